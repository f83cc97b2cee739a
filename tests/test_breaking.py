"""Breaking points by bisection (:mod:`mjmanip.servobench.breaking`)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mjmanip.servobench.breaking import bisect, breaking_point, value_at
from mjmanip.servobench.scenarios import LEVEL_VALUES, scenario

ROOT = Path(__file__).resolve().parents[1]


def test_value_at_maps_the_magnitude_onto_the_family():
    assert value_at("camera_pose", 1.0) == LEVEL_VALUES["camera_pose"][-1]
    assert value_at("pixel_noise", 0.4) == pytest.approx(2.0)
    assert value_at("latency", 0.6) == 2 and value_at("frame_rate", 0.0) == 22.0 and value_at("frame_rate", 1.0) == 5.0
    assert scenario("pixel_noise", "x", 0, value=1.25).env_kwargs == {"pixel_noise_px": 1.25}
    with pytest.raises(ValueError):
        value_at("nope", 1.0)


@pytest.mark.parametrize("step", [0.1, 0.37, 1.9, 3.99])
def test_bisection_brackets_a_step_within_its_resolution(step):
    calls = []

    def rate(m):
        calls.append(m)
        return 1.0 if m < step else 0.0

    m, lo, hi, _ = bisect(rate, 4.0, iterations=8)
    assert lo <= step <= hi and hi - lo == pytest.approx(4.0 / 2**8) and abs(m - step) <= 4.0 / 2**9
    assert len(calls) == 2 + 8  # the two ends, then one evaluation per halving


def test_bisection_reports_no_breaking_point_and_an_immediate_one():
    assert bisect(lambda m: 1.0, 2.0)[0] is None
    assert bisect(lambda m: 0.0, 2.0)[0] == 0.0


def test_a_real_breaking_point_of_the_estimated_calibration():
    b = breaking_point("estimated-calibration", "theta1", goals=1, m_max=1.0, iterations=1, time_limit_s=3.0)
    assert b.rates[0.0] == 1.0 and b.rates[1.0] == 0.0  # nominal holds; 45° of roll after calibrating does not
    assert b.m is not None and b.lo <= b.m <= b.hi <= 1.0


def test_the_searches_end_where_the_family_does():
    from mjmanip.servobench.breaking import DEFAULT_M_MAX, physical_end

    assert value_at("dropped_frames", physical_end("dropped_frames")) == pytest.approx(1.0)  # every frame lost
    assert value_at("dropped_frames", 3.0) == 1.0  # never past a probability of one
    assert value_at("frame_rate", physical_end("frame_rate")) == pytest.approx(1.25)  # inside the 1 s lost stop
    assert physical_end("pixel_noise") == DEFAULT_M_MAX and value_at("pixel_noise", DEFAULT_M_MAX) == 20.0
    with pytest.raises(ValueError, match="family must be one of"):
        physical_end("gravity")


def test_the_table_says_what_each_search_found():
    from mjmanip.benchmarks.breaking_points import table_markdown

    recs = [{"controller": "a", "family": "pixel_noise", "m": 0.5, "lo": 0.25, "hi": 0.75, "value": 2.5,
             "m_end": 4.0, "value_at_end": 20.0},
            {"controller": "a", "family": "camera_pose", "m": None, "lo": 4.0, "hi": 4.0, "value": None,
             "m_end": 4.0, "value_at_end": [0.4, 40.0]},
            {"controller": "b", "family": "pixel_noise", "m": 0.0, "lo": 0.0, "hi": 0.0, "value": 0.0,
             "m_end": 4.0, "value_at_end": 20.0},
            {"controller": "b", "family": "camera_pose", "failed": "worker died"}]
    text = table_markdown(recs, ["pixel_noise", "camera_pose"], ["a", "b"], "test")
    assert "| `a` | 2.5 (m = 0.50) | holds to the end (40.0 cm, 40.0°) |" in text
    assert "| `b` | fails at nominal | failed (worker died) |" in text


def _bench(*args):
    """``mjmanip bench breaking-points`` from the repository root (``tests.custom_controller``
    importable from the working directory, as for the servo suite's module controllers)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-c", "from mjmanip.cli import main; raise SystemExit(main())", "bench",
                           "breaking-points", "--no-progress", *args], capture_output=True, text=True, cwd=ROOT,
                          env=env)


def test_the_command_writes_the_table_and_resumes_a_finished_run(tmp_path):
    from mjmanip.util.jsonio import read_json

    out = tmp_path / "bp"
    # zero volts lose the marker within a second or two: each search is its two ends, one goal each
    first = _bench("--controllers", "tests.custom_controller:make", "--families", "pixel_noise,latency", "--goals", "1",
                   "--iterations", "1", "--workers", "1", "--out", str(out))
    assert first.returncode == 0, first.stderr
    doc = read_json(out / "breaking.json")
    assert [(r["controller"], r["family"], r["m"]) for r in doc["records"]] == [
        ("tests.custom_controller:make", "pixel_noise", 0.0), ("tests.custom_controller:make", "latency", 0.0)]
    assert (out / "breaking.png").stat().st_size > 0 and "fails at nominal" in (out / "breaking.md").read_text()
    again = _bench("--resume", str(out))  # every search finished: nothing runs again
    assert again.returncode == 0, again.stderr
    assert read_json(out / "breaking.json")["records"] == doc["records"]
    changed = _bench("--resume", str(out), "--goals", "2")
    assert changed.returncode == 2 and "started with other options" in changed.stderr


def test_an_episode_whose_cameras_see_no_goal_has_no_task():
    """A magnitude past the workspace (a 21-fold focal length: no configuration near home puts the
    marker in both images) is an episode without a task, recorded as such — not a crash of the run."""
    from mjmanip.servobench.runner import Episode, run_episode

    r = run_episode(Episode("calibrated-oracle", "focal_length", "x", 0, "closed-form", 5.0, value=20.0))
    assert r["stop"] == "no_goal_in_view" and not r["success"] and "could not sample a goal" in r["error"]


def test_the_table_tells_a_lost_workspace_from_a_broken_controller():
    from mjmanip.benchmarks.breaking_points import table_markdown

    rec = {"controller": "a", "family": "focal_length", "m": 3.75, "lo": 3.5, "hi": 4.0, "value": 0.5625,
           "m_end": 4.0, "value_at_end": 0.6, "value_at_hi": 0.6, "goals": 2, "no_task": [[3.5, 0], [4.0, 2]]}
    assert "holds until the cameras lose the workspace (60.0 %)" in table_markdown([rec], ["focal_length"], ["a"], "")
    rec["no_task"] = [[3.5, 0], [4.0, 1]]  # one episode of two still had a task there: the controller broke
    assert "56.2 % (m = 3.75)" in table_markdown([rec], ["focal_length"], ["a"], "")


def test_latency_is_quoted_in_whole_frames():
    from mjmanip.benchmarks.breaking_points import table_markdown

    rec = {"controller": "a", "family": "latency", "m": 0.625, "lo": 0.5, "hi": 0.75, "value": 2, "m_end": 4.0,
           "value_at_end": 16, "value_at_hi": 3, "goals": 5, "no_task": []}
    assert "| `a` | 3 frames (2 hold) |" in table_markdown([rec], ["latency"], ["a"], "")
