<mujoco model="crs_a465_physical">
  <compiler angle="radian" autolimits="true" />
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81" />
  <visual>
    <global offwidth="640" offheight="480" />
    <quality shadowsize="0" />
    <headlight ambient="0.3 0.3 0.3" diffuse="0.5 0.5 0.5" specular="0 0 0" />
    <rgba haze="0.9 0.9 0.9 1" />
  </visual>
  <asset>
    <material name="link" rgba="0.78 0.8 0.82 1" specular="0.2" shininess="0.2" />
    <material name="joint" rgba="0.22 0.3 0.45 1" specular="0.2" shininess="0.2" />
    <material name="base" rgba="0.3 0.3 0.32 1" specular="0.1" />
    <material name="marker" rgba="1 0 1 1" emission="1" specular="0" shininess="0" reflectance="0" />
  </asset>
  <default>
    <default class="crs_a465_physical">
      <joint limited="false" />
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0" material="link" />
      </default>
      <default class="marker">
        <geom type="sphere" contype="0" conaffinity="0" group="1" density="0" material="marker" size="0.01" />
      </default>
    </default>
  </default>
  <worldbody>
    <body name="base" childclass="crs_a465_physical">
      <geom name="base" class="visual" type="cylinder" material="base" pos="0 0 -0.0237" size="0.0474 0.0237" />
      <body name="link1">
        <inertial pos="0 0 -0.1" mass="6" diaginertia="0.04 0.04 0.04" />
        <joint name="joint1" type="hinge" axis="0 0 1" range="-3.05432619099008 3.05432619099008" limited="true" armature="1.21873715103686" damping="25" frictionloss="0.2" />
        <geom class="visual" type="cylinder" material="joint" size="0.029625 0.03081" />
        <body name="link2" quat="0.707106781186548 0.707106781186547 0 0">
          <inertial pos="0.12782619775739 0 0" mass="8" diaginertia="0.0662833333333332 0.568899627998263 0.626649627998263" quat="0.707106781186548 0 0 -0.707106781186547" />
          <joint name="joint2" type="hinge" axis="0 0 1" range="0 3.14159265358979" limited="true" armature="10.3216743020737" damping="35" frictionloss="2.5" />
          <geom class="visual" type="cylinder" material="joint" size="0.029625 0.03081" />
          <geom class="visual" type="capsule" fromto="0 0 0 0.305 0 0" size="0.0237" />
          <body name="link3" pos="0.305 0 0">
            <inertial pos="0.28032619775739 0 0" mass="4" diaginertia="0.00426666666666667 0.0570786666666667 0.0570786666666667" />
            <joint name="joint3" type="hinge" axis="0 0 1" range="-3.49065850398866 0.349065850398866" limited="true" armature="2.45114022473687" damping="36" frictionloss="2.5" />
            <geom class="visual" type="cylinder" material="joint" size="0.029625 0.03081" />
            <geom class="visual" type="capsule" fromto="0 0 0 0.3623 0 0" size="0.0237" />
            <site name="ee" size="0.005" group="3" rgba="0 1 0 0.5" pos="0.406 0 0" />
            <geom name="ee_marker" class="marker" pos="0.406 0 0" />
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="act1" joint="joint1" gear="16.952380952381" class="crs_a465_physical" ctrlrange="-70 70" ctrllimited="true" />
    <motor name="act2" joint="joint2" gear="16.952380952381" class="crs_a465_physical" ctrlrange="-70 70" ctrllimited="true" />
    <motor name="act3" joint="joint3" gear="16.952380952381" class="crs_a465_physical" ctrlrange="-70 70" ctrllimited="true" />
  </actuator>
  <keyframe>
    <key name="home" qpos="0 1.5707963267949 -1.5707963267949" />
  </keyframe>
</mujoco>
