"""Robot and task files: each bad input gets a message naming the file, the field (its TOML path),
what was wrong and what is allowed — and, for a TOML syntax error, the line of the mistake."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from mjmanip.design.task_file import load_task, task_from_mapping
from mjmanip.model.robot_file import RobotFileError, load_robot, robot_from_mapping

WAYPOINTS = "waypoints = [[0.5, 0.0, 0.5], [0.5, 0.1, 0.5]]\n"
ARM = '[[link]]\ntype = "R"\na = 0.3\nqlim = [-1, 1]\nmass = 1.0\n'


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _robot_error(tmp_path: Path, text: str, name: str = "arm.toml") -> str:
    path = _write(tmp_path, name, text)
    with pytest.raises(RobotFileError) as exc:
        load_robot(path)
    return str(exc.value).removeprefix(f"{path}: ")


def _task_error(tmp_path: Path, text: str) -> str:
    path = _write(tmp_path, "task.toml", text)
    with pytest.raises(RobotFileError) as exc:
        load_task(path)
    return str(exc.value).removeprefix(f"{path}: ")


# 1. the joint variable's DH parameter is named as the field, not as "a"
@pytest.mark.parametrize("kind, field, symbol", [("R", "theta", "θ"), ("P", "d", "d")])
def test_the_joint_variables_dh_parameter_is_reported_under_its_own_field(tmp_path, kind, field, symbol):
    msg = _robot_error(tmp_path, f'[[link]]\ntype = "{kind}"\n{field} = 0.1\n')
    kind_name = "revolute" if kind == "R" else "prismatic"
    assert msg == (f"link[1].{field}: must be 0 on a {kind_name} joint (its {symbol} is the joint variable q), "
                   "got 0.1; use offset for a constant added to q")
    assert load_robot(_write(tmp_path, "zero.toml", f'[[link]]\ntype = "{kind}"\n{field} = 0\n')).n == 1


def test_links_own_checks_keep_their_field(tmp_path):
    assert _robot_error(tmp_path, '[[link]]\ntype = "R"\ngear = 0\n') == "link[1].gear: must be non-zero, got 0"


# 2. names: no doubled "name: name", and a file stem that is not a valid name is made one
def test_a_bad_name_is_reported_once(tmp_path):
    assert _robot_error(tmp_path, 'name = "arm v1"\n' + ARM) == (
        "name: must be a non-empty string of letters, digits, '_' or '-', got 'arm v1'")


def test_the_default_name_is_the_file_stem_made_valid(tmp_path):
    assert load_robot(_write(tmp_path, "arm v1.2.toml", ARM)).name == "arm_v1_2"
    assert load_robot(_write(tmp_path, "arm-3_x.toml", ARM)).name == "arm-3_x"
    assert robot_from_mapping({"link": [{"type": "R"}]}).name == "robot"


# 3. qhome outside the limits: plain numbers, in the file's units
@pytest.mark.parametrize("head, link, expected", [
    ("qhome = [2]\n", ARM, "qhome[0]: must be within link[1].qlim = [-1, 1] rad, got 2"),
    ('angles = "deg"\nqhome = [0, 200]\n', ARM + '[[link]]\ntype = "R"\nqlim = [-90, 90.5]\n',
     "qhome[1]: must be within link[2].qlim = [-90, 90.5] deg, got 200"),
    ('lengths = "mm"\nqhome = [150]\n', '[[link]]\ntype = "P"\nqlim = [0, 100]\n',
     "qhome[0]: must be within link[1].qlim = [0, 100] mm, got 150"),
])
def test_qhome_outside_the_limits_prints_plain_numbers_and_units(tmp_path, head, link, expected):
    msg = _robot_error(tmp_path, head + link)
    assert msg == expected and "np.float64" not in msg


# 4. a [design] table with nothing free is refused when the file is read
@pytest.mark.parametrize("design", ['seed = "angular3"\n', 'robot_file = "arm.toml"\n',
                                    'seed = "angular3"\n[design.bounds]\n'])
def test_a_design_table_without_bounds_is_refused_at_load_time(tmp_path, design):
    _write(tmp_path, "arm.toml", ARM * 3)
    assert _task_error(tmp_path, WAYPOINTS + "[design]\n" + design) == (
        "design.bounds: required: nothing is free to design; add a [design.bounds] table of "
        'pattern = [lower, upper] in m, rad and kg (e.g. "a?" = [0.2, 1.0])')


def test_a_design_table_whose_pins_leave_nothing_free_is_refused(tmp_path):
    msg = _task_error(tmp_path, WAYPOINTS + '[design]\nseed = "angular3"\n[design.bounds]\na1 = [0.1, 1.0]\n'
                                            '[design.pin]\n"a?" = 0.5\n')
    assert msg == "design.pin: pins every parameter that design.bounds frees (a1); nothing is left free to design"


# 5. design.robot_file and design.pin errors name the task file and their own field
def test_a_missing_robot_file_names_the_task_file_and_the_field(tmp_path):
    msg = _task_error(tmp_path, WAYPOINTS + '[design]\nrobot_file = "nope.toml"\n[design.bounds]\n"a?" = [0, 1]\n')
    assert msg == (f"design.robot_file: no such file {str(tmp_path / 'nope.toml')!r} "
                   "(a relative path is read from the task file's folder)")


def test_an_error_in_the_robot_file_names_the_task_file_too(tmp_path):
    robot = _write(tmp_path, "arm.toml", '[[link]]\ntype = "R"\nalpha = "ninety"\n')
    msg = _task_error(tmp_path, WAYPOINTS + '[design]\nrobot_file = "arm.toml"\n[design.bounds]\n"a?" = [0, 1]\n')
    assert msg == f"design.robot_file: {robot}: link[1].alpha: must be a number, got 'ninety'"


def test_a_pin_matching_nothing_is_reported_under_design_pin(tmp_path):
    _write(tmp_path, "arm.toml", ARM * 3)
    msg = _task_error(tmp_path, WAYPOINTS + '[design]\nrobot_file = "arm.toml"\n[design.bounds]\n"a?" = [0.1, 1]\n'
                                            "[design.pin]\nzz9 = 0.0\n")
    assert msg.startswith("design.pin: pattern 'zz9' matches no parameter; parameters are theta1, d1, a1,")
    msg = _task_error(tmp_path, WAYPOINTS + '[design]\nseed = "angular3"\n[design.bounds]\n"zz?" = [0, 1]\n')
    assert msg.startswith("design.bounds: pattern 'zz?' matches no parameter; parameters are")
    msg = _task_error(tmp_path, WAYPOINTS + '[design]\nseed = "angular3"\n[design.bounds]\n"m?" = [0, 1]\n')
    assert msg.startswith("design.bounds.m?: the mass m1 needs a lower bound > 0 kg")


# 6. the first waypoint may have 3 or 6 values; the others as many as the first
def test_a_first_waypoint_of_a_wrong_length_is_told_both_lengths(tmp_path):
    msg = _task_error(tmp_path, "waypoints = [[0.5, 0, 0.5, 1], [0.5, 0.1, 0.5]]\n")
    assert msg == ("waypoints[0]: must be a list of 3 numbers [x, y, z] (a position task) or 6 "
                   "[x, y, z, μ, β, γ] (a pose task; μ, β, γ: roll, pitch, yaw), got [0.5, 0, 0.5, 1]")


@pytest.mark.parametrize("first, other, n, names", [
    ("[0.5, 0, 0.5]", "[0.5, 0.1, 0.5, 1]", 3, "[x, y, z]"),
    ("[0.5, 0, 0.5, 0, 0, 0]", "[0.5, 0.1, 0.5]", 6, "[x, y, z, μ, β, γ]"),
])
def test_a_later_waypoint_must_be_as_long_as_the_first(tmp_path, first, other, n, names):
    msg = _task_error(tmp_path, f"waypoints = [{first}, {first}, {other}]\n")
    assert msg == (f"waypoints[2]: must be a list of {n} numbers {names}, as long as waypoints[0] "
                   f"(the first waypoint sets the task's kind), got {other}")


def test_both_waypoint_lengths_load():
    assert task_from_mapping({"waypoints": [[1, 0, 0], [1, 1, 0]]}).kind == "position"
    assert task_from_mapping({"waypoints": [[1, 0, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0]]}).kind == "pose"


# 7. a TOML syntax error names the line of the mistake
def _syntax(tmp_path: Path, text: str) -> str:
    return _robot_error(tmp_path, text).removeprefix("not valid TOML: ")


def test_an_unclosed_array_is_reported_at_the_line_of_its_last_value(tmp_path):
    # tomllib: "Unclosed array (at line 4, column 1)", the [[link]] it read on to
    assert _syntax(tmp_path, 'name = "x"\nqhome = [0, 1\n\n[[link]]\ntype = "R"\n') == (
        "Unclosed array at line 2: ',' or ']' missing after its last value (tomllib noticed at line 4, column 1)")
    # a missing comma between the rows of a multi-line array, with a comment line in between
    text = 'name = "x"\nbase = [\n  [1, 0, 0, 0],\n  [0, 1, 0, 0]  # row 2\n  # row 3:\n  [0, 0, 1, 0],\n]\n'
    assert _syntax(tmp_path, text).startswith("Unclosed array at line 4: ")
    assert _syntax(tmp_path, 'name = "x"\r\nqhome = [0, 1\r\n[[link]]\r\n').startswith("Unclosed array at line 2: ")
    assert _syntax(tmp_path, 'name = "x"\nqhome = [0, 1\n') == (
        "Unclosed array at line 2: ',' or ']' missing after its last value (tomllib noticed at the end of the document)")


def test_syntax_errors_tomllib_places_right_keep_its_line(tmp_path):
    assert _syntax(tmp_path, 'name = "x"\nqhome = [0 1]\n') == "Unclosed array (at line 2, column 12)"
    assert _syntax(tmp_path, 'name = "x"\nqhome =\n[[link]]\ntype = "R"\n') == "Invalid value (at line 2, column 8)"
    assert _syntax(tmp_path, '[[link]]\ntype = "R"\ntype = "P"\n') == "Cannot overwrite a value (at line 3, column 11)"
    assert _syntax(tmp_path, '[[link]\ntype = "R"\n') == (
        "Expected ']]' at the end of an array declaration (at line 1, column 7)")
    # a comment line holding a triple quote might end a multi-line string: tomllib's position is kept
    assert _syntax(tmp_path, 'q = ["""a\n# b"""\n[[link]]\n') == "Unclosed array (at line 3, column 1)"


def test_a_file_that_is_not_utf8_is_reported_as_such(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_bytes(b'name = "\xff"\n')
    with pytest.raises(RobotFileError, match=re.escape(f"{path}: not valid TOML: not UTF-8 text (byte 8: ")):
        load_robot(path)


# 8. qlim, like ctrlrange, needs lower < upper
def test_equal_joint_limits_are_refused_as_a_fixed_joint(tmp_path):
    assert _robot_error(tmp_path, '[[link]]\ntype = "R"\nqlim = [1, 1]\n') == (
        "link[1].qlim: lower must be < upper, got [1, 1] (equal limits would make a fixed joint; "
        "every [[link]] is a moving joint)")
    assert _robot_error(tmp_path, '[[link]]\ntype = "R"\nqlim = [1, 0]\n') == "link[1].qlim: lower must be < upper, got [1, 0]"
