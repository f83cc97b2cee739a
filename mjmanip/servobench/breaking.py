"""Breaking points: per family and controller, the perturbation magnitude at which the success
rate falls below 50 %, by bisection over the family's magnitude.

The magnitude ``m`` is a fraction of the family's severe level (:data:`LEVEL_VALUES`): ``m = 1``
is "severe", ``m = 0`` the nominal case; camera_pose scales both its offset and its angle,
latency rounds to whole frames, frame_rate goes from 22 frames/s at 0 down to 5 at 1 (and below
at m > 1, floored at 1.25 frames/s). :func:`physical_end` is the largest magnitude a family's value
means something at (a frame lost with probability 1; the 1.25 frames/s floor), else
:data:`DEFAULT_M_MAX` × severe. :func:`bisect` is the search on any success-rate function (assumed
non-increasing in m); :func:`breaking_point` runs the benchmark's episodes (``goals`` seeds per
magnitude) through it; ``mjmanip bench breaking-points`` runs it for every controller and family.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from ..util.checks import choice, number
from .runner import Episode, run_suite
from .scenarios import FAMILIES, LEVEL_VALUES

__all__ = ["value_at", "physical_end", "DEFAULT_M_MAX", "bisect", "Breaking", "breaking_point"]

#: The search's upper end, × the family's severe level, where the family has no physical end
#: nearer: 4 × severe is 40 cm and 40° of camera motion, 60 % focal error, 180° of roll, 20 px of
#: noise, 16 frames (0.73 s) of latency, 40 % link-length error.
DEFAULT_M_MAX = 4.0
#: frames/s: the slowest camera the search goes to — 0.8 s between frames, inside the benchmark's
#: 1 s lost-marker stop (``VisualServoEnv(lost_timeout=1)``): below 1 frame/s every episode of every
#: controller stops at its first gap, which measures that rule, not the controller
_FRAME_RATE_FLOOR = 1.25


def value_at(family: str, m: float):
    """The family's value at magnitude ``m`` (module docstring)."""
    choice(family, "family", FAMILIES)
    m = number(m, "m", minimum=0.0)
    severe = LEVEL_VALUES[family][-1]
    if family == "camera_pose":
        return (m * severe[0], m * severe[1])
    if family == "latency":
        return int(round(m * severe))
    if family == "frame_rate":
        nominal = LEVEL_VALUES[family][0]
        return max(nominal - m * (nominal - severe), _FRAME_RATE_FLOOR)
    if family == "dropped_frames":
        return min(m * severe, 1.0)
    return m * severe


def physical_end(family: str) -> float:
    """The largest magnitude the search goes to in ``family``: dropped_frames up to a frame lost with
    probability 1, frame_rate down to 1.25 frames/s, the others :data:`DEFAULT_M_MAX` × severe."""
    choice(family, "family", FAMILIES)
    if family == "dropped_frames":
        return 1.0 / LEVEL_VALUES[family][-1]
    if family == "frame_rate":
        nominal, severe = LEVEL_VALUES[family][0], LEVEL_VALUES[family][-1]
        return (nominal - _FRAME_RATE_FLOOR) / (nominal - severe)
    return DEFAULT_M_MAX


@dataclass(frozen=True)
class Breaking:
    """A bisection's outcome: ``m`` the magnitude where the success rate crosses ``threshold``
    (within ``lo``, ``hi``: the last magnitude at or above it and the first below), ``None`` when the
    rate stays at or above it up to ``m_max``; ``value`` the family's value at ``m``; the rates seen
    and, per magnitude, how many episodes had no task (the cameras saw no goal region)."""

    family: str
    controller: str
    m: float | None
    lo: float
    hi: float
    value: object
    rates: dict
    no_task: dict = field(default_factory=dict)


def bisect(rate: Callable[[float], float], m_max: float = 4.0, *, threshold: float = 0.5, iterations: int = 6,
           rates: dict | None = None) -> tuple[float | None, float, float, dict]:
    """(m, lo, hi, rates): the magnitude in [0, m_max] where ``rate(m)`` falls below ``threshold``,
    after ``iterations`` halvings (|hi − lo| = m_max / 2^iterations); m = (lo + hi) / 2, or None
    if ``rate(m_max)`` is at or above the threshold (lo = hi = m_max), 0 if ``rate(0)`` is below."""
    seen = {} if rates is None else rates

    def r(m: float) -> float:
        if m not in seen:
            seen[m] = float(rate(m))
        return seen[m]

    if r(m_max) >= threshold:
        return None, m_max, m_max, seen
    if r(0.0) < threshold:
        return 0.0, 0.0, 0.0, seen
    lo, hi = 0.0, float(m_max)
    for _ in range(int(iterations)):
        mid = 0.5 * (lo + hi)
        if r(mid) >= threshold:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi), lo, hi, seen


def breaking_point(controller: str, family: str, goals: int = 10, *, m_max: float | None = None, iterations: int = 5,
                   measurement: str = "closed-form", time_limit_s: float = 30.0, executor=None,
                   robot: str | None = None) -> Breaking:
    """The breaking point of ``controller`` in ``family``: :func:`bisect` on the success rate of
    ``goals`` seeded episodes per magnitude (the same seeds at every magnitude), up to ``m_max``
    (default :func:`physical_end`)."""
    number(goals, "goals", integer=True, minimum=1)
    m_max = physical_end(family) if m_max is None else number(m_max, "m_max", positive=True)
    extra = {} if robot is None else {"robot": robot}
    no_task: dict[float, int] = {}

    def rate(m: float) -> float:
        v = value_at(family, m)
        eps = [Episode(controller, family, f"m={m:g}", seed, measurement, time_limit_s, value=v, **extra)
               for seed in range(goals)]
        results = run_suite(eps, executor)
        no_task[m] = sum(r["stop"] == "no_goal_in_view" for r in results)
        return sum(r["success"] for r in results) / goals

    m, lo, hi, rates = bisect(rate, m_max, iterations=iterations)
    return Breaking(family, controller, m, lo, hi, None if m is None else value_at(family, m), rates, no_task)
