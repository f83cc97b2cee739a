"""The observer-based sliding PID of [V ch. 3] for any number of image coordinates and joints.

:class:`ObserverPID` computes τ = −Kp J(q)ᵀ Gᵀ s0 [V 3.1] from the velocity field [V 3.3], the
observer [V 3.5–3.8] and the sliding PID [V 3.9–3.17], using only y, q and y_f; G is the image map
the law assumes (the thesis: R_θ' of [V 3.2], :func:`rotation_assumed`). Its states are integrated
exactly between calls with the previous input held; ``output="torque"`` sends τ through the motor
constant, ``output="volts"`` reads it as volts. For a robot: :func:`mjmanip.control.laws.thesis_law`.
The law, term by term, and its readings: docs/control.md §1.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..util.checks import choice, number, vector
from .gains import THESIS_GAINS, Gains

__all__ = ["velocity_field", "rotation_assumed", "expm", "ObserverPID"]

_OUTPUTS = ("torque", "volts")
# state layout, variable-major: x[m*v + axis] for v = ŷ, ∫z, σ, y_d, s_d
_NVAR = 5
# input layout: u[m*w + axis] for w = y, c (field term), y_f, sgn(s1)
_NIN = 4
_STATE_INDEX = {"y_hat": 0, "int_z": 1, "sigma": 2, "y_d": 3, "s_d": 4}


def velocity_field(y, y_d, y_goal, gains: Gains = THESIS_GAINS) -> np.ndarray:
    """ẏ_d = −k0 ỹ/(‖ỹ‖ + ε) − k1 (y_d − y_f), ỹ = y − y_f [V 3.3] (px/s).

    The field is driven by the *measured* y (it is time-independent: an interrupted motion resumes
    from where the robot is); with y held constant, y_d relaxes exponentially (rate k1) to
    ``y_f − (k0/k1) ỹ/(‖ỹ‖ + ε)``.
    """
    y, y_d, y_goal = (np.asarray(a, dtype=float) for a in (y, y_d, y_goal))
    e = y - y_goal
    return -gains.k0 * e / (np.linalg.norm(e) + gains.eps) - gains.k1 * (y_d - y_goal)


def rotation_assumed(theta1: float) -> np.ndarray:
    """R_θ' of [V 3.2] (= R_θ of [V 2.45]) for the assumed camera-one angle θ'1 (rad)."""
    c, s = math.cos(theta1), math.sin(theta1)
    return np.array([[-c, 0.0, s], [-s, 0.0, -c], [0.0, -1.0, 0.0]])


def expm(A: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (small dense matrices;
    accurate to round-off for the well-scaled matrices of this module)."""
    A = np.asarray(A, dtype=float)
    norm = np.abs(A).sum(axis=1).max() if A.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0)
    X = A / (2.0 ** s)
    E = np.eye(A.shape[0])
    term = np.eye(A.shape[0])
    for k in range(1, 20):
        term = term @ X / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


class ObserverPID:
    """The observer-based sliding PID of [V 3.1–3.17] with the velocity-field generator [V 3.3]
    (module docstring), on m image coordinates and n joints.

    Parameters
    ----------
    jacobian : callable ``J(q) -> (d, n)``: geometric Jacobian of the tool point(s) the image
        features follow (m/rad), from the law's own kinematic model of the robot.
    gains : :class:`~mjmanip.control.gains.Gains` (default Tables 4.6, 4.8).
    image_map : G, the (m, d) map from tool-point velocity to image velocity the law assumes
        (the thesis: R_θ' of :func:`rotation_assumed`); default the identity (m = d).
    output : ``"torque"`` (τ in N·m → ``v = τ / volt_to_torque``) or ``"volts"`` (τ read as volts).
    boundary_layer : 0 → ``sgn(s1)`` as printed [V 3.15]; φ > 0 → ``sat(s1/φ)`` (px/s).
    sgn_gain : factor on the switching term (1 as printed; 0 drops it, e.g. for linearisation).
    max_substep : largest integration sub-step of the internal states, s (≤ 1 ms default).
    v_max : voltage saturation, V (a number or one per joint; ``inf``: none).
    volt_to_torque : motor constant, N·m/V (a number or one per joint; 1: the output is the torque).
    point : optional ``p(q) -> (d,)``, the tool point(s) of ``jacobian`` from the same kinematic
        model (what the multirate predictor integrates, :class:`~mjmanip.control.sampled.SampledServo`).
    masked_map : optional ``keep -> G_keep`` (m, d): the image map to use when only the coordinates
        ``keep`` (bool, m) are in the output (:meth:`set_visible`); default G with the other rows
        zeroed. A law whose G mixes coordinates (a relative weighting) gives its own.

    Usage: :meth:`reset` then ``v = ctrl(t, y, q)`` at non-decreasing ``t``. After a call the
    internal signals of that instant are attributes (copies are in :meth:`signals`): ``y_hat``,
    ``y_d``, ``yd_dot``, ``yhat_dot``, ``z``, ``int_z``, ``s``, ``s_d``, ``s1``, ``sigma``, ``s0``,
    ``tau``, ``v`` (and ``v_unsat``).

    Raises
    ------
    ValueError : bad parameters; in calls, ``y``/``q`` of the wrong shape or not finite, or ``t``
        before the previous call (the message names the parameter).
    """

    def __init__(
        self,
        jacobian: Callable[[np.ndarray], np.ndarray],
        gains: Gains = THESIS_GAINS,
        *,
        image_map=None,
        output: str = "torque",
        boundary_layer: float = 0.0,
        sgn_gain: float = 1.0,
        max_substep: float = 1e-3,
        v_max=math.inf,
        volt_to_torque=1.0,
        point: Callable[[np.ndarray], np.ndarray] | None = None,
        masked_map: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        where = "ObserverPID"
        if not callable(jacobian):
            raise ValueError(f"{where}: jacobian must be a callable J(q) -> (d, n), got {type(jacobian).__name__}")
        if not isinstance(gains, Gains):
            raise ValueError(f"{where}: gains must be a mjmanip.control.Gains, got {type(gains).__name__}")
        choice(output, "output", _OUTPUTS, where=where)
        if image_map is not None:
            G = np.array(image_map, dtype=float)
            if G.ndim != 2 or G.size == 0 or not np.all(np.isfinite(G)):
                raise ValueError(f"{where}: image_map must be a finite (m, d) matrix, got shape {G.shape}")
            image_map = G
        if point is not None and not callable(point):
            raise ValueError(f"{where}: point must be a callable p(q) -> (d,), got {type(point).__name__}")
        self.jacobian = jacobian
        self.point = point
        self.gains = gains
        self.image_map = image_map
        self.output = output
        self.boundary_layer = number(boundary_layer, "boundary_layer", where=where, nonneg=True)
        self.sgn_gain = number(sgn_gain, "sgn_gain", where=where, nonneg=True)
        self.max_substep = number(max_substep, "max_substep", where=where, positive=True)
        self.v_max = np.atleast_1d(vector(v_max, "v_max", [(), None], where=where, positive=True, finite=False,
                                          what="a positive number or one per joint (inf: none)"))
        self.volt_to_torque = np.atleast_1d(vector(volt_to_torque, "volt_to_torque", [(), None], where=where,
                                                   positive=True, what="a positive finite number or one per joint"))
        self._out_scale = 1.0 / self.volt_to_torque if output == "torque" else np.ones(1)
        self.m: int | None = None if image_map is None else image_map.shape[0]
        #: ``keep -> G``: the image map for the coordinates ``keep`` alone (None: G with the other
        #: rows zeroed); :meth:`set_visible` uses it
        self.masked_map = masked_map
        self.visible: np.ndarray | None = None  # None: every coordinate in the output
        self._t: float | None = None
        self._disc: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        if self.m is not None:
            self._setup(self.m)

    # -- dimensions and the linear part ------------------------------------------------------------
    def _setup(self, m: int) -> None:
        g = self.gains
        self.m = m
        self._Kp = np.zeros(0)  # Kp acts on joints: sized to n at the first output (see _output)
        self._kd = g.k_d
        self._lz = g.diagonal("lambda_z", m)
        self._ly = g.diagonal("lambda_y", m)
        self._kb = g.diagonal("k_beta", m)
        self._kg = g.diagonal("k_gamma", m)
        self._kdlz, self._lzkd = self._kd * self._lz, self._lz + self._kd  # k_d Λz and Λz + k_d, once
        self._A, self._B = self._continuous_matrices()
        self._disc = {}
        self._last_disc: tuple | None = None  # (h, [Φ | Γ]) of the last call: the loop's h rarely changes
        self.x = np.zeros(_NVAR * m)
        self._y_in = np.zeros(m)
        # the step's work buffer z = [x, y, c, y_f, sgn(s1)] (9m): one product [Φ | Γ] z integrates a
        # sub-step, and the linear signals are rows on z[:6m] = [x, y] (a benchmark showed the per-call
        # overhead of a dozen small numpy operations dominating the 1 kHz step)
        self._z = np.zeros((_NVAR + _NIN) * m)
        self._zy = self._z[_NVAR * m:(_NVAR + 1) * m]
        self._zc, self._zf = self._z[(_NVAR + 1) * m:(_NVAR + 2) * m], self._z[(_NVAR + 2) * m:(_NVAR + 3) * m]
        self._zs, self._zxy = self._z[(_NVAR + 3) * m:], self._z[:(_NVAR + 1) * m]
        eye, lzkd = np.eye(m), np.diag(self._lzkd)
        # s1 = k_d Λz ∫z + (Λz + k_d) z and s0 = k_d Λz ∫z + k_d z + Kγ σ, z = y − ŷ [V 3.12, 3.17], on [x, y]
        self._S1 = np.hstack([-lzkd, np.diag(self._kdlz), np.zeros((m, 3 * m)), lzkd])
        self._S0 = np.hstack([-self._kd * eye, np.diag(self._kdlz), np.diag(self._kg), np.zeros((m, 2 * m)),
                              self._kd * eye])
        self._zero_signals()

    def _continuous_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """x' = A x + B u per axis for x = [ŷ, ∫z, σ, y_d, s_d], u = [y, c, y_f, sgn(s1)], c the held
        velocity-field term −k0 ỹ/(‖ỹ‖+ε); assembled variable-major (5m × 5m, 5m × 4m)."""
        g, m = self.gains, self.m
        kd, k1, k = g.k_d, g.k1, g.k
        A = np.zeros((_NVAR * m, _NVAR * m))
        B = np.zeros((_NVAR * m, _NIN * m))
        for a in range(m):
            ly, lz, kb = self._ly[a], self._lz[a], self._kb[a]
            Aa = np.array([
                [-ly - (lz + kd), kd * lz, 0.0, ly - k1, 1.0],  # [V 3.7–3.8] with ẏ_d of [V 3.3]
                [-1.0, 0.0, 0.0, 0.0, 0.0],                      # d∫z/dt = z
                [-kb * (lz + kd), kb * kd * lz, 0.0, 0.0, 0.0],  # [V 3.16], s1 = k_d Λz ∫z + (Λz + k_d) z
                [0.0, 0.0, 0.0, -k1, 0.0],                       # [V 3.3]
                [0.0, 0.0, 0.0, 0.0, -k],                        # [V 3.9]
            ])
            Ba = np.array([
                [lz + kd, 1.0, k1, 0.0],
                [1.0, 0.0, 0.0, 0.0],
                [kb * (lz + kd), 0.0, 0.0, self.sgn_gain],
                [0.0, 1.0, k1, 0.0],
                [0.0, 0.0, 0.0, 0.0],
            ])
            idx = m * np.arange(_NVAR) + a
            A[np.ix_(idx, idx)] = Aa
            B[np.ix_(idx, m * np.arange(_NIN) + a)] = Ba
        return A, B

    def _discrete(self, h: float) -> np.ndarray:
        """[Φ | Γ] of the exact zero-order-hold discretisation over a sub-step ``h`` (Van Loan)."""
        last = self._last_disc
        if last is not None and last[0] == h:
            return last[1]
        key = round(h, 12)
        K = self._disc.get(key)
        if K is None:
            n, p = self._B.shape
            M = np.zeros((n + p, n + p))
            M[:n, :n], M[:n, n:] = self._A * h, self._B * h
            K = np.ascontiguousarray(expm(M)[:n])  # [Φ | Γ]: x(h) = Φ x + Γ u
            if len(self._disc) > 64:
                self._disc.clear()
            self._disc[key] = K
        self._last_disc = (h, K)
        return K

    # -- lifecycle -------------------------------------------------------------------------------
    def _zero_signals(self) -> None:
        self._out = None  # (x, y, y_f) of the last output: the signals are derived from it on demand
        self._sig: dict[str, np.ndarray] | None = None
        self.s0 = np.zeros(self.m or 0)
        self.tau = np.zeros(0)
        self.v = np.zeros(0)
        self.v_unsat = np.zeros(0)

    def _signal(self, name: str) -> np.ndarray:
        """An internal signal at the last output (computed once per output, when first read: the
        control step itself needs only s0)."""
        if self._out is None:
            return np.zeros(self.m or 0)
        state = _STATE_INDEX.get(name)
        if state is not None:  # a state itself (what the loop logs): its slice of x, nothing derived
            m = self.m
            return self._out[0][state * m:(state + 1) * m]
        if self._sig is None:
            x, y, y_goal = self._out
            m, g = self.m, self.gains
            y_hat, int_z, sigma, y_d, s_d = x[0:m], x[m:2 * m], x[2 * m:3 * m], x[3 * m:4 * m], x[4 * m:5 * m]
            z = y - y_hat                                                    # [V 3.5]
            e = y - y_goal
            yd_dot = (-g.k0 / (math.sqrt(float(e @ e)) + g.eps)) * e - g.k1 * (y_d - y_goal)  # [V 3.3]
            yhat_dot = yd_dot - self._ly * (y_hat - y_d) + s_d + self._kdlz * int_z + self._lzkd * z
            s = yhat_dot - yd_dot + self._ly * (y_hat - y_d)                 # [V 3.10]
            self._sig = dict(y_hat=y_hat, int_z=int_z, sigma=sigma, y_d=y_d, s_d=s_d, z=z, yd_dot=yd_dot,
                             yhat_dot=yhat_dot, s=s, s1=s - s_d)
        return self._sig[name]

    y_hat = property(lambda self: self._signal("y_hat"), doc="ŷ at the last output, px.")
    int_z = property(lambda self: self._signal("int_z"), doc="∫z at the last output, px·s.")
    sigma = property(lambda self: self._signal("sigma"), doc="σ at the last output [V 3.16].")
    y_d = property(lambda self: self._signal("y_d"), doc="y_d at the last output, px.")
    s_d = property(lambda self: self._signal("s_d"), doc="s_d at the last output, px/s.")
    z = property(lambda self: self._signal("z"), doc="z = y − ŷ at the last output, px.")
    yd_dot = property(lambda self: self._signal("yd_dot"), doc="ẏ_d at the last output, px/s [V 3.3].")
    yhat_dot = property(lambda self: self._signal("yhat_dot"), doc="dŷ/dt at the last output, px/s.")
    s = property(lambda self: self._signal("s"), doc="s at the last output, px/s [V 3.10].")
    s1 = property(lambda self: self._signal("s1"), doc="s1 = s − s_d at the last output, px/s.")

    def reset(self, y0, y_goal, t0: float = 0.0, *, y_hat0=None, y_d0=None, s_init=None, sigma0=None,
              int_z0=None) -> None:
        """Initial conditions [V Table 4.7]: ŷ(0) = y_d(0) = y(0) (default ``y0``), s(0) = 0 (so
        s_d ≡ 0), σ(0) = 0, ∫z = 0; ``y_goal`` is y_f. The first call should be at ``t0``.
        The number of image coordinates m is that of ``y0``."""
        where = "ObserverPID.reset"
        y0 = vector(y0, "y0", self.m if self.image_map is not None else None, where=where)
        m = len(y0)
        if m != self.m:
            self._setup(m)
        self.y_goal = vector(y_goal, "y_goal", m, where=where)
        t0 = number(t0, "t0", where=where)
        x = np.zeros(_NVAR * m)
        opt = {"y_hat0": y_hat0, "y_d0": y_d0, "s_init": s_init, "sigma0": sigma0, "int_z0": int_z0}
        vals = {k: (None if v is None else vector(v, k, m, where=where)) for k, v in opt.items()}
        x[0:m] = y0 if vals["y_hat0"] is None else vals["y_hat0"]
        x[3 * m:4 * m] = y0 if vals["y_d0"] is None else vals["y_d0"]
        x[4 * m:5 * m] = 0.0 if vals["s_init"] is None else vals["s_init"]
        x[2 * m:3 * m] = 0.0 if vals["sigma0"] is None else vals["sigma0"]
        x[m:2 * m] = 0.0 if vals["int_z0"] is None else vals["int_z0"]
        self.x = x
        self._y_in = y0.copy()
        self._t = t0
        self._zero_signals()

    def set_goal(self, y_goal) -> None:
        """A new y_f without a bump: every state (ŷ, ∫z, σ — which holds gravity —, y_d, s_d) is
        kept; y_d then travels to the new goal along the velocity field [V 3.3]."""
        if self._t is None:
            raise RuntimeError("ObserverPID: call reset(y0, y_goal) first")
        self.y_goal = vector(y_goal, "y_goal", self.m, where="ObserverPID.set_goal")

    # -- stepping --------------------------------------------------------------------------------
    def _integrate(self, dt: float) -> None:
        """Advance x over ``dt`` with y held: sub-steps of at most ``max_substep``, the velocity
        field's term held over the call and sgn(s1) over each sub-step."""
        n = max(1, int(math.ceil(dt / self.max_substep - 1e-9)))
        K = self._discrete(dt / n)
        z, zs, zxy = self._z, self._zs, self._zxy
        y = self._y_in
        z[:_NVAR * self.m] = self.x  # x and y may have been set between calls (reset, reacquire, set_state)
        self._zy[:] = y
        self._zf[:] = self.y_goal
        c = np.subtract(y, self.y_goal, out=self._zc)
        c *= -self.gains.k0 / (math.sqrt(c.dot(c)) + self.gains.eps)  # [V 3.3], the field's first term
        bl = self.boundary_layer
        for _ in range(n):
            s1 = self._S1.dot(zxy)  # .dot: about half of matmul's dispatch cost on these small products
            if bl > 0:
                np.clip(s1 / bl, -1.0, 1.0, out=zs)  # sat(s1/φ)
            else:
                np.sign(s1, out=zs)  # [V 3.15]
            x = K.dot(z)
            z[:_NVAR * self.m] = x
        self.x = x

    def __call__(self, t: float, y, q) -> np.ndarray:
        """Advance the internal states to ``t`` (input held since the previous call) and return the
        voltages (n,) for the new sample ``y`` (px, m values) at joint positions ``q`` (rad)."""
        if self._t is None:
            raise RuntimeError("ObserverPID: call reset(y0, y_goal) first")
        y = np.asarray(y, dtype=float)
        q = np.asarray(q, dtype=float)
        if y.shape != (self.m,) or not all(map(math.isfinite, y.tolist())):
            raise ValueError(f"ObserverPID: y must be {self.m} finite image coordinates (px), "
                             f"got {y.tolist() if y.size < 10 else y.shape}")
        if q.ndim != 1 or q.size == 0 or not all(map(math.isfinite, q.tolist())):
            raise ValueError(f"ObserverPID: q must be finite joint positions (rad), "
                             f"got {q.tolist() if q.size < 10 else q.shape}")
        dt = float(t) - self._t
        if not (dt >= -1e-12):
            raise ValueError(f"ObserverPID: t must not decrease (previous call at {self._t}, got t={t})")
        if dt > 0:
            self._integrate(dt)
        self._t = float(t)
        self._y_in = y = y.copy()  # held for the next integration; the signals read it too
        return self._output(y, q)

    def _output(self, y: np.ndarray, q: np.ndarray) -> np.ndarray:
        x = self.x
        # s0 = k_d Λz ∫z + k_d z + Kγ σ, z = y − ŷ [V 3.17 with 3.5, 3.6, 3.12] (one row product on [x, y]);
        # the other signals are derived from (x, y, y_f) only when read (_signal)
        zxy = self._zxy
        zxy[:_NVAR * self.m] = x
        self._zy[:] = y
        s0 = self._S0.dot(zxy)
        J = np.asarray(self.jacobian(q))
        if len(self._Kp) != J.shape[1]:
            self._Kp = self.gains.diagonal("k_p", J.shape[1])
            self._negKp = -self._Kp
        w = s0 if self._GT is None else self._GT.dot(s0)
        tau = self._negKp * w.dot(J)                                    # −Kp Jᵀ w [V 3.1]
        v_unsat = tau * self._out_scale
        v = np.minimum(np.maximum(v_unsat, self._v_min), self._v_max)  # np.clip, without its dispatch cost
        # x is only ever replaced (reset, _integrate, set_state), never written in place: no copy
        self._out, self._sig = (x, y, self.y_goal), None
        self.s0, self.tau, self.v_unsat, self.v = s0, tau, v_unsat, v
        return v

    @property
    def image_map(self) -> np.ndarray | None:
        """G, the (m, d) image map the law assumes (None: the identity)."""
        return self._G

    @image_map.setter
    def image_map(self, G) -> None:
        self._G = G
        self._GT = None if G is None else G.T  # a view, as the expression G.T @ s0 forms it
        self.visible = None

    def map_for(self, keep) -> np.ndarray:
        """The image map (m, d) of the output on the coordinates ``keep`` (bool, m) alone."""
        keep = np.asarray(keep, dtype=bool)
        if self.masked_map is not None:
            return np.asarray(self.masked_map(keep), dtype=float)
        return (np.eye(len(keep)) if self._G is None else self._G) * keep[:, None]

    def integral_states(self, idx) -> np.ndarray:
        """(2, len(idx)) copies of ∫z and σ of the coordinates ``idx`` (what holds gravity)."""
        m, idx = self.m, np.asarray(idx, dtype=int)
        return np.vstack([self.x[m + idx], self.x[2 * m + idx]])

    def reacquire(self, idx, y, integrals=None) -> None:
        """Coordinates ``idx`` seen again at ``y`` after being left out: their observer restarts
        there (ŷ = y_d = y, so z = 0 and the velocity field resumes from the measured point, as at
        a reset) and their ∫z, σ take ``integrals`` (:meth:`integral_states` at the loss) — not
        what integrating a stale input meanwhile made of them. Without this the first frame after a
        loss jumps z by the whole motion since, and k_d z kicks the joints."""
        m, idx = self.m, np.asarray(idx, dtype=int)
        y = np.asarray(y, dtype=float)
        x = self.x.copy()  # x is replaced, never written in place (see _output)
        x[idx] = y
        x[3 * m + idx] = y
        if integrals is not None:
            x[m + idx], x[2 * m + idx] = integrals[0], integrals[1]
        self.x = x
        self._y_in = self._y_in.copy()
        self._y_in[idx] = y

    def set_visible(self, keep) -> None:
        """Leave the coordinates not in ``keep`` (bool, m; None: none left out) out of the output —
        the law on the features the cameras see (the left-out ones' states still run on their
        input). Used by :class:`~mjmanip.control.sampled.SampledServo` for lost markers."""
        if keep is None:
            self.image_map = self._G  # every coordinate back in (the setter clears ``visible``)
            return
        keep = np.asarray(keep, dtype=bool)
        self.visible = keep.copy()
        self._GT = np.ascontiguousarray(self.map_for(keep).T)

    @property
    def v_max(self) -> np.ndarray:
        """The voltage saturation, V (one entry, or one per joint)."""
        return self._v_max

    @v_max.setter
    def v_max(self, value) -> None:
        self._v_max = value
        self._v_min = -value

    # -- introspection ---------------------------------------------------------------------------
    @property
    def time(self) -> float | None:
        """Time of the last call (or of the reset)."""
        return self._t

    @time.setter
    def time(self, t: float | None) -> None:  # restoring a snapshot (linearisation)
        self._t = t

    @property
    def gain_p(self) -> np.ndarray:
        """Kp's diagonal as used (one entry per joint after the first call)."""
        return self._Kp

    def signals(self) -> dict[str, np.ndarray]:
        """Copies of the internal signals at the last call."""
        names = ("y_hat", "y_d", "yd_dot", "yhat_dot", "z", "int_z", "s", "s_d", "s1", "sigma", "s0", "tau", "v")
        return {n: np.array(getattr(self, n)) for n in names}

    @property
    def state_size(self) -> int:
        """Length of :meth:`get_state`: 6 m."""
        return (_NVAR + 1) * (self.m or 0)

    def get_state(self) -> np.ndarray:
        """The continuous states [ŷ, ∫z, σ, y_d, s_d] and the held input y, (6m,)."""
        return np.concatenate([self.x, self._y_in])

    def set_state(self, state) -> None:
        """Inverse of :meth:`get_state` (time is not part of it)."""
        state = np.asarray(state, dtype=float)
        if state.shape != (self.state_size,):
            raise ValueError(f"ObserverPID.set_state: state must have shape ({self.state_size},), got {state.shape}")
        m = self.m
        self.x = state[:_NVAR * m].copy()
        self._y_in = state[_NVAR * m:].copy()
