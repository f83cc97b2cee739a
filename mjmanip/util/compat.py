"""One place for the differences between the MuJoCo 3.x and 4.x Python APIs."""
from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["MUJOCO_VERSION", "full_inertia", "warning_counts"]

MUJOCO_VERSION: tuple[int, ...] = tuple(int(p) for p in mujoco.__version__.split(".")[:3] if p.isdigit())


def _fullm_takes_data() -> bool:
    """4.x: ``mj_fullM(m, d, dst)``; 3.x: ``mj_fullM(m, dst, M)`` with ``M = d.qM``."""
    signature = (mujoco.mj_fullM.__doc__ or "").split("->")[0]
    return "MjData" in signature


_FULLM_NEW = _fullm_takes_data()


def full_inertia(model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
    """The dense joint-space inertia matrix M(q) (nv × nv) of the last ``mj_forward``/``mj_step``.

    Wraps ``mj_fullM``, whose signature changed between MuJoCo 3.x (``(m, dst, qM)``) and 4.x
    (``(m, d, dst)``).
    """
    if out is None:
        out = np.zeros((model.nv, model.nv))
    if _FULLM_NEW:
        mujoco.mj_fullM(model, data, out)
    else:  # pragma: no cover - exercised on MuJoCo 3.x only
        mujoco.mj_fullM(model, out, data.qM)
    return out


def warning_counts(data: mujoco.MjData) -> dict[str, int]:
    """Non-zero MuJoCo warning counters of ``data`` by name (empty when there were none)."""
    out = {}
    for i in range(len(data.warning)):
        n = int(data.warning[i].number)
        if n:
            out[mujoco.mjtWarning(i).name] = n
    return out
