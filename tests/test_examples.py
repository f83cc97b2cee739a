"""The example files of ``assets/examples/`` and the file formats of ``docs/formats.md``.

Every example loads with the package's loaders; the example arm reaches every waypoint of the
position task by IK (within the solver's own tolerance) and the FANUC every pose of the pose task;
every TOML listing of docs/formats.md loads, and those that show an example file match it; and the
documented commands run (all but the pipeline, which is slow: its options are parsed only).
"""
from __future__ import annotations

import inspect
import json
import re
import shlex
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjmanip.cli import build_parser, main
from mjmanip.design.task_file import load_task, task_from_mapping
from mjmanip.kinematics.ik import IKSolver
from mjmanip.model import robots
from mjmanip.model.robot_file import load_mapping, load_robot, robot_from_mapping

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "assets" / "examples"
DOC = ROOT / "docs" / "formats.md"
ARM, POSITION, POSE = EXAMPLES / "arm3.toml", EXAMPLES / "position_task.toml", EXAMPLES / "pose_task.toml"
#: IKSolver.solve's own success tolerances (m, rad)
TOL_P = inspect.signature(IKSolver.solve).parameters["tol_position"].default
TOL_R = inspect.signature(IKSolver.solve).parameters["tol_orientation"].default


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", DOC.read_text(encoding="utf-8"), flags=re.S | re.M)


def test_every_example_is_documented_and_loads():
    assert sorted(p.name for p in EXAMPLES.iterdir()) == ["arm3.toml", "pose_task.toml", "position_task.toml"]
    doc = DOC.read_text(encoding="utf-8")
    for p in EXAMPLES.iterdir():
        assert f"assets/examples/{p.name}" in doc
    load_robot(ARM), load_task(POSITION), load_task(POSE)


def test_the_example_arm():
    robot = load_robot(ARM)
    assert (robot.name, robot.kinds, robot.source) == ("arm3", "RRR", str(ARM))
    shoulder = (robot.base @ robot.links[0].A(0.0))[:3, 3]  # frame 1's origin: the shoulder
    stretched = robot.fk(np.zeros(3))[:3, 3]
    assert np.linalg.norm(stretched - shoulder) == pytest.approx(0.9)  # its reach
    assert robot.qhome == pytest.approx(np.deg2rad([0, 70, -100]))
    assert robot.fk(robot.qhome)[:3, 3] == pytest.approx([0.544, 0.0, 0.498], abs=1e-3)
    model = mujoco.MjModel.from_xml_string(robot.to_mjcf())
    assert model.nq == 3 and model.dof_damping.tolist() == [0.0, 0.5, 0.2]
    assert robot.links[1].inertia.diagonal() == pytest.approx([0.004, 0.052, 0.052])
    assert robot.links[0].inertia_default and robot.links[2].inertia_default


def test_the_example_arm_reaches_each_position_waypoint_well_inside_its_workspace():
    robot, task = load_robot(ARM), load_task(POSITION)
    assert (task.name, task.kind, task.waypoints.shape) == ("arm3_seam", "position", (3, 3))
    shoulder = (robot.base @ robot.links[0].A(0.0))[:3, 3]
    ik = IKSolver(robot)
    for x in task.waypoints:
        assert 0.5 <= np.linalg.norm(x - shoulder) / 0.9 <= 0.8  # neither at full stretch nor at the base
        assert x[2] > shoulder[2] + 0.2  # above the shoulder: the forearm does not hide the marker from above
        res = ik.solve(x)
        assert res.success and res.position_error <= TOL_P, res.message
        assert np.linalg.norm(robot.fk(res.q)[:3, 3] - x) <= 10 * TOL_P
    d = task.design
    assert d.template.name == "arm3" and d.template.source == str(ARM)  # robot_file, relative to the task
    assert d.fitness == "weighted" and set(d.free) == {"a?", "m?"} and d.pin == {"a1": 0.0}


def test_the_pose_task_and_the_fanuc_reaches_each_pose():
    task = load_task(POSE)
    assert (task.name, task.kind, task.waypoints.shape) == ("torch_seam", "pose", (3, 6))
    W = task.waypoints
    assert W[:, :3] == pytest.approx(np.array([[0.65, -0.15, 0.4], [0.7, 0.0, 0.4], [0.65, 0.15, 0.4]]))  # mm → m
    assert W[:, 3:] == pytest.approx(np.deg2rad([[165, 0, 0], [180, 0, 0], [-165, 0, 0]]))  # deg → rad
    assert task.design.label == "fanuc_arc_mate_100" and set(task.design.free) == {"a?", "d?", "m?"}
    robot = robots.fanuc_arc_mate_100()
    ik, q0 = IKSolver(robot), None
    for x in W:
        res = ik.solve(x, q0=q0, n_starts=16)
        assert res.success and res.position_error <= TOL_P and res.orientation_error <= TOL_R, res.message
        q0 = res.q


def test_every_toml_listing_of_the_docs_loads_and_the_listed_examples_match_their_files():
    shipped = {load_mapping(p)["name"]: load_mapping(p) for p in (ARM, POSITION, POSE)}
    robots_seen = tasks_seen = 0
    for text in _blocks("toml"):
        doc = tomllib.loads(text)
        if "link" in doc:
            robot_from_mapping(doc, source="listing.toml")
            robots_seen += 1
        else:
            task_from_mapping(doc, source="listing.toml", base_dir=EXAMPLES)
            tasks_seen += 1
        if doc.get("name") in shipped:  # a listing of an example file: the same fields and values
            assert doc == shipped.pop(doc["name"])
    assert not shipped, f"examples not listed in docs/formats.md: {sorted(shipped)}"
    assert robots_seen >= 3 and tasks_seen >= 5


def _documented_commands() -> list[list[str]]:
    (block,) = [b for b in _blocks("bash") if "mjmanip model" in b]
    text = block.replace("\\\n", " ")
    return [shlex.split(line.split("#")[0]) for line in text.splitlines() if line.startswith("mjmanip ")]


def test_the_documented_commands_run(tmp_path, capsys):
    commands = _documented_commands()
    assert {c[1] for c in commands} == {"model", "render", "design", "pipeline"}
    ran = []
    for k, cmd in enumerate(commands):
        argv = [str(ROOT / a) if a.startswith("assets/") else a for a in cmd[1:]]
        if "--out" in argv:
            argv[argv.index("--out") + 1] = str(tmp_path / f"out{k}")
        if argv[0] == "pipeline":  # slow (about 90 s): the options are checked, the run is not
            args = build_parser().parse_args(argv)
            assert args.quick and args.robots is None and load_task(args.task).kind == "position"
            continue
        if argv[0] == "design":  # its smallest budget is --quick; no renders, one process
            argv += ["--no-render", "--workers", "1", "--no-progress"]
        if argv[0] == "render":
            argv += ["--resolution", "320x240", "--no-progress"]
        capsys.readouterr()
        ran.append(argv[0])
        assert main(argv) == 0, (cmd, capsys.readouterr().err)
        out = capsys.readouterr().out
        if argv[0] == "model" and "--out" not in argv:
            mujoco.MjModel.from_xml_string(out)
        elif argv[0] == "model":
            mujoco.MjModel.from_xml_path(argv[argv.index("--out") + 1])
        elif argv[0] == "design":
            results = json.loads((tmp_path / f"out{k}" / "results.json").read_text())
            assert results["reached"] is True
            assert {r["kind"] for r in results["robots"]} == {"seed", "designed"}
            assert all(r["reached"] for r in results["robots"])
    assert ran == ["model", "model", "render", "design", "design"]


def test_the_pipeline_compares_a_robot_file_and_picks_its_default_robots_by_task():
    from mjmanip.pipeline.run import PipelineConfig, _contenders

    assert PipelineConfig(task=str(POSITION)).selected() == ("designed", "crs_a465")  # a task of one's own
    assert PipelineConfig(task="weld-line").selected() == ("designed", "angular3", "scara", "angular6", "crs_a465")
    config = PipelineConfig(task=str(POSITION), robots=("crs_a465", str(ARM)))
    (crs, mine) = _contenders(config, None, load_robot(ARM))
    assert crs[2] == "reference" and mine[:3] == ("arm3", f"arm3 (RRR, robot file {ARM})", "user")
    with pytest.raises(ValueError, match=r"robots: 'ur5' is neither one of designed, crs_a465, angular3, scara, "
                                         r"angular6 \(for a position task\) nor a robot file"):
        PipelineConfig(task=str(POSITION), robots=("ur5",))
    with pytest.raises(ValueError, match=r"^robots: .*missing.toml"):
        PipelineConfig(task=str(POSITION), robots=(str(EXAMPLES / "missing.toml"),))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_example_task_designs_and_servoes_through_the_pipeline(tmp_path, capsys, seed):
    """The new user's case: their own 0.9 m arm and three waypoints, `mjmanip pipeline --quick`: the
    designed robot reaches every waypoint by IK (within the reach tolerance) and is servoed through
    them (closed-form cameras here; docs/formats.md gives the rendered run of seeds 1-3)."""
    out = tmp_path / "p"
    assert main(["pipeline", "--task", str(POSITION), "--quick", "--seed", str(seed), "--measurement", "closed-form",
                 "--no-video", "--no-progress", "--out", str(out), "--json"]) == 0, capsys.readouterr().err
    report = json.loads(capsys.readouterr().out)
    designed, crs = report["robots"]
    assert (designed["role"], crs["role"]) == ("designed", "reference")
    assert designed["refused"] is None and designed["reached"] is True
    assert designed["servo"]["summary"]["all_reached"], designed["servo"]["summary"]
