"""``mjmanip demo``, the main job on its defaults: the CRS A465 model check (both variants: MJCF,
M and g against the thesis, a drop test), then the quick design-then-servo pipeline on the weld line."""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
import numpy as np

from ..model import crs_a465
from ..pipeline import run_pipeline
from ..servo.open_loop import check_model, run_controls
from ..util.compat import full_inertia, warning_counts
from ..util.jsonio import write_json
from ..vision import gl
from .common import CliError, add_json, positive_float, say_for
from .pipeline import add_pipeline_options, pipeline_config, pipeline_outcome

__all__ = ["add_parser", "cmd_demo"]


def _crs_model_check(out: Path, seconds: float) -> dict:
    """Both CRS A465 variants: MJCF written and reloaded, M and g against the thesis, a zero-voltage
    drop and a 5 V step, MuJoCo's warnings."""
    report: dict = {}
    for variant in crs_a465.VARIANTS:
        t0 = time.perf_counter()
        robot = crs_a465.crs_a465(variant)
        path = robot.save_mjcf(out / f"crs_a465_{variant}.xml")
        model = mujoco.MjModel.from_xml_path(str(path))
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, 0)
        mujoco.mj_forward(model, data)
        M = full_inertia(model, data)
        H = crs_a465.inertia(crs_a465.Q_HOME)
        g = crs_a465.gravity(crs_a465.Q_HOME)
        check = check_model(model, seconds=1.0)
        report[variant] = {
            "mjcf": str(path),
            "gravity_m_s2": model.opt.gravity.tolist(),
            "link_masses_kg": model.body_mass[2:].tolist(),
            "mass_matrix_home": M.tolist(),
            "mass_matrix_rel_error_vs_thesis_H": float(np.linalg.norm(M - H) / np.linalg.norm(H)),
            "gravity_home_nm": data.qfrc_bias.tolist(),
            "gravity_rel_error_vs_thesis_g": float(np.linalg.norm(data.qfrc_bias - g) / np.linalg.norm(g)),
            "zero_voltage_drop": run_controls(model, seconds, np.zeros(3)),
            "five_volt_step": run_controls(model, seconds, np.array([5.0, 5.0, 5.0])),
            "menagerie_check": {"warnings": check["warnings"], "nan": check["nan"]},
            "warnings": warning_counts(data),
            "wall_time_s": time.perf_counter() - t0,
        }
    return report


def cmd_demo(args: argparse.Namespace) -> dict:
    """The main job: the CRS A465 model check, then the quick pipeline on the weld line."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    say = say_for(args)
    t0 = time.perf_counter()
    report: dict = {"mujoco": mujoco.__version__, "gl_backend": gl.BACKEND}
    try:
        report["renderer"] = str(gl.renderer_info())
    except gl.RenderingUnavailableError as exc:
        report["renderer"] = f"unavailable: {exc}"
        if args.measurement == "rendered":
            raise CliError(f"rendering is unavailable ({exc}); run with --measurement closed-form") from None
    say(f"MuJoCo {report['mujoco']}; {report['renderer']}")
    say("CRS A465 models (both variants): MJCF, M and g against the thesis, drop test")
    report["variants"] = _crs_model_check(out, args.seconds)
    args.quick = True
    args.task = args.task or "weld-line"
    pipe_out = out / "pipeline"
    config = pipeline_config(args, quick=True)
    report["pipeline"] = run_pipeline(config, pipe_out, say=say)
    report["pipeline_report"] = str(pipe_out / "report.md")
    report["wall_time_s"] = time.perf_counter() - t0
    write_json(out / "report.json", report)
    lines = ["# mjmanip demo", "", f"MuJoCo {report['mujoco']}; {report['renderer']}", "",
             "## CRS A465 models", "",
             "| variant | gravity (m/s²) | ‖M−H‖/‖H‖ at home | ‖g−g_thesis‖/‖g‖ | tool z after "
             f"{args.seconds:g} s at 0 V (m) | warnings |", "|---|---|---|---|---|---|"]
    for name, v in report["variants"].items():
        lines.append(f"| {name} | {v['gravity_m_s2'][2]:.2f} | {v['mass_matrix_rel_error_vs_thesis_H']:.2e} | "
                     f"{v['gravity_rel_error_vs_thesis_g']:.2e} | {v['zero_voltage_drop']['ee_final_m'][2]:.4f} | "
                     f"{v['menagerie_check']['warnings'] or 'none'} |")
    pm = (pipe_out / "report.md").read_text()
    comparison = pm.split("## Comparison", 1)[-1].split("\n### ", 1)[0].strip()
    lines += ["", "## Design-then-servo on the weld line (quick): [pipeline/report.md](pipeline/report.md)", "",
              comparison, "", f"Total wall time {report['wall_time_s']:.0f} s."]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    say("\n".join(lines))
    say(f"\nreport: {out / 'report.md'} (pipeline report: {pipe_out / 'report.md'}; report.json, MJCF, figures, "
        f"video in {out})")
    return report


def add_parser(sub) -> None:
    d = sub.add_parser("demo", help="the main job: quick design-then-servo pipeline on the weld line + CRS model check")
    d.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    d.add_argument("--seconds", type=positive_float, default=2.0, help="simulated seconds of the CRS drop test (default 2)")
    add_pipeline_options(d, task_default=None)
    add_json(d)
    d.set_defaults(func=cmd_demo, outcome=lambda report: pipeline_outcome(report.get("pipeline") or {}))
