"""A learned policy (``.npz``, :class:`mjmanip.envs.learned.MLPPolicy`) on the servo benchmark's
unperturbed episodes, torch-free: ``learned:PATH`` on seeded goals 0 … N−1 (the benchmark's
success rule: the true image point within 5 px for 0.5 s, within the time limit)::

    python scripts/eval_learned.py assets/policies/visual_servo.npz --goals 100 --workers 2 --out out/eval.json

A Reach-v0 policy (its file's ``env_id``) runs on Reach-v0 itself, built with the keywords it was
trained with, on seeds ``--first-seed`` … (its success: within ``goal_tolerance`` before the time
limit)::

    python scripts/eval_learned.py assets/policies/reach.npz --goals 100 --first-seed 20000
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from mjmanip.servobench.runner import episodes_for, run_suite  # noqa: E402
from mjmanip.util.jsonio import write_json  # noqa: E402
from mjmanip.util.parallel import process_pool  # noqa: E402


def eval_reach(path: Path, goals: int, first_seed: int) -> dict:
    """The policy on Reach-v0 (NumPy only): success rate, final distances (m), steps to success."""
    import gymnasium as gym

    import mjmanip  # noqa: F401  (registers the environments)
    from mjmanip.envs.learned import MLPPolicy

    policy = MLPPolicy.load(path)
    env = gym.make(policy.meta["env_id"], **policy.meta.get("env_kwargs", {}))
    episodes = []
    for seed in range(first_seed, first_seed + goals):
        obs, info = env.reset(seed=seed)
        policy.reset(obs)
        done, steps = False, 0
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs).astype(np.float32))
            done, steps = terminated or truncated, steps + 1
        episodes.append({"seed": seed, "success": bool(info["is_success"]), "final_m": float(info["distance"]),
                         "steps": steps})
    env.close()
    ok = [e for e in episodes if e["success"]]
    final = np.array([e["final_m"] for e in episodes])
    summary = {"policy": str(path), "env": policy.meta["env_id"], "goals": goals, "first_seed": first_seed,
               "success_rate": len(ok) / goals, "median_final_m": float(np.median(final)),
               "mean_final_m": float(final.mean()), "max_final_m": float(final.max()),
               "median_steps_to_success": float(np.median([e["steps"] for e in ok])) if ok else None}
    return {"summary": summary, "episodes": episodes}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policy", type=Path)
    ap.add_argument("--goals", type=int, default=100)
    ap.add_argument("--time-limit", type=float, default=30.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--first-seed", type=int, default=0, help="Reach-v0 policies: the first goal's seed")
    args = ap.parse_args(argv)
    if args.goals < 1:
        ap.error(f"--goals must be a positive integer, got {args.goals}")
    from mjmanip.envs.learned import MLPPolicy

    try:
        env_id = MLPPolicy.load(args.policy).meta.get("env_id", "")
    except (OSError, KeyError, ValueError) as exc:
        ap.error(f"policy {args.policy}: not a policy .npz (mjmanip.envs.learned): {exc}")
    if env_id.endswith("Reach-v0"):
        out = eval_reach(args.policy, args.goals, args.first_seed)
        print(out["summary"])
        if args.out:
            write_json(args.out, out, indent=1)
        return 0
    eps = episodes_for([f"learned:{args.policy}"], [], args.goals, time_limit_s=args.time_limit)
    if args.workers > 1:
        with process_pool(args.workers) as ex:
            results = run_suite(eps, ex)
    else:
        results = run_suite(eps)
    ok = [r for r in results if r["success"]]
    summary = {"policy": str(args.policy), "goals": len(results), "success_rate": len(ok) / len(results),
               "median_time_s": float(np.median([r["time_s"] for r in ok])) if ok else None,
               "median_final_px": float(np.median([r["final_px"] for r in results])),
               "stops": {s: sum(r["stop"] == s for r in results) for s in {r["stop"] for r in results if r["stop"]}},
               "peak_v": max(r["peak_v"] for r in results)}
    print(summary)
    if args.out:
        write_json(args.out, {"summary": summary, "episodes": results}, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
