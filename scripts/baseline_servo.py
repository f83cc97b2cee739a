#!/usr/bin/env python
"""The thesis controller as a baseline policy over ``mjmanip/VisualServo-v0``: success rate and
time to goal over seeded random goals, for the sampling configurations that converge.

    python scripts/baseline_servo.py [--episodes 100] [--measurement closed-form|rendered] [--markdown FILE]

A goal counts as reached when the environment terminates with ``goal_reached`` (within 5 px for
0.5 s); the time to goal is that moment minus the 0.5 s hold. Episodes last at most 30 s.
"""
from __future__ import annotations

import argparse
import statistics
import time
from collections import Counter
from pathlib import Path

import gymnasium as gym

import mjmanip  # noqa: F401  (registers the environments)
from mjmanip.envs.policies import ThesisServo, env_kwargs
from mjmanip.util.jsonio import write_json
from mjmanip.vision.sensors import MEASUREMENTS


def run(sampling: str, episodes: int, measurement: str) -> dict:
    env = gym.make("mjmanip/VisualServo-v0", measurement=measurement, **env_kwargs(sampling))
    base = env.unwrapped
    policy = ThesisServo(base.robot, base.dt, sampling=sampling)
    rows, t0 = [], time.perf_counter()
    for seed in range(episodes):
        obs, info = env.reset(seed=seed)
        policy.reset(obs)
        start_error = info["pixel_error"]
        while True:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            if terminated or truncated:
                break
        reached = info["termination"] == "goal_reached"
        rows.append({"seed": seed, "start_error_px": start_error, "reached": reached,
                     "end": info["termination"] or "time limit", "final_error_px": info["pixel_error"],
                     "time_to_goal_s": float(base.data.time - base.hold_time) if reached else None})
    env.close()
    wall = time.perf_counter() - t0
    times = [r["time_to_goal_s"] for r in rows if r["reached"]]
    return {"sampling": sampling, "measurement": measurement, "episodes": episodes,
            "control_period_s": base.dt, "success_rate": sum(r["reached"] for r in rows) / episodes,
            "mean_time_to_goal_s": statistics.mean(times) if times else None,
            "median_time_to_goal_s": statistics.median(times) if times else None,
            "ends": dict(Counter(r["end"] for r in rows)),
            "median_final_error_px": statistics.median(r["final_error_px"] for r in rows),
            "wall_time_s": wall, "episodes_detail": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--measurement", choices=MEASUREMENTS, default="closed-form")
    ap.add_argument("--samplings", nargs="+", default=["continuous", "multirate"])
    ap.add_argument("--json", type=Path, help="write the full results (per episode) here")
    ap.add_argument("--markdown", type=Path, help="write the summary table here")
    args = ap.parse_args()
    results = [run(s, args.episodes, args.measurement) for s in args.samplings]
    lines = ["| sampling | control period | cameras | goals | success rate | mean / median time to goal | "
             "median final error | how episodes ended | wall time |", "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        mean = "—" if r["mean_time_to_goal_s"] is None else f"{r['mean_time_to_goal_s']:.2f} / {r['median_time_to_goal_s']:.2f} s"
        ends = ", ".join(f"{k}: {v}" for k, v in sorted(r["ends"].items()))
        lines.append(f"| {r['sampling']} | {r['control_period_s'] * 1e3:g} ms | {r['measurement']} | {r['episodes']} | "
                     f"{100 * r['success_rate']:.0f} % | {mean} | {r['median_final_error_px']:.2f} px | {ends} | "
                     f"{r['wall_time_s']:.0f} s |")
    text = "\n".join(lines)
    print(text)
    if args.json:
        write_json(args.json, results)
    if args.markdown:
        args.markdown.write_text(text + "\n")


if __name__ == "__main__":
    main()
