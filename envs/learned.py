"""Learned policies without torch: a NumPy MLP read from an ``.npz`` file, and the observation
features it was trained on. The file format: :class:`MLPPolicy`.
"""
from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np

from mjmanip.util.jsonio import dumps

__all__ = ["MLPPolicy", "HeldPolicy", "save_policy", "FeatureObservation", "feature_spec", "features", "symlog",
           "ACTIVATIONS"]

ACTIVATIONS = {"relu": lambda x: np.maximum(x, 0.0), "tanh": np.tanh}
OUTPUTS = ("tanh", "clip")


def _slice(key: str) -> slice | None:
    """``"obs[i:j]"`` → slice(i, j) (a part of a Box observation), else None."""
    if not (key.startswith("obs[") and key.endswith("]")):
        return None
    try:
        i, j = (int(v) if v.strip() else None for v in key[4:-1].split(":"))
    except ValueError:
        raise ValueError(f"observation key {key!r}: a slice is written 'obs[i:j]' with integers i, j") from None
    return slice(i, j)


def _entry(obs, key: str) -> np.ndarray:
    if key == "obs":
        return np.asarray(obs, float).ravel()
    part = _slice(key)
    if part is not None:
        return np.asarray(obs, float).ravel()[part]
    if key == "image_error":
        return np.asarray(obs["image_coords"], float)[:3] - np.asarray(obs["goal"], float)
    return np.asarray(obs[key], float).ravel()


def _bounds(space: gym.Space, keys) -> tuple[np.ndarray, np.ndarray]:
    """Low and high of the concatenated entries ``keys`` of observations in ``space``."""
    lo, hi = [], []
    for k in keys:
        if k == "obs":
            a, b = space.low, space.high
        elif _slice(k) is not None:
            a, b = space.low.ravel()[_slice(k)], space.high.ravel()[_slice(k)]
        elif k == "image_error":  # coordinates − goal, each in its box
            a = space["image_coords"].low[:3] - space["goal"].high
            b = space["image_coords"].high[:3] - space["goal"].low
        elif isinstance(space[k], gym.spaces.MultiBinary):
            a, b = np.zeros(space[k].n), np.ones(space[k].n)
        else:
            a, b = space[k].low, space[k].high
        lo.append(np.ravel(a).astype(float))
        hi.append(np.ravel(b).astype(float))
    return np.concatenate(lo), np.concatenate(hi)


def symlog(x: np.ndarray) -> np.ndarray:
    """sign(x) · ln(1 + |x|): the same resolution at every scale (DreamerV3's input transform)."""
    return np.sign(x) * np.log1p(np.abs(x))


def features(obs, keys, offset, scale, symlog_mask=None) -> np.ndarray:
    """``(concat(entries of keys) − offset) / scale``, then :func:`symlog` where ``symlog_mask``
    (:class:`MLPPolicy`)."""
    x = (np.concatenate([_entry(obs, k) for k in keys]) - offset) / scale
    if symlog_mask is not None:
        x = np.where(symlog_mask, symlog(x), x)
    return x


def feature_spec(env: gym.Env, *, precision: bool = True) -> dict:
    """The default features of an environment: VisualServo-v0 — the image error (÷ 250 px), the
    image coordinates and goal (centred, ÷ half the image), the joint positions (− home), the
    visibility flags; a Box observation (Reach-v0) — centred and scaled to its bounds (±1).

    ``precision`` (default) adds the error once more in units of the success tolerance, through
    :func:`symlog` — sign(e)·ln(1 + |e|/tol): VisualServo-v0's image error (tol =
    ``goal_tolerance_px``), Reach-v0's goal − tool (the last three entries, tol = ``goal_tolerance``)
    — so that 2 px and 5 px differ as much as 200 px and 500 px do: the scaled features alone put
    the 5 px tolerance at 0.02 and Reach-v0's 1 cm at 0.007."""
    space = env.observation_space
    u = env.unwrapped
    if isinstance(space, gym.spaces.Dict):
        (W1, H1), (W2, H2) = u.rig[0].resolution, u.rig[1].resolution
        img = np.array([W1, H1, H2, W2], float) / 2
        n = len(u.robot.qhome)
        keys = ["image_error", "image_coords", "goal", "qpos", "visible"]
        offset = [np.zeros(3), img, img[:3], np.asarray(u.robot.qhome, float), np.zeros(2)]
        scale = [np.full(3, 250.0), img, img[:3], np.ones(n), np.ones(2)]
        fine = ("image_error", 3, float(u.goal_tolerance_px))
    else:
        lo, hi = space.low.astype(float), space.high.astype(float)
        finite = np.isfinite(lo) & np.isfinite(hi)
        keys = ["obs"]
        offset = [np.where(finite, (lo + hi) / 2, 0.0)]
        scale = [np.where(finite, np.maximum((hi - lo) / 2, 1e-9), 1.0)]
        tol = getattr(u, "goal_tolerance", None)
        fine = ("obs[-3:]", 3, float(tol)) if tol is not None and hasattr(u, "goal") else None
    mask = [np.zeros(len(o), bool) for o in offset]
    if precision and fine is not None:
        key, m, tol = fine
        keys.append(key)
        offset.append(np.zeros(m))
        scale.append(np.full(m, tol))
        mask.append(np.ones(m, bool))
    spec = {"obs_keys": keys, "obs_offset": np.concatenate(offset), "obs_scale": np.concatenate(scale)}
    if np.concatenate(mask).any():
        spec["obs_symlog"] = np.concatenate(mask)
    return spec


class FeatureObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """The environment with the features of ``spec`` (:func:`feature_spec`) as a flat float32 Box."""

    def __init__(self, env: gym.Env, spec: dict | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, spec=spec)
        gym.ObservationWrapper.__init__(self, env)
        self.preprocessing = spec or feature_spec(env)
        p = self.preprocessing
        self._keys, self._off, self._scale = p["obs_keys"], p["obs_offset"], p["obs_scale"]
        self._mask = p.get("obs_symlog")
        lo, hi = _bounds(env.observation_space, self._keys)  # the features of the observation's bounds
        lo, hi = (lo - self._off) / self._scale, (hi - self._off) / self._scale
        if self._mask is not None:  # symlog is monotone: the bounds map onto the bounds
            lo, hi = np.where(self._mask, symlog(lo), lo), np.where(self._mask, symlog(hi), hi)
        self.observation_space = gym.spaces.Box(lo.astype(np.float32), hi.astype(np.float32), dtype=np.float32)

    def observation(self, obs):
        return features(obs, self._keys, self._off, self._scale, self._mask).astype(np.float32)


class MLPPolicy:
    """A trained policy, NumPy only (its file format below): ``policy(obs) -> action``, ``reset(obs)``.

    ``meta["env_kwargs"]`` are the environment's keywords it was trained with (the benchmark builds
    its environment with their action keywords, :attr:`env_kwargs`).

    File format (``np.savez``; :func:`save_policy` writes it, :class:`MLPPolicy` reads it):

    * ``W0, b0, W1, b1, …`` — the layers, ``h_{k+1} = act(h_k @ W_k + b_k)`` (W_k of shape (in, out)),
      no activation after the last layer;
    * ``activation`` — ``"relu"`` or ``"tanh"`` (the hidden layers');
    * ``output`` — what turns the last layer into the action: ``"tanh"`` (SAC's squashed mean) or
      ``"clip"`` (PPO's mean, clipped to [−1, 1]); then ``action = low + (a + 1)(high − low)/2`` with
      ``action_low``, ``action_high`` (±1 for the set-point modes: the identity);
    * ``obs_keys`` — the observation entries the features are made of, in order (``"obs"``: the whole
      Box observation, e.g. Reach-v0's; ``"image_error"``: ``image_coords[:3] − goal``, px), and
      ``obs_offset``, ``obs_scale``: ``features = (concat(entries) − offset) / scale``; ``obs_symlog``
      (optional, booleans, one per feature; absent: none) — these features then go through
      :func:`symlog`, sign(x)·ln(1 + |x|); ``"obs[i:j]"``: a slice of a Box observation;
    * ``meta`` — JSON: ``env_id``, ``env_kwargs`` (what it was trained with: ``action_mode`` among
      them), ``control_period`` (s), and anything the trainer records (algorithm, steps, results).

    :class:`FeatureObservation` is the Gymnasium wrapper the trainer runs, so that the features the
    network saw in training are the ones :class:`MLPPolicy` computes.
    """

    #: the environment keywords that define what an action means (the benchmark passes these on)
    ACTION_KWARGS = ("action_mode", "max_joint_speed", "max_delta_q", "servo_hz", "normalize_action")

    def __init__(self, weights: list[np.ndarray], biases: list[np.ndarray], *, activation: str = "relu",
                 output: str = "tanh", obs_keys=("obs",), obs_offset=0.0, obs_scale=1.0, action_low=-1.0,
                 action_high=1.0, meta: dict | None = None, obs_symlog=None) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        if output not in OUTPUTS:
            raise ValueError(f"output must be one of {OUTPUTS}, got {output!r}")
        if len(weights) != len(biases) or not weights:
            raise ValueError("an MLP needs as many bias vectors as weight matrices (at least one)")
        self.weights = [np.asarray(w, float) for w in weights]
        self.biases = [np.asarray(b, float) for b in biases]
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            if w.ndim != 2 or b.shape != (w.shape[1],) or (k and w.shape[0] != self.weights[k - 1].shape[1]):
                raise ValueError(f"layer {k}: W {w.shape} and b {b.shape} do not chain")
        self.activation, self.output = activation, output
        self._act = ACTIVATIONS[activation]
        self.obs_keys = [str(k) for k in obs_keys]
        self.obs_offset, self.obs_scale = np.asarray(obs_offset, float), np.asarray(obs_scale, float)
        self.obs_symlog = None if obs_symlog is None else np.asarray(obs_symlog, bool)
        if self.obs_symlog is not None and self.obs_symlog.shape != (self.weights[0].shape[0],):
            raise ValueError(f"obs_symlog must have one flag per feature ({self.weights[0].shape[0]}), "
                             f"got shape {self.obs_symlog.shape}")
        self.action_low, self.action_high = np.asarray(action_low, float), np.asarray(action_high, float)
        self.meta = dict(meta or {})

    # -- files ---------------------------------------------------------------------------------
    @classmethod
    def load(cls, path: str | Path) -> "MLPPolicy":
        with np.load(path, allow_pickle=False) as z:
            n = sum(1 for k in z.files if k.startswith("W"))
            return cls([z[f"W{k}"] for k in range(n)], [z[f"b{k}"] for k in range(n)],
                       activation=str(z["activation"]), output=str(z["output"]),
                       obs_keys=[str(k) for k in z["obs_keys"]], obs_offset=z["obs_offset"], obs_scale=z["obs_scale"],
                       action_low=z["action_low"], action_high=z["action_high"], meta=json.loads(str(z["meta"])),
                       obs_symlog=z["obs_symlog"] if "obs_symlog" in z.files else None)

    def save(self, path: str | Path) -> Path:
        return save_policy(path, self.weights, self.biases, activation=self.activation, output=self.output,
                           obs_keys=self.obs_keys, obs_offset=self.obs_offset, obs_scale=self.obs_scale,
                           action_low=self.action_low, action_high=self.action_high, meta=self.meta,
                           obs_symlog=self.obs_symlog)

    # -- acting --------------------------------------------------------------------------------
    @property
    def env_kwargs(self) -> dict:
        """The action keywords of the environment it was trained with."""
        kw = self.meta.get("env_kwargs", {})
        return {k: kw[k] for k in self.ACTION_KWARGS if k in kw}

    def forward(self, x: np.ndarray) -> np.ndarray:
        """The network's output for features ``x`` (before the output map)."""
        h = np.asarray(x, float)
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = h @ w + b
            if k < last:
                h = self._act(h)
        return h

    def act(self, x: np.ndarray) -> np.ndarray:
        """The action for features ``x``."""
        y = self.forward(x)
        a = np.tanh(y) if self.output == "tanh" else np.clip(y, -1.0, 1.0)
        return self.action_low + (a + 1.0) * 0.5 * (self.action_high - self.action_low)

    def features(self, obs) -> np.ndarray:
        return features(obs, self.obs_keys, self.obs_offset, self.obs_scale, self.obs_symlog)

    def reset(self, obs) -> None:
        pass

    def __call__(self, obs) -> np.ndarray:
        return self.act(self.features(obs))


def save_policy(path: str | Path, weights, biases, *, activation: str, output: str, obs_keys, obs_offset, obs_scale,
                action_low=-1.0, action_high=1.0, meta: dict | None = None, obs_symlog=None) -> Path:
    """Write the ``.npz`` :class:`MLPPolicy` reads (plain arrays and strings: no pickles)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"W{k}": np.asarray(w, float) for k, w in enumerate(weights)}
    arrays.update({f"b{k}": np.asarray(b, float) for k, b in enumerate(biases)})
    n_out = np.asarray(weights[-1]).shape[1]
    arrays.update(activation=np.array(activation), output=np.array(output), obs_keys=np.array(list(obs_keys)),
                  obs_offset=np.asarray(obs_offset, float), obs_scale=np.asarray(obs_scale, float),
                  action_low=np.broadcast_to(np.asarray(action_low, float), (n_out,)).copy(),
                  action_high=np.broadcast_to(np.asarray(action_high, float), (n_out,)).copy(),
                  meta=np.array(dumps(meta or {}, indent=None)))
    if obs_symlog is not None:
        arrays["obs_symlog"] = np.asarray(obs_symlog, bool)
    with path.open("wb") as f:
        np.savez(f, **arrays)
    return path


class HeldPolicy:
    """An :class:`MLPPolicy` run by an environment stepping faster than it was trained at (the servo
    benchmark's 1 ms): it decides every ``round(policy period / env period)`` calls, from the
    observation then, and between decisions holds what the action means over a period — the same
    action for voltages and joint velocities, zero (no further step) for ``"delta_q"`` — so that the
    plant sees what it saw in training. ``reset(obs)`` starts a decision at the next call."""

    def __init__(self, policy: MLPPolicy, env_period: float) -> None:
        self.policy = policy
        trained = policy.meta.get("control_period") or env_period
        self.every = max(1, int(round(float(trained) / float(env_period))))
        self.mode = policy.meta.get("env_kwargs", {}).get("action_mode", "voltage")
        self._k, self._held, self._zero = 0, None, None

    def reset(self, obs) -> None:
        self._k = 0
        self.policy.reset(obs)

    def __call__(self, obs) -> np.ndarray:
        if self._k % self.every == 0:
            self._held = self.policy(obs)
            out = self._held
        else:
            out = np.zeros_like(self._held) if self.mode == "delta_q" else self._held
        self._k += 1
        return out
