"""The design thesis' case studies [D ch. 4] — predefined and EvoNorm-designed robots on its
tasks (``predefined-weld-line`` → [D Table 4.2.11], ``evonorm-weld-line`` → [D Table 4.3.21],
``tube-weld`` → [D Table 4.4.29]) — and the design of a robot for any task: ``mjmanip design``
(:func:`run`). docs/design.md says what each case compares, how the robots are evaluated and what
DIR/results.json, DIR/tables.md, the figures and DIR/mjcf/ hold.
"""
from __future__ import annotations

import math
import sys
import time
import xml.etree.ElementTree as ET
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import mujoco

from ..kinematics.homogenization import characteristic_length, homogenizing_length, thesis_condition_number
from ..kinematics.indices import HOMOGENIZED_INDICES, INDICES, THESIS_INDICES, mixes_units, verdict_indices
from ..model import robots
from ..model.mjcf import to_model
from ..model.tasks import TUBE_WELD, WELD_LINE
from ..util.jsonio import to_jsonable, write_json
from ..util.progress import advance, progress_bar
from .evaluator import DesignProblem, Evaluation, evaluate_population
from .fitness import default_weights
from .loop import DesignResult, design
from .reach import REACH_TOLERANCE_M
from .space import DesignSpace
from .task_file import DesignSpec, Task, load_task

PI = np.pi
#: Table headers in the thesis' order and symbols (Table 4.2.11: NC, MF, MC, MVS, DM, DI).
SYMBOLS = {"cn": "NC", "fm": "MF", "km": "MC", "sv": "MVS", "dm": "DM", "wi": "DI"}
SYMBOLS.update({n + "_h": SYMBOLS[n] + "_h" for n in THESIS_INDICES})
#: Every record carries both sets; a comparison shows one (:func:`comparison_indices`).
RECORD_INDICES = THESIS_INDICES + HOMOGENIZED_INDICES

# Bounds follow the ranges of the thesis' designed robots [D Tables 4.3.12, 4.3.15, 4.3.18, 4.4.24]
# (lengths 0–3 m and masses ~1–3 kg on the weld line; 10–600 mm and 0.5–7 kg on the tube), widened
# to contain the seed. θ offsets are pinned: for unlimited revolute joints they only re-label q.
WELD_FREE = {
    "angular3": {"d?": (0.0, 3.0), "a?": (0.0, 3.5), "alpha?": (-PI, PI), "m[xyz]?": (-3.0, 3.0), "m?": (0.5, 3.0)},
    # α pinned at the SCARA's (0, π, 0, 0): the thesis freed α too, which makes a general RRRP arm
    "scara": {"d?": (-1.0, 3.0), "a?": (0.0, 3.5), "m[xyz]?": (-3.0, 3.0), "m?": (0.5, 3.0)},
    "angular6": {"d?": (-0.5, 3.5), "a?": (-0.5, 3.5), "alpha?": (-PI, PI), "m[xyz]?": (-3.0, 3.0), "m?": (0.5, 3.0)},
}
TUBE_FREE = {"d?": (0.0, 0.8), "a?": (0.0, 0.8), "alpha?": (-PI, PI), "m[xyz]?": (-0.3, 0.3), "m?": (0.5, 8.0)}
LABEL = {"angular3": "3-DOF angular (RRR)", "scara": "SCARA (RRRP)", "angular6": "6-DOF angular",
         "fanuc_arc_mate_100": "FANUC Arc Mate 100"}


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def dh_table(robot) -> list[dict]:
    rows = []
    for i, l in enumerate(robot.links):
        var = f"{'-' if l.flip else ''}q{i + 1}"
        rows.append({"joint": i + 1, "type": "R" if l.is_revolute else "P",
                     "theta": f"{var}{l.offset:+.6g}" if l.is_revolute else l.theta,
                     "d": l.d if l.is_revolute else f"{var}{l.offset:+.6g}", "a": l.a, "alpha": l.alpha,
                     "mx": l.com[0], "my": l.com[1], "mz": l.com[2], "m": l.mass,
                     "inertia": np.asarray(l.inertia).tolist()})
    return rows


def comparison_indices(rows: str, robots_: list) -> tuple[str, ...]:
    """The six indices every robot of a comparison is judged by: raw where no robot's indices mix
    units on these task rows, homogenised for all of them otherwise."""
    return verdict_indices(rows, mixed=any(mixes_units(rows, [k == "P" for k in r.kinds]) for r in robots_))


def task_rows_of(task) -> str:
    """``"position"`` for a (P, 3) task, ``"pose"`` for a (P, 6) one."""
    return "position" if np.shape(task)[1] == 3 else "pose"


def robot_record(name: str, label: str, kind: str, robot, ev: Evaluation, rows: str, **extra) -> dict:
    e = ev.row(0) if len(ev) > 1 else ev
    reached = e.reached[0]
    J, prism = e.jacobian[0], [k == "P" for k in robot.kinds]
    rec = {
        "name": name, "label": label, "kind": kind, "joints": robot.kinds,
        "base": np.asarray(robot.base[:3, 3]).tolist(), "dh": dh_table(robot),
        # reached: every waypoint within the reach tolerance (mjmanip.design.reach); the miss per waypoint
        "reached": bool(reached.all()), "reached_per_pose": reached, "miss_m": e.position_error[0],
        "miss_rad": e.orientation_error[0],
        "qep_total": float(e.qep[0]), "qep_per_pose": e.qep_pose[0], "position_error": e.position_error[0],
        "orientation_error": e.orientation_error[0], "ik_success": e.success[0],
        "ik_solutions_rad": e.q[0], "indices": {nm: e.values[0, :, c] for c, nm in enumerate(e.names)},
        # over the waypoints reached (None when none is): an unreached pose's indices describe nothing
        "indices_mean": {nm: (float(np.mean(e.values[0, reached, c])) if reached.any() else None)
                         for c, nm in enumerate(e.names)},
        "mixed_units": mixes_units(rows, prism),
        "lengths": {"cn_h": characteristic_length(J, rows=rows, prismatic=prism).describe(),
                    "J_bar": homogenizing_length(J, rows=rows, prismatic=prism).describe()},
        # the thesis' own CN formula, for side-by-side tables only
        # (mjmanip.kinematics.homogenization.thesis_condition_number)
        "cn_thesis": thesis_condition_number(e.jacobian[0]),
    }
    rec.update(extra)
    rec["_robot"] = robot  # dropped from the JSON
    return rec


def report_problem(space, task, quick: bool, verdict: tuple[str, ...]) -> DesignProblem:
    """The evaluation used for every table: best IK branch per pose among many starts, ranked by
    the comparison's indices ``verdict``; raw and homogenised indices both recorded."""
    return DesignProblem(space, task, indices=RECORD_INDICES, branch_weights=default_weights(verdict),
                         branch="best", n_starts=16 if quick else 32)


def fmt(v: float) -> str:
    if not math.isfinite(v):
        return "∞" if v > 0 else ("−∞" if v < 0 else "nan")
    return f"{v:.4g}" if 1e-3 <= abs(v) < 1e4 or v == 0 else f"{v:.3e}"


def _header(n: str) -> str:
    return f"{SYMBOLS[n]} ({'min' if INDICES[n].better == 'lower' else 'max'})"


def _best_per_pose(records: list[dict], names: tuple[str, ...], P: int) -> dict[str, np.ndarray]:
    """Per index, the record that is best at each pose among those that reach it (-1: none does)."""
    best = {}
    for n in names:
        vals = np.array([[r["indices"][n][p] for p in range(P)] for r in records], float)
        ok = np.array([r["reached_per_pose"] for r in records], bool) & ~np.isnan(vals)
        worst = np.inf if INDICES[n].better == "lower" else -np.inf
        vals = np.where(ok, vals, worst)
        pick = np.argmin(vals, axis=0) if INDICES[n].better == "lower" else np.argmax(vals, axis=0)
        best[n] = np.where(ok.any(axis=0), pick, -1)
    return best


def index_note(records: list[dict], names: tuple[str, ...]) -> str:
    """The line under a table saying which indices it shows, and the lengths L of each robot."""
    if names == THESIS_INDICES:
        return ("Raw indices: on these task rows no robot's Jacobian or inertia mixes units, so a change of "
                "unit of length scales every robot's KM, FM, SV and DM alike and leaves the ranking.")
    ls = "; ".join(f"{r['label']}: J̄ at {r['lengths']['J_bar']}, NC_h at {r['lengths']['cn_h']}" for r in records)
    return ("Homogenised indices (units mix on these rows for at least one robot): J̄ = J with translational "
            "rows ÷ L and prismatic columns × L, M̄ = S M S; NC_h at the L minimising its mean over the task, "
            "the others at the Frobenius characteristic length (or the RMS lever arm where no L changes a CN). "
            f"Dimensionless, but DM_h ∝ (kg·m²)^−m. {ls}.")


def table_indices(records: list[dict]) -> tuple[str, ...]:
    """The indices a table of these robots compares: homogenised if any record's units mix."""
    return HOMOGENIZED_INDICES if any(r["mixed_units"] for r in records) else THESIS_INDICES


def thesis_table(records: list[dict], title: str, names: tuple[str, ...] | None = None) -> str:
    """Robot × pose × indices, best robot per pose and index in bold ([D Table 4.2.11] layout).
    ``names``: default :func:`table_indices`. A waypoint a robot does not reach shows its miss
    instead of indices, and is never ranked."""
    names = table_indices(records) if names is None else names
    P = len(records[0]["qep_per_pose"])
    head = ["R", "Pos", "QEP (m²)"] + [_header(n) for n in names]
    lines = [f"**{title}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    best = _best_per_pose(records, names, P)
    for i, r in enumerate(records):
        for p in range(P):
            cells = [r["label"] if p == 0 else "", str(p + 1), fmt(r["qep_per_pose"][p])]
            if not r["reached_per_pose"][p]:
                miss = f"not reached: misses by {fmt(r['miss_m'][p])} m"
                if r["miss_rad"][p] > 0:
                    miss += f", {fmt(r['miss_rad'][p])} rad"
                cells += [miss] + ["—"] * (len(names) - 1)
            else:
                for n in names:
                    s = fmt(r["indices"][n][p])
                    cells.append(f"**{s}**" if best[n][p] == i and len(records) > 1 else s)
            lines.append("| " + " | ".join(cells) + " |")
    lines += ["", index_note(records, names)]
    if len(records) > 1:
        lines += ["", wins_table(records, best, P, names)]
    return "\n".join(lines)


def wins_table(records, best, P, names) -> str:
    head = ["robot"] + [SYMBOLS[n] for n in names] + ["total (of %d)" % (P * len(names))]
    lines = ["Poses won per index (among the robots that reach the pose):", "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]
    for i, r in enumerate(records):
        w = [int(np.sum(best[n] == i)) for n in names]
        lines.append("| " + " | ".join([r["label"]] + [str(v) for v in w] + [str(sum(w))]) + " |")
    return "\n".join(lines)


def pairwise(designed: dict, seed: dict) -> dict:
    """Per index (:func:`table_indices` of the pair): poses both reach where the designed robot is
    strictly better than its seed."""
    names = table_indices([designed, seed])
    both = np.asarray(designed["reached_per_pose"], bool) & np.asarray(seed["reached_per_pose"], bool)
    out = {}
    for n in names:
        a, b = np.array(designed["indices"][n], float), np.array(seed["indices"][n], float)
        out[n] = int(np.sum(both & (a < b)) if INDICES[n].better == "lower" else np.sum(both & (a > b)))
    return out


def unreached_warnings(records: list[dict], task) -> list[str]:
    """One line per robot that misses waypoints, and per waypoint that no robot reaches."""
    out = []
    for r in records:
        if not r["reached"]:
            miss = ", ".join(f"{p + 1} by {fmt(m)} m" for p, (ok, m) in enumerate(zip(r["reached_per_pose"], r["miss_m"]))
                             if not ok)
            out.append(f"warning: {r['label']} does not reach waypoint(s) {miss} (reach tolerance "
                       f"{REACH_TOLERANCE_M:g} m)")
    for p in range(len(task)):
        if not any(r["reached_per_pose"][p] for r in records):
            m = min(float(r["miss_m"][p]) for r in records)
            out.append(f"warning: no robot reaches waypoint {p + 1} {np.round(np.asarray(task[p]), 4).tolist()} "
                       f"(closest miss {fmt(m)} m)")
    return out


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------
def render_robot(robot, Q: np.ndarray, points: np.ndarray, path: Path, size=(240, 180)) -> Path:
    """The robot at every task pose (frames side by side) from an offscreen free camera."""
    import matplotlib.image as mpimg

    w, h = size
    reach = float(np.sum([math.hypot(l.a, l.d if l.is_revolute else l.offset) for l in robot.links]))
    r = max(0.01 * max(reach, 0.5), 0.004)
    extra = [ET.Element("geom", {"type": "sphere", "size": f"{r:.4g}", "pos": " ".join(f"{v:.6g}" for v in p[:3]),
                                 "rgba": "0.1 0.55 1 1", "contype": "0", "conaffinity": "0"}) for p in points]
    model = to_model(robot, offscreen=(w, h), worldbody_extra=extra)
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    pts = [points[:, :3]]
    for q in Q:  # frame what the robot occupies over the task, and the task itself
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pts.append(data.xpos[1:])
        pts.append(data.site_xpos)
    pts = np.vstack(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    cam.lookat[:] = 0.5 * (lo + hi)
    cam.distance = 1.45 * max(float(np.linalg.norm(hi - lo)), 0.2)
    cam.azimuth, cam.elevation = 225.0, -25.0
    frames = []
    with mujoco.Renderer(model, height=h, width=w) as ren:
        for q in Q:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            ren.update_scene(data, camera=cam)
            frames.append(ren.render().copy())
    img = np.concatenate(frames, axis=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    mpimg.imsave(path, img)
    return path


def plot_history(runs: list[dict], path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = sorted({r["fitness"] for r in runs})
    fig, axes = plt.subplots(1, len(kinds) + 1, figsize=(4.2 * (len(kinds) + 1), 3.2), dpi=80)
    for ax, kind in zip(axes, kinds):
        for r in runs:
            if r["fitness"] != kind:
                continue
            f = np.array(r["history"]["best_f"], float)
            (ax.semilogy if kind == "discriminant" else ax.plot)(np.arange(1, len(f) + 1), f, label=r["label"])
        ax.set_title(f"best fitness ({kind})", fontsize=9)
        ax.set_xlabel("generation")
        ax.legend(fontsize=7)
    ax = axes[-1]
    for r in runs:
        ax.semilogy(np.arange(1, len(r["history"]["best_qep"]) + 1), np.maximum(r["history"]["best_qep"], 1e-30),
                    label=f"{r['label']} ({r['fitness'][:4]})")
    ax.set_title("QEP of the best design (m²)", fontsize=9)
    ax.set_xlabel("generation")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_indices(records: list[dict], path: Path, names: tuple[str, ...] = THESIS_INDICES) -> Path:
    """Bars of each index's mean over the waypoints each robot reaches (none: no bar)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(names), figsize=(2.3 * len(names), 3.0), dpi=80)
    x = np.arange(len(records))
    for ax, n in zip(axes, names):
        v = np.array([np.nan if r["indices_mean"][n] is None else r["indices_mean"][n] for r in records], float)
        v = np.where(np.isfinite(v) & (v > 0), v, np.nan)
        ax.bar(x, v, color=[f"C{i}" for i in range(len(records))])
        ax.set_yscale("log")
        ax.set_title(_header(n), fontsize=9)
        ax.set_xticks(x)
        ax.set_xticklabels([str(i + 1) for i in x], fontsize=7)
    fig.suptitle("  ".join(f"{i + 1}: {r['label']}" for i, r in enumerate(records)), fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------
# cases
# --------------------------------------------------------------------------------------------
def case_predefined(args) -> tuple[list[dict], list[dict], list[str], tuple[str, ...]]:
    chain = {name: robots.get(name) for name in ("angular3", "scara", "angular6")}
    verdict = comparison_indices("position", list(chain.values()))
    records = []
    for name, r in chain.items():
        space = DesignSpace(r, {}, inertia="scaled", name=name)  # the robot as built, nothing free
        ev = evaluate_population(report_problem(space, WELD_LINE, args.quick, verdict), np.zeros((1, 0)))
        records.append(robot_record(name, LABEL[name], "predefined", r, ev, "position"))
    title = "Predefined robots on the weld line (layout of [D] Table 4.2.11)"
    return records, [], [thesis_table(records, title, verdict)], verdict


def default_design(task: Task) -> DesignSpec:
    """The thesis' design set-up for a task: the file's ``[design]`` table if it has one, else the
    3-DOF angular arm with the weld-line bounds for a position task and the FANUC Arc Mate 100 with
    the tube-weld bounds for a pose task, weighted-sum fitness (the discriminant fitness cannot
    prefer better indices once the task is reached, docs/design.md)."""
    if task.design is not None:
        return task.design
    if task.kind == "position":
        return DesignSpec(robots.angular3(), WELD_FREE["angular3"], {}, "weighted", "angular3")
    return DesignSpec(robots.fanuc_arc_mate_100(), TUBE_FREE, {}, "weighted", "fanuc_arc_mate_100")


def run_design(spec: DesignSpec, waypoints: np.ndarray, *, fitness: str | None = None, pop_size: int = 100,
               generations: int = 100, seed: int = 0, executor=None, name: str | None = None,
               progress: bool = True, label: str = "design", checkpoints: Path | None = None) -> DesignResult:
    """EvoNorm on ``spec`` for ``waypoints`` (seeded with the template), with a progress bar over the
    generations on standard error. Returns the :class:`mjmanip.design.DesignResult`. ``checkpoints``:
    a folder for the run's state after every generation (``NAME.pkl``; a run finds its own there and
    continues it, :func:`mjmanip.design.design`)."""
    space = DesignSpace(spec.template, spec.free, pin=spec.pin, name=name or f"{spec.template.name}_design")
    problem = DesignProblem(space, waypoints)
    bar = progress_bar(generations, label, unit="gen", enabled=progress)

    def callback(es, ev, best) -> None:  # the best design so far: the QEP the result reports
        advance(bar, es.generation, note=f"best design's QEP {float(best.qep[0]):.2g} m²")

    checkpoint = None if checkpoints is None else Path(checkpoints) / f"{space.name}.pkl"
    try:
        return design(problem, fitness=fitness or spec.fitness, pop_size=pop_size, generations=generations,
                      seed=seed, x0=spec.template, executor=executor, callback=callback, checkpoint=checkpoint)
    finally:
        bar.close()


def _budget(args) -> tuple[int, int]:
    return (40, 25) if args.quick else (100, 100)


def _design_one(args, name, robot, task, free, executor, fitness, verdict, *, pin=None,
                label: str | None = None) -> tuple[dict, dict, DesignResult]:
    label = label or LABEL.get(name, name)
    pop, gens = _budget(args)
    spec = DesignSpec(robot, free, dict(pin or {}), fitness, name)
    res = run_design(spec, task, pop_size=pop, generations=gens, seed=args.seed, executor=executor,
                     name=f"{name}_evonorm_{fitness[:4]}", progress=not getattr(args, "no_progress", False),
                     label=f"  {label} ({fitness})", checkpoints=getattr(args, "checkpoints", None))
    space = res.problem.space
    rows = task_rows_of(task)
    ev = evaluate_population(report_problem(space, task, args.quick, verdict), res.x[None])
    front = res.pareto()
    rec = robot_record(space.name, f"{label}, EvoNorm ({fitness})", "designed", res.robot, ev, rows,
                       design_indices=list(res.problem.indices), seed_robot=name, fitness=fitness, nfev=res.nfev, generations=res.nit, pop_size=pop,
                       evonorm_seed=args.seed, seconds=res.seconds, stop_reason=res.stop_reason,
                       fun=res.fun, seed_clipped=res.seed_clipped,
                       history={"best_f": res.history.best_f, "mean_f": res.history.mean_f,
                                "nfev": res.history.nfev, "best_qep": res.best_qep},
                       bounds={p.name: [p.lower, p.upper] for p in space.parameters if p.free},
                       inertia_model=space.inertia, pareto_size=int(front.size),
                       feasible_evaluated=int(np.sum(res.archive_qep <= REACH_TOLERANCE_M ** 2)),
                       final_best_values=(dict(res.fitness.best) if fitness == "discriminant" else None))
    seed_ev = evaluate_population(report_problem(space, task, args.quick, verdict),
                                  space.encode(robot, clip=True)[None])
    seed_rec = robot_record(f"{name}_seed", f"{label} (seed, {space.inertia} inertia)", "seed",
                            space.decode(space.encode(robot, clip=True), name=f"{name}_seed"), seed_ev, rows)
    cells = len(task) * len(THESIS_INDICES)
    # the design's QEP (its own IK, as the progress bar shows it), and the tables': they re-solve the IK
    # for the best-index branch of many cold starts, another solution with its own residual
    beats = sum(pairwise(rec, seed_rec).values())
    _say(args, f"  {rec['label']}: {res.nfev} evaluations in {res.seconds:.1f} s, QEP {float(res.evaluation.qep[0]):.3g} m² "
               f"(at the tables' IK branch {rec['qep_total']:.3g} m²), beats the seed on {beats}/{cells} (pose, index) cells")
    return rec, seed_rec, res


def _say(args, text: str) -> None:
    """Progress text: standard output, or standard error when the caller wants JSON on stdout."""
    print(text, file=sys.stderr if getattr(args, "json", False) else sys.stdout, flush=True)


def _design_case(args, specs, task, title, combined: bool = False, extra_robots=()):
    fits = ["discriminant", "weighted"] if args.fitness == "both" else [args.fitness]
    verdict = comparison_indices(task_rows_of(task), [row[1] for row in specs] + list(extra_robots))
    workers = args.workers
    executor = ProcessPoolExecutor(workers) if workers > 1 else None
    designed, seeds, tables = {f: [] for f in fits}, [], []
    try:
        for spec_row in specs:
            name, robot, free = spec_row[:3]
            extra = spec_row[3] if len(spec_row) > 3 else {}
            seed_rec = None
            for fit in fits:
                rec, seed_rec, _ = _design_one(args, name, robot, task, free, executor, fit, verdict, **extra)
                rec["pairwise_wins_vs_seed"] = pairwise(rec, seed_rec)
                designed[fit].append(rec)
            seeds.append(seed_rec)
    finally:
        if executor is not None:
            executor.shutdown()
    if combined:  # predefined and designed side by side ([D] Table 4.4.29)
        tables.append(thesis_table(seeds + [r for fit in fits for r in designed[fit]], title, verdict))
    else:  # the designed robots side by side ([D] Table 4.3.21)
        for fit in fits:
            tables.append(thesis_table(designed[fit], f"{title}: EvoNorm-designed robots, {fit} fitness", verdict))
    for fit in fits:
        for rec, seed in zip(designed[fit], seeds):
            tables.append(thesis_table([seed, rec], f"{rec['label']} against its seed"))
    runs = [r for fit in fits for r in designed[fit]]
    return seeds + runs, runs, tables, verdict


def case_evonorm_weld(args):
    specs = [(n, robots.get(n), WELD_FREE[n]) for n in ("angular3", "scara", "angular6")]
    return _design_case(args, specs, WELD_LINE, "Weld line (layout of [D] Table 4.3.21)")


def case_tube(args):
    specs = [("fanuc_arc_mate_100", robots.fanuc_arc_mate_100(), TUBE_FREE)]
    r = robots.fanuc_arc_mate_100()
    records, runs, tables, verdict = _design_case(args, specs, TUBE_WELD, "Tube weld (layout of [D] Table 4.4.29)",
                                                  combined=True, extra_robots=[r])
    # the FANUC as mjmanip.model.robots builds it (thesis point-mass convention), for reference
    space = DesignSpace(r, {}, inertia="scaled")
    ev = evaluate_population(report_problem(space, TUBE_WELD, args.quick, verdict), np.zeros((1, 0)))
    records.insert(0, robot_record("fanuc_arc_mate_100", "FANUC Arc Mate 100 (thesis point masses)", "predefined",
                                   r, ev, "pose"))
    return records, runs, tables, verdict


def case_task(args):
    """One design for ``args.task`` (a thesis task name or a task file)."""
    task: Task = args.task_obj
    spec = default_design(task)
    label = f"{spec.label} on {task.name}"
    specs = [(spec.template.name, spec.template, spec.free, {"pin": spec.pin, "label": label})]
    return _design_case(args, specs, task.waypoints, f"{task.name} ({task.kind} task)", combined=True)


CASES = {"predefined-weld-line": case_predefined, "evonorm-weld-line": case_evonorm_weld, "tube-weld": case_tube}


def run(args) -> dict:
    """Run a case (or ``--task``) and write its outputs to ``args.out``; returns the results document."""
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if args.task is not None:
        if not hasattr(args, "task_obj"):
            args.task_obj = load_task(args.task)
        label, case = f"task {args.task_obj.name}", case_task
        task = args.task_obj.waypoints
        if args.fitness is None:  # the task's own choice, as the pipeline takes it
            args.fitness = default_design(args.task_obj).fitness
    else:
        label, case = f"case {args.case}", CASES[args.case]
        task = WELD_LINE if args.case != "tube-weld" else TUBE_WELD
    if args.fitness is None:
        args.fitness = "both"  # a case study compares the thesis' two fitnesses
    _say(args, f"{label}{' (quick)' if args.quick else ''}, seed {args.seed}")
    records, runs, tables, verdict = case(args)
    for line in unreached_warnings(records, task):
        print(line, file=sys.stderr, flush=True)

    mjcf_dir = out / "mjcf"
    for rec, robot in _robots_of(records, args):
        if rec["kind"] == "designed":
            path = robot.save_mjcf(mjcf_dir / f"{rec['name']}.xml")
            m = mujoco.MjModel.from_xml_path(str(path))
            rec["mjcf"] = str(path.relative_to(out))
            rec["mjcf_loads"] = m.nv == robot.n
    figures = []
    if runs:
        figures.append(plot_history(runs, out / "fitness_history.png"))
    figures.append(plot_indices(records, out / "indices.png", verdict))
    if not args.no_render:
        for rec, robot in _robots_of(records, args):
            figures.append(render_robot(robot, np.array(rec["ik_solutions_rad"]), task, out / f"render_{rec['name']}.png"))
    elapsed = time.perf_counter() - t0
    doc = {"case": args.case, "task_name": None if args.task is None else args.task_obj.name,
           "quick": args.quick, "seed": args.seed, "fitness": args.fitness,
           "workers": args.workers, "seconds": elapsed, "task": task, "indices": list(verdict),
           "indices_note": index_note(records, verdict),
           "index_definitions": {n: INDICES[n].description for n in RECORD_INDICES},
           "reached": all(r["reached"] for r in records),
           "ik": "DLS, best branch per pose (index score) among the starts; QEP = sum of squared errors",
           "robots": records, "figures": [str(Path(f).relative_to(out)) for f in figures]}
    doc["robots"] = [{k: v for k, v in r.items() if not k.startswith("_")} for r in records]
    doc = to_jsonable(doc)
    write_json(out / "results.json", doc)
    (out / "tables.md").write_text("\n\n".join(tables) + "\n")
    if not getattr(args, "json", False):
        print("\n\n".join(tables))
    _say(args, f"\nwrote {out / 'results.json'}, {out / 'tables.md'} and {len(figures)} figures in {elapsed:.1f} s")
    return doc


def _robots_of(records, args):
    """(record, DHRobot) pairs."""
    return [(rec, rec["_robot"]) for rec in records]
