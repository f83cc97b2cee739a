"""The body's own contribution: the co-design ablated, every candidate with its own nested gains.

Three arms on the same task, with equal surrogate budgets, the same optimiser and seeds, and every
candidate servoed with its own nested gains (:func:`mjmanip.plant.gains.nested_gains`, Kp and k1,
``inner`` closed-loop runs on the surrogate's horizon):

* ``cameras`` — the template's body (angular3 on the weld line), the two camera parameters searched;
* ``body`` — the cameras of the placement rule (clearance 1.089 m, the longest lens), the body and its
  motors searched (the motors are part of the body: gear per joint and motor size,
  :class:`~mjmanip.plant.motors.MotorChoice`);
* ``joint`` — body, motors and cameras, as ``pipeline --co-design``.

Each arm's chosen design is then measured over the whole task (closed-form cameras) with nested
gains from ``final`` runs; the body's contribution is, per seed, the cameras arm's time per
waypoint minus the joint arm's (what the body adds on top of the best cameras), reported with the
mean and a 95 % Student-t interval over the seeds. The defaults are the quick pipeline's budget
(16 × 10 surrogate evaluations, 4 nested runs per candidate, 12 for the chosen design, 8 finalists
and 8 more validated). ``python -m mjmanip.codesign.ablation --help``.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..design.case_studies import WELD_FREE
from ..design.space import DesignSpace
from ..kinematics.indices import THESIS_INDICES
from ..model import robots
from ..model.dh import DHRobot
from ..model.tasks import WELD_LINE
from ..util.jsonio import dumps, from_jsonable, write_json
from ..util.parallel import executor_for
from .evaluate import CoDesignProblem, evaluate_candidate
from .fitness import CoDesignFitness
from .search import co_design
from .space import CoDesignSpace

__all__ = ["ARMS", "arm_space", "run_arm", "interval", "summarise", "main"]

ARMS = ("cameras", "body", "joint")


def arm_space(arm: str, template: DHRobot, free: dict) -> CoDesignSpace:
    """The decision space of one arm (module docstring)."""
    if arm == "cameras":
        return CoDesignSpace(DesignSpace(template, {}, name=f"{template.name}_cameras"))
    if arm == "body":
        return CoDesignSpace(DesignSpace(template, free, name=f"{template.name}_body"), clearance=None,
                             lens_fraction=None, motors=True)
    if arm == "joint":
        return CoDesignSpace(DesignSpace(template, free, name=f"{template.name}_codesign"), motors=True)
    raise ValueError(f"arm must be one of {ARMS}, got {arm!r}")


def run_arm(arm: str, seed: int, *, template: DHRobot, free: dict, task: np.ndarray, pop: int, gens: int,
            inner: int, final: int, finalists: int = 4, sample: int = 4, executor=None) -> dict:
    """One arm, one seed: the search (surrogate, nested gains from ``inner`` runs; candidates through
    ``executor``), then its chosen design over the whole task with nested gains from ``final`` runs
    (closed-form cameras)."""
    space = arm_space(arm, template, free)
    problem = CoDesignProblem(space, task, THESIS_INDICES, nested_budget=inner)
    x0 = [space.encode(template)]
    if "lens_fraction" in space.camera_free:
        x0.append(space.encode(template, {"lens_fraction": space.bound("lens_fraction")[0]}))
    ref = evaluate_candidate(problem, x0[0], "full")
    fitness = CoDesignFitness(THESIS_INDICES, reference=ref.indices, reference_cartesian_mm=ref.worst_cartesian_mm)
    t0 = time.perf_counter()
    res = co_design(problem, fitness, pop_size=pop, generations=gens, seed=seed, x0=np.array(x0),
                    finalists=finalists, sample=sample, progress=False, label=f"ablation {arm}", executor=executor)
    score = evaluate_candidate(replace(problem, nested_budget=final), res.x, "full")
    return {"arm": arm, "seed": seed, "nfev": res.nfev, "search_s": res.seconds, "wall_s": time.perf_counter() - t0,
            "x": res.x.tolist(), "cameras": res.candidate.cameras, "spearman": res.spearman.get("rho"),
            "motors": None if res.candidate.motors is None else res.candidate.motors.as_dict(),
            "search_full": res.full.as_dict(), "final": score.as_dict(),
            "time_per_waypoint_s": score.time_per_waypoint_s, "all_reached": score.all_reached,
            "worst_cartesian_mm": score.worst_cartesian_mm, "peak_v": score.peak_v,
            "worst_overshoot_px": score.worst_overshoot_px, "gains": score.gains}


def interval(values, level: float = 0.95) -> dict:
    """Mean and Student-t ``level`` interval of the mean (n ≥ 2)."""
    from scipy.stats import t as student

    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    n = len(v)
    if n == 0:
        return {"n": 0, "mean": math.nan, "lo": math.nan, "hi": math.nan}
    m = float(v.mean())
    if n < 2:
        return {"n": n, "mean": m, "lo": math.nan, "hi": math.nan}
    h = float(student.ppf(0.5 + level / 2, n - 1) * v.std(ddof=1) / math.sqrt(n))
    return {"n": n, "mean": m, "lo": m - h, "hi": m + h, "sd": float(v.std(ddof=1))}


def summarise(rows: list[dict]) -> dict:
    """Per arm: mean and 95 % interval of time per waypoint, worst Cartesian error, peak |v|; the
    body's contribution (cameras − joint, paired by seed) and the body-only arm against the joint."""
    out = {}
    for arm in ARMS:
        r = [x for x in rows if x["arm"] == arm]
        if r:
            out[arm] = {k: interval([x[k] for x in r]) for k in ("time_per_waypoint_s", "worst_cartesian_mm", "peak_v")}
            out[arm]["all_reached"] = all(x["all_reached"] for x in r)
    by = {(x["arm"], x["seed"]): x for x in rows}
    seeds = sorted({x["seed"] for x in rows})
    for name, (a, b) in {"body_contribution_s": ("cameras", "joint"),
                         "cameras_contribution_s": ("body", "joint")}.items():
        d = [by[(a, s)]["time_per_waypoint_s"] - by[(b, s)]["time_per_waypoint_s"] for s in seeds
             if (a, s) in by and (b, s) in by]
        out[name] = interval(d)
        out[name]["what"] = f"time per waypoint, {a} arm − {b} arm, paired by seed"
    return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(prog="python -m mjmanip.codesign.ablation", description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    p.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS)
    p.add_argument("--pop", type=int, default=16)
    p.add_argument("--gens", type=int, default=10)
    p.add_argument("--inner", type=int, default=4, help="nested gain runs per candidate (surrogate)")
    p.add_argument("--final", type=int, default=12, help="nested gain runs of each chosen design (whole task)")
    p.add_argument("--finalists", type=int, default=8, help="finalists re-run over the whole task per arm")
    p.add_argument("--sample", type=int, default=8, help="more validated candidates (the rank correlation)")
    p.add_argument("--workers", type=int, default=2, help="worker processes for the candidates (1: serial)")
    p.add_argument("--out", default="ablation.json")
    a = p.parse_args(argv)
    template = robots.angular3()
    out = Path(a.out)
    rows = from_jsonable(json.loads(out.read_text()))["rows"] if out.exists() else []
    done = {(r["arm"], r["seed"]) for r in rows}
    settings = {"template": template.name, "task": "weld line", "pop": a.pop, "gens": a.gens, "inner": a.inner,
                "final": a.final, "finalists": a.finalists, "sample": a.sample, "optimizer": "evonorm",
                "measurement": "closed-form", "motors": "body and joint arms",
                "finalist_choice": "the validated set's best over the whole task"}
    if out.exists():
        before = from_jsonable(json.loads(out.read_text()))["settings"]
        if before != settings:
            p.error(f"--out {out}: its rows were measured with other settings ({before}); use another --out")
    todo = [(seed, arm) for seed in a.seeds for arm in a.arms if (arm, seed) not in done]
    with executor_for(a.workers) as executor:
        for seed, arm in todo:
            r = run_arm(arm, seed, template=template, free=WELD_FREE["angular3"], task=WELD_LINE, pop=a.pop,
                        gens=a.gens, inner=a.inner, final=a.final, finalists=a.finalists, sample=a.sample,
                        executor=executor)
            rows.append(r)
            print(f"{arm} seed {seed}: {r['time_per_waypoint_s']:.3f} s/waypoint, {r['worst_cartesian_mm']:.1f} mm, "
                  f"{r['peak_v']:.1f} V, reached {r['all_reached']}, gains {r['gains'].get('log2_factors')}, "
                  f"cameras {r['cameras']}, {r['wall_s']:.0f} s", flush=True)
            write_json(out, {"settings": settings, "rows": rows, "summary": summarise(rows)})
    res = {"settings": settings, "rows": rows, "summary": summarise(rows)}
    write_json(out, res)
    print(dumps(res["summary"]))
    return res


if __name__ == "__main__":  # pragma: no cover
    main()
