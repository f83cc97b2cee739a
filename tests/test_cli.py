"""The ``mjmanip`` command line: the main job, every subcommand, and the error paths (exit 2 with
a message naming the field or option)."""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest

from mjmanip.cli import build_parser, main
from mjmanip.cli.common import EXIT_BROKEN_PIPE, EXIT_INCOMPLETE, EXIT_INTERRUPTED

ROOT = Path(__file__).resolve().parents[1]
#: A small, fast pipeline for the demo test: two robots, a tiny design budget, closed-form cameras.
FAST = ["--measurement", "closed-form", "--robots", "designed,crs_a465", "--population", "12", "--generations", "3",
        "--time-limit", "3", "--no-video", "--no-progress"]


def test_demo_runs_the_pipeline_and_the_model_check(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--seconds", "0.5", *FAST]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert set(report["variants"]) == {"thesis", "physical"}
    thesis = report["variants"]["thesis"]
    assert thesis["mass_matrix_rel_error_vs_thesis_H"] < 1e-9
    assert thesis["gravity_rel_error_vs_thesis_g"] < 1e-9
    assert thesis["menagerie_check"] == {"warnings": {}, "nan": False}
    for v in report["variants"].values():
        mujoco.MjModel.from_xml_path(v["mjcf"])
        assert v["zero_voltage_drop"]["ee_final_m"][2] < v["zero_voltage_drop"]["ee_start_m"][2]  # it droops
    pipe = report["pipeline"]
    assert pipe["task"]["name"] == "weld-line" and [r["role"] for r in pipe["robots"]] == ["designed", "reference"]
    assert all("servo" in r for r in pipe["robots"])
    assert (tmp_path / "pipeline" / "report.md").is_file() and (tmp_path / "pipeline" / "designed_robot.xml").is_file()
    out = capsys.readouterr().out
    assert "report:" in out and str(tmp_path / "report.md") in out
    assert (tmp_path / "report.md").read_text().startswith("# mjmanip demo")


def test_model_subcommand(tmp_path, capsys):
    assert main(["model", "scara"]) == 0
    assert capsys.readouterr().out.startswith("<mujoco model=\"scara\">")
    out = tmp_path / "crs.xml"
    assert main(["model", "crs_a465", "--variant", "physical", "--out", str(out)]) == 0
    assert mujoco.MjModel.from_xml_path(str(out)).opt.gravity[2] == pytest.approx(-9.81)


def test_model_from_a_robot_file(tmp_path, capsys):
    arm = tmp_path / "arm.toml"
    arm.write_text('name = "arm"\nangles = "deg"\n[[link]]\ntype = "R"\nalpha = 90\nmass = 2\n'
                   '[[link]]\ntype = "R"\na = 0.4\nmass = 1.5\ncom = [-0.2, 0, 0]\n'
                   '[[link]]\ntype = "P"\nqlim = [0, 0.3]\nmass = 0.5\n')
    assert main(["model", str(arm), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["robot"] == "arm" and doc["joints"] == "RRP"
    assert mujoco.MjModel.from_xml_string(doc["mjcf"]).nv == 3


@pytest.mark.parametrize(
    "argv, message",
    [
        (["demo", "--seconds", "-1"], "--seconds: must be a finite number > 0"),
        (["demo", "--seconds", "nan"], "--seconds: must be a finite number > 0"),
        (["demo", "--seconds", "two"], "expected a number"),
        (["model", "crs_a465", "--variant", "heavy"], "invalid choice: 'heavy'"),
        (["pipeline", "--out", "x", "--measurement", "slow"], "invalid choice: 'slow'"),
        (["servo", "--out", "x", "--measurement", "fast"], "invalid choice: 'fast'"),
        (["pipeline", "--out", "x", "--seed", "-3"], "--seed: must be >= 0"),
        (["pipeline", "--out", "x", "--time-limit", "0"], "--time-limit: must be a finite number > 0"),
        (["servo", "--out", "x", "--start", "0", "1"], "--start: expected 3 arguments"),
        ([], "the following arguments are required: command"),
    ],
)
def test_argument_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_design_needs_a_case_or_a_task_or_a_run_to_resume(tmp_path, capsys):
    assert main(["design", "--out", str(tmp_path / "x")]) == 2
    assert "mjmanip: error: give --case or --task (or --resume DIR)" in capsys.readouterr().err
    assert main(["design", "--resume", str(tmp_path / "nothing")]) == 2
    assert "--resume " in capsys.readouterr().err


def _bad_files(tmp_path: Path) -> dict[str, Path]:
    files = {
        "alpha": 'name = "x"\n[[link]]\ntype = "R"\nalpha = "ninety"\n',
        "field": 'name = "x"\n[[link]]\ntype = "R"\nalfa = 1\n',
        "syntax": 'name = "x"\n[[link]\n',
        "waypoint": 'name = "t"\nwaypoints = [[1.0, 0.0, 0.5], [1.0, 0.2]]\n',
        "seed": 'waypoints = [[1.0, 0.0, 0.5], [1.0, 0.2, 0.5]]\n[design]\nseed = "ur5"\n',
    }
    out = {}
    for k, text in files.items():
        out[k] = tmp_path / f"{k}.toml"
        out[k].write_text(text)
    return out


def test_bad_files_and_parameters_exit_2_naming_the_field(tmp_path, capsys):
    f = _bad_files(tmp_path)
    cases = [
        (["model", "ur5"], "robot: unknown robot 'ur5'"),
        (["model", str(f["alpha"])], "link[1].alpha: must be a number, got 'ninety'"),
        (["model", str(f["field"])], "link[1].alfa: unknown field"),
        (["model", str(f["syntax"])], "not valid TOML"),
        (["model", str(tmp_path / "missing.toml")], "no such file"),
        (["model", str(f["alpha"]), "--variant", "thesis"], "--variant applies to crs_a465 only"),
        (["pipeline", "--out", str(tmp_path / "o"), "--task", str(f["waypoint"])], "--task: "),
        (["pipeline", "--out", str(tmp_path / "o"), "--task", str(f["waypoint"])], "waypoints[1]: must be a list of 3"),
        (["pipeline", "--out", str(tmp_path / "o"), "--task", str(f["seed"])], "design.seed: must be one of"),
        (["pipeline", "--out", str(tmp_path / "o"), "--task", "no-such-task"], "not a task name"),
        (["pipeline", "--out", str(tmp_path / "o"), "--robots", "designed,ur5"], "--robots: "),
        (["pipeline", "--out", str(tmp_path / "o"), "--population", "3"], "--population: population must be"),
        (["design", "--out", str(tmp_path / "o"), "--task", str(f["waypoint"])], "--task: "),
        (["design", "--out", str(tmp_path / "o"), "--case", "tube-weld", "--seed", "-1"], "--seed must be >= 0"),
        (["render", "ur5", "--out", str(tmp_path / "o")], "robot: unknown robot 'ur5'"),
        (["render", "--out", str(tmp_path / "o"), "--seconds", "-2"], "--seconds must be a positive number"),
        (["servo", "--out", str(tmp_path / "o")], "--test: give --test one|two"),
        (["servo", "--out", str(tmp_path / "o"), "--start", "0", "4", "0"], "outside the joint limits"),
        (["servo", "--out", str(tmp_path / "o"), "--start", "1.5", "1.5708", "-1.5708"],
         "--start [1.5, 1.5708, -1.5708] puts the marker outside the image of camera two"),
        (["servo", "--out", str(tmp_path / "o"), "--test", "one", "--pixel-noise", "-1"], "--pixel-noise must be"),
        (["bench", "no_such_bench"], "bench: unknown benchmark 'no_such_bench'"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("mjmanip: error: ") and message in err, (argv, err)


def test_variant_only_for_the_crs(capsys):
    assert main(["model", "scara", "--variant", "thesis"]) == 2
    assert "--variant applies to crs_a465 only" in capsys.readouterr().err


def test_servo_subcommand_thesis_test_and_custom_start(tmp_path, capsys):
    assert main(["servo", "--test", "one", "--measurement", "closed-form", "--seconds", "0.5", "--no-progress",
                 "--out", str(tmp_path / "a"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["test"] == "one" and doc["sim_time_s"] == pytest.approx(0.5, abs=0.01)
    assert (tmp_path / "a" / "summary.json").is_file()
    assert main(["servo", "--start", "0", "1.5708", "-1.5708", "--goal", "1400", "400", "450",
                 "--measurement", "closed-form", "--sampling", "multirate", "--seconds", "3", "--no-progress",
                 "--out", str(tmp_path / "b")]) == 0
    doc = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert doc["y_goal_px"] == [1400.0, 400.0, 450.0] and doc["y_initial_px"] == pytest.approx([1226, 513, 513], abs=0.01)
    assert doc["final_error_px"] < 0.25 * 217.0  # ‖y(0) − y_f‖ = 217 px
    # every option for every start: the thesis sampling, a controller period, noise
    assert main(["servo", "--start", "0", "1.5708", "-1.5708", "--sampling", "thesis", "--control-period", "0.01",
                 "--pixel-noise", "1", "--measurement", "closed-form", "--seconds", "0.3", "--no-progress",
                 "--out", str(tmp_path / "c")]) == 0
    doc = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert doc["y_initial_px"] == pytest.approx([1226, 513, 513], abs=0.01)


def test_design_subcommand_on_a_task_file(tmp_path, capsys):
    task = tmp_path / "task.toml"
    task.write_text("name = 'short'\nwaypoints = [[1.0, 0.5, 0.5], [1.0, 0.0, 0.5], [1.0, -0.5, 0.5]]\n"
                    "[design]\njoints = 'RRR'\n[design.bounds]\n'a?' = [0.2, 1.5]\n'alpha?' = [-3.1416, 3.1416]\n"
                    "'m?' = [0.5, 2.0]\n[design.pin]\nalpha1 = 1.5708\n")
    assert main(["design", "--task", str(task), "--quick", "--fitness", "weighted", "--workers", "1", "--no-render",
                 "--no-progress", "--out", str(tmp_path / "d")]) == 0
    doc = json.loads((tmp_path / "d" / "results.json").read_text())
    assert doc["task_name"] == "short" and {r["kind"] for r in doc["robots"]} == {"seed", "designed"}
    designed = next(r for r in doc["robots"] if r["kind"] == "designed")
    assert designed["qep_total"] < 1e-10 and designed["mjcf_loads"]


def test_render_subcommand(tmp_path, capsys):
    assert main(["render", "crs_a465", "--out", str(tmp_path), "--no-video", "--resolution", "640x480", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert Path(doc["snapshot"]).is_file() and doc["visible"] == [True, True]


def test_bench_lists_the_scripts(capsys):
    assert main(["bench", "--list", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"design", "evonorm", "ik", "model", "vision"} <= set(doc["benchmarks"])


def test_a_bare_bench_lists_them_with_a_hint_and_runs_none(capsys, monkeypatch):
    ran = []
    from mjmanip.cli import bench as B

    monkeypatch.setattr(B, "_run_child", lambda *a, **k: ran.append(a))  # a benchmark run would show here
    assert main(["bench"]) == 0
    out = capsys.readouterr().out
    assert "vision: python -m mjmanip.benchmarks.vision" in out and "none run" in out and "mjmanip bench all" in out
    assert main(["bench", "--quick", "--json"]) == 0
    assert {"design", "vision", "all"} <= set(json.loads(capsys.readouterr().out)["benchmarks"])
    assert ran == []


def test_bench_all_writes_rows_with_their_anchors(tmp_path, capfd):
    """`mjmanip bench all --json FILE`: rows with value, unit, anchor, anchor_value, ratio (one cheap
    section here; the benchmark itself is never part of the test run)."""
    out = tmp_path / "rows.json"
    assert main(["bench", "all", "--only", "vision", "--quick", "--json", str(out)]) == 0
    assert "roi_measurement_ms" in capfd.readouterr().out  # the table, on stdout
    doc = json.loads(out.read_text())
    rows = {r["name"]: r for r in doc["rows"]}
    assert {"roi_measurement_ms", "roi_measurement_one_window_ms"} <= set(rows)
    for r in rows.values():
        assert {"name", "value", "unit", "anchor", "anchor_value", "ratio"} <= set(r)
        assert r["value"] > 0 and r["anchor_value"] > 0
        assert r["ratio"] == pytest.approx(r["value"] / r["anchor_value"])
        assert r["max_centroid_diff_px"] < 0.01  # ROI, full frame and one-window centroids agree
    roi = rows["roi_measurement_ms"]
    assert roi["unit"] == "ms per camera" and roi["target"] == "value <= 1.5"
    assert roi["met"] is (roi["value"] <= 1.5)  # the row's verdict is its target applied to its value
    assert doc["machine"]["cpus"] >= 1 and doc["sections"] == ["vision"]
    assert main(["bench", "all", "--only", "no_such_section"]) == 2


def test_the_projection_floor_row_builds():
    """The env section's floor row runs (a few steps; nothing timed is asserted)."""
    from mjmanip.benchmarks.env import visual_servo_floor_row

    row = visual_servo_floor_row(20)
    assert row["name"] == "env_step_visual_servo_projection_floor" and row["unit"] == "µs per step"
    assert row["value"] > 0 and row["anchor_value"] > 0 and row["ratio"] == pytest.approx(row["value"] / row["anchor_value"])


def test_scripts_are_thin_wrappers_that_still_work(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, *a], capture_output=True, text=True, cwd=ROOT)  # noqa: E731
    r = run("scripts/design.py", "--case", "predefined-weld-line", "--quick", "--no-render", "--out", str(tmp_path / "d"))
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "d" / "results.json").read_text())["case"] == "predefined-weld-line"
    r = run("scripts/render_views.py", "--robot", "crs_a465", "--no-video", "--resolution", "640x480",
            "--out", str(tmp_path / "r"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "r" / "views_home.png").is_file()
    r = run("scripts/design.py", "--case", "predefined-weld-line", "--seed", "-1", "--out", str(tmp_path / "e"))
    assert r.returncode == 2 and "--seed must be >= 0" in r.stderr
    far = tmp_path / "far.toml"  # the exit statuses of mjmanip design: 3 when a waypoint is out of reach
    far.write_text("name = 'far'\nwaypoints = [[100, 100, 100], [101, 100, 100]]\n")
    r = run("scripts/design.py", "--task", str(far), "--quick", "--no-render", "--no-progress", "--out",
            str(tmp_path / "f"))
    assert r.returncode == 3 and "mjmanip: incomplete: design: " in r.stderr, r.stderr


def test_console_entry_point_runs_as_module():
    out = subprocess.run([sys.executable, "-m", "mjmanip", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.startswith("mjmanip ")


def test_design_on_an_unreachable_task_warns_says_reached_false_and_exits_3(tmp_path, capsys):
    far = tmp_path / "far.toml"
    far.write_text("name = 'far'\nwaypoints = [[100, 100, 100], [101, 100, 100]]\n")
    assert main(["design", "--task", str(far), "--quick", "--fitness", "both", "--workers", "1", "--no-render",
                 "--no-progress", "--out", str(tmp_path / "d")]) == EXIT_INCOMPLETE
    err = capsys.readouterr().err
    # a script can tell: exit 3, and the last line says why
    assert re.fullmatch(r"mjmanip: incomplete: design: angular3 on far, EvoNorm \(discriminant\): waypoint 1 not "
                        r"reached \(miss [0-9.e+]+ m\)"
                        r" \(and 1 more waypoint\(s\)\)", err.strip().splitlines()[-1]), err
    assert "warning: no robot reaches waypoint 1" in err and "warning: no robot reaches waypoint 2" in err
    doc = json.loads((tmp_path / "d" / "results.json").read_text())
    assert doc["reached"] is False and doc["robots"]
    for r in doc["robots"]:
        assert r["reached"] is False and min(r["miss_m"]) > 100.0
        assert all(v is None for v in r["indices_mean"].values())  # no index of an unreached pose is averaged
        assert f"warning: {r['label']} does not reach waypoint(s) 1 by" in err
    tables = (tmp_path / "d" / "tables.md").read_text()
    pose_rows = [ln for ln in tables.splitlines() if re.match(r"\| [^|]*\| [12] \|", ln)]
    assert len(pose_rows) >= 2 * len(doc["robots"]) and all("not reached: misses by" in ln for ln in pose_rows)


def test_bench_name_help_shows_the_benchmarks_own_options(capfd):
    assert main(["bench", "servo-suite", "--help"]) == 0
    out = capfd.readouterr().out
    assert "mjmanip bench servo-suite" in out and "--controllers" in out and "--families" in out
    assert main(["bench", "--help"]) == 0 and "--list" in capfd.readouterr().out
    assert main(["bench", "no-such", "--help"]) == 2


def _last_line(err: str) -> str:
    return err.strip().splitlines()[-1]


def test_pipeline_with_its_only_robot_refused_exits_3(tmp_path, capsys):
    far = tmp_path / "far.toml"
    far.write_text("name = 'far'\nwaypoints = [[100, 100, 100], [101, 100, 100]]\n")
    assert main(["pipeline", "--task", str(far), "--robots", "crs_a465", "--measurement", "closed-form",
                 "--time-limit", "1", "--no-video", "--no-progress", "--out", str(tmp_path / "p"), "--json"]) == 3
    out, err = capsys.readouterr()
    assert json.loads(out)["robots"][0]["refused"].startswith("out of reach")  # --json unchanged
    assert _last_line(err).startswith("mjmanip: incomplete: pipeline: crs_a465 refused: out of reach (tolerance "
                                      "0.0001 m, 0.001 rad): the IK misses waypoint 1 by"), err


def test_servo_stopped_before_its_goal_exits_3(tmp_path, capsys):
    assert main(["servo", "--goal", "99999", "0", "0", "--measurement", "closed-form", "--seconds", "1",
                 "--no-progress", "--out", str(tmp_path / "s")]) == EXIT_INCOMPLETE
    err = capsys.readouterr()
    assert "stopped safely: marker not seen" in err.out
    assert _last_line(err.err).startswith("mjmanip: incomplete: servo: stopped before the goal: marker not seen by "
                                          "camera one"), err.err
    assert json.loads((tmp_path / "s" / "summary.json").read_text())["diverged"] is True


def test_a_closed_stdout_ends_quietly_without_a_traceback():
    """`mjmanip model crs_a465 --json | head -1`: the reader is gone before the write (a pipe whose
    read end is closed: deterministic, whatever the pipe buffer's size)."""
    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run([sys.executable, "-m", "mjmanip", "model", "crs_a465", "--json"], stdout=w,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(w)
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr, proc.stderr
    assert proc.returncode == EXIT_BROKEN_PIPE
    head = subprocess.run(f"{sys.executable} -m mjmanip model crs_a465 | head -c 10", shell=True, capture_output=True,
                          text=True, timeout=120)
    assert head.stdout == "<mujoco mo" and "Traceback" not in head.stderr


def test_ctrl_c_exits_130_with_one_line(monkeypatch, capsys):
    import mjmanip.cli.model as model_cli

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(model_cli, "cmd_model", interrupted)
    try:
        status = main(["model", "scara"])
    except KeyboardInterrupt:  # not let through to pytest, which would stop the whole run
        pytest.fail("KeyboardInterrupt escaped main()")
    assert status == EXIT_INTERRUPTED
    assert capsys.readouterr().err == "mjmanip: interrupted\n"


def _walk(parser: argparse.ArgumentParser, name: str = "mjmanip"):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _walk(sub, f"{name} {sub_name}")
        else:
            yield name, action


def test_every_option_of_every_subcommand_has_help():
    parser = build_parser()
    seen = list(_walk(parser))
    assert {n for n, _ in seen} >= {"mjmanip servo", "mjmanip design", "mjmanip bench", "mjmanip pipeline"}
    missing = [(n, a.option_strings) for n, a in seen
               if a.option_strings and "-h" not in a.option_strings and not (a.help or "").strip()]
    assert missing == []
    desc = parser.description
    assert desc.endswith(".") and not desc.endswith(":") and len(desc) > 40  # a whole sentence
    assert "exit status" in parser.format_help() and "3" in parser.epilog


def test_progress_counts_simulated_seconds_with_one_decimal(capsys):
    from mjmanip.util.progress import advance, progress_bar

    bar = progress_bar(40.0, "servo", unit="sim s")
    advance(bar, 6.500000000000505)
    text = str(bar)
    bar.close()
    assert "6.5/40.0 sim s" in text and "6.500000000000505" not in text, text
    gens = progress_bar(25, "design", unit="gen")
    advance(gens, 3)
    text = str(gens)
    gens.close()
    assert "3/25" in text, text  # whole counts stay whole


def test_design_on_a_task_file_takes_its_fitness_unless_told(tmp_path):
    """design --task runs the task file's design.fitness (as the pipeline does); a case study both."""
    from mjmanip.cli import build_parser
    from mjmanip.design import case_studies

    task = tmp_path / "task.toml"
    task.write_text("name = 'short'\nwaypoints = [[1.0, 0.5, 0.5], [1.0, 0.0, 0.5], [1.0, -0.5, 0.5]]\n"
                    "[design]\njoints = 'RRR'\nfitness = 'discriminant'\n[design.bounds]\n'a?' = [0.2, 1.5]\n")
    seen = []
    parser = build_parser()
    for argv, expect in ((["design", "--task", str(task)], "discriminant"),
                         (["design", "--task", str(task), "--fitness", "both"], "both"),
                         (["design", "--case", "tube-weld"], "both")):
        args = parser.parse_args([*argv, "--out", str(tmp_path / "o")])
        original = case_studies.CASES.get("tube-weld"), case_studies.case_task
        stop = RuntimeError("stop before designing")

        def fake(a, _stop=stop):
            seen.append(a.fitness)
            raise _stop
        case_studies.case_task = fake
        case_studies.CASES["tube-weld"] = fake
        try:
            with pytest.raises(RuntimeError, match="stop before designing"):
                case_studies.run(args)
        finally:
            case_studies.CASES["tube-weld"], case_studies.case_task = original
        assert seen[-1] == expect, argv


def test_servo_suite_titles_say_what_ran(tmp_path):
    from mjmanip.benchmarks import servo_suite

    argv = ["--controllers", "thesis-multirate", "--families", "pixel_noise", "--goals", "1", "--workers", "1",
            "--no-throughput", "--no-progress"]
    assert servo_suite.main([*argv, "--out", str(tmp_path / "a")]) == 0
    assert (tmp_path / "a" / "results.md").read_text().startswith(
        "# Servo benchmark: closed-form cameras, 1 goal per scenario")


def test_bench_passes_on_what_its_benchmark_exited_with(monkeypatch, capfd):
    """A benchmark's own usage error is the command's (2), one that ran but produced nothing is
    incomplete (3), an interrupted one is interrupted (130); the last line says which."""
    from mjmanip.cli import bench as B

    for child, expect, last in ((2, 2, "mjmanip: error: bench: servo-suite: bad options (see above)"),
                                (1, 3, "mjmanip: incomplete: bench: servo-suite exited 1"),
                                (130, 130, "mjmanip: interrupted"), (143, 143, "mjmanip: terminated")):
        monkeypatch.setattr(B, "_run_child", lambda cmd, **kw: child)
        assert main(["bench", "servo-suite", "--out", "unused"]) == expect
        assert _last_line(capfd.readouterr().err) == last


def test_the_servo_suite_refuses_an_empty_selection(tmp_path, capsys):
    from mjmanip.benchmarks import servo_suite

    for opt, msg in (("--families", "--families: name at least one of"), ("--controllers", "--controllers: name")):
        with pytest.raises(SystemExit) as exc:
            servo_suite.main([opt, "", "--out", str(tmp_path / "o"), "--no-throughput"])
        assert exc.value.code == 2 and msg in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
