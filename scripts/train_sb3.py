"""Train Stable-Baselines3 agents on mjmanip's environments and record learning curves.

Needs the optional ``rl`` extra (Stable-Baselines3 and its PyTorch; not part of the test suite or
CI)::

    .venv/bin/pip install -e ".[rl]"
    .venv/bin/python scripts/train_sb3.py --env reach --algo sac --steps 20000 --seed 0 --out out/rl/reach_sac
    .venv/bin/python scripts/train_sb3.py --env visual-servo --algo sac --steps 30000 --seed 0 --out out/rl/vs_sac
    .venv/bin/python scripts/train_sb3.py --plot out/rl/reach_sac out/rl/vs_sac --figure docs/images/gymnasium/learning_curves.png

Environments: ``reach`` = ``mjmanip/Reach-v0`` (the CRS A465 at 9.81 m/s², joint position targets
tracked by MuJoCo servos), ``reach-torque`` (the same arm, motor voltages), and
``visual-servo`` = ``mjmanip/VisualServo-v0`` with state observations (image coordinates,
visibility, encoders, goal, frame age) and the closed-form camera projection, a 15 s time limit
(the thesis plant, whose gravity is scaled to 1398 m/s² [V App. A]), and ``visual-servo-physical``,
the same with the CRS A465 at 9.81 m/s²; all with ``normalize_action=True``. Both are checked with Stable-Baselines3's ``check_env`` first.

The set-point environments (issue #28; docs/gymnasium.md "Learning"): ``visual-servo-jv`` —
VisualServo-v0, closed-form cameras, ``action_mode="joint_velocity"`` (the servo amplifier of
:mod:`mjmanip.envs.actuation`), ``reward_mode="normalized"``, a 10 s time limit; ``reach-jv`` —
Reach-v0 with joint-velocity set-points. They train on the features of
:class:`mjmanip.envs.learned.FeatureObservation` (``MlpPolicy``), on ``n_envs`` environments
(Stable-Baselines3's ``make_vec_env``, ``SubprocVecEnv`` for 2 or more), with the algorithm's
keywords from a TOML file::

    python scripts/train_sb3.py --config scripts/rl/visual_servo_sac.toml --out /tmp/rl/vs_jv_sac
    python scripts/train_sb3.py --export /tmp/rl/vs_jv_sac/model.zip --policy assets/policies/visual_servo.npz

At each evaluation the agent is saved (``model.zip``) and its actor exported to ``policy.npz``
(:class:`mjmanip.envs.learned.MLPPolicy`: SAC — the actor's mean, tanh-squashed; PPO — the
Gaussian's mean, clipped), ``best_model.zip`` / ``best_policy.npz`` for the best evaluation so far
(success rate, then mean return); ``--export`` exports any saved agent; ``--resume RUN`` goes on
training a saved run (its ``model.zip``, its ``curve.csv`` and, when saved, ``replay_buffer.pkl``)
to ``--steps`` environment steps in all. The benchmark runs such a
file torch-free: ``learned:PATH`` (``scripts/eval_learned.py PATH --goals 100``).
A ``[curriculum]`` table (``goal_spread_start``, ``goal_spread_steps``) widens VisualServo-v0's goal
draws from near home to the full distribution (:meth:`VisualServoEnv.set_goal_spread`).

Every ``--eval-every`` steps the deterministic policy runs ``--eval-episodes`` episodes on fixed
seeds (10 000, 10 001, …: the same goals at every evaluation); ``curve.csv`` gets the training
step, the wall time, the mean return, the success rate (``info["is_success"]`` at the episode's
end) and the mean final distance (m) or pixel error (px). ``summary.json`` holds the settings, the
training steps per second (wall, evaluations excluded) and the last evaluation; ``model.zip`` the
agent.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from mjmanip.util.jsonio import from_jsonable, write_json  # noqa: E402 (after the checkout's path)

ENVS = {
    "reach": ("mjmanip/Reach-v0", {"action": "position", "normalize_action": True}, "distance", "m"),
    "reach-torque": ("mjmanip/Reach-v0", {"normalize_action": True}, "distance", "m"),
    "visual-servo": ("mjmanip/VisualServo-v0", {"measurement": "closed-form", "normalize_action": True,
                                                "time_limit": 15.0}, "pixel_error", "px"),
    "visual-servo-physical": ("mjmanip/VisualServo-v0", {"robot": "crs_a465_physical", "measurement": "closed-form",
                                                         "normalize_action": True, "time_limit": 15.0},
                              "pixel_error", "px"),
}
#: Rewards the agent trains on are the environment's times this (pixels → kilopixels for the visual
#: servo, whose lost-marker penalty is 2658 px a step); evaluations report the environment's own.
TRAIN_REWARD_SCALE = {"reach": 1.0, "reach-torque": 1.0, "visual-servo": 1e-3, "visual-servo-physical": 1e-3}
#: the set-point environments: (env id, keywords, info key of the error, its unit), on features
SETPOINT_ENVS = {
    "visual-servo-jv": ("mjmanip/VisualServo-v0", {"measurement": "closed-form", "action_mode": "joint_velocity",
                                                   "reward_mode": "normalized", "time_limit": 10.0},
                        "pixel_error", "px"),
    "reach-jv": ("mjmanip/Reach-v0", {"action": "joint_velocity"}, "distance", "m"),
}
ENVS.update(SETPOINT_ENVS)
TRAIN_REWARD_SCALE.update({k: 1.0 for k in SETPOINT_ENVS})
EVAL_SEED = 10_000


def make_env(name: str, *, training: bool = False, env_kwargs: dict | None = None):
    import gymnasium as gym

    import mjmanip  # noqa: F401  (registers the environments)

    env_id, kwargs, _, _ = ENVS[name]
    env = gym.make(env_id, **{**kwargs, **(env_kwargs or {})})
    scale = TRAIN_REWARD_SCALE[name]
    if training and scale != 1.0:
        env = gym.wrappers.TransformReward(env, lambda r: scale * r)
    if name in SETPOINT_ENVS:
        from mjmanip.envs.learned import FeatureObservation

        env = FeatureObservation(env)
    return env


def evaluate(model, name: str, episodes: int, env_kwargs: dict | None = None) -> dict:
    """Deterministic episodes on fixed seeds: mean return, success rate, mean final error."""
    env = make_env(name, env_kwargs=env_kwargs)
    key = ENVS[name][2]
    returns, success, final = [], [], []
    for k in range(episodes):
        obs, info = env.reset(seed=EVAL_SEED + k)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
        success.append(bool(info.get("is_success", False)))
        final.append(float(info[key]))
    env.close()
    return {"mean_return": float(np.mean(returns)), "success_rate": float(np.mean(success)),
            "mean_final_error": float(np.mean(final))}


def load_config(path: Path | None) -> dict:
    """The TOML run file: ``env``, ``algo``, ``steps``, ``seed``, ``n_envs``, ``eval_every``,
    ``eval_episodes``, ``[env_kwargs]`` (over the environment's), ``[hyperparameters]`` (the
    algorithm's keywords; ``net_arch`` → ``policy_kwargs``)."""
    if path is None:
        return {}
    import tomllib

    return tomllib.loads(Path(path).read_text())


def export_policy(model, path: Path, *, env_name: str, env_kwargs: dict, spec: dict, extra: dict | None = None) -> Path:
    """The agent's deterministic actor as an :class:`mjmanip.envs.learned.MLPPolicy` ``.npz``:
    SAC — ``latent_pi`` (Linear + activation) then ``mu``, tanh; PPO — ``mlp_extractor.policy_net``
    then ``action_net``, clipped. Actions are mapped onto the agent's action space (the identity
    for the set-point modes' [−1, 1])."""
    import torch

    from mjmanip.envs.learned import save_policy

    pol = model.policy
    if hasattr(pol, "actor"):  # SAC
        seq, head, output = pol.actor.latent_pi, pol.actor.mu, "tanh"
    else:  # PPO
        seq, head, output = pol.mlp_extractor.policy_net, pol.action_net, "clip"
    linears = [m for m in seq if isinstance(m, torch.nn.Linear)] + [head]
    acts = {type(m).__name__ for m in seq if not isinstance(m, torch.nn.Linear)}
    if len(acts) > 1:
        raise ValueError(f"one hidden activation expected, found {sorted(acts)}")
    activation = {"ReLU": "relu", "Tanh": "tanh"}[acts.pop()] if acts else "relu"
    W = [m.weight.detach().cpu().numpy().T.astype(float) for m in linears]
    b = [m.bias.detach().cpu().numpy().astype(float) for m in linears]
    space = model.action_space
    env_id, base, _, _ = ENVS[env_name]
    kwargs = {**base, **env_kwargs}
    control_period = kwargs.get("control_period", 0.05) if "VisualServo" in env_id else None
    meta = {"env_id": env_id, "env_name": env_name, "env_kwargs": kwargs, "control_period": control_period,
            "algo": type(model).__name__, **(extra or {})}
    return save_policy(path, W, b, activation=activation, output=output, obs_keys=spec["obs_keys"],
                       obs_offset=spec["obs_offset"], obs_scale=spec["obs_scale"],
                       action_low=space.low, action_high=space.high, meta=meta, obs_symlog=spec.get("obs_symlog"))


def train(args) -> dict:
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    import torch

    torch.set_num_threads(int(args.cfg.get("torch_threads", 1)))  # a shared machine: no oversubscription
    cfg = args.cfg
    env_kwargs = dict(cfg.get("env_kwargs", {}))
    check = make_env(args.env, env_kwargs=env_kwargs)
    check_env(check if args.env in SETPOINT_ENVS else check.unwrapped, warn=True)
    spec = check.preprocessing if args.env in SETPOINT_ENVS else None  # FeatureObservation: the features
    check.close()
    n_envs = int(cfg.get("n_envs", 1))
    if n_envs == 1:
        env = make_env(args.env, training=True, env_kwargs=env_kwargs)
    else:
        env = make_vec_env(lambda: make_env(args.env, training=True, env_kwargs=env_kwargs), n_envs=n_envs,
                           seed=args.seed, vec_env_cls=SubprocVecEnv)
    policy = "MlpPolicy" if args.env in SETPOINT_ENVS or not args.env.startswith("visual-servo") else "MultiInputPolicy"
    algo = {"sac": SAC, "ppo": PPO}[args.algo]
    curriculum = cfg.get("curriculum")  # goal_spread_start (0, 1] → 1 over goal_spread_steps (VisualServo-v0)
    hyper = dict(cfg.get("hyperparameters", {}))
    if "net_arch" in hyper:
        hyper["policy_kwargs"] = {"net_arch": list(hyper.pop("net_arch"))}
    resume = getattr(args, "resume", None)
    if resume is None:
        model = algo(policy, env, seed=args.seed, verbose=0, device="cpu", **hyper)
    else:  # the saved agent (its networks, optimisers, step count), its replay buffer if it was saved
        model = algo.load(resume / "model.zip", env=env, device="cpu")
        if (resume / "replay_buffer.pkl").exists() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(resume / "replay_buffer.pkl")
        elif hasattr(model, "learning_starts"):  # an empty buffer: a few batches of (random) steps first
            model.learning_starts = model.num_timesteps + 4 * model.batch_size
        if model.num_timesteps >= args.steps:
            raise SystemExit(f"--resume {resume}: the agent has trained {model.num_timesteps} steps already, "
                             f"--steps {args.steps} asks for no more")
    if curriculum:  # the evaluations draw from the full distribution (a fresh environment)
        model.get_env().env_method("set_goal_spread", float(curriculum["goal_spread_start"]))
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    if resume is not None:  # the run's curve so far: its evaluations and training wall time go on
        with (resume / "curve.csv").open() as f:
            rows = [{k: (int(v) if k == "step" else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]
    train_wall = [rows[-1]["train_wall_s"] if rows else 0.0]
    best = [max([(r["success_rate"], r["mean_return"]) for r in rows], default=(-1.0, -np.inf))]  # the best so far
    if resume is not None and resume.resolve() != out.resolve():
        import shutil

        for name in ("best_model.zip", "best_policy.npz"):
            if (resume / name).exists():
                shutil.copy2(resume / name, out / name)

    def checkpoint(row: dict) -> None:
        model.save(out / "model.zip")
        if hasattr(model, "save_replay_buffer"):  # what --resume needs to go on as if never stopped
            model.save_replay_buffer(out / "replay_buffer.pkl")
        if spec is not None:
            extra = {"steps": row["step"], "eval": row}
            export_policy(model, out / "policy.npz", env_name=args.env, env_kwargs=env_kwargs, spec=spec, extra=extra)
            if (row["success_rate"], row["mean_return"]) > best[0]:
                best[0] = (row["success_rate"], row["mean_return"])
                model.save(out / "best_model.zip")
                export_policy(model, out / "best_policy.npz", env_name=args.env, env_kwargs=env_kwargs, spec=spec,
                              extra=extra)
        with (out / "curve.csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.t0 = time.perf_counter()
            self.next = (model.num_timesteps // args.eval_every + 1) * args.eval_every

        def _on_step(self) -> bool:
            if curriculum and self.num_timesteps % 1000 < n_envs:  # the goal curriculum: widen the draws
                frac = min(1.0, self.num_timesteps / float(curriculum["goal_spread_steps"]))
                start = float(curriculum["goal_spread_start"])
                self.training_env.env_method("set_goal_spread", start + (1.0 - start) * frac)
            if self.num_timesteps >= self.next:  # n_envs steps at a time
                self.next += args.eval_every
                train_wall[0] += time.perf_counter() - self.t0
                row = {"step": self.num_timesteps, "train_wall_s": train_wall[0],
                       **evaluate(self.model, args.env, args.eval_episodes, env_kwargs)}
                rows.append(row)
                print(f"step {row['step']:>7}: return {row['mean_return']:10.1f}  success {row['success_rate']:.2f}  "
                      f"final error {row['mean_final_error']:.4g} {ENVS[args.env][3]}  ({train_wall[0]:.0f} s, "
                      f"{row['step'] / max(train_wall[0], 1e-9):.0f} steps/s)", flush=True)
                checkpoint(row)
                self.t0 = time.perf_counter()
            return True

    if resume is None:
        first = {"step": 0, "train_wall_s": 0.0, **evaluate(model, args.env, args.eval_episodes, env_kwargs)}
        rows.append(first)
        print(f"step       0: return {first['mean_return']:10.1f}  success {first['success_rate']:.2f}", flush=True)
    else:
        first = rows[0]
        print(f"resumed {resume} at step {model.num_timesteps}", flush=True)
    model.learn(total_timesteps=args.steps - model.num_timesteps, callback=Curve(), reset_num_timesteps=resume is None)
    checkpoint(rows[-1])
    summary = {"env": ENVS[args.env][0], "env_kwargs": {**ENVS[args.env][1], **env_kwargs}, "algo": args.algo,
               "seed": args.seed, "n_envs": n_envs, "hyperparameters": cfg.get("hyperparameters", {}),
               "train_reward_scale": TRAIN_REWARD_SCALE[args.env],
               "steps": args.steps, "eval_every": args.eval_every, "eval_episodes": args.eval_episodes,
               "train_steps_per_s": args.steps / max(train_wall[0], 1e-9), "final": rows[-1], "initial": first}
    write_json(out / "summary.json", summary, indent=2)
    print(f"{args.steps} steps at {summary['train_steps_per_s']:.0f} steps/s (training, evaluations excluded); "
          f"wrote {out}")
    return summary


def export_saved(model_path: Path, policy_path: Path) -> Path:
    """Export a saved agent (a run directory's ``model.zip`` or ``best_model.zip``; the run's
    settings from its ``run.json``) to ``.npz``."""
    from stable_baselines3 import PPO, SAC

    run = from_jsonable(json.loads((model_path.parent / "run.json").read_text()))
    model = {"sac": SAC, "ppo": PPO}[run["algo"]].load(model_path, device="cpu")
    if run["env"] not in SETPOINT_ENVS:
        raise SystemExit(f"{run['env']} is not a set-point environment: its agent has no features to export")
    env = make_env(run["env"], env_kwargs=run["env_kwargs"])
    spec = env.preprocessing
    env.close()
    path = export_policy(model, policy_path, env_name=run["env"], env_kwargs=run["env_kwargs"], spec=spec,
                         extra={"exported_from": str(model_path)})
    print(f"wrote {path}")
    return path


#: The thesis controller's success rate on VisualServo-v0 (100 seeded goals, docs/gymnasium.md:
#: multirate, its 1 kHz output), drawn for reference on the visual-servo panels.
THESIS_BASELINE_SUCCESS = 100.0


def _variant(s: dict) -> str:
    kw = s["env_kwargs"]
    reward = f", {kw['reward_mode']} reward" if "reward_mode" in kw else ""
    if s["env"].endswith("Reach-v0"):
        return f"{kw.get('action', 'torque')} actions{reward}"
    plant = "CRS A465 at 9.81 m/s²" if kw.get("robot") == "crs_a465_physical" else "thesis plant"
    mode = f", {kw['action_mode']}" if kw.get("action_mode", "voltage") != "voltage" else ""
    return plant + mode + reward


def _run_summary(d: Path, data: list[dict]) -> dict:
    """What the figure needs of a run: its summary.json, or — for a run stopped before it wrote one —
    its run.json and the training rate of its curve."""
    if (d / "summary.json").is_file():
        return from_jsonable(json.loads((d / "summary.json").read_text()))
    run = from_jsonable(json.loads((d / "run.json").read_text()))
    env_id, kwargs = ENVS[run["env"]][:2]
    last = data[-1]
    return {"env": env_id, "algo": run["algo"], "seed": run["seed"], "env_kwargs": {**kwargs, **run["env_kwargs"]},
            "train_steps_per_s": int(last["step"]) / float(last["train_wall_s"])}


def plot(dirs: list[Path], figure: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401  (matplotlib.ticker.FuncFormatter)

    fig, axes = plt.subplots(len(dirs), 2, figsize=(9, 2.8 * len(dirs)), dpi=90, squeeze=False)
    for row, d in zip(axes, dirs):
        with (d / "curve.csv").open() as f:
            data = list(csv.DictReader(f))
        s = _run_summary(d, data)
        x = [int(r["step"]) for r in data]
        row[0].plot(x, [float(r["mean_return"]) for r in data], marker="o", ms=3)
        row[0].set_ylabel("mean return")
        row[1].plot(x, [100 * float(r["success_rate"]) for r in data], marker="o", ms=3, color="C2")
        row[1].set_ylabel("success (%)")
        row[1].set_ylim(-5, 105)
        if "VisualServo" in s["env"]:
            row[1].axhline(THESIS_BASELINE_SUCCESS, ls="--", color="C3", lw=1,
                           label="thesis controller (1 kHz law, 100 goals)")
            row[1].legend(fontsize=7, loc="center right")
        for ax in row:
            ax.set_xlabel("training steps")
            ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v / 1000:g}k"))
            ax.set_title(f"{s['env'].split('/')[-1]} ({_variant(s)})\n{s['algo'].upper()}, seed {s['seed']}, "
                         f"{s['train_steps_per_s']:.0f} steps/s", fontsize=8)
            ax.grid(alpha=0.3)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure)
    print(f"wrote {figure}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", choices=sorted(ENVS), default=None)
    ap.add_argument("--algo", choices=("sac", "ppo"), default=None)
    ap.add_argument("--steps", type=int, default=None, help="training steps (environment steps)")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--eval-every", type=int, default=None)
    ap.add_argument("--eval-episodes", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--plot", type=Path, nargs="+", default=None, help="run directories to plot instead of training")
    ap.add_argument("--figure", type=Path, default=Path("learning_curves.png"))
    ap.add_argument("--config", type=Path, default=None, help="a TOML run file (load_config): defaults for "
                    "--env, --algo, --steps, --seed, --eval-every, --eval-episodes (the flags win)")
    ap.add_argument("--export", type=Path, default=None, help="a saved model.zip to export to --policy (.npz)")
    ap.add_argument("--policy", type=Path, default=Path("policy.npz"))
    ap.add_argument("--resume", type=Path, default=None, help="a run directory (model.zip, curve.csv, its replay "
                    "buffer if saved) to go on training to --steps in all, with the same --config")
    args = ap.parse_args(argv)
    if args.plot:
        plot(args.plot, args.figure)
        return 0
    if args.export:
        export_saved(args.export, args.policy)
        return 0
    args.cfg = load_config(args.config)
    defaults = {"env": "reach", "algo": "sac", "steps": 20_000, "seed": 0, "eval_every": 2_000, "eval_episodes": 10}
    for key, default in defaults.items():  # the command line over the run file over the defaults
        if getattr(args, key) is None:
            setattr(args, key, args.cfg.get(key, default))
    if args.env not in ENVS:
        ap.error(f"unknown env {args.env!r}; choose among {sorted(ENVS)}")
    for name in ("steps", "eval_every", "eval_episodes"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be a positive integer, got {getattr(args, name)}")
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        ap.error("Stable-Baselines3 is not installed: pip install -e '.[rl]' (the optional 'rl' extra)")
    if args.resume is not None:
        missing = [n for n in ("model.zip", "curve.csv") if not (args.resume / n).is_file()]
        if missing:
            ap.error(f"--resume {args.resume}: not a run directory (no {', '.join(missing)})")
    args.out = args.out or Path("out/rl") / f"{args.env}_{args.algo}_seed{args.seed}"
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "run.json", {"env": args.env, "algo": args.algo, "seed": args.seed,
                                       "env_kwargs": args.cfg.get("env_kwargs", {}), "config": args.cfg}, indent=2)
    train(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
