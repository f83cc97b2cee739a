"""Bad input gets a clear, specific error: which file and field, what was wrong, what is allowed —
from the library and through the command line (exit status 2, no traceback)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mjmanip import DHRobot, Link
from mjmanip.cli import main
from mjmanip.model.robot_file import RobotFileError, load_robot, robot_from_mapping

ARM = '''name = "arm"
lengths = "{lengths}"
{base}
[[link]]
type = "R"
a = {a}
mass = {mass}
'''


def _write(tmp_path, *, mass="1.0", a="0.5", lengths="m", base=""):
    path = tmp_path / "arm.toml"
    path.write_text(ARM.format(mass=mass, a=a, lengths=lengths, base=base))
    return path


@pytest.mark.parametrize("command", [["model"], ["render", "--no-video", "--no-progress"]])
def test_zero_mass_in_a_robot_file_is_exit_2_naming_the_file_and_field(tmp_path, capsys, command):
    path = _write(tmp_path, mass="0.0")
    out = tmp_path / "out"
    argv = [command[0], str(path), *command[1:]] + (["--out", str(out)] if command[0] == "render" else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{path}: link[1].mass: 0 kg; a moving link of a MuJoCo model needs mass > 0" in err
    assert "Traceback" not in err


def test_tiny_mass_gets_its_own_message(tmp_path, capsys):
    assert main(["model", str(_write(tmp_path, mass="1e-16"))]) == 2
    assert "link[1].mass: 1e-16 kg is below MuJoCo's smallest mass of a moving body" in capsys.readouterr().err
    assert main(["model", str(_write(tmp_path, mass="1e-14"))]) == 2  # mass above, its rod's inertia below
    assert "link[1].inertia: principal moments" in capsys.readouterr().err


def test_an_overflowing_default_inertia_is_reported_as_such(tmp_path):
    with pytest.raises(RobotFileError, match=r"link\[1\]\.inertia: the default solid rod's .* overflows"):
        load_robot(_write(tmp_path, mass="1e-300", a="1e300"))
    with pytest.raises(ValueError, match="overflows to a non-finite value"):
        Link(a=1e300, mass=1e-300)


def test_the_library_names_a_massless_link_of_a_robot_built_in_code():
    robot = DHRobot([Link(a=0.5, mass=1.0), Link(a=0.4)], name="two")
    with pytest.raises(ValueError, match=r"two: link 2 \(joint2\) mass: 0 kg"):
        robot.to_mjcf()


def _mm_doc(**extra) -> dict:
    doc = {"name": "mm_arm", "lengths": "mm", "link": [
        {"type": "R", "d": 300.0, "a": 400.0, "mass": 2.0, "com": [-200.0, 0.0, 10.0],
         "inertia": [2e4, 3e4, 4e4, 0.0, 0.0, 0.0]},
        {"type": "P", "offset": 50.0, "qlim": [0.0, 250.0], "mass": 1.0}]}
    doc.update(extra)
    return doc


def test_millimetres_scale_every_length_field():
    r = robot_from_mapping(_mm_doc(base=[0.0, 0.0, 500.0], qhome=[0.0, 100.0]), source="mm.toml")
    l1, l2 = r.links
    assert l1.d == pytest.approx(0.3) and l1.a == pytest.approx(0.4)
    np.testing.assert_allclose(l1.com, [-0.2, 0.0, 0.01])
    np.testing.assert_allclose(np.diag(l1.inertia), [0.02, 0.03, 0.04])  # kg·mm² → kg·m²: × 1e-6
    assert l2.offset == pytest.approx(0.05) and l2.qlim == pytest.approx((0.0, 0.25))
    np.testing.assert_allclose(r.qhome, [0.0, 0.1])
    np.testing.assert_allclose(r.base[:3, 3], [0.0, 0.0, 0.5])  # was 500 m up before
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = [100.0, 200.0, 300.0]
    rm = robot_from_mapping(_mm_doc(base=T.tolist()), source="mm.toml")
    np.testing.assert_allclose(rm.base[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(rm.base[:3, :3], T[:3, :3])  # the rotation is not a length


def test_a_robot_read_from_a_file_remembers_it(tmp_path):
    path = _write(tmp_path)
    r = load_robot(path)
    assert r.source == str(path) and r.replace(name="other").source == str(path)
    assert r.link_field(0, "mass") == f"{path}: link[1].mass"
    assert math.isclose(r.links[0].a, 0.5)


def test_one_measurement_spelling_everywhere_and_a_bad_one_names_the_allowed_values():
    import gymnasium as gym

    from mjmanip.model import robots
    from mjmanip.pipeline import PipelineConfig
    from mjmanip.plant import RobotSetup, prepare, servo_waypoints
    from mjmanip.servo.experiments import ServoConfig
    from mjmanip.servobench import episodes_for
    from mjmanip.vision.sensors import MEASUREMENTS

    assert MEASUREMENTS == ("rendered", "closed-form")
    refused = "measurement must be one of 'rendered', 'closed-form', got 'fast'"
    setup = RobotSetup("a", "a", "predefined", robots.angular3(), np.zeros((2, 3)), {})
    for make in (lambda: ServoConfig(measurement="fast"), lambda: PipelineConfig(measurement="fast"),
                 lambda: prepare("a", "a", "predefined", robots.angular3(), np.zeros((2, 3)), measurement="fast"),
                 lambda: servo_waypoints(setup, measurement="fast"),
                 lambda: gym.make("mjmanip/VisualServo-v0", measurement="fast"),
                 lambda: episodes_for(["calibrated-oracle"], ["latency"], 1, measurement="fast")):
        with pytest.raises(ValueError, match=refused):
            make()
