"""A law under a :class:`~mjmanip.control.sampling.Sampling`: the frame and control clocks, the held
or predicted image input, the held output — driven once per physics step by the servo loop."""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..util.checks import number, vector
from .frames import LatestFrame
from .predictor import FramePredictor
from .sampling import Clock, Sampling, make_sampling

__all__ = ["SampledServo"]


class SampledServo:
    """The controller under a :class:`Sampling`, driven once per physics step.

    Per step the loop asks :meth:`frame_due`, measures when it is (``(y, visible)``) and calls
    :meth:`step`, which returns the controls to apply until the next step. Lost coordinates (not
    visible) keep their last value (``continuous``/``thesis``) or their encoder prediction
    (``multirate``); :attr:`lost_time` is how long (s) some coordinate has not been seen.

    Parameters
    ----------
    law : a law with ``reset(y0, y_goal, t0, **kw)``, ``law(t, y, q) -> u``, ``set_goal``,
        ``get_state``/``set_state`` and ``max_substep`` — :class:`~mjmanip.control.observer_pid.ObserverPID`
        or a law of :mod:`mjmanip.control.laws`.
    sampling : a :class:`Sampling` or a name of :data:`~mjmanip.control.sampling.SAMPLINGS`.
    dt : physics step, s.
    point : ``p(q) -> (d,)``, the tool point(s) from the encoders, for the multirate predictor
        (default the law's own ``point``; required when the sampling predicts).
    M0 : the predictor's initial image Jacobian (default: ``broyden_prior`` × the law's
        ``image_map``, or zeros).
    mask_lost_after : None (default: the thesis' behaviour) or s ≥ 0: a coordinate not seen for
        longer than this (0: not seen in the latest frame) is left out of the law's output (its
        ``set_visible``; its states still run on the held or predicted input, and restart at the
        measured point when it is seen again), so the law degrades to the visible features — for a law on
        more coordinates than joints (several markers, one hidden by the robot's own links). The
        law can then go on while the visible coordinates' image map ``(G J(q))`` keeps rank n;
        :attr:`lost_time` counts from the last frame at which it did, :attr:`events` records every
        change of the mask (time, coordinates left out, whether the rest still has rank n) and
        :attr:`determined` says whether the latest frame's visible coordinates alone have rank n
        (the goal schedule may then judge the frame on them).
    """

    def __init__(self, law, sampling: "str | Sampling", dt: float, *,
                 point: Callable[[np.ndarray], np.ndarray] | None = None, M0=None,
                 mask_lost_after: float | None = None) -> None:
        if not (callable(law) and hasattr(law, "reset") and hasattr(law, "get_state")):
            raise ValueError(f"SampledServo: law must be a control law (ObserverPID or a law of mjmanip.control.laws), "
                             f"got {type(law).__name__}")
        self.sampling = make_sampling(sampling)
        self.dt = number(dt, "dt", where="SampledServo", positive=True)
        self.law = law
        law.max_substep = self.sampling.max_substep
        self.frame_clock = Clock(self.sampling.camera_period, self.dt)
        self.control_clock = Clock(self.sampling.control_period, self.dt)
        self.predictor = None
        if self.sampling.predict:
            point = point or getattr(law, "point", None)
            if point is None:
                raise ValueError("SampledServo: the sampling predicts between frames and needs point(q), the tool "
                                 "point(s) from the encoders")
            G = getattr(law, "image_map", None)
            if M0 is None and self.sampling.broyden_prior > 0 and G is not None:
                M0 = self.sampling.broyden_prior * G  # the law's own assumed geometry, nominal scale
            self.predictor = FramePredictor(point, gain=self.sampling.broyden_gain,
                                            min_step=self.sampling.broyden_min_step, M0=M0,
                                            blend_time=self.sampling.blend_time, dt=self.dt)
        self.mask_lost_after = None
        if mask_lost_after is not None:
            self.mask_lost_after = number(mask_lost_after, "mask_lost_after", where="SampledServo", nonneg=True)
            if not all(hasattr(law, a) for a in ("set_visible", "map_for", "jacobian")):
                raise ValueError(f"SampledServo: mask_lost_after needs a law with set_visible, map_for and jacobian "
                                 f"(an ObserverPID), got {type(law).__name__}")
        self._t: float | None = None
        # what reset() starts: the held frame, the held output, the counters
        self.frame: LatestFrame | None = None
        self.v = np.zeros(0)
        self.updates, self.lost_time, self.determined = 0, 0.0, False

    @property
    def controller(self):
        """The law (the name the thesis experiments use)."""
        return self.law

    def reset(self, y0, y_goal, q0, t0: float = 0.0, **law_kwargs) -> None:
        """Start at time ``t0`` with the first frame ``y0`` and encoders ``q0``; the law is reset
        with ``y0, y_goal`` (keywords passed on) and evaluated at ``t0``."""
        y0 = vector(y0, "y0", None, where="SampledServo.reset")
        q0 = vector(q0, "q0", None, where="SampledServo.reset")
        self.law.reset(y0, y_goal, t0, **law_kwargs)
        if self.predictor is not None:
            self.predictor.reset(q0, y0)
        self.frame = LatestFrame(len(y0))
        self.frame.reset(y0, t0)
        self._t = float(t0)
        self.frame_clock.reset(t0)
        self.control_clock.reset(t0)
        self.updates = 1
        self.lost_time = 0.0
        self._q_last = q0
        self._rank_ok_t = float(t0)
        self._mask: tuple | None = None
        # the latest frame's visible coordinates determine the pose (only a masking servo judges that)
        self.determined = self.mask_lost_after is not None
        self._held = np.zeros((2, len(y0)))  # ∫z, σ of coordinates left out, at their loss
        self.events: list[tuple[float, list[int], bool]] = []
        self.masked_time = 0.0
        if self.mask_lost_after is not None:
            self.law.set_visible(None)
        self.v = np.array(self.law(t0, y0, q0), dtype=float)

    # the held frame (one holder: :class:`~mjmanip.control.frames.LatestFrame`)
    @property
    def y_held(self) -> np.ndarray:
        """The image point held from each coordinate's last sighting."""
        return self.frame.held

    @y_held.setter
    def y_held(self, y) -> None:
        self.frame.held = y

    @property
    def last_seen(self) -> np.ndarray:
        """Time of each coordinate's last sighting, s."""
        return self.frame.last_seen

    @last_seen.setter
    def last_seen(self, times) -> None:
        self.frame.last_seen = times

    @property
    def frames(self) -> int:
        """Frames taken since :meth:`reset` (the first frame included)."""
        return 0 if self.frame is None else self.frame.frames

    @frames.setter
    def frames(self, n: int) -> None:
        self.frame.frames = int(n)

    def frame_due(self, t: float) -> bool:
        """Whether a camera frame is taken at time ``t`` (the loop measures only then)."""
        return self.frame_clock.due(t)

    @property
    def y_input(self) -> np.ndarray:
        """The image point the law would be given now (held or predicted)."""
        return self.predictor.predict() if self.predictor is not None else self.y_held

    def step(self, t: float, q, frame: tuple | None = None) -> np.ndarray:
        """One physics step at time ``t``: encoders ``q``, and ``frame = (y, visible)`` when
        :meth:`frame_due` said so (``visible`` a bool or one per coordinate; y may be NaN where not
        visible). Returns the controls to hold until the next step."""
        if self._t is None:
            raise RuntimeError("SampledServo: call reset() first")
        q = np.asarray(q, dtype=float)
        if q.shape != self._q_last.shape or not all(map(math.isfinite, q.tolist())):
            raise ValueError(f"SampledServo.step: q must be {len(self._q_last)} finite joint positions, got {q}")
        self._t = float(t)
        self._q_last = q
        if self.predictor is not None:
            self.predictor.propagate(q)
        if frame is not None:
            y, vis = frame
            y = np.asarray(y, dtype=float)
            if y.shape != (len(self.frame),):
                raise ValueError(f"SampledServo.step: frame y must have shape ({len(self.frame)},), got {y.shape}")
            vis = np.broadcast_to(np.asarray(vis, dtype=bool), y.shape) & np.isfinite(y)
            self.frame.update(t, y, vis)
            if self.predictor is not None:
                self.predictor.correct(y, vis)
            self.frame_clock.advance(t)
            if self.mask_lost_after is not None:
                self._update_mask(float(t), q, vis, y)
        if self.mask_lost_after is None:
            self.lost_time = self.frame.lost_time(t)
        else:
            self.lost_time = float(t) - self._rank_ok_t
            if self._mask is not None:
                self.masked_time += self.dt
        if self.control_clock.due(t):
            self.v = np.array(self.law(t, self.y_input, q), dtype=float)
            self.updates += 1
            self.control_clock.advance(t)
        return self.v

    def _full_rank(self, keep: np.ndarray, q: np.ndarray) -> bool:
        """Whether the coordinates ``keep`` alone determine the joints' motion: (G J(q)) on those
        rows well-conditioned with rank n."""
        A = (self.law.map_for(keep) @ np.asarray(self.law.jacobian(q)))[keep]
        if A.shape[0] < A.shape[1]:
            return False
        sv = np.linalg.svd(A, compute_uv=False)
        return bool(sv[0] > 0 and sv[-1] > 1e-3 * sv[0])  # well-conditioned, not merely rank n

    def _update_mask(self, t: float, q: np.ndarray, vis: np.ndarray, y: np.ndarray) -> None:
        """At a frame: leave out of the law the coordinates lost for longer than ``mask_lost_after``
        (their ∫z, σ kept aside), take back those seen again (:meth:`ObserverPID.reacquire`), check
        the rank of what is left, and whether the frame's visible coordinates determine the pose
        (:attr:`determined`)."""
        lost = (t - self.last_seen) > self.mask_lost_after + 1e-9
        was = np.zeros(len(lost), dtype=bool) if self._mask is None else self._mask_bool
        back = np.flatnonzero(was & ~lost)
        if back.size:
            self.law.reacquire(back, y[back], self._held[:, back])
        gone = np.flatnonzero(lost & ~was)
        if gone.size:
            self._held[:, gone] = self.law.integral_states(gone)
        if not lost.any():
            self.determined = bool(vis.all()) or self._full_rank(vis, q)  # a miss within the grace
            if self._mask is not None:
                self.events.append((t, [], True))
            self._mask, self._rank_ok_t = None, t
            self.law.set_visible(None)
            return
        full = self._full_rank(~lost, q)
        # with mask_lost_after = 0 what is left in is this frame's visible set: one rank check
        self.determined = bool(vis.all()) or (full if np.array_equal(~lost, vis) else self._full_rank(vis, q))
        if full:
            self._rank_ok_t = t
        mask = tuple(np.flatnonzero(lost).tolist())
        if mask != self._mask:
            self.events.append((t, list(mask), full))
            self._mask, self._mask_bool = mask, lost.copy()
            self.law.set_visible(~lost)

    def retarget(self, y_goal, **law_kwargs) -> np.ndarray:
        """Switch to a new goal without a bump (every state of the law and the predictor's image
        Jacobian are kept; y_d travels to the new goal along the velocity field [V 3.3]); the output
        for the new goal at the current time is returned and held."""
        self.law.set_goal(y_goal, **law_kwargs)
        self.v = np.array(self.law(self._t, self.y_input, self._q_last), dtype=float)
        return self.v

    # -- state, for linearisation ---------------------------------------------------------------------
    def get_state(self) -> np.ndarray:
        """Every continuous state of the sampled controller: the law's, the held frame, the held
        output and the predictor's."""
        parts = [self.law.get_state(), self.y_held, self.v]
        if self.predictor is not None:
            parts.append(self.predictor.get_state())
        return np.concatenate(parts)

    def set_state(self, state) -> None:
        state = np.asarray(state, dtype=float)
        a = len(self.law.get_state())
        m, n = len(self.y_held), len(self.v)
        self.law.set_state(state[:a])
        self.y_held = state[a:a + m].copy()
        self.v = state[a + m:a + m + n].copy()
        if self.predictor is not None:
            self.predictor.set_state(state[a + m + n:])

    def snapshot(self) -> dict:
        """Everything needed to :meth:`restore` this servo (timers included)."""
        snap = dict(state=self.get_state(), t=self._t, next_frame=self.frame_clock.next,
                    next_ctrl=self.control_clock.next, law_t=self.law.time, last_seen=self.last_seen.copy(),
                    frames=self.frames, updates=self.updates, q_last=self._q_last.copy())
        if self.predictor is not None:
            p = self.predictor
            snap.update(M=p.M.copy(), y_valid=p.y_valid.copy(), disp_valid=p.disp_valid.copy(), pupd=p.updates,
                        P_valid=p.P_valid.copy(), partial=p._partial)
        return snap

    def restore(self, snap: dict) -> None:
        self.set_state(snap["state"])
        self._t, self.frame_clock.next, self.control_clock.next = snap["t"], snap["next_frame"], snap["next_ctrl"]
        self.law.time = snap["law_t"]
        self.last_seen = snap["last_seen"]
        self.frames, self.updates, self._q_last = snap["frames"], snap["updates"], snap["q_last"].copy()
        if self.predictor is not None:
            p = self.predictor
            p.M, p.y_valid, p.disp_valid, p.updates = snap["M"].copy(), snap["y_valid"].copy(), snap["disp_valid"].copy(), snap["pupd"]
            p.P_valid, p._partial = snap["P_valid"].copy(), snap["partial"]
