"""Fitness functions of robot design: the thesis' discriminant method [D 3.3.1–3.3.2], a plain
weighted sum, and the non-dominated (Pareto) set."""
from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from ..kinematics.indices import INDICES
from ..util.checks import number
from .reach import REACH_TOLERANCE_M

if TYPE_CHECKING:  # pragma: no cover
    from .evaluator import Evaluation

__all__ = ["DEFAULT_WEIGHTS", "default_weights", "DiscriminantFitness", "WeightedSumFitness", "pareto_front"]

#: Default weights of the weighted-sum fitness and of the ``branch="best"`` score, for the raw
#: indices and their homogenised twins. FM ≡ 1/KM, so ranking both "higher is better" (as the
#: thesis does) cancels exactly in log space: FM gets 0.
DEFAULT_WEIGHTS = {"cn": 1.0, "fm": 0.0, "km": 1.0, "sv": 1.0, "dm": 1.0, "wi": 1.0,
                   "cn_h": 1.0, "fm_h": 0.0, "km_h": 1.0, "sv_h": 1.0, "dm_h": 1.0, "wi_h": 1.0}


def default_weights(names: Sequence[str]) -> dict[str, float]:
    """:data:`DEFAULT_WEIGHTS` for the indices ``names`` (0 for an index it does not list)."""
    return {nm: DEFAULT_WEIGHTS.get(nm, 0.0) for nm in names}
_LOG_CLAMP = 1e-300


def _log_score(values: np.ndarray, names: Sequence[str], weights: Mapping[str, float],
               reference: np.ndarray | None = None, cap: float | None = None) -> np.ndarray:
    """Σ_k w_k · clip(±log(v_k / ref_k), −cap, cap), lower is better; values clamp to [1e-300, 1e300]."""
    score = np.zeros(values.shape[:-1])
    for c, nm in enumerate(names):
        w = float(weights.get(nm, 0.0))
        if w == 0.0:
            continue
        v = np.clip(np.nan_to_num(values[..., c], nan=np.inf), _LOG_CLAMP, 1.0 / _LOG_CLAMP)
        if np.isnan(values[..., c]).any():  # NaN is worst whatever the direction
            v = np.where(np.isnan(values[..., c]), _LOG_CLAMP if INDICES[nm].better == "higher" else 1 / _LOG_CLAMP, v)
        lv = np.log(v) - (0.0 if reference is None else math.log(min(max(float(reference[c]), _LOG_CLAMP), 1 / _LOG_CLAMP)))
        sk = lv if INDICES[nm].better == "lower" else -lv
        score = score + w * (sk if cap is None else np.clip(sk, -cap, cap))
    return score


class DiscriminantFitness:
    """The thesis' fitness with the discriminant method [D 3.3.1–3.3.2] (docs/design.md)::

        MetDisc(err, BV, AV) = err if AV is not better than BV, else 0
        fe = QEP + Σ_k MetDisc(err, BV_k, AV_k),   err = QEP / 6 (the thesis) or a constant

    AV_k is a design's index aggregated over the task poses, BV_k the best value so far. The
    individuals are scored **in population order** and BV_k is updated as soon as an individual
    improves it, so the fitness is order-dependent but deterministic for a given population and
    history. The first individual ever scored sets the BVs and gets no penalty.

    Parameters
    ----------
    indices : names, or None (default) for every index of the evaluation — the problem's, normally
        the thesis' six (CN, FM, KM, SV, Wd, WI), homogenised where units mix.
    penalty : ``"qep"`` — err = QEP / len(indices), as printed; or a constant err >= 0. With the
        thesis' form the penalty vanishes with the QEP: once designs reach the task, the indices
        only scale a near-zero number (see ``docs/design.md``).
    """

    name = "discriminant"

    def __init__(self, indices: Sequence[str] | None = None, *, penalty: str | float = "qep") -> None:
        names = None if indices is None else tuple(indices)
        if names is not None and (not names or any(nm not in INDICES for nm in names)):
            raise ValueError(f"indices must be names from INDICES ({', '.join(INDICES)}), got {list(names)}")
        if not (penalty == "qep" or (isinstance(penalty, numbers.Real) and not isinstance(penalty, bool)
                                     and math.isfinite(penalty) and penalty >= 0)):
            raise ValueError(f"penalty must be 'qep' or a finite number >= 0, got {penalty!r}")
        self.indices = names
        self.penalty = penalty
        self.best: dict[str, float] = {}

    def reset(self) -> None:
        self.best = {}

    def __call__(self, ev: "Evaluation") -> np.ndarray:
        names = ev.names if self.indices is None else self.indices
        missing = [nm for nm in names if nm not in ev.names]
        if missing:
            raise ValueError(f"indices name indices the evaluation does not have: {missing} "
                             f"(it has {', '.join(ev.names)})")
        cols = [ev.names.index(nm) for nm in names]
        out = np.empty(len(ev))
        for i in range(len(ev)):  # in order: BV_k changes as individuals improve it
            qep = float(ev.qep[i])
            err = qep / len(names) if self.penalty == "qep" else float(self.penalty)
            f = qep
            for nm, c in zip(names, cols):
                av = float(ev.aggregate[i, c])
                bv = self.best.get(nm)
                if math.isnan(av):  # an undefined index never improves anything
                    f += err
                elif bv is None or INDICES[nm].is_better(av, bv):
                    self.best[nm] = av  # the first individual sets BV_k unpenalised
                else:
                    f += err  # [D 3.3.1]: AV is not better than BV
            out[i] = f
        return out


class WeightedSumFitness:
    """A plain weighted sum, order-independent::

        f = QEP / qep_scale + Σ_k w_k · clip(s_k, −cap, cap)
        s_k = log(AV_k / ref_k) (lower-better index),  s_k = −log(AV_k / ref_k) (higher-better)

    Logarithms make the indices' very different scales comparable and a ratio to a reference
    (normally the seed robot's aggregate) sets s_k = 0 at the reference. ``qep_scale`` (m², default
    the reach tolerance squared, :data:`~mjmanip.design.reach.REACH_TOLERANCE_M`) makes a design
    that misses the task by more than about the reach tolerance lose to one that reaches it: a
    miss of 1.5 tolerances costs 2.25, what the capped index terms of one index can buy at most.
    ``cap`` (default ln 10: improving an index more than tenfold over the reference earns nothing
    more) keeps one unbounded index — the dynamic manipulability of a design with tiny inertias,
    a dynamic isotropy near 0 — from buying all the others.

    Parameters
    ----------
    weights : ``{index: weight >= 0}``, or None (default) for :data:`DEFAULT_WEIGHTS` on the
        evaluation's indices (FM gets 0: FM ≡ 1/KM).
    reference : ``{index: value}`` (default 1 for every index).
    qep_scale : m², default ``REACH_TOLERANCE_M ** 2`` (1e-8).
    cap : bound of each |s_k| (natural log units), or None for no bound.
    """

    name = "weighted"

    def __init__(self, weights: Mapping[str, float] | None = None, *, reference: Mapping[str, float] | None = None,
                 qep_scale: float = REACH_TOLERANCE_M ** 2, cap: float | None = math.log(10.0)) -> None:
        w = {} if weights is None else dict(weights)
        for k, v in w.items():
            if k not in INDICES or isinstance(v, bool) or not isinstance(v, numbers.Real) or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"weights must map names from INDICES to finite weights >= 0, got {k!r}: {v!r}")
        ref = dict(reference or {})
        for k, v in ref.items():
            if k not in INDICES or not (isinstance(v, numbers.Real) and math.isfinite(v) and v > 0):
                raise ValueError(f"reference must map index names to finite values > 0, got {k!r}: {v!r}")
        self.weights = None if weights is None else w
        self.reference = ref
        self.qep_scale = number(qep_scale, "qep_scale", positive=True)
        self.cap = number(cap, "cap", positive=True, allow=(None,))

    @classmethod
    def from_evaluation(cls, ev: "Evaluation", row: int = 0, **kwargs) -> "WeightedSumFitness":
        """Reference = design ``row`` of ``ev`` (its aggregate; non-positive/inf values skipped)."""
        ref = {nm: float(v) for nm, v in zip(ev.names, ev.aggregate[row]) if math.isfinite(v) and v > 0}
        return cls(reference=ref, **kwargs)

    def __call__(self, ev: "Evaluation") -> np.ndarray:
        weights = default_weights(ev.names) if self.weights is None else self.weights
        missing = [nm for nm, w in weights.items() if w and nm not in ev.names]
        if missing:
            raise ValueError(f"weights name indices the evaluation does not have: {missing} "
                             f"(it has {', '.join(ev.names)})")
        ref = np.array([self.reference.get(nm, 1.0) for nm in ev.names])
        return ev.qep / self.qep_scale + _log_score(ev.aggregate, ev.names, weights, ref, self.cap)


def pareto_front(F) -> np.ndarray:
    """Indices of the non-dominated rows of F (N, m), every column to be minimised.

    Row a dominates b when a <= b everywhere and a < b somewhere. Exact duplicates are kept once
    (the first). NaN counts as +inf.
    """
    F = np.asarray(F, dtype=float)
    if F.ndim != 2:
        raise ValueError(f"F must be an (N, m) array of objectives, got shape {F.shape}")
    F = np.where(np.isnan(F), np.inf, F)
    order = np.lexsort(F.T[::-1])  # lexicographic: a dominating row never comes after its victim
    front: list[int] = []
    for i in order:
        if front:
            Ff = F[front]
            if np.any(np.all(Ff <= F[i], axis=1)):  # dominated or duplicate
                continue
        front.append(int(i))
    return np.array(sorted(front), dtype=int)
