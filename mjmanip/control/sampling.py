"""When camera frames reach the controller and when its output changes [V Table 4.5].

:data:`SAMPLINGS` holds the three configurations: ``continuous`` (frames and updates every physics
step, the setting of the thesis' theorem [V §3.2]), ``thesis`` (Table 4.5 as printed: frames every
45 ms, held; the output held every 50 ms) and ``multirate`` (22 frames/s cameras, a 1 kHz controller,
the image point predicted between frames by :class:`mjmanip.control.predictor.FramePredictor`);
:func:`make_sampling` varies one. :class:`Clock` is the servo loop's one periodic schedule of frames
and controller updates. Why ``thesis`` diverges and ``multirate`` does not: docs/control.md §2.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from ..util.checks import number

__all__ = ["Sampling", "SAMPLINGS", "make_sampling", "Clock"]


@dataclass(frozen=True)
class Sampling:
    """When frames reach the controller and when its output changes.

    Attributes
    ----------
    name : label.
    camera_period : s between camera frames; None → a frame every physics step.
    control_period : s between controller updates (input sampled, output held); None → every step.
    predict : inter-frame prediction from the encoders (the multirate design).
    max_substep : largest integration sub-step of the controller's states, s.
    broyden_gain : step of the Broyden update of M̂ (0 < g ≤ 1).
    broyden_min_step : smallest tool displacement between two frames (m) that updates M̂.
    blend_time : time constant (s) with which a frame's correction of the prediction enters
        (0: at once, a jump); it keeps the law's ``k_d z`` feed-through free of steps.
    broyden_prior : M̂(0) = this × G, the law's image map (px/m; its own assumed camera geometry
        with a nominal scale). 0 (default): M̂(0) = 0, fully uncalibrated — the first frame
        interval is then a plain hold and M̂ is learnt over the first few frames.
    """

    name: str
    camera_period: float | None = None
    control_period: float | None = None
    predict: bool = False
    max_substep: float = 1e-3
    broyden_gain: float = 1.0
    broyden_min_step: float = 1e-3
    blend_time: float = 0.0
    broyden_prior: float = 0.0

    def __post_init__(self) -> None:
        for key in ("camera_period", "control_period"):
            val = getattr(self, key)
            if val is not None:
                object.__setattr__(self, key, number(val, key, where="Sampling", positive=True))
        number(self.max_substep, "max_substep", where="Sampling", positive=True)
        number(self.broyden_gain, "broyden_gain", where="Sampling", positive=True, maximum=1)
        for key in ("broyden_min_step", "blend_time", "broyden_prior"):
            number(getattr(self, key), key, where="Sampling", nonneg=True)


#: The three named configurations (see the module docstring).
SAMPLINGS = {
    "continuous": Sampling("continuous"),
    "thesis": Sampling("thesis", camera_period=0.045, control_period=0.05),
    "multirate": Sampling("multirate", camera_period=0.045, control_period=0.001, predict=True, blend_time=0.02),
}


def make_sampling(sampling: "str | Sampling", **changes) -> Sampling:
    """A named configuration (:data:`SAMPLINGS`) or a :class:`Sampling`, with fields changed,
    e.g. ``make_sampling("multirate", control_period=0.005)``.

    Raises
    ------
    ValueError : unknown name or field.
    """
    if isinstance(sampling, Sampling):
        base = sampling
    elif isinstance(sampling, str) and sampling in SAMPLINGS:
        base = SAMPLINGS[sampling]
    else:
        raise ValueError(f"sampling must be one of {tuple(SAMPLINGS)} or a Sampling, got {sampling!r}")
    known = {f.name for f in fields(Sampling)}
    bad = set(changes) - known
    if bad:
        raise ValueError(f"make_sampling: unknown sampling field(s) {sorted(bad)}; known {sorted(known)}")
    return replace(base, **changes) if changes else base


class Clock:
    """A periodic schedule on the physics clock: an event is due at the first physics step at or
    after its scheduled time (to within 1e-6 of a step, for the round-off of summed times), and the
    next one is scheduled one ``period`` later (skipping any already past).

    Parameters
    ----------
    period : s between events; None → every physics step.
    dt : the physics step, s.
    """

    def __init__(self, period: float | None, dt: float) -> None:
        self.dt = number(dt, "dt", where="Clock", positive=True)
        self.period = self.dt if period is None else number(period, "period", where="Clock", positive=True)
        self._tol = 1e-6 * self.dt
        self.next = math.inf

    def reset(self, t0: float) -> None:
        """Start at ``t0`` (an event happens at ``t0``; the next is due one period later)."""
        self.next = float(t0) + self.period

    def due(self, t: float) -> bool:
        """Whether an event is due at physics time ``t``."""
        return t >= self.next - self._tol

    def advance(self, t: float) -> None:
        """The event due at ``t`` happened: schedule the next one."""
        while self.next <= t + self._tol:
            self.next += self.period

    def steps_until_due(self, t: float) -> int:
        """Physics steps from ``t`` until the next event is due (0 if it is due now)."""
        if t >= self.next - self._tol:  # due now (as due(), inline: the loop's hot path)
            return 0
        return max(1, math.ceil((self.next - t) / self.dt - 1e-6))
