"""The co-design fitness: servo terms from the closed loop, index terms from the design thesis.

    f = t̄ + w_miss · (steps not reached) + w_stop · [safety stop] + w_over · overshoot / step
        + w_sat · [saturated] + w_vis · max(0, 1 − margin / margin₀) + QEP / qep_scale
        + w_acc · max(0, e_cart / e_ref − 1) + w_idx · Σ_k clip(∓ln(AV_k / ref_k), −cap, cap)

t̄ is the mean time per waypoint (s; a step not reached counts its time limit), the overshoot is
taken relative to the mean image step, margin is the marker disc's smallest distance to an image
border over the run (px), e_cart the worst Cartesian error at the switches against e_ref, the
seed's over the whole task with the placement rule's cameras (a faster loop bought with coarser
cameras — 5 px is more millimetres through a wider lens — pays for the accuracy it loses), and the index terms are the weighted fitness of
:mod:`mjmanip.design.fitness` (FM weight 0) referenced to the seed robot. Lower is better; an infeasible candidate scores
+inf. Every weight is in seconds of servo time, so the terms read as "worth that many seconds
per waypoint".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ..design.fitness import DEFAULT_WEIGHTS
from ..kinematics.indices import INDICES
from .evaluate import ServoScore

__all__ = ["CoDesignFitness"]


@dataclass(frozen=True)
class CoDesignFitness:
    """Weights of the co-design fitness (module docstring); ``reference`` = the seed's index
    means, ``index_names`` = the indices of the index terms."""

    index_names: tuple[str, ...]
    reference: Mapping[str, float] = field(default_factory=dict)
    reference_cartesian_mm: float | None = None
    w_miss: float = 10.0
    w_stop: float = 10.0
    w_over: float = 1.0
    w_sat: float = 2.0
    w_vis: float = 1.0
    margin_px: float = 40.0
    qep_scale: float = 1e-6
    w_acc: float = 0.5
    w_idx: float = 0.05
    cap: float = math.log(10.0)

    def index_term(self, score: ServoScore) -> float:
        total = 0.0
        for name in self.index_names:
            w = DEFAULT_WEIGHTS.get(name, 0.0)
            v, ref = score.indices.get(name), self.reference.get(name)
            if not w or v is None or ref is None or not (ref > 0 and math.isfinite(ref)):
                continue
            lv = math.log(min(max(v, 1e-300), 1e300) / ref)
            total += w * float(np.clip(lv if INDICES[name].better == "lower" else -lv, -self.cap, self.cap))
        return total

    def __call__(self, score: ServoScore) -> float:
        if not score.feasible or not math.isfinite(score.time_per_waypoint_s):
            return math.inf
        f = score.time_per_waypoint_s
        f += self.w_miss * (score.goals - score.waypoints_reached)
        f += self.w_stop * (score.stop_reason is not None)
        if score.mean_step_px > 0 and math.isfinite(score.worst_overshoot_px):
            f += self.w_over * score.worst_overshoot_px / score.mean_step_px
        f += self.w_sat * score.saturated
        if math.isfinite(score.visibility_margin_px):
            f += self.w_vis * max(0.0, 1.0 - score.visibility_margin_px / self.margin_px)
        f += score.qep / self.qep_scale
        ref = self.reference_cartesian_mm
        if ref is not None and ref > 0 and math.isfinite(score.worst_cartesian_mm):
            f += self.w_acc * max(0.0, score.worst_cartesian_mm / ref - 1.0)
        return f + self.w_idx * self.index_term(score)
