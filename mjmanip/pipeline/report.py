"""The pipeline's report: report.md (the comparison table, per-robot tables), figures, and the
designed robot's files."""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import mujoco
import numpy as np

from ..design.case_studies import SYMBOLS, plot_history, plot_indices
from ..kinematics.indices import INDICES, THESIS_INDICES
from ..model.dh import DHRobot
from ..model.robot_file import robot_to_toml
from ..vision.sensors import RigSensor
from ..vision.views import render_snapshot
from ..plant.pose import marker_points
from ..plant.setup import TOLERANCE_PX, RobotSetup

if TYPE_CHECKING:  # pragma: no cover
    from ..plant.servo import ServoRun

__all__ = ["comparison_table", "report_markdown", "write_outputs"]


def _fmt(v, spec: str = ".3g") -> str:
    if v is None:
        return "—"
    if isinstance(v, str):
        return v
    v = float(v)
    if not math.isfinite(v):
        return "∞" if v > 0 else "nan"
    return format(v, spec)


def comparison_table(report: dict) -> str:
    """One markdown table: per robot the index means at the task poses and the servo metrics."""
    names = tuple(report.get("indices", THESIS_INDICES))
    head = (["robot", "joints", "task", "control"]
            + [f"{SYMBOLS[n]} ({'min' if INDICES[n].better == 'lower' else 'max'})" for n in names]
            + ["reached", "time / waypoint (s)", "max overshoot (px)", "worst final error (px)",
               "worst Cartesian error (mm)", "peak \\|v\\| (V)", "peak \\|τ\\| (N·m)", "Kp (× thesis)", "lens (mm)"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in report["robots"]:
        task = "as given" if r["task"].get("transform", "none").startswith("none") else f"scaled ×{r['task']['scale']:.3g}"
        if r["task"].get("orientation", "").startswith("not controlled"):
            task += ", positions only"
        if "servo" in r and r["servo"]["summary"]["measurement"] != report["config"]["measurement"]:
            task += f", {r['servo']['summary']['measurement']} cameras (occluded)"
        idx = [_fmt(r["indices"]["mean"][n], ".4g") if "indices" in r else "—" for n in names]
        control = r.get("control", "—")
        if "servo" not in r:
            lines.append("| " + " | ".join([r["label"], r["joints"], task, control] + idx
                                           + [f"refused: {r['refused']}"] + ["—"] * 8) + " |")
            continue
        ws = r["servo"]["waypoints"]
        sm = r["servo"]["summary"]
        reached = f"{sm['waypoints_reached']}/{sm['goals']}" + ("" if sm["stop_reason"] is None else " (stopped)")
        t_mean = sm.get("time_per_waypoint_s")
        over = max((max(w["overshoot_px"]) for w in ws), default=None)
        fin = max((w["feature_error_px"] if "features" in sm else w["final_error_px"] for w in ws), default=None)
        cart = max((w["cartesian_error_m"] for w in ws), default=None)
        pv = max((max(w["peak_control"]) for w in ws), default=None)
        pt = max((max(w["peak_torque_nm"]) for w in ws), default=None)
        lines.append("| " + " | ".join([r["label"], r["joints"], task, control] + idx + [
            reached, _fmt(t_mean), _fmt(over), _fmt(fin), _fmt(None if cart is None else 1e3 * cart),
            _fmt(pv), _fmt(pt), _fmt(r["gains"]["k_p_factor"]), _fmt(r["cameras"]["focal_length_mm"])]) + " |")
    return "\n".join(lines)


def _motor_choice_text(motors: dict) -> str:
    """The design's motor choice on top of the rule, with the torque–speed line it gives (or nothing)."""
    ch = motors.get("choice")
    if not ch:
        return ""
    return (f" with the design's motors: gear × {np.round(ch['gear_factor'], 3).tolist()}, motor size × "
            f"{np.round(ch['motor_size'], 3).tolist()} ({np.round(motors['added_mass'], 3).tolist()} kg more); stall "
            f"torque {np.round(motors['stall_torque'], 0).tolist()} N·m, no-load speed "
            f"{np.round(motors['no_load_speed'], 2).tolist()} rad/s")


def nested_gains_table(report: dict) -> list[str]:
    """``--nested-gains``: each robot with the transferred gains (the comparison above) beside its own
    (:func:`mjmanip.plant.gains.nested_gains`)."""
    lines = ["### Nested gains", "",
             "Each robot's own Kp and k1 (log₂ factors on the transferred ones), searched on its closed loop over the "
             "whole task with closed-form cameras under the same constraints for every robot (every waypoint reached, "
             "no safety stop, the marker in both images, peak |v| ≤ 0.9 of the motors' range, overshoot ≤ 10 px), "
             "then servoed with the pipeline's measurement.", "",
             "| robot | time / waypoint, transferred (s) | time / waypoint, nested (s) | nested / transferred | "
             "Kp × transfer | k1 (1/s) | reached | max overshoot (px) | worst Cartesian error (mm) | peak \\|v\\| (V) | "
             "search runs | search wall (s) |", "|" + "---|" * 12]
    for r in report["robots"]:
        if "nested_gains" not in r:
            continue
        ng, ws = r["nested_gains"], r["nested_gains"]["servo"]["waypoints"]
        sm, t0 = ng["servo"]["summary"], r["servo"]["summary"]["time_per_waypoint_s"]
        t1 = sm["time_per_waypoint_s"]
        cart = max((w["cartesian_error_m"] for w in ws if w["cartesian_error_m"] is not None), default=None)
        lines.append("| " + " | ".join([
            r["label"], _fmt(t0), _fmt(t1), _fmt(None if not (t0 and t1) else t1 / t0),
            _fmt(ng["gains"]["k_p_factor_vs_transfer"]), _fmt(ng["gains"]["k1"]),
            f"{sm['waypoints_reached']}/{sm['goals']}" + ("" if sm["stop_reason"] is None else " (stopped)"),
            _fmt(max((max(w["overshoot_px"]) for w in ws), default=None)),
            _fmt(None if cart is None else 1e3 * cart), _fmt(max((max(w["peak_control"]) for w in ws), default=None)),
            str(len(ng["search"]["evaluations"])), _fmt(ng["search"]["seconds"], ".0f")]) + " |")
    return lines + [""]


def _co_design_section(c: dict) -> list[str]:
    full = c["full"]
    sp = c["spearman"]
    lines = [f"Co-design: {c['optimizer']}, seed {c['seed']}, {c['nfev']} surrogate evaluations (the task's first "
             f"steps, closed-form cameras) in {c['seconds']:.0f} s; the surrogate's Spearman rank correlation with "
             f"the full task's time per waypoint over the {sp['n']} validated candidates: ρ = {_fmt(sp['rho'], '.2f')}. "
             f"Chosen: lens fraction {c['cameras']['lens_fraction']:.3f}, clearance {c['cameras']['clearance']:.3f} m; "
             f"over the whole task with closed-form cameras {_fmt(full['time_per_waypoint_s'])} s per waypoint, "
             f"{full['waypoints_reached']}/{full['goals']} reached (the rendered run below is the result). "
             f"Pareto set (time vs {c['pareto_index']}): {c['pareto_size']} candidates "
             "(co_design_tradeoff.png)."]
    rendered = c.get("rendered") is not None
    if rendered:
        on = ("the choice made on those runs" if c.get("chosen_on") == "rendered" else
              "none reached every waypoint, so the choice was made on the closed-form runs")
        n_fin = sum(1 for v in c["validated"] if "rendered_time_s" in v)
        n_ok = sum(1 for v in c["validated"] if v.get("rendered_all_reached"))
        lines[0] += (f" The {n_fin} finalists were run again with rendered cameras ({n_ok} reached every "
                     f"waypoint), {on}; Spearman ρ of the surrogate with the rendered time: "
                     f"{_fmt(sp['rho_rendered'], '.2f')}, of the closed-form full time with it: "
                     f"{_fmt(sp['rho_closed_form_rendered'], '.2f')}.")
    head = "| validated candidate | lens fraction | surrogate time (s) | full time (s) | full: all reached |"
    if rendered:
        head += " rendered time (s) | rendered: all reached | rendered worst Cartesian error (mm) | rendered: why not |"
    lines += ["", head, "|---" * head.count(" |") + "|"]
    for i, v in enumerate(c["validated"]):
        row = (f"| {i + 1} | {_fmt(v.get('lens_fraction'), '.3f')} | {_fmt(v['short_time_s'])} | {_fmt(v['full_time_s'])} | "
               f"{'yes' if v['full_all_reached'] else 'no'} |")
        if rendered:
            row += (f" {_fmt(v['rendered_time_s'])} | {'yes' if v['rendered_all_reached'] else 'no'} | "
                    f"{_fmt(v['rendered_worst_cartesian_mm'], '.1f')} | {(v['rendered_failure'] or '').split(' (')[0]} |"
                    if "rendered_time_s" in v else " — | — | — | |")
        lines.append(row)
    return lines + [""]


def _waypoint_table(r: dict) -> str:
    stacked = "features" in r["servo"]["summary"]
    head = ["waypoint", "step (px)", "time (s)", "reached",
            "max overshoot (px)" if stacked else "overshoot y1/y2/y3 (px)",
            "worst marker error (px)" if stacked else "final error (px)",
            "Cartesian error (mm)", "orientation error (°)", "peak \\|v\\| per joint (V)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for w in r["servo"]["waypoints"]:
        ori = "—" if w["orientation_error_rad"] is None else _fmt(math.degrees(w["orientation_error_rad"]))
        over = _fmt(max(w["overshoot_px"])) if stacked else "/".join(_fmt(v, ".2g") for v in w["overshoot_px"])
        err = w.get("feature_error_px") if stacked else w["final_error_px"]
        lines.append("| " + " | ".join([str(w["index"]), _fmt(w["step_px"]), _fmt(w["time_s"]),
                                        "yes" if w["reached"] else "no", over, _fmt(err),
                                        _fmt(1e3 * w["cartesian_error_m"]), ori,
                                        "/".join(_fmt(v, ".2g") for v in w["peak_control"])]) + " |")
    return "\n".join(lines)


def _kp_text(r: dict) -> str:
    g = r["gains"]
    if g.get("k_p_factors"):
        return (f"Kp per joint = {', '.join(f'{v:.3g}' for v in g['k_p'])} N·s/px "
                f"({', '.join(f'{v:.3g}' for v in g['k_p_factors'])} × thesis).")
    return f"Kp = {g['k_p'][0]:.4g} N·s/px ({g['k_p_factor']:.3g} × thesis)."


def report_markdown(report: dict) -> str:
    """DIR/report.md."""
    t = report["task"]
    c = report["config"]
    lines = [f"# Design-then-servo: {t['name']} ({t['kind']} task, {len(t['waypoints'])} waypoints)", "",
             f"Quick: {c['quick']}; EvoNorm {c['population']} × {c['generations']}, {c['fitness']} fitness, seed "
             f"{c['seed']}; servo: {c['measurement']} cameras, {c['sampling']} sampling, switch at {c['tolerance_px']:g} px "
             f"held {c['hold_s']:g} s or after {c['time_limit_s']:g} s per waypoint. Wall time "
             f"{report['wall_time_s']:.0f} s.", ""]
    if "design" in report:
        d = report["design"]
        lines += [f"Design: seed {d['seed_robot']}, {d['nfev']} evaluations in {d['seconds']:.1f} s, QEP "
                  f"{d['qep_m2']:.3g} m².", ""]
    if "co_design" in report:
        lines += _co_design_section(report["co_design"])
    names = tuple(report.get("indices", THESIS_INDICES))
    units = ("homogenised (J̄ = J with translational rows ÷ L and prismatic columns × L, M̄ = S M S; the rows or "
             "joints of at least one robot mix units, so every robot is compared on these; L per robot below)"
             if names != THESIS_INDICES else "raw (no robot's rows or joints mix units)")
    lines += ["## Comparison", "",
              f"Indices: means over the task poses at the IK configurations the servo drives to (position rows of J "
              f"for position tasks and for robots that cannot orient the tool, all six rows otherwise), {units}. "
              "Control: *visual servoing* is the thesis law on the image point alone (3 joints); *visual servoing "
              "(pose)* the same law on the image points of the tool's three markers (pose tasks, 6 joints: the "
              "orientation from the images too; worst final error = the worst marker's image point, Kp = the "
              "geometric mean of its per-joint gains); *joint-assisted* adds a joint-space PD to the IK solution "
              "of each waypoint in the null space of the position rows (more than 3 joints on a position task), "
              "so it is not pure visual servoing. "
              "Servo: the run starts at waypoint 1; time, overshoot, final and Cartesian "
              "errors per goal (waypoints 2…), peaks over the run.", "", comparison_table(report), ""]
    if any("nested_gains" in r for r in report["robots"]):
        lines += nested_gains_table(report)
    for r in report["robots"]:
        lines += [f"### {r['label']}", ""]
        if r["refused"]:
            lines += [f"Refused: {r['refused']}", ""]
            continue
        if "indices" in r and names != THESIS_INDICES:
            ln = r["indices"]["lengths"]
            lines += [f"Homogenised indices: J̄ and M̄ at {ln['J_bar']}, NC_h at {ln['cn_h']}.", ""]
        note = r["task"].get("transform", "")
        if note.startswith("none (") and note.endswith(")"):  # "none (as given)": say what it is
            note = note[len("none ("):-1]
        lines += [f"Task: {note}." + (f" Orientation {r['task']['orientation']}." if "orientation" in r["task"] else "")
                  + (f" Cameras: {r['task']['cameras']}." if "cameras" in r["task"] else ""),
                  f"IK: {r['ik']['branch']}.",
                  f"Cameras: lens {r['cameras']['focal_length_mm']:.2f} mm, camera one at "
                  f"{np.round(r['cameras']['positions_m'][0], 3).tolist()} m, camera two at "
                  f"{np.round(r['cameras']['positions_m'][1], 3).tolist()} m, marker radius "
                  f"{1e3 * r['cameras']['marker_radius_m']:.1f} mm.",
                  f"Motors: gear scale k = {np.round(r['motors']['k'], 3).tolist()}" + _motor_choice_text(r['motors'])
                  + "; " + _kp_text(r), ""]
        if r.get("markers"):
            mk = r["markers"]
            mount = mk["mounting"] or {}
            turned = not np.allclose(mount.get("rotation", np.eye(3)), np.eye(3))
            lines += [f"Markers: {mk['k']} ({', '.join(mk['colours'])}), radius {1e3 * mk['radius_m']:.1f} mm, "
                      f"mounted {'turned and ' if turned else ''}moved by "
                      f"{np.round(mount.get('offset_m', [0, 0, 0]), 3).tolist()} m on the tool (smallest image "
                      f"separation along the task {_fmt(mount.get('separation'))} summed radii; the mounting in "
                      f"report.json); law: {mk['law']}.", ""]
        if "servo" in r:
            sm = r["servo"]["summary"]
            lines += [_waypoint_table(r), "",
                      f"{sm['waypoints_reached']}/{sm['goals']} reached; {sm['sim_time_s']:.1f} simulated s in "
                      f"{sm['wall_time_s']:.1f} s wall" + (f"; stopped: {sm['stop_reason']}" if sm["stop_reason"] else "")
                      + ".", ""]
    lines += ["## Decisions", ""] + [f"* **{k.replace('_', ' ')}**: {v}" for k, v in report["decisions"].items()]
    if report.get("figures"):
        lines += ["", "## Figures", ""] + [f"![{Path(f).stem}]({f})" for f in report["figures"] if f.endswith(".png")]
        mp4 = [f for f in report["figures"] if f.endswith(".mp4")]
        lines += [f"* video: [{f}]({f})" for f in mp4]
    return "\n".join(lines)


def _plot_errors(setups: Sequence[RobotSetup], runs: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [s for s in setups if s.name in runs and len(runs[s.name].log["t"])]
    fig, axes = plt.subplots(len(done), 1, figsize=(8, 1.9 * len(done) + 0.6), sharex=False, dpi=80, squeeze=False)
    for ax, s in zip(axes[:, 0], done):
        L = runs[s.name].log
        wp = L["wp"].astype(int)
        d = L["y"] - s.goals_px[wp]
        stacked = s.features.style == "stacked"
        # stacked features: the worst marker's image point (what the 5 px tolerance bounds)
        e = np.linalg.norm(d.reshape(len(d), -1, 2), axis=2).max(axis=1) if stacked else np.linalg.norm(d, axis=1)
        ax.semilogy(L["t"], np.maximum(e, 1e-2), lw=1)
        for t_sw in L["t"][1:][np.diff(wp) != 0]:
            ax.axvline(t_sw, color="0.7", lw=0.8)
        ax.axhline(TOLERANCE_PX, color="r", lw=0.6, ls="--")
        ax.set_ylabel("worst marker (px)" if stacked else "‖y − y_goal‖ (px)", fontsize=8)
        ax.set_title(s.label, fontsize=9)
    axes[-1, 0].set_xlabel("simulated time (s); grey lines: waypoint switches; red: tolerance")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _plot_screens(s: RobotSetup, run: "ServoRun", path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    L = run.log
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), dpi=80)
    W, H = s.rig[0].resolution
    if s.features.style == "stacked":  # every marker's image path in each camera
        names = s.markers.colour_names
        for c, ax in enumerate(axes):
            for j in range(s.markers.k):
                i = s.features.source.index((c, j, 0))
                ax.plot(L["y"][:, i], L["y"][:, i + 1], lw=1, label=f"marker {j + 1} ({names[j]})")
                ax.plot(s.goals_px[:, i], s.goals_px[:, i + 1], "ko", ms=3)
            ax.set(xlim=(0, W), ylim=(H, 0), xlabel="u (px)", ylabel="v (px)",
                   title=f"screen {'one' if c == 0 else 'two'} (dots: waypoint goals)")
    else:
        cols2 = s.rig[1].project(L["x"])[:, 0]
        goals2 = s.rig[1].project(s.waypoints[:, :3])[:, 0]
        axes[0].plot(L["y"][:, 0], L["y"][:, 1], "r", lw=1, label="y")
        axes[0].plot(L["y_d"][:, 0], L["y_d"][:, 1], "k--", lw=0.8, label="y_d")
        axes[0].plot(s.goals_px[:, 0], s.goals_px[:, 1], "bo", ms=4, label="waypoints")
        axes[0].set(xlim=(0, W), ylim=(H, 0), xlabel="y1 (px)", ylabel="y2 (px)", title="screen one")
        axes[1].plot(cols2, L["y"][:, 2], "r", lw=1)
        axes[1].plot(goals2, s.goals_px[:, 2], "bo", ms=4)
        axes[1].set(xlim=(0, W), ylim=(H, 0), xlabel="y'1 (px)", ylabel="y3 (px)", title="screen two")
    axes[0].legend(fontsize=7)
    fig.suptitle(s.label, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _snapshot(s: RobotSetup, path: Path) -> Path:
    model = mujoco.MjModel.from_xml_string(s.xml)
    data = mujoco.MjData(model)
    names = list(s.markers.names) if s.markers is not None else ["ee_marker"]
    with RigSensor(model, s.rig, marker_geom=names) as rs:
        # overlay: the next goal (waypoint 2) in both cameras — every marker's for a pose task
        if s.markers is not None:
            pts = marker_points(s.markers, s.waypoints[1:2])[0]
            desired = [c.project(pts) for c in s.rig]
        else:
            desired = [c.project(s.waypoints[1, :3]) for c in s.rig]
        png, _ = render_snapshot(rs, model, data, s.rig, s.Q[0], path, scale=0.3, desired=desired)
    return png


def _robot_files(robot: DHRobot, prefix: str, setups: Sequence[RobotSetup], role: str, out: Path) -> dict:
    """PREFIX_robot.xml / .urdf / .toml and, as simulated (motors, cameras), PREFIX_scene.xml."""
    robot.save_mjcf(out / f"{prefix}_robot.xml")
    robot.save_urdf(out / f"{prefix}_robot.urdf")
    (out / f"{prefix}_robot.toml").write_text(robot_to_toml(robot))
    s = next((s for s in setups if s.role == role), None)
    if s is not None and s.xml:
        (out / f"{prefix}_scene.xml").write_text(s.xml)
    return {"robot": f"{prefix}_robot.xml", "urdf": f"{prefix}_robot.urdf", "robot_file": f"{prefix}_robot.toml",
            "scene": f"{prefix}_scene.xml" if s is not None and s.xml else None,
            "cameras": None if s is None or s.rig is None else s.camera}


def write_outputs(report: dict, setups: Sequence[RobotSetup], runs: dict, designed: DHRobot | None,
                  out: Path, *, co_designed: DHRobot | None = None) -> list[Path]:
    """The designed (and co-designed) robot's MJCF (bare: designed_robot.xml; as simulated, with
    motors and cameras: designed_scene.xml), URDF (designed_robot.urdf) and robot file
    (designed_robot.toml) — ``co_designed_*`` likewise, with its camera placement in report.json —,
    every servoed robot's log
    (logs/NAME.npz: t, wp, y — the true image point —, y_d, y_hat, ctrl, tau, x, q) and the figures;
    returns the figure and video paths (report.json / report.md are written by :func:`run_pipeline`)."""
    files: list[Path] = []
    for name, run in runs.items():
        (out / "logs").mkdir(exist_ok=True)
        np.savez_compressed(out / "logs" / f"{name}.npz", **run.log)
    report["logs"] = {name: f"logs/{name}.npz" for name in runs}
    if co_designed is not None:
        report["co_designed_files"] = _robot_files(co_designed, "co_designed", setups, "co-designed", out)
    if designed is not None:
        report["mjcf"] = _robot_files(designed, "designed", setups, "designed", out)
        d = report.get("design")
        if d:
            files.append(plot_history([{"fitness": report["config"]["fitness"], "label": designed.name,
                                        "history": {"best_f": d["history_best_f"], "best_qep": d["best_qep"]}}],
                                      out / "fitness_history.png"))
    recs = [{"label": r["label"], "indices_mean": r["indices"]["mean"]} for r in report["robots"] if "indices" in r]
    if recs:
        files.append(plot_indices(recs, out / "indices.png", tuple(report.get("indices", THESIS_INDICES))))
    if runs:
        files.append(_plot_errors(setups, runs, out / "servo_errors.png"))
    for s in setups:
        if s.role in ("designed", "co-designed") and s.name in runs:
            prefix = s.role.replace("-", "_")
            files.append(_plot_screens(s, runs[s.name], out / f"{prefix}_screens.png"))
            try:
                files.append(_snapshot(s, out / f"{prefix}_views.png"))
            except Exception as exc:  # rendering unavailable: the report says so, the run is still valid
                report["snapshot_error"] = str(exc)
            v = runs[s.name].summary.get("video")
            if v:
                files.append(Path(v))
    return files
