"""Classic uncalibrated image-based visual servoing for an eye-to-hand rig: an image Jacobian
estimated online (Broyden), a joint-velocity command, an inner joint-velocity loop on the motors.

On ``VisualServo-v0`` observations only (image point, visibility, encoders, goal, frame age):

1. **Exploration** (``explore_s`` per joint, at the start): each joint in turn is driven at
   ``explore_speed`` rad/s, and the image change between the frames before and after gives the
   column of the initial Jacobian estimate Ĵ (∂y/∂q, px/rad). No camera or kinematic model is used.
2. **Servo** at every fresh frame: q̇_ref = −λ Ĵ⁺ (y − y_f), scaled so that no joint exceeds
   ``max_speed``; the Broyden rank-one update Ĵ ← Ĵ + ((Δy − Ĵ Δq) Δqᵀ) / (Δqᵀ Δq) with the image and
   joint changes since the previous frame (skipped when the arm barely moved). With a coordinate
   not seen, the command is zero.
3. **Inner loop** every control period: a PI on the joint-velocity error, plus the motors' viscous
   friction as feed-forward (motor data: the gear N·m/V and the viscous coefficient, from the
   robot's actuators; nothing of the arm's inertia or gravity — the integral holds gravity),
   saturated at the motors' voltage range.
"""
from __future__ import annotations

import numpy as np

from mjmanip.control.laws import motor_constants
from mjmanip.model.dh import DHRobot
from mjmanip.util.checks import number

__all__ = ["BroydenIBVS", "RLSIBVS"]


def _per_joint(value, name: str, n: int, *, positive: bool) -> np.ndarray:
    try:
        v = np.asarray(value, float)
    except (TypeError, ValueError):
        v = None
    ok = v is not None and v.shape in ((), (n,)) and np.all(np.isfinite(v)) and np.all(v > 0 if positive else v >= 0)
    if not ok:
        raise ValueError(f"BroydenIBVS: {name} must be a {'positive' if positive else 'non-negative'} finite number "
                         f"or {n} of them (one per joint), got {value!r}")
    return np.broadcast_to(v, (n,)).copy()


class BroydenIBVS:
    """Uncalibrated IBVS with a Broyden image Jacobian (module docstring).

    Parameters
    ----------
    robot : the robot (only its motor constants — gear, viscous friction, voltage range — are used).
    control_period : the environment's step, s.
    gain : λ, 1/s.   max_speed : joint-speed bound of the command, rad/s.
    kv, ki : the inner loop's PI gains, N·m·s/rad and N·m/rad (a scalar, or one per joint).
    explore_speed, explore_s : the exploratory motion.
    """

    name = "ibvs-broyden"

    def __init__(self, robot: DHRobot, control_period: float, *, gain: float = 1.5, max_speed: float = 0.6,
                 kv=60.0, ki=600.0, explore_speed: float = 0.25, explore_s: float = 0.2) -> None:
        self.dt = number(control_period, "control_period", positive=True)
        self.gain = number(gain, "gain", positive=True)
        self.max_speed = number(max_speed, "max_speed", positive=True)
        self.kv, self.ki = _per_joint(kv, "kv", robot.n, positive=True), _per_joint(ki, "ki", robot.n, positive=False)
        self.explore_speed = number(explore_speed, "explore_speed", positive=True)
        self.explore_s = number(explore_s, "explore_s", positive=True)
        self.n = robot.n
        self.gear, self.vmax = motor_constants(robot)
        self.damping = np.array([l.damping for l in robot.links], float)
        self.reset_state()

    def reset_state(self) -> None:
        self.t = 0.0
        self.J = np.zeros((3, self.n))
        self.q_prev = None
        self.qd_ref = np.zeros(self.n)
        self.integral = np.zeros(self.n)
        self.frame_y = None
        self.frame_q = None

    def reset(self, obs: dict) -> None:
        """Start an episode from the reset observation."""
        self.reset_state()
        self.goal = np.asarray(obs["goal"], float)
        self.q_prev = np.asarray(obs["qpos"], float).copy()
        y = self._y(obs)
        if y is not None:
            self.frame_y, self.frame_q = y, self.q_prev.copy()

    @staticmethod
    def _y(obs: dict) -> np.ndarray | None:
        vis = np.asarray(obs["visible"], bool)
        if not vis.all():
            return None
        return np.asarray(obs["image_coords"][:3], float).copy()

    def _exploring(self) -> int:
        """Index of the joint being explored now, or -1 when exploration is over."""
        k = int(self.t // self.explore_s)
        return k if k < self.n else -1

    def __call__(self, obs: dict) -> np.ndarray:
        q = np.asarray(obs["qpos"], float)
        qd = (q - self.q_prev) / self.dt if self.q_prev is not None else np.zeros(self.n)
        self.q_prev = q.copy()
        fresh = float(obs["frame_age"][0]) < 0.5 * self.dt
        y = self._y(obs)
        j = self._exploring()
        if j >= 0:
            self.qd_ref = np.zeros(self.n)
            self.qd_ref[j] = self.explore_speed
        if fresh:
            self._on_frame(y, q, j)
        self.t += self.dt
        # inner loop: motor friction feed-forward + PI on the velocity error
        err = self.qd_ref - qd
        self.integral += err * self.dt
        tau = self.damping * self.qd_ref + self.kv * err + self.ki * self.integral
        v = np.clip(tau / self.gear, -self.vmax, self.vmax)
        # anti-windup: stop integrating where the motor is saturated in the error's direction
        sat = (np.abs(v) >= self.vmax) & (np.sign(err) == np.sign(v))
        self.integral[sat] -= err[sat] * self.dt
        return v

    def _command(self, y: np.ndarray | None) -> None:
        """The joint-speed reference of the frame y: −gain Ĵ⁺ (y − y*), scaled into the speed limit
        (zero until Ĵ has been estimated, and while the marker is not seen)."""
        if y is None or not np.any(self.J):
            self.qd_ref = np.zeros(self.n)
            return
        cmd = -self.gain * (np.linalg.pinv(self.J, rcond=1e-3) @ (y - self.goal))
        peak = float(np.max(np.abs(cmd)))
        self.qd_ref = cmd * (self.max_speed / peak) if peak > self.max_speed else cmd

    def _on_frame(self, y: np.ndarray | None, q: np.ndarray, exploring: int) -> None:
        if self.frame_y is not None and y is not None:
            dy, dq = y - self.frame_y, q - self.frame_q
            if dq @ dq > 1e-8:  # Broyden's rank-one update (from Ĵ = 0 the first one-joint motion gives its column)
                self.J += np.outer(dy - self.J @ dq, dq) / (dq @ dq)
        if y is not None:
            self.frame_y, self.frame_q = y.copy(), q.copy()
        if exploring < 0:
            self._command(y)


class RLSIBVS(BroydenIBVS):
    """Uncalibrated IBVS with the image Jacobian estimated by recursive least squares with a
    forgetting factor and a motion threshold — the dynamic quasi-Newton estimator of Piepmeier,
    McMurray & Lipkin (IEEE T-RA 20(1), 2004) for a static goal (its ∂y/∂t term is zero here) — in
    place of :class:`BroydenIBVS`'s per-frame Broyden step. Exploration, the servo law and the
    inner loop are :class:`BroydenIBVS`'s.

    The estimator, at a new frame (a ``frame_age`` that did not grow):

    * the frame's joint position is the encoders' ``frame_age`` ago (from the encoder history; the
      environment's ``frame_age`` counts from a frame's delivery, so under latency the image is
      still older than its joints — the latency family is this estimator's limit too);
    * the update waits until the joints have moved at least ``min_motion`` rad (2-norm) from the
      last update's frame, then uses the whole change Δq, Δy since then: the pixel noise enters
      Δy once per ``min_motion`` of motion instead of once per frame;
    * Ĵ ← Ĵ + (Δy − Ĵ Δq) Δqᵀ P / (μ + Δqᵀ P Δq),  P ← (P − P Δq Δqᵀ P / (μ + Δqᵀ P Δq)) / μ,
      P₀ = ``p0`` I (from Ĵ = 0 the first one-joint motion gives that joint's column, as Broyden), the
      forgetting factor μ = ``forgetting``, and P's eigenvalues capped at ``p0`` (no wind-up along
      directions the motion does not excite).

    Parameters (beyond :class:`BroydenIBVS`'s): ``forgetting`` μ ∈ (0, 1]; ``min_motion`` rad;
    ``p0`` (rad⁻²).
    """

    name = "ibvs-rls"

    def __init__(self, robot: DHRobot, control_period: float, *, forgetting: float = 0.95, min_motion: float = 0.02,
                 p0: float = 1e4, explore_s: float = 0.3, **kwargs) -> None:
        self.forgetting = number(forgetting, "forgetting", positive=True)
        if self.forgetting > 1:
            raise ValueError(f"RLSIBVS: forgetting must be in (0, 1], got {forgetting!r}")
        self.min_motion = number(min_motion, "min_motion", positive=True)
        self.p0 = number(p0, "p0", positive=True)
        super().__init__(robot, control_period, explore_s=explore_s, **kwargs)

    def reset_state(self) -> None:
        super().reset_state()
        self.P = self.p0 * np.eye(self.n)
        self.q_hist: list[np.ndarray] = []
        self.last_age = np.inf

    def reset(self, obs: dict) -> None:
        super().reset(obs)
        self.q_hist = [self.q_prev.copy()]
        self.last_age = float(obs["frame_age"][0])

    def __call__(self, obs: dict) -> np.ndarray:
        q = np.asarray(obs["qpos"], float)
        self.q_hist.append(q.copy())
        if len(self.q_hist) > 2000:
            del self.q_hist[:1000]
        age = float(obs["frame_age"][0])
        new = age < self.last_age + 0.5 * self.dt  # a new frame arrived (its age did not grow)
        self.last_age = age
        self._frame_q_now = self.q_hist[-1 - min(int(round(age / self.dt)), len(self.q_hist) - 1)]
        # BroydenIBVS.__call__ calls _on_frame only for frames taken this period: pass the test's verdict
        obs = dict(obs)
        obs["frame_age"] = np.array([0.0 if new else np.inf])
        return super().__call__(obs)

    def _on_frame(self, y: np.ndarray | None, q: np.ndarray, exploring: int) -> None:
        qf = self._frame_q_now
        if y is not None and self.frame_y is not None:
            dy, dq = y - self.frame_y, qf - self.frame_q
            if np.linalg.norm(dq) >= self.min_motion:
                Pdq = self.P @ dq
                den = self.forgetting + dq @ Pdq
                self.J += np.outer(dy - self.J @ dq, Pdq) / den
                P = (self.P - np.outer(Pdq, Pdq) / den) / self.forgetting
                w, V = np.linalg.eigh(0.5 * (P + P.T))
                self.P = (V * np.clip(w, 1e-9, self.p0)) @ V.T
                self.frame_y, self.frame_q = y.copy(), qf.copy()
        elif y is not None:
            self.frame_y, self.frame_q = y.copy(), qf.copy()
        if exploring < 0:
            self._command(y)
