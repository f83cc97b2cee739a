"""Stepping MuJoCo's physics and catching its divergence: :class:`PhysicsStepper` runs ``nstep``
physics steps in one ``mj_step`` call (or one ``mj_step1`` / inner loop / ``mj_step2`` per step) and
raises :class:`SimulationDiverged` where MuJoCo found a bad state and reset the simulation, so
that the simulation never goes on silently from a reset or a NaN."""
from __future__ import annotations

import math
from typing import Callable

import mujoco
import numpy as np

__all__ = ["SimulationDiverged", "PhysicsStepper", "step_physics"]


class SimulationDiverged(RuntimeError):
    """The physics state became non-finite (NaN or inf), or MuJoCo reset an unstable simulation."""


#: MuJoCo's own state checks, run at every sub-step of ``mj_step``: a NaN, inf or > 1e10 entry in
#: qpos, qvel or qacc is warned about and the simulation is reset to ``qpos0`` (it would then go
#: on from there silently).
_BAD_STATE = {int(mujoco.mjtWarning.mjWARN_BADQPOS): "position", int(mujoco.mjtWarning.mjWARN_BADQVEL): "velocity",
              int(mujoco.mjtWarning.mjWARN_BADQACC): "acceleration"}


class PhysicsStepper:
    """``nstep`` physics steps of one ``(model, data)`` in one ``mj_step`` call with the current
    controls; raises :class:`SimulationDiverged` when MuJoCo found a bad state and reset the
    simulation during them (its warning counters for qpos, qvel and qacc, read through a view made
    once) or when the final velocities are not finite.

    The final state needs no more than that: MuJoCo checks qpos and qvel before and qacc after each
    sub-step's forward pass, so the last integration starts from finite, bounded values; its qvel is
    checked here, and qpos = qpos + h·qvel is then finite too. This is the hot path of the
    environments and the servo loop: one call costs about 1.5 µs of Python besides ``mj_step``.
    """

    __slots__ = ("model", "data", "_warn", "_qvel", "_zeros")

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model, self.data = model, data
        self._warn = data.warning.number  # a live view of MuJoCo's counters
        self._qvel = data.qvel
        self._zeros = bytes(self._warn.nbytes)  # every counter at zero

    def __call__(self, nstep: int = 1) -> None:
        before = self.snapshot()
        mujoco.mj_step(self.model, self.data, nstep=nstep)
        self.check(before, nstep)

    def run_inner(self, nstep: int, inner: Callable) -> None:
        """``nstep`` physics steps with the controls ``inner(t, data)`` computed at each one (an inner
        motor loop): ``mj_step1`` (positions, velocities, ``qfrc_bias`` of the current state),
        ``data.ctrl`` ← ``inner``, ``mj_step2``; checked as :meth:`__call__` is."""
        before = self.snapshot()
        self.steps_with(nstep, inner)
        self.check(before, nstep)

    def steps_with(self, nstep: int, inner: Callable) -> None:
        """:meth:`run_inner` without the check (the caller checks several calls at once)."""
        m, d = self.model, self.data
        for _ in range(nstep):
            mujoco.mj_step1(m, d)
            d.ctrl[:] = inner(d.time, d)
            mujoco.mj_step2(m, d)

    def snapshot(self) -> tuple[bytes, float]:
        """What :meth:`check` compares against: every warning counter (one cheap copy) and the clock."""
        return self._warn.tobytes(), self.data.time

    def check(self, before: tuple[bytes, float], nstep: int) -> None:
        """Raise :class:`SimulationDiverged` if the ``nstep`` physics steps run since ``before``
        (:meth:`snapshot`) — in one ``mj_step`` call or several — reset the simulation or ended in
        a non-finite state. One check covers any number of calls: a reset's counter stays set and
        its clock stays behind."""
        counts, t0 = before
        w, d = self._warn, self.data
        now = w.tobytes()
        # a reset clears the counters before counting itself, and restarts the clock: a changed counter
        # tells, and where a counter was already set (an earlier reset, caught) the clock going back
        # does — with every counter at zero and unchanged, no reset happened (the clock is not read)
        clock_back = now != self._zeros and d.time < t0 + (nstep - 0.5) * self.model.opt.timestep
        if (clock_back or now != counts) and self._reset_happened(counts, clock_back):
            bad = [name for k, name in _BAD_STATE.items() if int(w[k])]
            raise SimulationDiverged(f"MuJoCo reset the simulation at t = {d.time:.4f} s (unstable: "
                                     f"non-finite or huge {' and '.join(bad) or 'state'})")
        if not all(map(math.isfinite, self._qvel.tolist())):
            raise SimulationDiverged(f"non-finite state at t = {d.time:.4f} s (qpos={d.qpos}, qvel={self._qvel})")

    def _reset_happened(self, counts: bytes, clock_back: bool) -> bool:
        """Whether MuJoCo reset the simulation in the call that started from the counters
        ``counts``: a bad-state counter changed, or one is set and the clock went back (other
        warnings, e.g. a full contact buffer, are MuJoCo's to report)."""
        was = np.frombuffer(counts, dtype=self._warn.dtype)
        now = [int(self._warn[k]) for k in _BAD_STATE]
        return any(n != int(was[k]) for n, k in zip(now, _BAD_STATE)) or (clock_back and any(now))


def step_physics(model: mujoco.MjModel, data: mujoco.MjData, nstep: int = 1) -> None:
    """``nstep`` physics steps (one ``mj_step`` call) with the current controls, checked as
    :class:`PhysicsStepper` does (keep a stepper where this is called every step)."""
    PhysicsStepper(model, data)(nstep)
