"""Breaking points by bisection (:mod:`mjmanip.servobench.breaking`)."""
from __future__ import annotations

import pytest

from mjmanip.servobench.breaking import bisect, breaking_point, value_at
from mjmanip.servobench.scenarios import LEVEL_VALUES, scenario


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
