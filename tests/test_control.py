"""The visual-servo controller (mjmanip.control) and the closed loop of the thesis' experiments
(mjmanip.servo)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mjmanip.control import (SAMPLINGS, THESIS_GAINS, FramePredictor, Gains, ObserverPID, SampledServo,
                             expm, make_sampling, rotation_assumed, thesis_law, velocity_field)
from mjmanip.model.crs_a465 import Q_HOME, VOLT_TO_TORQUE, position_jacobian
from mjmanip.kinematics.site import SiteKinematics
from mjmanip.model.robots import crs_a465
from mjmanip.control.servo_spec import make_servo
from mjmanip.servo.experiments import ServoConfig, run_servo, thesis_plant
from mjmanip.servo.stability import linearised_stability

Y0 = np.array([1226.0, 513.0, 513.0])
YF = np.array([1850.0, 100.0, 200.0])
KIN = SiteKinematics(crs_a465())  # the law's own model of the CRS A465


def crs_jacobian(q):
    return KIN.position_jacobian(q)


def make(**kw) -> ObserverPID:
    c = thesis_law(KIN, **kw)  # the CRS A465's motor constants, R_θ' with θ'1 = 0
    c.reset(Y0, YF)
    return c


# --------------------------------------------------------------------------------------------
# gains, helpers
# --------------------------------------------------------------------------------------------
def test_default_gains_are_tables_4_6_and_4_8():
    g = THESIS_GAINS
    assert g.lambda_y == g.lambda_z == (30.0,) * 3
    assert g.k_gamma == (0.1,) * 3 and g.k_p == (0.025,) * 3 and g.k_beta == (5.2,) * 3
    assert (g.k_d, g.k, g.k0, g.k1, g.eps) == (500.0, 0.1, 0.1, 2.0, 0.1)
    assert Gains(k_p=(1, 2, 3)).k_p == (1.0, 2.0, 3.0)
    assert THESIS_GAINS.scaled(k_p=2).k_p == (0.05,) * 3


@pytest.mark.parametrize("kw, name", [({"k_d": -1}, "k_d"), ({"k_p": (1, -2)}, "k_p"), ({"k_p": ()}, "k_p"),
                                      ({"eps": math.nan}, "eps"), ({"lambda_y": 0}, "lambda_y")])
def test_bad_gains_name_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        Gains(**kw)


def test_gains_fit_a_law_of_any_size():
    """A scalar gain is a uniform diagonal of any size; distinct entries must match the size."""
    assert np.array_equal(THESIS_GAINS.diagonal("lambda_y", 6), np.full(6, 30.0))
    g = Gains(k_p=(1.0, 2.0))
    assert np.array_equal(g.diagonal("k_p", 2), [1.0, 2.0])
    with pytest.raises(ValueError, match="k_p has 2 different diagonal entries"):
        g.diagonal("k_p", 3)


def test_expm_matches_eigendecomposition():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(6, 6))
    A = A + A.T
    w, V = np.linalg.eigh(A)
    assert np.allclose(expm(A), V @ np.diag(np.exp(w)) @ V.T, rtol=1e-11, atol=1e-11)


def test_law_jacobian_is_the_thesis_closed_form():
    """The law's J(q) (MuJoCo's mj_jacSite on its own model) is [V D.2]."""
    rng = np.random.default_rng(2)
    for q in rng.uniform(-3, 3, size=(20, 3)):
        assert np.allclose(crs_jacobian(q), position_jacobian(q), atol=1e-14)


def test_thesis_law_takes_the_motor_constants_from_the_robot():
    c = thesis_law(crs_a465())
    assert np.allclose(c.volt_to_torque, VOLT_TO_TORQUE) and np.allclose(c.v_max, 70.0)
    assert np.allclose(c.image_map, rotation_assumed(0.0))


def test_rotation_assumed_is_orthogonal_and_thesis_3_2():
    R = rotation_assumed(0.3)
    assert np.allclose(R @ R.T, np.eye(3))
    assert np.allclose(rotation_assumed(0.0), [[-1, 0, 0], [0, 0, -1], [0, -1, 0]])


# --------------------------------------------------------------------------------------------
# trajectory generator [V 3.3]
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("step", [1e-3, 0.05, 2.0])
def test_velocity_field_closed_form_with_y_held(step):
    """With y held, y_d relaxes to y_f − (k0/k1) ỹ/(‖ỹ‖+ε) at rate k1, whatever the call spacing
    (the states are integrated exactly)."""
    c = make()
    g = THESIS_GAINS
    e = Y0 - YF
    target = YF - g.k0 / g.k1 * e / (np.linalg.norm(e) + g.eps)
    t = 0.0
    while t < 2.0 - 1e-12:
        t = min(2.0, t + step)
        c(t, Y0, Q_HOME)
    expected = target + (Y0 - target) * math.exp(-g.k1 * 2.0)
    assert np.allclose(c.y_d, expected, atol=1e-6)
    assert np.allclose(c.yd_dot, velocity_field(Y0, c.y_d, YF))


def test_velocity_field_with_perfect_tracking_is_a_straight_line():
    """y = y_d: the field points at y_f, so y_d moves on the segment y0 → y_f [V Fig. 4.10]."""
    y = Y0.copy()
    d0 = (YF - Y0) / np.linalg.norm(YF - Y0)
    h = 1e-3
    norms = []
    for _ in range(5000):
        k1 = velocity_field(y, y, YF)
        k2 = velocity_field(y + h / 2 * k1, y + h / 2 * k1, YF)
        k3 = velocity_field(y + h / 2 * k2, y + h / 2 * k2, YF)
        k4 = velocity_field(y + h * k3, y + h * k3, YF)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        off = (y - Y0) - ((y - Y0) @ d0) * d0
        assert np.linalg.norm(off) < 1e-9
        norms.append(np.linalg.norm(y - YF))
    assert np.all(np.diff(norms) < 0) and norms[-1] < np.linalg.norm(Y0 - YF) * math.exp(-2.0 * 5.0)  # faster than k1


# --------------------------------------------------------------------------------------------
# observer [V 3.5–3.10]
# --------------------------------------------------------------------------------------------
def test_observer_estimate_converges_to_a_known_signal():
    """ŷ → y and s0 → Λy Δy + Kγ σ + Δẏ [V 3.18] for a smooth known y(t) (q fixed; goal at the
    centre, so that the observer's forcing Δẏ + Λy (ŷ − y_d) stays of the order of the signal)."""
    c = ObserverPID(crs_jacobian)
    c.reset(Y0, Y0)
    amp, w = np.array([40.0, 25.0, 30.0]), 2.0
    dt = 1e-3
    zs, diff, size = [], [], []
    for k in range(1, 4001):
        t = k * dt
        y = Y0 + amp * np.sin(w * t)
        ydot = amp * w * np.cos(w * t)
        c(t, y, Q_HOME)
        if t > 1.0:
            zs.append(np.abs(c.z).max())
            s0_318 = 30.0 * (y - c.y_d) + 0.1 * c.sigma + (ydot - c.yd_dot)
            diff.append(np.abs(c.s0 - s0_318).max())
            size.append(np.abs(s0_318).max())
    assert max(zs) < 0.3  # px, for a 40 px, 2 rad/s signal
    assert np.abs(c.y_hat - y).max() < 0.05
    assert max(diff) < 0.01 * max(size)


def test_output_torque_reading_is_volts_over_16_95():
    a, b = make(output="torque"), make(output="volts")
    y = Y0 + np.array([3.0, -2.0, 1.0])
    for t in (0.001, 0.002, 0.003):
        va, vb = a(t, y, Q_HOME), b(t, y, Q_HOME)
    assert np.allclose(va * VOLT_TO_TORQUE, vb)
    assert np.allclose(a.tau, b.tau)
    assert np.allclose(a.tau, -0.025 * crs_jacobian(Q_HOME).T @ rotation_assumed(0.0).T @ a.s0)


def test_output_is_saturated():
    c = make(output="volts")
    v = c(0.01, Y0 + 500.0, Q_HOME)
    assert np.all(np.abs(v) <= 70.0) and np.any(np.abs(c.v_unsat) > 70.0)


def test_boundary_layer_and_state_round_trip():
    c = make(boundary_layer=5.0)
    for t in np.arange(1, 50) * 1e-3:
        c(t, Y0 + 10 * t, Q_HOME)
    st = c.get_state()
    d = make(boundary_layer=5.0)
    d.set_state(st)
    d._t = c.time
    assert np.allclose(d(c.time + 1e-3, Y0, Q_HOME), c(c.time + 1e-3, Y0, Q_HOME))


@pytest.mark.parametrize("args, name", [
    ((0.001, [1.0, 2.0], Q_HOME), "y"),
    ((0.001, [np.nan, 2.0, 3.0], Q_HOME), "y"),
    ((0.001, Y0, [0.0, 1.0]), "q"),
    ((0.001, Y0, [0.0, np.inf, 1.0]), "q"),
    ((-1.0, Y0, Q_HOME), "t"),
])
def test_bad_call_inputs_raise_value_error_naming_the_parameter(args, name):
    c = make()
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        c(*args)


def test_bad_constructor_and_reset_inputs():
    with pytest.raises(ValueError, match="output"):
        ObserverPID(crs_jacobian, output="amps")
    with pytest.raises(ValueError, match="jacobian"):
        ObserverPID(None)
    c = ObserverPID(crs_jacobian)
    with pytest.raises(ValueError, match="y_goal"):
        c.reset(Y0, [1.0, 2.0])
    with pytest.raises(RuntimeError, match="reset"):
        c(0.0, Y0, Q_HOME)
    with pytest.raises(ValueError, match="sampling"):
        make_sampling("fastest")
    with pytest.raises(ValueError, match="sampling"):
        ServoConfig(sampling="fastest")
    with pytest.raises(ValueError, match="ServoConfig: measurement must be one of 'rendered', 'closed-form', got 'fast'"):
        ServoConfig(measurement="fast")
    with pytest.raises(ValueError, match="unknown sampling field"):
        make_sampling("multirate", camera_rate=22)


# --------------------------------------------------------------------------------------------
# sampling and the predictor
# --------------------------------------------------------------------------------------------
def test_thesis_sampling_schedule():
    servo = SampledServo(ObserverPID(crs_jacobian), "thesis", 1e-3)
    servo.reset(Y0, YF, Q_HOME)
    frames, ticks = [], []
    for k in range(1, 1001):
        t = k * 1e-3
        due = servo.frame_due(t)
        before = servo.updates
        servo.step(t, Q_HOME, (Y0, True) if due else None)
        if due:
            frames.append(k)
        if servo.updates > before:
            ticks.append(k)
    assert frames == list(range(45, 1001, 45))
    assert ticks == list(range(50, 1001, 50))
    assert set(SAMPLINGS) == {"continuous", "thesis", "multirate"}


def test_predictor_learns_the_image_jacobian_uncalibrated():
    """A linear 'camera' y = M x: Broyden from M̂ = 0 predicts exactly along the motion, and with
    motion in all directions M̂ → M."""
    M = np.array([[-1900.0, 30.0, 5.0], [10.0, 40.0, -1950.0], [0.0, -2300.0, 20.0]])
    pred = FramePredictor(lambda q: q, min_step=0.0)  # the tool point is q itself
    q = np.zeros(3)
    pred.reset(q, M @ q)
    rng = np.random.default_rng(3)
    vel = rng.normal(size=3) * 0.05
    errs = []
    for k in range(1, 4001):
        if k % 50 == 0:
            vel = rng.normal(size=3) * 0.05
        q = q + vel * 1e-3
        pred.propagate(q)
        errs.append(np.abs(pred.predict() - M @ q).max())
        if k % 45 == 0:
            pred.correct(M @ q, np.ones(3, bool))
    assert np.allclose(pred.M, M, rtol=1e-6, atol=1e-3)
    assert max(errs[2000:]) < 1e-4


def test_invisible_frames_are_held_and_counted():
    servo = SampledServo(ObserverPID(crs_jacobian), "continuous", 1e-3)
    servo.reset(Y0, YF, Q_HOME)
    for k in range(1, 101):
        servo.step(k * 1e-3, Q_HOME, (np.array([np.nan, np.nan, 500.0]), np.array([True, True, True])))
    assert np.allclose(servo.y_held[:2], Y0[:2]) and servo.y_held[2] == 500.0
    assert servo.lost_time == pytest.approx(0.1)


# --------------------------------------------------------------------------------------------
# closed loop (closed-form measurement unless said otherwise)
# --------------------------------------------------------------------------------------------
def test_test_one_continuous_converges():
    s = run_servo(ServoConfig(test="one", sampling="continuous", seconds=12.0)).summary
    assert not s["diverged"] and s["stop_reason"] is None
    assert s["final_error_px"] < 5.0 and s["settling_time_norm_s"] is not None
    # y1's overshoot is docs/control.md's 41 px (its table rounds to 1 px; the thesis reads ≈ 50 px
    # off its Fig. 4.3): the run is deterministic, so a change of the plant or the law moves it
    assert s["overshoot_px"][0] == pytest.approx(41.0, abs=0.5)
    assert max(s["peak_voltage_v"]) < 15.0  # thesis: < 15 V


def test_test_one_multirate_converges():
    s = run_servo(ServoConfig(test="one", sampling="multirate", seconds=12.0)).summary
    assert not s["diverged"]
    assert s["final_error_px"] < 5.0 and max(s["peak_voltage_v"]) < 15.0
    assert s["frames"] == int(12.0 / 0.045) + 1


def test_test_two_continuous_converges_to_a_bounded_residual():
    s = run_servo(ServoConfig(test="two", sampling="continuous", seconds=30.0, log_every=20)).summary
    assert not s["diverged"]
    assert s["final_error_px"] < 15.0
    assert s["theta1_deg"] == pytest.approx(22.5) and s["theta1_assumed_deg"] == 0.0


@pytest.mark.parametrize("output", ["torque", "volts"])
def test_thesis_sampling_is_detected_as_diverged_and_stops_cleanly(output):
    r = run_servo(ServoConfig(test="one", sampling="thesis", output=output, seconds=20.0))
    s = r.summary
    assert s["diverged"] and s["message"].startswith("stopped safely")
    assert s["sim_time_s"] < 5.0 and s["first_saturation_s"] < 1.0
    assert all(np.isfinite(v).all() for v in r.log.values())


def test_marker_out_of_view_stops_safely():
    s = run_servo(ServoConfig(test="one", sampling="continuous", seconds=5.0, blackout=(1, 0.5, 9.0))).summary
    assert s["diverged"] and "camera two" in s["stop_reason"]
    assert s["sim_time_s"] == pytest.approx(1.0, abs=0.01)


@pytest.mark.slow
def test_rendered_roi_measurement_agrees_with_closed_form():
    """2 s of test one with rendered (segmented ROI) measurement: the loop sees the same image points as the
    closed-form projection to well under a pixel, so the runs agree."""
    pytest.importorskip("cv2")
    from mjmanip.vision import gl

    try:
        gl.require_rendering()
    except gl.RenderingUnavailableError as exc:  # pragma: no cover
        pytest.skip(str(exc))
    for sampling, seconds in (("continuous", 1.5), ("multirate", 2.0)):
        cfg = ServoConfig(test="one", sampling=sampling, seconds=seconds)
        rend = run_servo(replace_measurement(cfg, "rendered"))
        closed = run_servo(cfg)
        assert not rend.summary["diverged"], rend.summary.get("message")
        assert rend.summary["roi_fallbacks"] <= 2
        assert np.abs(rend.log["y"] - closed.log["y"]).max() < 0.5
        # ‖ỹ‖ falls from 811 px to below 200 px in 1.5 s (the thesis' "fast first second")
        assert rend.summary["final_error_px"] < 200.0


def replace_measurement(cfg: ServoConfig, measurement: str) -> ServoConfig:
    from dataclasses import replace

    return replace(cfg, measurement=measurement)


def test_linearised_stability_thesis_unstable_multirate_stable():
    th = linearised_stability(ServoConfig(test="one", sampling="thesis"))
    mr = linearised_stability(ServoConfig(test="one", sampling="multirate"))
    # docs/control.md's rho = 51.6 per 450 ms period (rounded to 0.1; finite differences at h = 1e-6
    # move it far less)
    assert th["rho"] == pytest.approx(51.6, abs=0.05) and not th["stable"]
    assert mr["rho"] < 1 and mr["stable"]
    # the period is linearised about an equilibrium: its nominal run stays within a tenth of the
    # finite-difference step h = 1e-6 (round-off grows by up to rho per period in the thesis loop)
    assert th["equilibrium_drift"] < 1e-7 and mr["equilibrium_drift"] < 1e-7


def test_external_control_holds_each_coordinate_from_its_last_sighting():
    from mjmanip.servo.loop import ExternalControl

    ec = ExternalControl(3, 0.05, 0.001)
    ec.reset([10.0, 20.0, np.nan], None, np.zeros(3), t0=1.0)
    np.testing.assert_array_equal(ec.y_held, [10.0, 20.0, 0.0])  # never seen: 0, not NaN
    ec.step(1.05, np.zeros(3), (np.array([11.0, 21.0, 31.0]), np.array([True, True, True])))
    np.testing.assert_array_equal(ec.y_held, [11.0, 21.0, 31.0])
    assert ec.lost_time == 0.0 and ec.last_seen.tolist() == [1.05] * 3
    # camera two loses the marker, and a NaN where the flag says seen is not taken either
    ec.step(1.10, np.zeros(3), (np.array([12.0, np.nan, 99.0]), np.array([True, True, False])))
    np.testing.assert_array_equal(ec.y_held, [12.0, 21.0, 31.0])
    assert ec.last_seen.tolist() == [1.10, 1.05, 1.05] and ec.lost_time == pytest.approx(0.05)
    ec.step(1.20, np.zeros(3))  # no frame: the lost time grows
    assert ec.lost_time == pytest.approx(0.15) and ec.frames == 3
    ec.step(1.25, np.zeros(3), (np.array([13.0, 23.0, 33.0]), True))  # one flag for every coordinate
    assert ec.y_held.tolist() == [13.0, 23.0, 33.0] and ec.lost_time == 0.0


def test_one_latest_frame_holder_for_the_sampled_servo_and_the_external_control():
    """SampledServo and ExternalControl hold the frame in one LatestFrame (no copy of the rule)."""
    from mjmanip.control import THESIS_Y_INITIAL
    from mjmanip.control.frames import LatestFrame
    from mjmanip.servo.loop import ExternalControl

    cfg = ServoConfig(test="one", sampling="multirate")
    servo = make_servo(thesis_plant(cfg).servo, cfg.timestep)
    servo.reset(np.array(THESIS_Y_INITIAL), np.array(cfg.y_goal), np.zeros(3))
    ec = ExternalControl(3, 0.05, 0.001)
    ec.reset([1.0, 2.0, 3.0], None, np.zeros(3))
    assert isinstance(servo.frame, LatestFrame) and isinstance(ec.frame, LatestFrame)
    f = LatestFrame(3)
    f.reset([1.0, np.nan, 3.0], 0.5)
    assert f.held.tolist() == [1.0, 0.0, 3.0] and f.frames == 1 and f.lost_time(0.75) == 0.25
    f.update(1.0, [4.0, 5.0, np.inf], [True, False, True])  # an infinite coordinate is not taken
    assert f.held.tolist() == [4.0, 0.0, 3.0] and f.last_seen.tolist() == [1.0, 0.5, 0.5] and f.frames == 2
    f.last_seen = [2.0, 1.5, 3.0]  # a restored state: the lost time follows
    assert f.lost_time(2.0) == 0.5
    with pytest.raises(ValueError, match="y must have 3"):
        f.update(1.0, [1.0, 2.0], True)
    with pytest.raises(ValueError, match="m must be an integer >= 1"):
        LatestFrame(0)


def test_external_control_takes_flags_as_a_list_too():
    from mjmanip.servo.loop import ExternalControl

    ec = ExternalControl(3, 0.05, 0.001)
    ec.reset([1.0, 2.0, 3.0], None, np.zeros(3))
    ec.step(0.05, np.zeros(3), ([4.0, 5.0, 6.0], [True, False, True]))
    assert ec.y_held.tolist() == [4.0, 2.0, 6.0] and ec.last_seen.tolist() == [0.05, 0.0, 0.05]


def test_the_loop_checks_its_parts_and_names_what_is_missing():
    """ServoLoop takes a LoopServo, a LoopSensor and LoopObservers (mjmanip.servo.protocols); a part
    without a member fails when the loop is built, naming it, instead of being guessed around."""
    from mjmanip.servo.loop import ExternalControl, ServoLoop
    from mjmanip.servo.observers import VideoObserver
    from mjmanip.vision.sensors import ClosedFormSensor

    p = thesis_plant(ServoConfig(test="one"))
    model, data = p.scene()
    sensor = ClosedFormSensor(model, p.rig)
    control = ExternalControl(model.nu, 0.05, model.opt.timestep)
    loop = ServoLoop(model, data, control, sensor)
    assert loop.truth is sensor and not control.determined and control.law is None

    class Blind:
        features = sensor.features

    with pytest.raises(TypeError, match="the sensor \\(Blind\\) is not a LoopSensor: it has no measure, measurement"):
        ServoLoop(model, data, control, Blind())
    with pytest.raises(TypeError, match="the servo \\(object\\) is not a LoopServo: it has no determined, frame_due"):
        ServoLoop(model, data, object(), sensor)
    with pytest.raises(TypeError, match="the goal schedule \\(list\\) is not a LoopGoals: it has no advance_goals"):
        ServoLoop(model, data, control, sensor, [])
    with pytest.raises(TypeError, match="the observer \\(int\\) is not a LoopObserver"):
        ServoLoop(model, data, control, sensor, observers=[3])
    assert VideoObserver(None, 5.0).renders
    with pytest.raises(ValueError, match="fps must be a finite number > 0"):
        VideoObserver(None, 0.0)
