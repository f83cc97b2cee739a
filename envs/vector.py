"""Vector environments: N copies of ``mjmanip/Reach-v0`` or ``mjmanip/VisualServo-v0`` stepped in
one call by a few threads, equal to Gymnasium's ``SyncVectorEnv`` of the same copies step for step.

    envs = gym.make_vec("mjmanip/Reach-v0", num_envs=64)          # a ThreadedVectorEnv (nthread=2 on 2 CPUs)
    envs = make_vector_env("mjmanip/VisualServo-v0", 8, measurement="closed-form")

Each copy is the single environment itself (``gym.make`` of the id, with its wrappers); the
threads share the copies out and MuJoCo's ``mj_step`` releases the GIL, so the copies' physics
runs on several cores while their Python (action check, observation, reward) takes turns. Nothing
of a copy is computed twice or elsewhere, hence bit-identical results (``tests/test_vector_env.py``).
"""
from __future__ import annotations

import itertools
import os
import threading
import weakref
from copy import deepcopy
from typing import Any, Callable, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import concatenate, iterate

__all__ = ["ThreadedVectorEnv", "make_vector_env", "make_reach_vector_env", "make_visual_servo_vector_env",
           "default_nthread"]


def default_nthread(num_envs: int) -> int:
    """The CPUs this process may run on, at most ``num_envs`` (the default ``nthread``)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cpus = os.cpu_count() or 1
    return max(1, min(int(num_envs), cpus))


def _renders(env: gym.Env) -> bool:
    """Whether a copy holds OpenGL renderers (their contexts belong to the thread that made them)."""
    base = env.unwrapped
    return (getattr(base, "render_mode", None) is not None or getattr(base, "measurement", None) == "rendered"
            or getattr(base, "obs_mode", "state") != "state")


class _Pool:
    """``nthread − 1`` worker threads and the caller: :meth:`run` calls ``fn(i)`` for i = 0 … n−1,
    each thread taking the next index of a shared counter, so that a thread the OS runs late (a
    busy machine) takes fewer copies, or none: the caller waits for the copies, not the threads.

    Threads wake each other through pipes: ``os.write`` releases the GIL, so a thread preempted by
    the one it wakes is never preempted holding the GIL (with a lock or a queue the woken thread
    would wait, on a busy machine for milliseconds, for the GIL held by the preempted one).
    """

    def __init__(self, nthread: int) -> None:
        self._job = None
        self._broken = False
        self._wake = [os.pipe() for _ in range(nthread - 1)]
        self._done_r, self._done_w = os.pipe()
        self._threads = [threading.Thread(target=self._serve, args=(r,), name=f"mjmanip-vector-{k + 1}", daemon=True)
                         for k, (r, _) in enumerate(self._wake)]
        for t in self._threads:
            t.start()

    def _drain(self, job, caller: bool) -> bool:
        """Copies from the job's counter until none is left; whether this thread finished the last."""
        fn, todo, finished, n, failures = job
        last = False
        for i in todo:  # itertools.count: each next() is one atomic step under the GIL
            if i >= n:
                break
            try:
                fn(i)
            except BaseException as exc:  # noqa: BLE001 - re-raised by run() in the caller
                failures.append((i, exc))
            if next(finished) == n - 1:
                last = True
        if last and not caller:
            os.write(self._done_w, b"\0")
        return last

    def _serve(self, wake: int) -> None:
        while os.read(wake, 1) == b"\0":
            job = self._job  # None, or a job already done, if this thread woke late: nothing to do
            if job is not None:
                self._drain(job, caller=False)
            del job  # no reference to the environment while this thread sleeps

    def run(self, fn: Callable[[int], None], n: int) -> None:
        if self._broken:
            raise RuntimeError("a step of this vector environment was interrupted while its threads were stepping "
                               "copies; make a new one")
        failures: list = []
        self._job = job = (fn, itertools.count(), itertools.count(), n, failures)
        for _, w in self._wake:
            os.write(w, b"\0")
        try:
            if not self._drain(job, caller=True):
                os.read(self._done_r, 1)  # a worker finished the last copy
        except BaseException:  # e.g. KeyboardInterrupt: a worker may still be stepping a copy
            self._broken = True
            raise
        self._job = None  # no reference to fn (the environment) left behind
        if failures:
            i, exc = min(failures, key=lambda f: f[0])
            exc.add_note(f"(in copy {i} of the vector environment; its other copies were stepped: reset it)")
            raise exc

    def close(self) -> None:
        for _, w in self._wake:
            os.write(w, b"\1")
        for t in self._threads:
            t.join()
        for fd in [fd for pair in self._wake for fd in pair] + [self._done_r, self._done_w]:
            os.close(fd)
        self._wake, self._threads = [], []


class ThreadedVectorEnv(SyncVectorEnv):
    """A :class:`gymnasium.vector.VectorEnv` stepping its copies on ``nthread`` threads.

    It is Gymnasium's ``SyncVectorEnv`` (spaces, ``reset`` with per-copy seeds — an int seeds copy i
    with seed + i —, ``call``/``get_attr``/``set_attr``, infos as dicts of arrays with ``_key``
    masks, ``metadata["autoreset_mode"]``, ``NEXT_STEP`` by default) whose ``step`` runs the copies
    on threads; each copy's step (and its autoreset) is the single environment's own, so the
    results equal ``SyncVectorEnv``'s bit for bit. A copy that fails (e.g.
    :class:`~mjmanip.servo.loop.SimulationDiverged`) raises in the caller, naming the copy; the
    others were stepped, so reset before stepping again.

    Parameters
    ----------
    env_fns : callables that make the copies (as ``SyncVectorEnv``'s).
    nthread : threads, the caller's included (default :func:`default_nthread`); 1 steps the copies
        in order on the calling thread. Copies that render (``render_mode``, rendered measurement,
        pixel observations) need 1: their OpenGL contexts belong to the thread that made them.
    copy, autoreset_mode : as ``SyncVectorEnv``'s.
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], *, nthread: int | None = None, copy: bool = True,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP) -> None:
        env_fns = list(env_fns)
        if not env_fns:
            raise ValueError("env_fns must make at least one environment, got none")
        if nthread is not None and (isinstance(nthread, bool) or not isinstance(nthread, (int, np.integer))
                                    or nthread < 1):
            raise ValueError(f"nthread must be a whole number >= 1 (threads stepping the copies), got {nthread!r}")
        super().__init__(env_fns, copy=copy, autoreset_mode=autoreset_mode)
        renders = any(_renders(e) for e in self.envs)
        if renders and nthread not in (None, 1):
            self.close()
            raise ValueError(f"nthread must be 1 for environments that render (render_mode, measurement='rendered' or "
                             f"pixel observations: OpenGL contexts stay on the thread that made them), got {nthread}")
        self.nthread = 1 if renders else min(self.num_envs, int(nthread or default_nthread(self.num_envs)))
        self._pool = _Pool(self.nthread) if self.nthread > 1 else None
        # the threads stop when the environment is closed or collected (they hold no reference to it)
        self._stop_pool = weakref.finalize(self, self._pool.close) if self._pool is not None else None
        n = self.num_envs
        self._step_infos: list[dict] = [{}] * n
        self._final_infos: list[dict | None] = [None] * n
        self._actions: list = [None] * n

    def _step_copy(self, i: int) -> None:
        """Copy i's part of ``SyncVectorEnv.step``: its step, or its reset where it ended last step."""
        env, mode = self.envs[i], self.autoreset_mode
        final = None
        if mode == AutoresetMode.NEXT_STEP and self._autoreset_envs[i]:
            self._env_obs[i], info = env.reset()
            self._rewards[i] = 0.0
            self._terminations[i] = False
            self._truncations[i] = False
        else:
            if mode == AutoresetMode.DISABLED and self._autoreset_envs[i]:
                raise RuntimeError(f"copy {i} ended its episode and autoreset_mode is DISABLED: reset it first "
                                   f"(reset(options={{'reset_mask': ...}}))")
            obs, self._rewards[i], self._terminations[i], self._truncations[i], info = env.step(self._actions[i])
            self._env_obs[i] = obs
            if mode == AutoresetMode.SAME_STEP and (self._terminations[i] or self._truncations[i]):
                final = {"final_obs": obs, "final_info": info}
                self._env_obs[i], info = env.reset()
        self._step_infos[i], self._final_infos[i] = info, final

    def step(self, actions):
        """Step every copy (autoresetting as ``autoreset_mode`` says); the batched results."""
        acts = list(iterate(self.action_space, actions))
        if len(acts) != self.num_envs:
            raise ValueError(f"actions must hold one action per copy ({self.num_envs}), got {len(acts)}")
        self._actions = acts
        if self._pool is None:
            for i in range(self.num_envs):
                self._step_copy(i)
        else:
            self._pool.run(self._step_copy, self.num_envs)
        infos: dict[str, Any] = {}
        for i in range(self.num_envs):  # in copy order, as SyncVectorEnv builds them
            if self._final_infos[i] is not None:
                infos = self._add_info(infos, self._final_infos[i], i)
            infos = self._add_info(infos, self._step_infos[i], i)
        self._actions = [None] * self.num_envs
        self._observations = concatenate(self.single_observation_space, self._env_obs, self._observations)
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        obs = self._observations
        if self.copy:
            obs = deepcopy(obs)
        return obs, np.copy(self._rewards), np.copy(self._terminations), np.copy(self._truncations), infos

    def close_extras(self, **kwargs: Any) -> None:
        if getattr(self, "_stop_pool", None) is not None:
            self._stop_pool()  # once: a finalizer runs at most once
            self._pool = None
        super().close_extras(**kwargs)

    def __repr__(self) -> str:
        return f"ThreadedVectorEnv(num_envs={self.num_envs}, nthread={self.nthread})"


def make_vector_env(env_id: str, num_envs: int, *, nthread: int | None = None, copy: bool = True,
                    autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, **kwargs) -> ThreadedVectorEnv:
    """``num_envs`` copies of ``gym.make(env_id, **kwargs)`` in a :class:`ThreadedVectorEnv` (what
    ``gym.make_vec(env_id, num_envs, **kwargs)`` gives for the mjmanip ids)."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")

    def make() -> gym.Env:
        return gym.make(env_id, **kwargs)

    return ThreadedVectorEnv([make] * int(num_envs), nthread=nthread, copy=copy, autoreset_mode=autoreset_mode)


def make_reach_vector_env(num_envs: int = 1, **kwargs) -> ThreadedVectorEnv:
    """The ``vector_entry_point`` of ``mjmanip/Reach-v0`` (``gym.make_vec`` passes ``max_episode_steps``)."""
    return make_vector_env("mjmanip/Reach-v0", num_envs, **kwargs)


def make_visual_servo_vector_env(num_envs: int = 1, **kwargs) -> ThreadedVectorEnv:
    """The ``vector_entry_point`` of ``mjmanip/VisualServo-v0`` (threads with ``measurement="closed-form"``;
    a rendering copy is stepped on the calling thread)."""
    return make_vector_env("mjmanip/VisualServo-v0", num_envs, **kwargs)
