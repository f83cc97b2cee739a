"""mjmanip.util.checks: every helper's accepted values and canonical forms, every refusal with its
message (which parameter, what was wrong, what is allowed), and the ``error=`` class."""
from __future__ import annotations

import math
import re
from fractions import Fraction

import numpy as np
import pytest

from mjmanip.util.checks import choice, fail, flag, known_keys, matrices, number, resolution, vector


class FileError(ValueError):
    """Stands for a caller's own error class (the robot-file readers pass RobotFileError)."""


def refused(fn, *args, raises: type[Exception] = ValueError, **kwargs) -> str:
    """The message of the error ``fn(*args, **kwargs)`` raises (exactly of class ``raises``)."""
    with pytest.raises(Exception) as exc:
        fn(*args, **kwargs)
    assert type(exc.value) is raises, (type(exc.value), str(exc.value))
    return str(exc.value)


# --------------------------------------------------------------------------------------------
# fail
# --------------------------------------------------------------------------------------------
def test_fail_builds_the_message_and_does_not_raise():
    e = fail("Camera(c)", "roll", "a finite angle", math.inf)
    assert type(e) is ValueError and str(e) == "Camera(c): roll must be a finite angle, got inf"
    assert str(fail("", "x", "> 0", -1)) == "x must be > 0, got -1"
    assert str(fail("arm.toml: link[1].mass", "", ">= 0", -1)) == "arm.toml: link[1].mass: must be >= 0, got -1"
    assert str(fail("W", "x", "set", show=False)) == "W: x must be set"
    assert type(fail("W", "x", "set", error=FileError)) is FileError


def test_fail_shows_values_plainly_and_briefly():
    assert str(fail("", "x", "ok", np.float64(1.5))) == "x must be ok, got 1.5"  # not np.float64(1.5)
    assert str(fail("", "x", "ok", np.array([1.0, 2.0]))) == "x must be ok, got [1.0, 2.0]"
    assert str(fail("", "x", "ok", "s")) == "x must be ok, got 's'"
    long = str(fail("", "x", "ok", list(range(100))))
    assert long.endswith("...") and len(long) < 160


# --------------------------------------------------------------------------------------------
# number
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("value, kwargs, expected", [
    (1, {}, 1.0),
    (np.float64(2.5), {}, 2.5),
    (np.int32(3), {}, 3.0),
    (Fraction(1, 4), {}, 0.25),
    (-7.0, {}, -7.0),
    (0.5, dict(positive=True), 0.5),
    (0, dict(nonneg=True), 0.0),
    (2, dict(minimum=2, maximum=3), 2.0),
    (0.999, dict(nonneg=True, below=1), 0.999),
    (1, dict(positive=True, maximum=1), 1.0),
    (math.inf, dict(finite=False), math.inf),
    (-math.inf, dict(finite=False), -math.inf),
    (5, dict(integer=True), 5),
    (np.int64(5), dict(integer=True, minimum=1), 5),
    (640.0, dict(whole=True), 640),
    (8, dict(whole=True, minimum=8), 8),
    (None, dict(allow=(None,)), None),
    ("fit", dict(allow=("fit",), positive=True), "fit"),
    (3, dict(allow=(None,), integer=True), 3),
])
def test_number_accepts_and_returns_the_canonical_form(value, kwargs, expected):
    out = number(value, "x", **kwargs)
    assert out == expected and type(out) is type(expected)


@pytest.mark.parametrize("value, kwargs, message", [
    # not a number at all
    ("1.5", {}, "x must be a finite number, got '1.5'"),
    (None, {}, "x must be a finite number, got None"),
    (True, {}, "x must be a finite number, got True"),
    (np.bool_(False), {}, "x must be a finite number, got False"),
    (1 + 2j, {}, "x must be a finite number, got (1+2j)"),
    (np.array(1.0), {}, "x must be a finite number, got 1.0"),
    ([1.0], {}, "x must be a finite number, got [1.0]"),
    # not finite
    (math.nan, {}, "x must be a finite number, got nan"),
    (math.inf, {}, "x must be a finite number, got inf"),
    (math.nan, dict(finite=False, positive=True), "x must be a positive number, got nan"),
    # out of range
    (0, dict(positive=True), "x must be a positive finite number, got 0"),
    (-1e-9, dict(nonneg=True), "x must be a non-negative finite number, got -1e-09"),
    (1, dict(minimum=2), "x must be a finite number >= 2, got 1"),
    (4, dict(maximum=3), "x must be a finite number <= 3, got 4"),
    (3, dict(below=3), "x must be a finite number < 3, got 3"),
    (1.5, dict(positive=True, maximum=1), "x must be a finite number in (0, 1], got 1.5"),
    (1, dict(nonneg=True, below=1), "x must be a finite number in [0, 1), got 1"),
    (math.inf, dict(positive=True), "x must be a positive finite number, got inf"),
    # integers
    (1.0, dict(integer=True), "x must be an integer, got 1.0"),
    (0, dict(integer=True, positive=True), "x must be a positive integer, got 0"),
    (-1, dict(integer=True, nonneg=True), "x must be a non-negative integer, got -1"),
    (1, dict(integer=True, minimum=2), "x must be an integer >= 2, got 1"),
    (True, dict(integer=True), "x must be an integer, got True"),
    (6.5, dict(whole=True), "x must be an integer, got 6.5"),
    (math.inf, dict(whole=True), "x must be an integer, got inf"),
    (7.0, dict(whole=True, minimum=8), "x must be an integer >= 8, got 7.0"),
    # what is allowed besides numbers, and the caller's own description
    ("auto", dict(allow=(None,), integer=True, minimum=1), "x must be None or an integer >= 1, got 'auto'"),
    ("fat", dict(allow=("fit",), positive=True), "x must be 'fit' or a positive finite number, got 'fat'"),
    (0.0, dict(positive=True, what="a positive length in m"), "x must be a positive length in m, got 0.0"),
    ("a", dict(what="a finite angle in radians"), "x must be a finite angle in radians, got 'a'"),
])
def test_number_refusals_say_what_is_allowed(value, kwargs, message):
    assert refused(number, value, "x", **kwargs) == message


def test_number_names_where_and_lets_the_field_path_stand_for_the_name():
    assert refused(number, -1, "mass", where="Link(j1)", nonneg=True) == \
        "Link(j1): mass must be a non-negative finite number, got -1"
    assert refused(number, "ninety", "", where="arm.toml: link[2].alpha", finite=False) == \
        "arm.toml: link[2].alpha: must be a number, got 'ninety'"


def test_number_error_classes():
    """``error`` for every refusal; ``type_error`` (when given) only for a value that is no number."""
    assert refused(number, "x", "d", error=FileError, raises=FileError) == "d must be a finite number, got 'x'"
    refused(number, math.nan, "d", error=FileError, raises=FileError)
    refused(number, 0, "d", positive=True, error=FileError, raises=FileError)
    assert refused(number, "x", "d", type_error=TypeError, raises=TypeError) == "d must be a finite number, got 'x'"
    refused(number, 1.5, "n", integer=True, type_error=TypeError, raises=TypeError)
    refused(number, math.nan, "d", type_error=TypeError)  # a number, just not finite: ValueError
    refused(number, -1, "d", positive=True, type_error=TypeError)


# --------------------------------------------------------------------------------------------
# vector
# --------------------------------------------------------------------------------------------
def test_vector_accepts_each_shape_spec():
    out = vector([1, 2, 3], "p", 3)
    assert out.dtype == float and out.shape == (3,) and out.tolist() == [1.0, 2.0, 3.0]
    assert vector(np.eye(4), "T", (4, 4)).shape == (4, 4)
    assert vector(2, "g", ()).shape == ()
    assert vector([5.0], "y", None).shape == (1,) and vector(range(7), "y", None).shape == (7,)
    assert vector([1], "n", np.int64(1)).shape == (1,)  # a numpy int is a length too
    alts = [(), (1,), 3]
    assert [vector(v, "t", alts).shape for v in (1.0, [1.0], [1, 2, 3])] == [(), (1,), (3,)]
    assert vector(np.ones(6), "W", [(6,), (6, 6)]).shape == (6,)
    assert vector(np.ones((6, 6)), "W", [(6,), (6, 6)]).shape == (6, 6)


def test_vector_returns_a_fresh_array_optionally_read_only():
    src = np.array([1.0, 2.0])
    out = vector(src, "v", 2)
    out[0] = 9.0
    assert src[0] == 1.0 and out.flags.writeable
    ro = vector(src, "v", 2, readonly=True)
    with pytest.raises(ValueError, match="read-only"):
        ro[0] = 0.0


def test_vector_signs_and_infinities():
    assert vector([1, 2], "k", 2, positive=True).tolist() == [1.0, 2.0]
    assert vector([0, 2], "k", 2, nonneg=True).tolist() == [0.0, 2.0]
    assert vector([math.inf, 1], "v_max", None, positive=True, finite=False)[0] == math.inf
    assert refused(vector, [0, 2], "k", 2, positive=True) == "k must be 2 finite numbers, each > 0, got [0, 2]"
    assert refused(vector, [-1, 2], "k", 2, nonneg=True) == "k must be 2 finite numbers, each >= 0, got [-1, 2]"
    assert refused(vector, [math.nan, 1], "v_max", None, positive=True, finite=False) == \
        "v_max must be one or more numbers, each > 0, got [nan, 1]"
    assert refused(vector, [-math.inf], "v_max", None, positive=True, finite=False).startswith("v_max must be")


@pytest.mark.parametrize("value, shape, kwargs, message", [
    # not numbers
    ("abc", 3, {}, "p must be 3 finite numbers, got 'abc'"),
    ([[1, 2], [3]], 2, {}, "p must be 2 finite numbers, got [[1, 2], [3]]"),
    (None, (4, 4), {}, "p must have shape (4, 4), got shape ()"),
    ({"a": 1}, 2, dict(what="2 finite image coordinates"), "p must be 2 finite image coordinates, got {'a': 1}"),
    # wrong shape
    ([1, 2], 3, {}, "p must have shape (3,), got shape (2,)"),
    (np.eye(3), (4, 4), {}, "p must have shape (4, 4), got shape (3, 3)"),
    ([], None, {}, "p must have shape (m,) with m >= 1, got shape (0,)"),
    (np.ones((2, 2)), [(), None], {}, "p must have shape () or (m,) with m >= 1, got shape (2, 2)"),
    ([1, 2], 3, dict(what="3 coordinates in m"), "p must have shape (3,) (3 coordinates in m), got shape (2,)"),
    (np.ones(5), [(6,), (6, 6)], {}, "p must have shape (6,) or (6, 6), got shape (5,)"),
    # not finite
    ([0, math.nan], 2, {}, "p must be finite (no NaN or inf), got [0, nan]"),
    ([0, math.inf, 0], 3, dict(what="3 coordinates in m"), "p must be finite (3 coordinates in m), got [0, inf, 0]"),
    # the caller's description
    ([1, -1], None, dict(positive=True, what="a positive number or one per joint"),
     "p must be a positive number or one per joint, got [1, -1]"),
])
def test_vector_refusals_say_which_part_failed(value, shape, kwargs, message):
    assert refused(vector, value, "p", shape, **kwargs) == message


def test_vector_generated_descriptions():
    assert refused(vector, "x", "p", [(), 3]) == "p must be a finite number or 3 finite numbers, got 'x'"
    assert refused(vector, "x", "p", (2, 2), finite=False) == "p must be an array of shape (2, 2) of numbers, got 'x'"
    assert refused(vector, "x", "p", None) == "p must be one or more finite numbers, got 'x'"


def test_vector_where_and_error_classes():
    assert refused(vector, [1], "com", 3, where="Link(j1)") == "Link(j1): com must have shape (3,), got shape (1,)"
    refused(vector, [1], "com", 3, error=FileError, raises=FileError)
    refused(vector, [math.nan] * 3, "com", 3, error=FileError, raises=FileError)
    refused(vector, [-1.0], "k", 1, positive=True, error=FileError, raises=FileError)
    refused(vector, "abc", "com", 3, type_error=TypeError, raises=TypeError)  # not numbers at all
    refused(vector, [1], "com", 3, type_error=TypeError)  # numbers, wrong shape: ValueError


# --------------------------------------------------------------------------------------------
# matrices
# --------------------------------------------------------------------------------------------
def test_matrices_accepts_stacks_without_copying():
    J = np.zeros((5, 3, 4))
    assert matrices(J, "J") is J
    out = matrices([[1, 2]], "J")
    assert out.dtype == float and out.shape == (1, 2)
    assert matrices(np.eye(3), "M", square=True).shape == (3, 3)


@pytest.mark.parametrize("value, square, message", [
    ("abc", False, "J must be a numeric array of shape (..., m, n), got 'abc'"),
    ([1.0, 2.0], False, "J must have shape (..., m, n) with m, n >= 1, got shape (2,)"),
    (np.zeros((3, 0)), False, "J must have shape (..., m, n) with m, n >= 1, got shape (3, 0)"),
    (np.zeros((2, 3)), True, "J must be square (..., n, n), got shape (2, 3)"),
    ([[1.0, math.nan]], False, "J must be finite everywhere (no NaN or inf)"),
])
def test_matrices_refusals(value, square, message):
    assert refused(matrices, value, "J", square=square) == message


def test_matrices_where_and_error():
    msg = refused(matrices, [1.0], "J", where="IndexEvaluator", error=FileError, raises=FileError)
    assert msg.startswith("IndexEvaluator: J must have shape")


# --------------------------------------------------------------------------------------------
# choice, flag
# --------------------------------------------------------------------------------------------
def test_choice():
    assert choice("closed-form", "measurement", ("rendered", "closed-form")) == "closed-form"
    assert choice(None, "render_mode", (None, "human")) is None
    assert choice("Deg", "", ("rad", "deg"), where="f: angles", ignore_case=True) == "deg"
    assert refused(choice, "film", "measurement", ("rendered", "closed-form"), where="ServoConfig") == \
        "ServoConfig: measurement must be one of 'rendered', 'closed-form', got 'film'"
    msg = refused(choice, "grad", "", ("rad", "deg"), where="f: angles", ignore_case=True, error=FileError,
                  raises=FileError)
    assert msg == "f: angles: must be one of 'rad', 'deg', got 'grad'"
    assert refused(choice, "Rendered", "measurement", ("rendered",)) == \
        "measurement must be one of 'rendered', got 'Rendered'"  # case counts
    assert refused(choice, 1, "", ("r",), where="t", ignore_case=True) == "t: must be one of 'r', got 1"
    assert refused(choice, np.array(["a", "b"]), "x", ("a",)).startswith("x must be one of 'a', got")
    assert refused(choice, [1], "x", ("a",)) == "x must be one of 'a', got [1]"


def test_flag():
    assert flag(True, "x") is True and flag(np.False_, "x") is False
    assert refused(flag, 1, "", where="arm.toml: link[1].flip") == \
        "arm.toml: link[1].flip: must be true or false, got 1"
    assert refused(flag, "true", "roi") == "roi must be true or false, got 'true'"
    refused(flag, None, "roi", error=FileError, raises=FileError)


# --------------------------------------------------------------------------------------------
# resolution
# --------------------------------------------------------------------------------------------
def test_resolution_accepts_pixel_counts():
    for value in ((640, 480), [640.0, 480], np.array([640, 480]), (np.int64(640), np.float64(480.0))):
        out = resolution(value)
        assert out == (640, 480) and all(type(v) is int for v in out)


@pytest.mark.parametrize("value", [(0, 480), (640, -1), (640.5, 480), (640,), (640, 480, 3), 5, None, "ab",
                                   (True, 480), ("640", 480), (math.nan, 480), (math.inf, 480)])
def test_resolution_refusals(value):
    msg = refused(resolution, value, where="Camera(c)")
    assert msg.startswith("Camera(c): resolution must be two positive integers (width, height) in pixels, got ")


def test_resolution_name_and_error():
    assert refused(resolution, (0, 0), "size", error=FileError, raises=FileError) == \
        "size must be two positive integers (width, height) in pixels, got (0, 0)"


# --------------------------------------------------------------------------------------------
# known_keys
# --------------------------------------------------------------------------------------------
def test_known_keys():
    known_keys({"a": 1}, ("a", "b"), where="t")
    known_keys({}, (), where="t")
    assert refused(known_keys, {"a": 1, "zz": 2}, ("a", "b"), where="arm.toml: ") == \
        "arm.toml: zz: unknown field; known fields: a, b"
    assert refused(known_keys, {"zz": 2}, ("a",), where="arm.toml: link[1].") == \
        "arm.toml: link[1].zz: unknown field; known fields: a"
    assert refused(known_keys, {"zz": 2}, ("a",), where="t.toml: design", error=FileError, raises=FileError) == \
        "t.toml: design.zz: unknown field; known fields: a"


def test_every_message_names_the_parameter():
    """The rule of the module: whatever fails, the message starts with where and the name."""
    cases = [(number, ("v", "speed")), (vector, ("v", "speed", 3)), (matrices, ("v", "speed")),
             (choice, ("v", "speed", ("a",))), (flag, ("v", "speed")), (resolution, ("v", "speed"))]
    for fn, args in cases:
        assert re.match(r"Robot\(r\): speed must ", refused(fn, *args, where="Robot(r)")), fn.__name__
