"""Every controller's breaking point in every perturbation family of the servo benchmark
(``mjmanip bench breaking-points``; docs/benchmark.md).

    mjmanip bench breaking-points [--quick] [--controllers NAME|MODULE:CALLABLE,…] [--families F,G,…]
                                  [--goals N] [--iterations K] [--workers N] [--resume DIR] --out DIR

The breaking point of a controller in a family is the magnitude at which its success rate over
``--goals`` seeded goals falls below 50 %, found by bisection up to the family's physical end
(:mod:`mjmanip.servobench.breaking`: a frame lost with probability 1, 1.25 frames/s, else 4 × the
severe level). Each (controller, family) search is one unit of the run, kept in ``DIR/journal`` as
it finishes. Writes ``DIR/breaking.json``, ``DIR/breaking.md`` (the table) and ``DIR/breaking.png``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from mjmanip.servobench.breaking import breaking_point, physical_end, value_at
from mjmanip.servobench.controllers import CONTROLLERS, resolve_controller
from mjmanip.servobench.runner import NOT_APPLICABLE
from mjmanip.servobench.scenarios import FAMILIES, LEVEL_VALUES
from mjmanip.util.files import check_output_dir
from mjmanip.util.jsonio import write_json
from mjmanip.vision.sensors import MEASUREMENTS

from .common import check_scheduler, cwd_on_path, parse_run, run_journaled, start_journal

__all__ = ["main", "search", "table_markdown", "plot_breaking", "UNITS"]

#: How each family's value reads in the table.
UNITS = {"camera_pose": "offset, angle", "focal_length": "relative", "theta1": "°", "pixel_noise": "px σ",
         "dropped_frames": "probability", "latency": "frames", "kinematics": "relative", "frame_rate": "frames/s"}
#: The controllers of the default run (every built-in one).
DEFAULT_CONTROLLERS = tuple(CONTROLLERS)


def search(unit: dict) -> dict:
    """One unit: the breaking point of ``unit["controller"]`` in ``unit["family"]`` as a JSON record
    (the magnitude and the family's value there, the bracket, every success rate measured)."""
    b = breaking_point(unit["controller"], unit["family"], unit["goals"], iterations=unit["iterations"],
                       measurement=unit["measurement"])
    return {"controller": b.controller, "family": b.family, "m": b.m, "lo": b.lo, "hi": b.hi,
            "m_end": physical_end(b.family), "value": _plain(b.value),
            "value_at_end": _plain(value_at(b.family, physical_end(b.family))),
            "rates": [[m, r] for m, r in sorted(b.rates.items())],
            "no_task": [[m, k] for m, k in sorted(b.no_task.items())], "goals": unit["goals"],
            "value_at_hi": _plain(value_at(b.family, b.hi))}


def _failed(unit: dict, exc: BaseException) -> dict:
    """The record of a search whose worker died twice (:func:`mjmanip.util.parallel.run_units`)."""
    return {"controller": unit["controller"], "family": unit["family"], "failed": f"{type(exc).__name__}: {exc}"}


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def _value_text(family: str, value) -> str:
    if value is None:
        return "—"
    if family == "camera_pose":
        return f"{100 * value[0]:.1f} cm, {value[1]:.1f}°"
    if family in ("focal_length", "kinematics"):
        return f"{100 * value:.1f} %"
    if family == "latency":
        return f"{value} frames"
    return f"{value:.3g}"


def _cell(rec: dict | None) -> str:
    if rec is None:
        return "n/a"
    if "failed" in rec:
        return f"failed ({rec['failed']})"
    f = rec["family"]
    if rec["m"] is None:
        return f"holds to the end ({_value_text(f, rec['value_at_end'])})"
    if rec["m"] == 0:
        return "fails at nominal"
    if dict((m, k) for m, k in rec.get("no_task", [])).get(rec["hi"], 0) == rec.get("goals"):
        # the first magnitude it failed at had no task in any episode: it broke with the workspace
        return f"holds until the cameras lose the workspace ({_value_text(f, rec['value_at_hi'])})"
    if f == "latency":  # whole frames: the first that fails, and the last that holds
        return f"{_value_text(f, rec['value_at_hi'])} ({value_at(f, rec['lo'])} hold)"
    return f"{_value_text(f, rec['value'])} (m = {rec['m']:.2f})"


def table_markdown(records: list[dict], families, controllers, meta: str) -> str:
    """The table: one row per controller, one column per family, the family's value at the breaking
    point (m: × the family's severe level)."""
    by = {(r["controller"], r["family"]): r for r in records}
    lines = [f"Breaking points: {meta}", "",
             "| controller | " + " | ".join(f"{f} ({UNITS[f]})" for f in families) + " |",
             "|---|" + "---|" * len(families)]
    for c in controllers:
        lines.append(f"| `{c}` | " + " | ".join(_cell(by.get((c, f))) for f in families) + " |")
    return "\n".join(lines)


def plot_breaking(records: list[dict], families, controllers, path) -> None:
    """Breaking magnitude (× severe) per family, one marker per controller; a triangle at the family's
    end where a controller holds to it, a cross at 0 where it fails at nominal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(1.25 * len(families) + 2.5, 3.6), dpi=100)
    markers = "osD^vP*X"
    by = {(r["controller"], r["family"]): r for r in records if "failed" not in r}
    for k, c in enumerate(controllers):
        dodge = 0.1 * (k - (len(controllers) - 1) / 2)
        label = c
        for j, f in enumerate(families):
            rec = by.get((c, f))
            if rec is None:
                continue
            if rec["m"] is None:
                y, mk = rec["m_end"], "^"
            elif rec["m"] == 0:
                y, mk = 0.0, "x"
            else:
                y, mk = rec["m"], markers[k % len(markers)]
                ax.plot([j + dodge] * 2, [rec["lo"], rec["hi"]], "-", color=f"C{k}", lw=1)
            ax.plot(j + dodge, y, mk, color=f"C{k}", ms=6, label=label)
            label = None  # one legend entry per controller
    for j, f in enumerate(families):
        ax.plot([j - 0.4, j + 0.4], [physical_end(f)] * 2, ":", color="0.5", lw=1)
    ax.axhline(1.0, color="0.7", lw=0.8)
    ax.set_xticks(range(len(families)))
    ax.set_xticklabels(families, fontsize=8, rotation=20)
    ax.set_ylabel("breaking magnitude (× severe)")
    ax.set_title("where success falls below 50 %\n▲ holds to the family's end (dotted), × fails at nominal",
                 fontsize=8)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="mjmanip bench breaking-points", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/breaking_points"),
                    help="output folder: breaking.json, breaking.md, breaking.png and the journal")
    ap.add_argument("--quick", action="store_true", help="2 goals and 3 halvings per search")
    ap.add_argument("--controllers", default=",".join(DEFAULT_CONTROLLERS),
                    help=f"comma-separated, of {', '.join(CONTROLLERS)} or module:callable (default all built-in)")
    ap.add_argument("--families", default=",".join(FAMILIES), help=f"comma-separated, of {', '.join(FAMILIES)}")
    ap.add_argument("--goals", type=int, default=None, help="seeded goals per magnitude (default 5; quick 2)")
    ap.add_argument("--iterations", type=int, default=None,
                    help="halvings of the bracket (default 4: the end / 16; quick 3)")
    ap.add_argument("--measurement", choices=MEASUREMENTS, default="closed-form",
                    help="closed-form (default) or rendered cameras")
    ap.add_argument("--workers", type=int, default=2, help="worker processes, one search each (default 2)")
    ap.add_argument("--scheduler", default=None, help="dask scheduler address, e.g. tcp://10.0.0.5:8786")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar on standard error")
    ap.add_argument("--resume", type=Path, default=None, metavar="DIR",
                    help="continue the interrupted run in DIR: its finished searches are kept")
    return ap


def _units(ap, args) -> list[dict]:
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    families = [f.strip() for f in args.families.split(",") if f.strip()]
    if not controllers:
        ap.error(f"--controllers: name at least one of {', '.join(CONTROLLERS)} (or module:callable)")
    bad = [f for f in families if f not in FAMILIES]
    if bad or not families:
        ap.error(f"--families: {'unknown family ' + repr(bad[0]) if bad else 'none given'}; families: "
                 f"{', '.join(FAMILIES)}")
    if any(":" in c and c not in CONTROLLERS for c in controllers):
        cwd_on_path()
    for c in controllers:
        try:
            resolve_controller(c)
        except ValueError as exc:
            ap.error(f"--controllers: {exc}")
    goals = args.goals or (2 if args.quick else 5)
    iterations = args.iterations or (3 if args.quick else 4)
    if goals < 1 or iterations < 1:
        ap.error(f"--goals and --iterations must be at least 1, got {goals} and {iterations}")
    args.controller_list, args.family_list = controllers, families
    return [{"controller": c, "family": f, "goals": goals, "iterations": iterations, "measurement": args.measurement}
            for c in controllers for f in families if (c, f) not in NOT_APPLICABLE]


def _write(args, records: list[dict], units: list[dict], wall: float, partial: bool) -> str:
    u = units[0]
    meta = (f"{u['measurement']} cameras, {u['goals']} goal{'s' if u['goals'] > 1 else ''} per magnitude, "
            f"{u['iterations']} halvings; the family's value where success falls below 50 % (m: × the severe "
            f"level {', '.join(f'{f} {_value_text(f, LEVEL_VALUES[f][-1])}' for f in args.family_list)}); "
            f"{len(records)} of {len(units)} searches in {wall:.0f} s wall"
            + (" (interrupted: partial)" if partial else ""))
    text = table_markdown(records, args.family_list, args.controller_list, meta)
    write_json(args.out / "breaking.json", {"records": records, "meta": meta, "partial": partial, "wall_s": wall,
                                            "controllers": args.controller_list, "families": args.family_list})
    (args.out / "breaking.md").write_text(text + "\n")
    if records:
        plot_breaking(records, args.family_list, args.controller_list, args.out / "breaking.png")
    return text


def main(argv=None) -> int:
    ap = _parser()
    args = parse_run(ap, argv, "breaking-point run")
    units = _units(ap, args)
    check_scheduler(ap, args.scheduler)
    try:
        check_output_dir(args.out)
        journal = start_journal(args, {"units": units}, argv)
    except ValueError as exc:
        ap.error(str(exc))
    return run_journaled(args, journal, units, search, _failed, what="breaking points", unit="search",
                         write=lambda recs, wall, partial: _write(args, recs, units, wall, partial),
                         command="mjmanip bench breaking-points",
                         wrote=f"{args.out / 'breaking.json'}, breaking.md, breaking.png",
                         failure=lambda r: f"search failed: {r['controller']} in {r['family']}: {r['failed']}")

if __name__ == "__main__":
    raise SystemExit(main())
