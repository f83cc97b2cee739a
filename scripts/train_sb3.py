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
EVAL_SEED = 10_000


def make_env(name: str, *, training: bool = False):
    import gymnasium as gym

    import mjmanip  # noqa: F401  (registers the environments)

    env_id, kwargs, _, _ = ENVS[name]
    env = gym.make(env_id, **kwargs)
    scale = TRAIN_REWARD_SCALE[name]
    if training and scale != 1.0:
        env = gym.wrappers.TransformReward(env, lambda r: scale * r)
    return env


def evaluate(model, name: str, episodes: int) -> dict:
    """Deterministic episodes on fixed seeds: mean return, success rate, mean final error."""
    env = make_env(name)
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


def train(args) -> dict:
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_checker import check_env

    check = make_env(args.env)
    check_env(check.unwrapped, warn=True)
    check.close()
    env = make_env(args.env, training=True)
    policy = "MultiInputPolicy" if args.env.startswith("visual-servo") else "MlpPolicy"
    algo = {"sac": SAC, "ppo": PPO}[args.algo]
    model = algo(policy, env, seed=args.seed, verbose=0, device="cpu")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    train_wall = [0.0]

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps % args.eval_every == 0:
                train_wall[0] += time.perf_counter() - self.t0
                row = {"step": self.num_timesteps, "train_wall_s": train_wall[0], **evaluate(self.model, args.env,
                                                                                            args.eval_episodes)}
                rows.append(row)
                print(f"step {row['step']:>7}: return {row['mean_return']:10.1f}  success {row['success_rate']:.2f}  "
                      f"final error {row['mean_final_error']:.4g} {ENVS[args.env][3]}  ({train_wall[0]:.0f} s)",
                      flush=True)
                self.t0 = time.perf_counter()
            return True

    first = {"step": 0, "train_wall_s": 0.0, **evaluate(model, args.env, args.eval_episodes)}
    rows.append(first)
    model.learn(total_timesteps=args.steps, callback=Curve())
    model.save(out / "model.zip")
    with (out / "curve.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    summary = {"env": ENVS[args.env][0], "env_kwargs": ENVS[args.env][1], "algo": args.algo, "seed": args.seed,
               "train_reward_scale": TRAIN_REWARD_SCALE[args.env],
               "steps": args.steps, "eval_every": args.eval_every, "eval_episodes": args.eval_episodes,
               "train_steps_per_s": args.steps / max(train_wall[0], 1e-9), "final": rows[-1], "initial": first}
    write_json(out / "summary.json", summary, indent=2)
    print(f"{args.steps} steps at {summary['train_steps_per_s']:.0f} steps/s (training, evaluations excluded); "
          f"wrote {out}")
    return summary


#: The thesis controller's success rate on VisualServo-v0 (100 seeded goals, docs/gymnasium.md:
#: multirate, its 1 kHz output), drawn for reference on the visual-servo panels.
THESIS_BASELINE_SUCCESS = 100.0


def _variant(s: dict) -> str:
    kw = s["env_kwargs"]
    if s["env"].endswith("Reach-v0"):
        return f"{kw.get('action', 'torque')} actions"
    return "CRS A465 at 9.81 m/s²" if kw.get("robot") == "crs_a465_physical" else "thesis plant"


def plot(dirs: list[Path], figure: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(dirs), 2, figsize=(9, 2.8 * len(dirs)), dpi=90, squeeze=False)
    for row, d in zip(axes, dirs):
        s = from_jsonable(json.loads((d / "summary.json").read_text()))
        with (d / "curve.csv").open() as f:
            data = list(csv.DictReader(f))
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
            ax.set_title(f"{s['env'].split('/')[-1]} ({_variant(s)}) — {s['algo'].upper()}, seed {s['seed']}, "
                         f"{s['train_steps_per_s']:.0f} steps/s", fontsize=8)
            ax.grid(alpha=0.3)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure)
    print(f"wrote {figure}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", choices=sorted(ENVS), default="reach")
    ap.add_argument("--algo", choices=("sac", "ppo"), default="sac")
    ap.add_argument("--steps", type=int, default=20_000, help="training steps (environment steps)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-every", type=int, default=2_000)
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--plot", type=Path, nargs="+", default=None, help="run directories to plot instead of training")
    ap.add_argument("--figure", type=Path, default=Path("learning_curves.png"))
    args = ap.parse_args(argv)
    if args.plot:
        plot(args.plot, args.figure)
        return 0
    for name in ("steps", "eval_every", "eval_episodes"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be a positive integer, got {getattr(args, name)}")
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        ap.error("Stable-Baselines3 is not installed: pip install -e '.[rl]' (the optional 'rl' extra)")
    args.out = args.out or Path("out/rl") / f"{args.env}_{args.algo}_seed{args.seed}"
    train(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
