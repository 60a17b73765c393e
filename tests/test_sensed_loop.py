"""The compiled sensed loop (nftsm.kernel.sensed_loop): every sensed or planned run gives the Python
loop's Result bit for bit, stops where and as it does, and reads fixes in flight in order; kinds
without a compiled form keep the Python loop."""

import math

import numpy as np
import pytest

import nftsm
from nftsm.errors import RegistrationError, SimulationDiverged, SingularControl
from nftsm.sensing.sensors import (
    GYRO,
    POSE_STAMP,
    POSE_X,
    CompiledSensor,
    RobotGeometry,
    SensorSuite,
    register_sensor,
)
from nftsm.sensing.sensors.external_pose import ExternalPoseSettings
from nftsm.simulation import sensed
from nftsm.simulation.sensed import compiled_loop_runs, simulate_sensed
from test_sensors import ExactRate, ExactRateModel

ENCODERS = {"sensor.kind": "encoders", "sensor.encoders.ticks_per_rev": 2048, "sensor.encoders.tick_noise": 0.3,
            "sensor.encoders.radius_error": 0.005, "sensor.encoders.axle_error": -0.004, "sensor.seed": 7}
ALL_THREE = {"sensor.kind": ["encoders", "gyro", "external_pose"], "sensor.gyro.noise_density": 0.01, "sensor.gyro.bias": 0.02,
             "sensor.gyro.bias_walk": 0.01, "sensor.external_pose.rate": 20.0, "sensor.external_pose.latency": 0.033,
             "sensor.external_pose.position_std": 0.01, "sensor.external_pose.heading_std": 0.005, "sensor.seed": 3}
CASES = {
    **{f"encoders-{kind}": {**ENCODERS, "observer.kind": kind} for kind in ("none", "levant", "eso", "high_gain", "kalman")},
    "encoders-200Hz": {**ENCODERS, "sensor.encoders.rate": 200.0, "observer.kind": "kalman"},
    "three-sensors": {**ALL_THREE, "observer.kind": "none"},
    "three-sensors-ekf": {**ALL_THREE, "sensor.external_pose.latency": 0.12, "observer.kind": "kalman",
                          "observer.kalman.model": "unicycle"},
    "external-pose-levant": {"sensor.kind": "external_pose", "sensor.external_pose.rate": 50.0, "sensor.external_pose.latency": 0.1,
                             "sensor.external_pose.heading_std": 0.01, "sensor.seed": 5, "observer.kind": "levant"},
    "pid-delay": {**ENCODERS, "observer.kind": "eso", "controller.kind": "pid", "simulation.delay": 0.003},
    "pi_smc-torque-limit": {**ENCODERS, "controller.kind": "pi_smc", "actuator.torque_limit": 0.5},
    "mismatch-disturbance": {**ENCODERS, "robot.m": 4.0, "disturbance.kind": "paper"},
    "full-plant": {**ENCODERS, "robot.plant": "full"},
    "pure-pursuit": {**ENCODERS, "kinematic.kind": "pure_pursuit", "controller.kind": "pid"},
}
SHORT = {"simulation.control": "sampled", "simulation.duration": 0.6}


def both_loops(scenario, monkeypatch):
    """The Result of the compiled loop and of the Python loop (SampledLoop) for one scenario."""
    assert compiled_loop_runs(scenario)
    compiled = simulate_sensed(scenario)
    with monkeypatch.context() as patch:
        patch.setattr(sensed, "compiled_loop_runs", lambda scenario: False)
        python = simulate_sensed(scenario)
    return compiled, python


def assert_same_bits(compiled, python):
    for name, values in python.signals.items():
        assert np.array_equal(compiled.signals[name], values, equal_nan=True), name
    assert np.array_equal(compiled.weights, python.weights)
    for key in ("estimation", "sensors", "observer"):
        assert compiled.provenance.get(key) == python.provenance.get(key), key


@pytest.mark.parametrize("case", list(CASES))
def test_the_compiled_loop_is_the_python_loop_bit_for_bit(case, monkeypatch):
    scenario = nftsm.load_scenario("paper-sine", {**SHORT, **CASES[case]})
    compiled, python = both_loops(scenario, monkeypatch)
    assert_same_bits(compiled, python)
    assert np.all(np.isfinite(compiled["x_e"])) and compiled["t"].size == 601


def test_a_planned_run_is_the_python_loop_bit_for_bit_with_and_without_sensors(monkeypatch):
    pytest.importorskip("casadi")
    for overrides in ({}, {**ENCODERS, "observer.kind": "eso"}):
        scenario = nftsm.load_scenario("paper-sine", {**SHORT, "kinematic.kind": "nmpc", "controller.kind": "pid", **overrides})
        compiled, python = both_loops(scenario, monkeypatch)
        assert_same_bits(compiled, python)
        assert compiled.provenance["planner"]["calls"] == python.provenance["planner"]["calls"] == 13  # t = 0, 0.05, .., 0.6


def errors_of_both_loops(scenario, monkeypatch, error):
    """The ``error`` that the compiled loop and the Python loop raise on ``scenario``."""
    raised = []
    for compiled in (True, False):
        with monkeypatch.context() as patch:
            patch.setattr(sensed, "compiled_loop_runs", lambda scenario, compiled=compiled: compiled)
            with pytest.raises(error) as caught:
                simulate_sensed(scenario)
        raised.append(caught.value)
    return raised


def test_a_run_that_leaves_the_state_bound_stops_as_the_python_loop_does(monkeypatch):
    for bound in (0.5, 2.0):  # 0.5: the initial speed is beyond it already; 2.0: x passes it in a plant step at t = 2.069 s
        scenario = nftsm.load_scenario("paper-sine", {**SHORT, **ENCODERS, "simulation.duration": 3.0, "simulation.state_bound": bound})
        compiled, python = errors_of_both_loops(scenario, monkeypatch, SimulationDiverged)
        assert str(compiled) == str(python) and compiled.time == python.time
        assert np.array_equal(compiled.state, python.state, equal_nan=True)


def test_a_singular_law_stops_the_compiled_loop_with_the_python_loops_error(monkeypatch):
    scenario = nftsm.load_scenario("paper-sine", {**SHORT, **ENCODERS, "controller.kind": "tsm"})
    compiled, python = errors_of_both_loops(scenario, monkeypatch, SingularControl)
    assert str(compiled) == str(python) and "tsm singularity" in str(compiled)


def test_fixes_in_flight_arrive_in_order_each_at_the_first_sample_after_its_latency():
    rate, latency, sample_time = 20.0, 0.137, 1e-3  # about three fixes under way at once
    settings = ExternalPoseSettings(rate=rate, latency=latency)
    suite = SensorSuite(("external_pose",), lambda name: settings, RobotGeometry(0.03, 0.1), sample_time, 0)
    suite.reset(np.zeros(5))
    delivered = []
    for k in range(2000):
        t = k * sample_time
        raw = suite.read(k, t, np.array((t, 0.0, 0.0, 0.0, 0.0)))  # x = t: a fix's x is the time it describes
        if not math.isnan(raw[POSE_X]):
            delivered.append((t, raw[POSE_STAMP], raw[POSE_X]))
    t, stamps, x = np.array(delivered).T
    expected = np.arange(stamps.size) / rate
    assert np.allclose(stamps, expected, atol=1e-12) and np.array_equal(stamps, x)
    arrival = np.ceil((expected + latency) / sample_time - 1e-9) * sample_time  # the first sample at or after it
    assert np.allclose(t, arrival, atol=1e-12)
    assert stamps.size == int((2000 * sample_time - latency) * rate) + 1


def test_a_kind_without_a_compiled_form_keeps_the_python_loop_and_a_compiled_kind_needs_compiled_functions():
    register_sensor("exact_rate_for_test", ExactRate, (GYRO,), ExactRateModel, replace=True)  # a Python model only
    scenario = nftsm.load_scenario("paper-sine", {**SHORT, "sensor.kind": ["encoders", "exact_rate_for_test"]})
    assert not compiled_loop_runs(scenario)
    result = simulate_sensed(scenario)
    assert np.all(np.isfinite(result["x_e"]))
    assert compiled_loop_runs(nftsm.load_scenario("paper-sine", {**SHORT, **ENCODERS}))
    assert not compiled_loop_runs(nftsm.load_scenario("paper-sine", {**SHORT, **ENCODERS, "actuator.interface": "velocity"}))
    with pytest.raises(RegistrationError, match="give its model, its compiled form"):
        register_sensor("neither_for_test", ExactRate, (GYRO,))
    plain = CompiledSensor(lambda settings, robot, sample_time: [1, 0, 0], lambda b, s, t: None, lambda b, s, d, t: None,
                           lambda b, s, k, t, truth, raw, noise: None)
    with pytest.raises(RegistrationError, match=r"compiled.reset must be a numba-compiled function"):
        register_sensor("plain_for_test", ExactRate, (GYRO,), compiled=plain)
