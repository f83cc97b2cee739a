"""Nested gains: a robot's own gains for its task (:func:`nested_gains`) — Kp and k1 [V 3.1, 3.3]
as log₂ factors on the transferred gains, found by a small deterministic search on the robot's
whole closed loop (:func:`mjmanip.plant.servo.servo_waypoints`) under constraints the same for every
robot (:class:`GainConstraints`: every waypoint reached, no stop, the marker in view, no voltage
near saturation, bounded overshoot). docs/codesign.md, "Nested gains", gives the search and its cost.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from ..control.gains import Gains
from ..util.checks import choice, number
from ..vision.features import frame_margin
from ..vision.sensors import MEASUREMENTS
from .servo import servo_waypoints
from .setup import RobotSetup

__all__ = ["GainConstraints", "GainScore", "NestedGainsRecord", "score_gains", "apply_factors", "nested_gains",
           "visibility_margin",
           "DEFAULT_BOUNDS", "DEFAULT_GRID", "INFEASIBLE_S"]

#: log₂ bounds of each tuned factor on the transferred gain: Kp from ¼× to 64×, k1 from ½× to 16×.
DEFAULT_BOUNDS = {"k_p": (-2.0, 6.0), "k1": (-1.0, 4.0), "k_gamma": (-3.0, 3.0), "k_beta": (-3.0, 3.0),
                  "k0": (-3.0, 6.0)}
#: The coarse grid of :func:`nested_gains` (log₂ factors), in the order it is evaluated.
DEFAULT_GRID = tuple({"k_p": k1 + d, "k1": k1} for d, k1s in ((1, (3, 2, 1, 0)), (0, (3, 2, 1)), (2, (3, 2, 1, 0)))
                     for k1 in k1s)
#: The score of a candidate that violates a constraint: this many seconds plus its violations.
INFEASIBLE_S = 100.0


@dataclass(frozen=True)
class GainConstraints:
    """What every robot's gains must satisfy over its task (the same for all robots).

    v_fraction : peak |v| ≤ this fraction of the motors' voltage range (0.9 of ±70 V).
    overshoot_px : worst overshoot past a waypoint's image goal, px (any image coordinate).
    margin_px : the marker's disc at least this far inside both images over the run, px.
    all_reached : every waypoint reached (within the switching rule's 5 px for 0.2 s) in time.
    """

    v_fraction: float = 0.9
    overshoot_px: float = 10.0
    margin_px: float = 0.0
    all_reached: bool = True

    def __post_init__(self) -> None:
        number(self.v_fraction, "v_fraction", where="GainConstraints", positive=True, maximum=1.0)
        number(self.overshoot_px, "overshoot_px", where="GainConstraints", positive=True)
        number(self.margin_px, "margin_px", where="GainConstraints")


@dataclass(frozen=True)
class GainScore:
    """One closed-loop run of a set-up with given gains (see :func:`score_gains`)."""

    factors: dict
    time_per_waypoint_s: float
    waypoints_reached: int
    goals: int
    stop_reason: str | None
    peak_v: float
    v_limit: float
    worst_overshoot_px: float
    worst_cartesian_mm: float
    visibility_margin_px: float
    violations: dict
    objective: float
    wall_s: float

    @property
    def feasible(self) -> bool:
        return not self.violations

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["feasible"] = self.feasible
        return d


@dataclass(frozen=True)
class NestedGainsRecord:
    """What :func:`nested_gains` did: the transferred gains' score, every evaluation in order, the
    chosen factors (log₂ and linear) and their score, and the settings."""

    params: tuple[str, ...]
    transferred: GainScore
    chosen: GainScore
    evaluations: tuple[GainScore, ...]
    log2_factors: dict
    budget: int
    measurement: str
    constraints: GainConstraints
    seconds: float

    @property
    def improvement(self) -> float:
        """Chosen / transferred time per waypoint (< 1: faster)."""
        return self.chosen.time_per_waypoint_s / self.transferred.time_per_waypoint_s

    def summary(self) -> dict:
        return {"params": list(self.params), "log2_factors": self.log2_factors,
                "factors": {k: 2.0 ** v for k, v in self.log2_factors.items()},
                "budget": self.budget, "evaluations": len(self.evaluations), "measurement": self.measurement,
                "constraints": dataclasses.asdict(self.constraints), "seconds": self.seconds,
                "transferred": self.transferred.as_dict(), "chosen": self.chosen.as_dict(),
                "time_ratio": self.improvement}


def _param_names(setup: RobotSetup, params: tuple[str, ...], per_joint: bool) -> tuple[str, ...]:
    names = []
    fields_ = {f.name for f in dataclasses.fields(Gains)}
    for p in params:
        if p not in fields_:
            raise ValueError(f"nested_gains: {p!r} is not a gain of mjmanip.control.gains.Gains")
        if p == "k_p" and per_joint:
            names += [f"k_p{j + 1}" for j in range(setup.robot_m.n)]
        else:
            names.append(p)
    return tuple(names)


def apply_factors(gains: Gains, log2_factors: dict, n_joints: int) -> Gains:
    """``gains`` with each named gain multiplied by 2^factor (``k_pJ``: joint J's Kp alone)."""
    joint = {k: v for k, v in log2_factors.items() if k.startswith("k_p") and k != "k_p"}
    plain = {k: 2.0 ** v for k, v in log2_factors.items() if k not in joint}
    g = gains.scaled(**plain) if plain else gains
    if joint:
        kp = g.diagonal("k_p", n_joints).copy()
        for k, v in joint.items():
            kp[int(k[3:]) - 1] *= 2.0 ** v
        g = dataclasses.replace(g, k_p=tuple(kp))
    return g


def visibility_margin(setup: RobotSetup, x: np.ndarray) -> float:
    """Smallest distance (px) from the marker's disc to an image border over the marker positions
    ``x`` (k, 3) of a run (:func:`mjmanip.vision.features.frame_margin`, the one visibility rule)."""
    if len(x) == 0:
        return math.nan
    worst = math.inf
    for cam in setup.rig:
        uv = cam.project(x)
        r = cam.focal_pixels * setup.marker_r / cam.depth(x)
        worst = min(worst, float(np.nanmin(frame_margin(uv[:, 0], uv[:, 1], r, *cam.resolution))))
    return worst


def score_gains(setup: RobotSetup, gains: Gains, *, constraints: GainConstraints = GainConstraints(),
                measurement: str = "closed-form", sampling: str = "multirate", time_limit_s: float = 10.0,
                factors: dict | None = None) -> GainScore:
    """Servo ``setup`` through its waypoints with ``gains`` and check ``constraints`` (module
    docstring): the objective is the mean time per waypoint (a step not reached counts its time
    limit) if every constraint holds, else :data:`INFEASIBLE_S` + the violations."""
    choice(measurement, "measurement", MEASUREMENTS, where="score_gains")
    t0 = time.perf_counter()
    s = dataclasses.replace(setup, gains=gains)
    run = servo_waypoints(s, measurement=measurement, sampling=sampling, time_limit_s=time_limit_s, log_every=10)
    ws, goals = run.goals, run.summary["goals"]
    times = [w.time_s if w.reached else time_limit_s for w in ws] + [time_limit_s] * (goals - len(ws))
    t = float(np.mean(times)) if times else math.nan
    peak = max((max(w.peak_control) for w in ws), default=math.nan)
    vlim = float(abs(setup.motors.ctrlrange[1])) if setup.motors is not None else math.inf
    over = max((max(w.overshoot_px) for w in ws), default=math.nan)
    cart = 1e3 * max((w.cartesian_error_m for w in ws if w.cartesian_error_m is not None), default=math.nan)
    margin = visibility_margin(s, run.log["x"]) if s.markers is None else math.nan
    reached = int(sum(w.reached for w in ws))
    viol = {}
    if constraints.all_reached and reached < goals:
        viol["not_reached"] = goals - reached
    if run.summary["stop_reason"] is not None:
        viol["stop"] = 1.0
    if not (peak <= constraints.v_fraction * vlim):
        viol["voltage"] = (peak / vlim - constraints.v_fraction) if math.isfinite(peak) else 1.0
    if not (over <= constraints.overshoot_px):
        viol["overshoot"] = (over - constraints.overshoot_px) / constraints.overshoot_px if math.isfinite(over) else 1.0
    if math.isfinite(margin) and margin < constraints.margin_px:
        viol["margin"] = (constraints.margin_px - margin) / 100.0
    obj = t if not viol else INFEASIBLE_S + sum(viol.values()) + (t if math.isfinite(t) else time_limit_s)
    return GainScore(dict(factors or {}), t, reached, goals, run.summary["stop_reason"], float(peak), vlim, float(over),
                     float(cart), float(margin), viol, float(obj), time.perf_counter() - t0)


def nested_gains(setup: RobotSetup, *, budget: int = 16, params: tuple[str, ...] = ("k_p", "k1"),
                 per_joint: bool = False, bounds: dict | None = None,
                 grid: dict | None = None, step: float = 1.0, min_step: float = 0.25,
                 constraints: GainConstraints = GainConstraints(), measurement: str = "closed-form",
                 sampling: str = "multirate", time_limit_s: float = 10.0,
                 start: Gains | None = None) -> tuple[Gains, NestedGainsRecord]:
    """``setup``'s own gains for its task (module docstring): at most ``budget`` closed-loop runs
    (≥ 1: the transferred gains ``start``, default ``setup.gains``), a coarse log₂ ``grid`` (points
    as {name: log₂ factor}, others at 0; default :data:`DEFAULT_GRID`, 11 points with k1 up to 8×
    and Kp up to 32×; ``k_p`` sets every joint's with ``per_joint``), then a compass
    search from the best (``step`` in log₂, halved down to ``min_step``). Deterministic. Returns
    the gains with the lowest objective (the transferred ones if nothing feasible beats them) and
    the :class:`NestedGainsRecord`."""
    number(budget, "budget", where="nested_gains", integer=True, minimum=1)
    if setup.refused is not None or setup.Q is None:
        raise ValueError(f"nested_gains: {setup.name} was refused: {setup.refused}")
    t0 = time.perf_counter()
    base = start or setup.gains
    n = setup.robot_m.n
    names = _param_names(setup, tuple(params), per_joint)
    bnd = {**DEFAULT_BOUNDS, **(bounds or {})}

    family = ["k_p" if p.startswith("k_p") else p for p in names]  # k_pJ: joint J's Kp, bounded as Kp
    lo = np.array([bnd.get(f, (-3.0, 3.0))[0] for f in family])
    hi = np.array([bnd.get(f, (-3.0, 3.0))[1] for f in family])
    cache: dict[tuple, GainScore] = {}
    order: list[GainScore] = []

    def evaluate(z) -> GainScore | None:
        z = np.clip(np.round(np.asarray(z, float), 6), lo, hi)
        key = tuple(z.tolist())
        if key in cache:
            return cache[key]
        if len(order) >= budget:
            return None
        fac = dict(zip(names, key))
        sc = score_gains(setup, apply_factors(base, fac, n), constraints=constraints, measurement=measurement,
                         sampling=sampling, time_limit_s=time_limit_s, factors=fac)
        cache[key] = sc
        order.append(sc)
        return sc

    z0 = np.zeros(len(names))
    first = evaluate(z0)
    best_z, best = z0, first
    # the coarse grid, in order: the points on the log2 diagonal Kp = 2·k1 first (Kp keeps the
    # loop's bandwidth above the faster reference), fastest first, then Kp = k1 and Kp = 4·k1
    for p in (DEFAULT_GRID if grid is None else grid):
        pt = {k: float(v) for k, v in dict(p).items()}
        z = np.clip(np.array([pt.get(f, 0.0) for f in family]), lo, hi)
        sc = evaluate(z)
        if sc is None:
            break
        if sc.objective < best.objective:
            best_z, best = z, sc
    # the compass search
    h = float(step)
    while len(order) < budget and h >= min_step - 1e-12:
        improved = False
        for j in range(len(names)):
            for sgn in (1.0, -1.0):
                z = best_z.copy()
                z[j] += sgn * h
                z = np.clip(z, lo, hi)
                if np.allclose(z, best_z):
                    continue
                sc = evaluate(z)
                if sc is None:
                    break
                if sc.objective < best.objective:
                    best_z, best, improved = z, sc, True
            if len(order) >= budget:
                break
        if not improved:
            h /= 2.0
    fac = dict(zip(names, best_z.round(6).tolist()))
    rec = NestedGainsRecord(names, first, best, tuple(order), fac, int(budget), measurement, constraints,
                            time.perf_counter() - t0)
    return apply_factors(base, fac, n), rec
