"""Every benchmark's headline rows in one run, each beside its anchor measured in the same run.

    mjmanip bench all [--quick] [--only env,vision,throughput,design] [--json FILE] [--markdown FILE]
    python -m mjmanip.benchmarks.all …   (the same)

Sections (each row: ``name``, ``what``, ``value``, ``unit``, ``anchor``, ``anchor_value``,
``ratio`` = value / anchor_value, and ``target`` / ``met`` where the project sets one):

* ``env`` (:mod:`mjmanip.benchmarks.env`) — environment steps against raw ``mj_step`` on the same
  model and actions (``env_step_reach``, ``env_step_visual_servo_projection``, …) and Gymnasium's
  Reacher-v5 against its own raw physics;
* ``vision`` (:mod:`mjmanip.benchmarks.vision`) — ROI marker measurement at the thesis
  resolution against full-frame rendering (``roi_measurement_ms``);
* ``throughput`` (:mod:`mjmanip.benchmarks.servo_suite`) — rendered VisualServo-v0 under the
  thesis policy at 1 kHz, simulated s per wall s, against its rendering alone
  (``thesis_policy_rendered_realtime``);
* ``design`` (:mod:`mjmanip.benchmarks.design`) — design evaluations per second in place against
  recompiling an MJCF per design and against Robotics Toolbox (``design_evals_6dof``, …).

``--json FILE`` writes ``{"rows": [...], "machine": {...}, ...}``; ``--markdown FILE`` the table
(docs/benchmarks.md is this output). Benchmarks never run in the default test suite.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time
from pathlib import Path

from mjmanip.util.jsonio import write_json

__all__ = ["SECTIONS", "TARGETS", "collect", "markdown", "main"]

#: The project's targets: row name → (field, comparison, bound).
TARGETS = {
    "env_step_reach": ("ratio", "<=", 1.15),
    "env_step_visual_servo_projection": ("ratio", "<=", 1.15),
    "thesis_policy_rendered_realtime": ("value", ">=", 8.0),
    "design_evals_6dof": ("value", ">=", 2500.0),
    "roi_measurement_ms": ("value", "<=", 1.5),
}
SECTIONS = ("env", "vision", "throughput", "design")


def _section_rows(section: str, quick: bool) -> list[dict]:
    if section == "env":
        from . import env
        return env.rows(quick)
    if section == "vision":
        from . import vision
        return vision.rows(quick)
    if section == "throughput":
        from . import servo_suite
        return [servo_suite.throughput_row(2.0 if quick else 5.0)]
    if section == "design":
        from . import design
        return design.rows(quick)
    raise ValueError(f"bench all: unknown section {section!r}; sections: {', '.join(SECTIONS)}")


def _machine() -> dict:
    import mujoco
    import numpy as np

    from mjmanip.vision.gl import renderer_info

    try:
        gl = str(renderer_info())
    except Exception as exc:  # rendering unavailable: the rendering rows will fail and say why
        gl = f"unavailable ({exc})"
    return {"cpus": os.cpu_count(), "load_average_1min": os.getloadavg()[0], "python": platform.python_version(),
            "mujoco": mujoco.__version__, "numpy": np.__version__, "renderer": gl, "platform": platform.platform(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


def _judge(row: dict) -> dict:
    target = TARGETS.get(row["name"])
    if target is not None:
        field, op, bound = target
        v = row[field]
        row["target"] = f"{field} {op} {bound:g}"
        row["met"] = bool(v <= bound if op == "<=" else v >= bound)
    return row


def collect(quick: bool = False, sections=SECTIONS, progress=None) -> dict:
    """Run the sections (in order, one process) and return the document ``--json`` writes."""
    bad = [s for s in sections if s not in SECTIONS]
    if bad:
        raise ValueError(f"bench all: unknown section {bad[0]!r}; sections: {', '.join(SECTIONS)}")
    machine = _machine()
    t0 = time.perf_counter()
    rows, walls = [], {}
    for section in sections:
        if progress:
            progress(f"bench all: {section} …")
        t = time.perf_counter()
        for row in _section_rows(section, quick):
            row["section"] = section
            rows.append(_judge(row))
        walls[section] = time.perf_counter() - t
    machine["load_average_1min_end"] = os.getloadavg()[0]
    return {"rows": rows, "machine": machine, "quick": quick, "sections": list(sections), "wall_s": walls,
            "total_wall_s": time.perf_counter() - t0}


def _fmt(v: float) -> str:
    if v == 0 or 0.01 <= abs(v) < 1e5:
        return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"
    return f"{v:.2e}"


def markdown(doc: dict) -> str:
    """The table of :func:`collect`'s rows, with the machine it ran on."""
    m = doc["machine"]
    lines = [f"Measured {m['date']} on {m['cpus']} CPUs (load average {m['load_average_1min']:.2f} at the start, "
             f"{m['load_average_1min_end']:.2f} at the end), Python {m['python']}, MuJoCo {m['mujoco']}, "
             f"renderer {m['renderer']}; {'--quick' if doc['quick'] else 'full'} run, "
             f"{doc['total_wall_s']:.0f} s.", "",
             "| row | what | value | anchor (same run) | anchor value | ratio | target |", "|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        target = "" if "target" not in r else f"{r['target']}: {'met' if r['met'] else '**not met**'}"
        lines.append(f"| `{r['name']}` | {r['what']} | {_fmt(r['value'])} {r['unit']} | {r['anchor']} "
                     f"| {_fmt(r['anchor_value'])} | {_fmt(r['ratio'])} | {target} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="mjmanip bench all", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps, frames and designs (a few minutes)")
    ap.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated sections of {', '.join(SECTIONS)}")
    ap.add_argument("--json", type=Path, metavar="FILE", help="write the rows as JSON")
    ap.add_argument("--markdown", type=Path, metavar="FILE", help="write the table as markdown")
    args = ap.parse_args(argv)
    sections = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = [s for s in sections if s not in SECTIONS]
    if bad or not sections:
        what = f"unknown section {bad[0]!r}" if bad else "no section given"
        ap.error(f"--only: {what}; sections: {', '.join(SECTIONS)}")
    doc = collect(args.quick, sections, progress=lambda text: print(text, file=sys.stderr, flush=True))
    text = markdown(doc)
    print(text)
    if args.json:
        write_json(args.json, doc)
    if args.markdown:
        args.markdown.write_text(text + "\n")
    missed = [r["name"] for r in doc["rows"] if r.get("met") is False]
    if missed:
        print(f"\ntargets not met: {', '.join(missed)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
