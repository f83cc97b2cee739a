"""The closed loop linearised at the goal: spectral radius of one sampling period, per sampling
configuration (docs/control.md) — the loop's own step (:meth:`mjmanip.servo.loop.ServoLoop.step`)
differentiated, nothing re-implemented."""
from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np

from ..model.crs_a465 import Q_HOME
from ..vision.features import image_point
from ..vision.sensors import ClosedFormSensor
from .experiments import ServoConfig, thesis_plant
from .loop import Goal, GoalSchedule, ServoLoop, StopRules
from .plant import build_loop

__all__ = ["goal_configuration", "linearised_stability"]


def goal_configuration(config: ServoConfig, *, tol: float = 1e-9) -> np.ndarray:
    """q_f with y(q_f) = y_f (closed-form projection), by damped Newton from home."""
    plant = thesis_plant(config)
    model, data = plant.scene()
    sensor = ClosedFormSensor(model, plant.rig)
    y_goal = np.asarray(config.y_goal, dtype=float)

    def y_of(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        return sensor.true_y(data)[0]

    q = Q_HOME.copy()
    for _ in range(100):
        r = y_of(q) - y_goal
        if np.linalg.norm(r) < tol:
            break
        Jy = np.column_stack([(y_of(q + 1e-6 * e) - y_of(q - 1e-6 * e)) / 2e-6 for e in np.eye(3)])
        step = np.linalg.solve(Jy, -r)
        q = q + step * min(1.0, 0.2 / max(np.abs(step).max(), 1e-12))
    return q


def _loop_at_equilibrium(cfg: ServoConfig, M_scale: float):
    """(loop, servo, M_true, q_f) of ``cfg``'s closed loop at rest at the goal q_f: y = y_f, q̇ = 0, σ
    holding gravity (Coulomb friction removed: it is not differentiable at rest)."""
    q_f = goal_configuration(cfg)
    plant = thesis_plant(cfg)
    model, data = plant.scene()
    model.dof_frictionloss[:] = 0.0
    sensor = ClosedFormSensor(model, plant.rig)
    y_goal = np.asarray(cfg.y_goal, dtype=float)
    data.qpos[:] = q_f
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    v_eq = data.qfrc_bias.copy() / model.actuator_gear[:, 0]  # equilibrium voltages
    M_true = None
    if cfg.sampling_config.predict:
        x0 = data.geom_xpos[sensor.gid].copy()
        cols = []
        for e in np.eye(3):
            yp = image_point(sensor.project(x0 + 1e-6 * e)[0].copy())
            ym = image_point(sensor.project(x0 - 1e-6 * e)[0].copy())
            cols.append((yp - ym) / 2e-6)
        M_true = np.column_stack(cols)
    # the sgn term is not differentiable at rest: the linearised loop leaves it out
    spec = replace(plant.servo, sgn_gain=0.0, M0=None if M_true is None else M_scale * M_true)
    plant = replace(plant, servo=spec, measurement="closed-form", pixel_noise_px=0.0, drop_prob=0.0, blackout=None,
                    stops=StopRules(max_lost_s=None, max_saturated_s=None), log_every=0)
    loop = build_loop(plant, GoalSchedule([Goal(y_goal)], advance=False), model=model, data=data)
    servo = loop.servo
    law = servo.law
    tau_eq = v_eq * (law.volt_to_torque if cfg.output == "torque" else 1.0)
    J = law.jacobian(q_f)
    A = law.gains.diagonal("k_p", 3)[:, None] * (J.T @ law.image_map.T)
    s0_eq = np.linalg.solve(A, -tau_eq)
    sigma_eq = s0_eq / np.array(cfg.gains.k_gamma)
    data.time = 0.0
    loop.start(y0=y_goal, law_kwargs={"sigma0": sigma_eq})
    return loop, servo, M_true, q_f


def _monodromy(loop: ServoLoop, servo, n_period: int, h: float) -> tuple[np.ndarray, float]:
    """(Phi, drift): the product of the loop's one-step Jacobians (central differences, step
    h·max(1, |x_i|)) over one regular period from the equilibrium, and how far (max |Δq|, |Δq̇|)
    the nominal run drifts from it meanwhile."""
    model, data = loop.model, loop.data

    def full_state() -> np.ndarray:
        return np.concatenate([data.qpos, data.qvel, servo.get_state()])

    def set_full(xv: np.ndarray) -> None:
        data.qpos[:] = xv[0:3]
        data.qvel[:] = xv[3:6]
        servo.set_state(xv[6:])

    # the step right after reset only applies the reset output: run one period (at rest, it stays
    # at the equilibrium) so that the analysed period is a regular one
    mujoco.mj_forward(model, data)
    for _ in range(n_period):
        loop.step()
    x_eq = full_state()
    n = len(x_eq)
    Phi = np.eye(n)
    residual = 0.0
    for k in range(n_period):
        snap = servo.snapshot()
        t_k = float(data.time)
        x_k = full_state()
        Jk = np.zeros((n, n))
        for i in range(n):
            hi = h * max(1.0, abs(x_k[i]))
            outs = []
            for sgn in (1.0, -1.0):
                servo.restore(snap)
                data.time = t_k
                xp = x_k.copy()
                xp[i] += sgn * hi
                set_full(xp)
                mujoco.mj_forward(model, data)
                loop.step()
                outs.append(full_state())
            Jk[:, i] = (outs[0] - outs[1]) / (2 * hi)
        servo.restore(snap)
        data.time = t_k
        set_full(x_k)
        mujoco.mj_forward(model, data)
        loop.step()
        residual = max(residual, float(np.abs(full_state()[:6] - x_eq[:6]).max()))
        Phi = Jk @ Phi
    return Phi, residual


def linearised_stability(config: ServoConfig, *, M_scale: float = 1.0, h: float = 1e-6,
                         return_matrix: bool = False) -> dict:
    """Spectral radius of the sampled-data loop linearised at the goal.

    The whole loop as implemented — MuJoCo step (Coulomb friction removed: it is not
    differentiable at rest), closed-form camera, the law under its sampling with its holds and
    timers, the switching term dropped (sgn has zero derivative off s1 = 0) — is differentiated by
    central finite differences, one loop step at a time, at the equilibrium (y = y_f, q̇ = 0, σ
    holding gravity), and the step Jacobians are multiplied over one period of the sampling
    pattern (LCM of the camera and controller periods). For ``multirate`` the predictor's M̂ is
    frozen at ``M_scale`` × the true image Jacobian at the goal. The autonomous s_d states
    (e^{−k t}, identically 0 with s(0) = 0) are left out of the spectrum.

    Returns ``rho`` (per period), ``period_s``, ``rho_per_50ms`` = rho^(0.05/period) (comparable
    across samplings), ``growth_per_s`` = ln(rho)/period and the dominant eigenvalues (and with
    ``return_matrix`` the monodromy matrix ``Phi`` and its ``state_labels``).
    """
    cfg = replace(config, measurement="closed-form", pixel_noise_px=0.0, drop_prob=0.0, blackout=None)
    loop, servo, M_true, q_f = _loop_at_equilibrium(cfg, M_scale)
    s = cfg.sampling_config
    periods = [int(round((p or cfg.timestep) / cfg.timestep)) for p in (s.camera_period, s.control_period)]
    n_period = math.lcm(*periods)
    Phi, residual = _monodromy(loop, servo, n_period, h)
    n = len(Phi)
    # s_d = s(0) e^{−kt} is autonomous (block-triangular Phi): its e^{−kT} is not a loop mode
    keep = [i for i in range(n) if not (12 + 6 <= i < 15 + 6)]
    eig = np.linalg.eigvals(Phi[np.ix_(keep, keep)])
    order = np.argsort(-np.abs(eig))
    rho = float(np.abs(eig[order[0]]))
    period = n_period * cfg.timestep
    extra = {}
    if return_matrix:
        labels = ([f"q{i}" for i in (1, 2, 3)] + [f"qd{i}" for i in (1, 2, 3)]
                  + [f"{v}{i}" for v in ("yhat", "intz", "sigma", "yd", "sd", "yin") for i in (1, 2, 3)]
                  + [f"{v}{i}" for v in ("yheld", "vheld") for i in (1, 2, 3)]
                  + ([f"{v}{i}" for v in ("anchor", "disp", "pprev", "pending") for i in (1, 2, 3)]
                     if servo.predictor is not None else []))
        extra = dict(Phi=Phi, state_labels=labels)
    return dict(
        **extra,
        sampling=s.name, output=cfg.output, test=cfg.test, period_s=period, rho=rho,
        rho_per_50ms=rho ** (0.05 / period), growth_per_s=math.log(rho) / period if rho > 0 else -math.inf,
        stable=rho < 1.0, dominant=[complex(e) for e in eig[order[:4]]], equilibrium_drift=residual,
        q_goal=q_f.tolist(), M_scale=M_scale if M_true is not None else None,
    )
