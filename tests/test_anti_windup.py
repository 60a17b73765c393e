"""Anti-windup of the PID speed loop: its integrals are held while a torque saturates, unless they unwind."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nftsm import Controller, Plant, ScenarioError, load_scenario, simulate
from nftsm.control.registry import LawRegistrationError, get_law, register_law
from nftsm.kernel import layout as L
from nftsm.kernel.closed_loop import held_integral_rate
from nftsm.kernel.lowering import build_parameters
from nftsm.metrics import summary_metrics

finite = st.floats(-1e3, 1e3, allow_nan=False)
# the PID's two integrals are the first two of its four states, after the weights and the observer's z1, z2
INTEGRALS = slice(-4, -2)


@given(rate=finite, integral=finite, tau1=finite, tau2=finite, limit=st.floats(0.1, 10.0))
def test_a_held_integral_never_grows_and_is_free_while_no_torque_saturates(rate, integral, tau1, tau2, limit):
    applied1, applied2 = (max(-limit, min(limit, tau)) for tau in (tau1, tau2))
    held = held_integral_rate(rate, integral, 1.0, tau1, tau2, applied1, applied2)
    saturated = applied1 != tau1 or applied2 != tau2
    assert held_integral_rate(rate, integral, 0.0, tau1, tau2, applied1, applied2) == rate  # anti-windup off
    if not saturated:
        assert held == rate
    elif rate * integral < 0.0:
        assert held == rate  # unwinding towards zero is allowed
    else:
        assert held == 0.0


def _pid(**overrides):
    return load_scenario("paper-sine").with_overrides({
        "controller.kind": "pid", "simulation.control": "sampled", "simulation.duration": 4.0,
        "initial_error.pose": [0.2, -0.2, 0.1], "initial_error.speed": [0.1, -0.1], **overrides})


def test_only_the_pid_declares_anti_windup_and_the_parameter_follows_its_setting():
    assert build_parameters(_pid())[L.P_ANTI_WINDUP] == 1.0
    assert build_parameters(_pid(**{"controller.pid.anti_windup": False}))[L.P_ANTI_WINDUP] == 0.0
    assert build_parameters(_pid(**{"controller.kind": "pi_smc"}))[L.P_ANTI_WINDUP] == 0.0
    assert get_law("pid").anti_windup is not None and get_law("pi_smc").anti_windup is None


def test_a_run_whose_torques_never_saturate_is_the_run_without_anti_windup_bit_for_bit():
    for limit in (math.inf, 50.0):  # no limit; a limit the run never reaches
        on = simulate(_pid(**{"actuator.torque_limit": limit}))
        off = simulate(_pid(**{"actuator.torque_limit": limit, "controller.pid.anti_windup": False}))
        assert np.max(np.abs(on["tau1_cmd"])) < 50.0
        for name in ("x", "y", "theta", "v", "w", "tau1", "tau2"):
            assert np.array_equal(on[name], off[name]), name


def _loop(scenario, steps):
    """The scenario's controller and plant in a user's loop; per sample: the integrals before and
    after the step, and whether a torque saturated."""
    controller, plant = Controller(scenario), Plant(scenario)
    dt = scenario.simulation.sample_time
    state = plant.reset()
    out = []
    for k in range(steps):
        before = controller.state[INTEGRALS]
        u = controller.step(k * dt, *plant.measure(state))
        saturated = (controller.signals["tau1_cmd"] != controller.signals["tau1"]
                     or controller.signals["tau2_cmd"] != controller.signals["tau2"])
        out.append((before, controller.state[INTEGRALS], saturated))
        state = plant.advance(state, u, k * dt, dt)
    return out


def _winding(before, after):
    """Channels whose integral moved away from zero (or left it) in the step."""
    return (after != before) & ((after - before) * before >= 0.0)


def test_while_a_torque_saturates_the_integrals_only_move_towards_zero_and_without_anti_windup_they_wind_up():
    scenario = _pid(**{"actuator.torque_limit": 0.4})
    held = _loop(scenario, 1000)
    assert sum(s for _, _, s in held) > 100  # the limit binds on many samples
    assert not any(np.any(_winding(before, after)) for before, after, saturated in held if saturated)
    assert any(np.any(_winding(before, after)) for before, after, saturated in held if not saturated)
    wound = _loop(scenario.with_overrides({"controller.pid.anti_windup": False}), 1000)
    assert sum(bool(np.any(_winding(before, after))) for before, after, saturated in wound if saturated) > 100


def test_anti_windup_keeps_the_reference_where_the_wound_up_pid_loses_it():
    # the league's tuned PID on the paper's circle with a 1 N m limit: wound up, the pose error
    # grows to metres; held, the robot tracks
    gains = {"controller.pid.kp": 5.24, "controller.pid.ki": 40.0, "controller.pid.kd": 0.107,
             "kinematic.k1": 3.78, "kinematic.k2": 5.52, "kinematic.k3": 3.69}
    scenario = _pid(**gains, **{"actuator.torque_limit": 1.0, "simulation.duration": 20.0})
    cost = {}
    for aw in (True, False):
        metrics = summary_metrics(simulate(scenario.with_overrides({"controller.pid.anti_windup": aw})))
        cost[aw] = metrics["itae_x_e"] + metrics["itae_y_e"] + metrics["itae_theta_e"]
    assert cost[True] < 5.0 and cost[False] > 100 * cost[True], cost


def test_a_bad_anti_windup_setting_or_declaration_is_refused_with_its_name():
    with pytest.raises(ScenarioError, match="anti_windup"):
        _pid(**{"controller.pid.anti_windup": "yes"})
    with pytest.raises(LawRegistrationError, match="anti_windup.*state_names=\\['z'\\]"):
        register_law("one_state_aw", get_law("pid").speed_loop, state_names=("z",), anti_windup=lambda s: True)
