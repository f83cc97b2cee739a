"""A learned policy (``.npz``, :class:`mjmanip.envs.learned.MLPPolicy`) on the servo benchmark's
unperturbed episodes, torch-free: ``learned:PATH`` on seeded goals 0 … N−1 (the benchmark's
success rule: the true image point within 5 px for 0.5 s, within the time limit)::

    python scripts/eval_learned.py assets/policies/visual_servo.npz --goals 100 --workers 2 --out out/eval.json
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policy", type=Path)
    ap.add_argument("--goals", type=int, default=100)
    ap.add_argument("--time-limit", type=float, default=30.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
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
