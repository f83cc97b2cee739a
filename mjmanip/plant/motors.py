"""The motor terms of a robot that servoes a task: the CRS A465's DC motors [V App. A] behind gears
scaled to the robot's gravity load (:func:`scaled_crs_motors`, the rule every pipeline robot gets),
a design's own choice of gear and motor size on top of it (:class:`MotorChoice`: the torque–speed
trade and the mass a larger motor adds), and the CRS's own motors (:func:`crs_motors`).
docs/pipeline.md ("Motors") and docs/codesign.md explain the rule and the choice."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from ..model import crs_a465 as crs
from ..model.dh import DHRobot

__all__ = ["CRS_PLANT", "MOTOR_MASS_KG", "GEAR_FACTOR_RANGE", "MOTOR_SIZE_RANGE", "MotorChoice", "MotorScaling",
           "gravity_moments", "scaled_crs_motors", "crs_motors"]

#: The CRS A465 thesis plant [V App. A]: the reference of the motor scaling (its joints 1, 2, 3), of the
#: marker's size and of the gain transfer.
CRS_PLANT = crs.crs_a465("thesis")


def _subtree(model: mujoco.MjModel, body: int) -> np.ndarray:
    ids = []
    for b in range(1, model.nbody):
        a = b
        while a > 0 and a != body:
            a = model.body_parentid[a]
        if a == body:
            ids.append(b)
    return np.array(ids)


def gravity_moments(robot: DHRobot, Q: np.ndarray, *, g: float | None = None) -> np.ndarray:
    """Worst-case static gravity load per joint over the configurations ``Q`` (k, n).

    Revolute joint j: ``g · ‖z_j × Σ_{i ≥ j} m_i (c_i − p_j)‖`` — the gravity torque the joint would
    carry if its axis were horizontal (N·m); prismatic joint: ``g · Σ_{i ≥ j} m_i`` (N). ``g``
    defaults to the magnitude of the robot's gravity.
    """
    model = robot.to_model(scene=False, marker=False)
    data = mujoco.MjData(model)
    g = float(np.linalg.norm(robot.gravity)) if g is None else float(g)
    subs = [_subtree(model, int(model.jnt_bodyid[j])) for j in range(model.njnt)]
    S = np.zeros(model.njnt)
    for q in np.atleast_2d(Q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for j, sub in enumerate(subs):
            m = model.body_mass[sub]
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                first = (m[:, None] * (data.xipos[sub] - data.xanchor[j])).sum(axis=0)
                S[j] = max(S[j], g * float(np.linalg.norm(np.cross(data.xaxis[j], first))))
            else:
                S[j] = max(S[j], g * float(m.sum()))
    return S


#: The mass of one CRS A465 joint motor with its gearhead (kg) in the motor choice's cost: the links'
#: masses carry motors of the CRS's size; a motor σ times larger adds (σ − 1) × this at its joint. An
#: assumption of this model — neither thesis gives the motors' masses.
MOTOR_MASS_KG = 0.5
#: The range of a motor choice: gear factors (× the rule's transmission) and motor sizes (× the CRS's).
GEAR_FACTOR_RANGE = (0.25, 4.0)
MOTOR_SIZE_RANGE = (1.0, 4.0)


@dataclass(frozen=True)
class MotorChoice:
    """A design's motors, on top of the CRS-motor rule (:func:`scaled_crs_motors`).

    gear_factor : per joint (or one for all), the transmission × the rule's k_j: a lower gear gives
        more speed per volt and less torque (the no-load speed × 1/γ, the stall torque × γ; reflected
        rotor inertia and back-EMF damping × γ²).
    motor_size : per joint (or one for all), the motor × the CRS's: torque per volt, back-EMF
        damping, rotor inertia and Coulomb friction × σ (the no-load speed kept), and (σ − 1) ×
        :data:`MOTOR_MASS_KG` more mass at its joint — joint j+1's motor rides on link j at the
        origin of frame j; joint 1's stands on the base.
    """

    gear_factor: float | tuple[float, ...] = 1.0
    motor_size: float | tuple[float, ...] = 1.0

    def __post_init__(self) -> None:
        for name, (lo, hi) in (("gear_factor", GEAR_FACTOR_RANGE), ("motor_size", MOTOR_SIZE_RANGE)):
            value = getattr(self, name)
            try:
                v = np.asarray(value, float)
            except (TypeError, ValueError):
                v = np.array([np.nan])
            if v.ndim > 1 or v.size == 0 or not np.all(np.isfinite(v)) or np.any(v < lo) or np.any(v > hi):
                raise ValueError(f"MotorChoice: {name} must be one number or one per joint, each in [{lo:g}, {hi:g}], "
                                 f"got {value!r}")
            object.__setattr__(self, name, float(v) if v.ndim == 0 else tuple(v.tolist()))

    def per_joint(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(γ, σ) as arrays of ``n`` (one number applies to every joint)."""
        out = []
        for name, value in (("gear_factor", self.gear_factor), ("motor_size", self.motor_size)):
            v = np.asarray(value, float)
            if v.ndim == 1 and v.shape != (n,):
                raise ValueError(f"MotorChoice: {name} has {v.size} values; the robot has {n} joints (give one "
                                 f"number, or one per joint)")
            out.append(np.broadcast_to(v, (n,)).astype(float))
        return out[0], out[1]

    def with_masses(self, robot: DHRobot) -> DHRobot:
        """``robot`` carrying the extra mass of its larger motors (class docstring)."""
        _, sigma = self.per_joint(robot.n)
        links = list(robot.links)
        for j in range(1, robot.n):  # joint j + 1's motor (sigma[j]) rides on link j (links[j - 1]) at frame j
            links[j - 1] = links[j - 1].with_point_mass((sigma[j] - 1.0) * MOTOR_MASS_KG)
        return robot.replace(links=links)

    def as_dict(self) -> dict:
        return {"gear_factor": np.atleast_1d(self.gear_factor).tolist(),
                "motor_size": np.atleast_1d(self.motor_size).tolist()}


@dataclass(frozen=True)
class MotorScaling:
    """The motor terms given to a robot (per joint) and why.

    ``k`` is the gear scale relative to the CRS A465 joint the motor is taken from (``crs_joint``,
    1-based), ``moment`` the joint's worst-case gravity load over the task (N·m or N) and
    ``crs_moment`` the CRS joint's at its home pose. The DC motor's torque–speed line at the joint,
    τ = gear · v − damping · q̇ (back-EMF folded into the damping [V A.1]), is explicit in
    ``stall_torque`` (gear × the voltage limit) and ``no_load_speed`` (stall torque / damping).
    ``choice`` is the design's :class:`MotorChoice` (None: the rule alone) and ``added_mass`` the
    mass its motors add per joint (kg).
    """

    k: np.ndarray
    crs_joint: np.ndarray
    moment: np.ndarray
    crs_moment: np.ndarray
    gear: np.ndarray
    ctrlrange: tuple[float, float]
    armature: np.ndarray
    damping: np.ndarray
    frictionloss: np.ndarray
    rule: str
    choice: MotorChoice | None = None
    added_mass: np.ndarray | None = None

    @property
    def stall_torque(self) -> np.ndarray:
        return self.gear * float(self.ctrlrange[1])

    @property
    def no_load_speed(self) -> np.ndarray:
        return self.stall_torque / self.damping

    def as_dict(self) -> dict:
        d = {}
        for f in self.__dataclass_fields__:
            v = getattr(self, f)
            d[f] = v.tolist() if isinstance(v, np.ndarray) else v.as_dict() if isinstance(v, MotorChoice) else v
        d["stall_torque"], d["no_load_speed"] = self.stall_torque.tolist(), self.no_load_speed.tolist()
        return d


@lru_cache(maxsize=1)
def _crs_reference_moments() -> np.ndarray:
    return gravity_moments(CRS_PLANT, crs.Q_HOME)


def scaled_crs_motors(robot: DHRobot, Q: np.ndarray, *, k_floor: float = 0.01,
                      choice: MotorChoice | None = None) -> tuple[DHRobot, MotorScaling]:
    """Give ``robot`` the CRS A465's motors [V App. A] behind gears scaled to its size and mass.

    Joint j takes the motor of CRS joint min(j, 3) (voltage input, ±70 V, Ka/Ra of [V A.1]) behind a
    transmission k_j times the CRS one, k_j = S_j / S_crs, with S the worst-case gravity load of
    :func:`gravity_moments` (the robot's over the configurations ``Q``, the CRS's at home), so the
    voltage range keeps the CRS's headroom over gravity. A transmission k times stronger reflects
    the same motor as gear × k, rotor inertia (armature) and viscous friction × k², Coulomb
    friction × k; a prismatic joint gets the same with k in 1/m (a screw). k_j is floored at
    ``k_floor`` × max k (a joint without gravity load, e.g. a vertical-axis tool roll).
    With a :class:`MotorChoice` (``robot`` already carrying its motors' mass,
    :meth:`MotorChoice.with_masses`, as :func:`prepare` gives it) each joint's transmission is γ_j k_j
    and its motor σ_j times the CRS's: gear × γσ, armature and damping × γ²σ, Coulomb friction × γσ.
    """
    gamma, sigma = (np.ones(robot.n), np.ones(robot.n)) if choice is None else choice.per_joint(robot.n)
    S = gravity_moments(robot, Q)
    crs_joint = np.minimum(np.arange(robot.n), 2)
    S_ref = _crs_reference_moments()[crs_joint]
    k = S / S_ref
    k = np.maximum(k, k_floor * max(float(k.max()), 1e-9))
    kg = k * gamma
    base = [CRS_PLANT.links[j] for j in crs_joint]
    gear = np.array([b.gear for b in base]) * kg * sigma
    arm = np.array([b.armature for b in base]) * kg ** 2 * sigma
    damp = np.array([b.damping for b in base]) * kg ** 2 * sigma
    fric = np.array([b.frictionloss for b in base]) * kg * sigma
    rng = CRS_PLANT.links[0].ctrlrange
    links = [l.with_(gear=float(gear[j]), ctrlrange=rng, armature=float(arm[j]), damping=float(damp[j]),
                     frictionloss=float(fric[j])) for j, l in enumerate(robot.links)]
    rule = ("CRS A465 motor of joint min(j,3) behind a gear k_j = S_j/S_crs; gear×k, armature×k², damping×k², "
            "frictionloss×k; ±70 V")
    added = None
    if choice is not None:
        rule += "; the design's motors: transmission γ_j k_j, motor σ_j × the CRS's (gear×γσ, armature, damping×γ²σ)"
        added = np.array([(sigma[j] - 1.0) * MOTOR_MASS_KG for j in range(robot.n)])
    scaling = MotorScaling(k, crs_joint + 1, S, S_ref, gear, rng, arm, damp, fric, rule, choice, added)
    return robot.replace(links=links), scaling


def crs_motors(robot: DHRobot) -> MotorScaling:
    """The CRS A465's own motor terms, in the :class:`MotorScaling` form (k = 1)."""
    n = robot.n
    one = np.ones(n)
    return MotorScaling(one, np.arange(1, n + 1), _crs_reference_moments(), _crs_reference_moments(),
                        np.array([l.gear for l in robot.links]), robot.links[0].ctrlrange,
                        np.array([l.armature for l in robot.links]), np.array([l.damping for l in robot.links]),
                        np.array([l.frictionloss for l in robot.links]), "the CRS A465's own motors [V App. A]")
