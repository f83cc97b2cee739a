<mujoco model="crs_a465_scene">
  <include file="crs_a465.xml" />
  <visual>
    <global offwidth="2452" offheight="1026" />
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" width="64" height="64" rgb1="0.8 0.82 0.85" rgb2="0.55 0.57 0.6" />
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.62 0.64 0.66" rgb2="0.56 0.58 0.6" mark="edge" markrgb="0.5 0.52 0.54" />
    <material name="floor" texture="grid" texrepeat="8 8" texuniform="true" reflectance="0" specular="0" />
  </asset>
  <worldbody>
    <light name="top" pos="0 0 2.133" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.6 0.6 0.6" />
    <geom name="floor" type="plane" size="2.133 2.133 0.05" pos="0 0 -0.3555" material="floor" contype="0" conaffinity="0" />
    <geom name="pedestal" type="cylinder" class="visual" material="base" fromto="0 0 -0.3555 0 0 0" size="0.0474" />
    <camera name="cam1" pos="0.406 1.788 0.305" xyaxes="-1 0 0 0 0 1" focalpixel="3478.26 3478.26" sensorsize="0.00845940211485053 0.00353970088492522" resolution="2452 1026" principal="0 0" />
    <camera name="cam2" pos="0.5 0 1.788" xyaxes="1 0 0 0 1 0" focalpixel="3478.26 3478.26" sensorsize="0.00845940211485053 0.00353970088492522" resolution="2452 1026" principal="0 0" />
  </worldbody>
</mujoco>
