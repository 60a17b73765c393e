"""The kinematic trackers as records: selected by ``kinematic.kind``, run in every compiled path.

Independent checks: the command the kernel recorded equals the tracker's own function called from
Python at the recorded pose; the central-difference rate equals eq (7)'s closed-form rate; a
tracker registered from outside that is eq (7) again runs like ``backstepping``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nftsm.control.kinematic import backstepping_velocity, backstepping_velocity_rate
from nftsm.control.trackers.lqr import lqr_command_diagonal
from nftsm.control.trackers.pure_pursuit import pure_pursuit_command
from nftsm.control.tracking import RATE_STEP, TRACKERS, compiled_taking_functions, register_tracker
from nftsm.dynamics.robot import pose_error, pose_error_rate
from nftsm.errors import ScenarioError
from nftsm.kernel import layout as L
from nftsm.kernel.kinds import tracker_module
from nftsm.kernel.lowering import build_parameters
from nftsm.scenario.schema import load_scenario
from nftsm.simulation.batch import simulate_metrics
from nftsm.simulation.single import simulate

SHORT = {"simulation.duration": 3.0}


def test_the_registry_holds_the_four_compiled_trackers_with_backstepping_first():
    assert TRACKERS.names()[0] == "backstepping"
    assert set(TRACKERS.names()) >= {"backstepping", "pure_pursuit", "regulated_pure_pursuit", "lqr"}


def test_backstepping_is_the_default_and_computed_inline():
    scenario = load_scenario("paper-sine")
    assert scenario.kinematic.kind == "backstepping"
    params = build_parameters(scenario)
    assert params[L.P_TRACKER] == L.TRACKER_CLOSED_FORM
    assert build_parameters(load_scenario("paper-sine", {"kinematic.kind": "lqr"}))[L.P_TRACKER] == L.TRACKER_FUNCTION


def test_an_unknown_tracker_is_refused_naming_the_registered_ones():
    with pytest.raises(ScenarioError) as error:
        load_scenario("paper-sine", {"kinematic.kind": "stanley"})
    text = str(error.value)
    assert "kinematic" in text and "'stanley'" in text and "pure_pursuit" in text


@pytest.mark.parametrize(("key", "value", "field"), [
    ("kinematic.lqr.q_x", -1.0, "q_x"),
    ("kinematic.pure_pursuit.lookahead", 0.0, "lookahead"),
    ("kinematic.regulated_pure_pursuit.min_lookahead_dist", 2.0, "min_lookahead_dist"),
])
def test_bad_tracker_settings_are_refused_naming_the_field(key, value, field):
    kind = key.split(".")[1]
    with pytest.raises(ScenarioError) as error:
        load_scenario("paper-sine", {"kinematic.kind": kind, key: value})
    assert field in str(error.value)


def test_the_difference_rate_equals_eq7s_closed_form_rate():
    """The generated tracker of eq (7) (its registry command, rate by central difference) against
    eq (7) and its closed-form rate with eq (6): O(h^2) apart."""
    scenario = load_scenario("paper-sine")
    params = build_parameters(scenario)
    module = tracker_module("backstepping", "sine")
    rng = np.random.default_rng(3)
    k = scenario.kinematic
    for _ in range(20):
        t = rng.uniform(0.5, 15.0)
        x_r, y_r, theta_r, v_r, w_r, v_r_rate, w_r_rate = module.sampler(t, params)
        x, y, theta = x_r + rng.normal(0, 0.1), y_r + rng.normal(0, 0.1), theta_r + rng.normal(0, 0.1)
        v, w = v_r + rng.normal(0, 0.2), w_r + rng.normal(0, 0.2)
        out = np.empty(4)
        module.tracker(t, np.array([x, y, theta, v, w]), params, out)
        x_e, y_e, theta_e = pose_error(x, y, theta, x_r, y_r, theta_r)
        assert out[:2] == pytest.approx(backstepping_velocity(x_e, y_e, theta_e, v_r, w_r, k.k1, k.k2, k.k3), abs=1e-14)
        rates = pose_error_rate(x_e, y_e, theta_e, v, w, v_r, w_r)
        expected = backstepping_velocity_rate(x_e, y_e, theta_e, *rates, v_r, v_r_rate, w_r_rate, k.k1, k.k2, k.k3)
        assert out[2:] == pytest.approx(expected, abs=50 * RATE_STEP**2)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["pure_pursuit", "regulated_pure_pursuit", "lqr"])
def test_each_tracker_tracks_paper_sine_under_the_nftsm_speed_loop(kind):
    result = simulate(load_scenario("paper-sine", {"kinematic.kind": kind, "simulation.duration": 10.0}))
    pose = np.hypot(result["x_e"], result["y_e"])
    assert pose[0] == pytest.approx(math.hypot(0.1, 0.2))
    assert np.all(np.isfinite(pose))
    assert pose[-1] < 0.05 and np.max(pose[len(pose) // 2:]) < 0.1


@pytest.mark.slow
def test_the_recorded_commands_are_the_trackers_own_functions():
    """The kernel's v_c, w_c at recorded instants against the tracker functions called from Python."""
    lqr = load_scenario("paper-sine", {**SHORT, "kinematic.kind": "lqr", "kinematic.lqr.q_y": 4.0})
    pursuit = load_scenario("paper-sine", {**SHORT, "kinematic.kind": "pure_pursuit", "kinematic.pure_pursuit.lookahead": 0.4})
    for scenario in (lqr, pursuit):
        result = simulate(scenario)
        params = build_parameters(scenario)
        sampler = tracker_module(scenario.kinematic.kind, "sine").sampler
        for i in range(0, len(result["t"]), 500):
            t, x, y, theta = (float(result[n][i]) for n in ("t", "x", "y", "theta"))
            x_r, y_r, theta_r, v_r, w_r, _, _ = sampler(t, params)
            if scenario.kinematic.kind == "lqr":
                x_e, y_e, theta_e = pose_error(x, y, theta, x_r, y_r, theta_r)
                # the kernel's gain comes from the tracker's memory (remembered_gain), bit for bit the computed one
                assert (result["v_c"][i], result["w_c"][i]) == lqr_command_diagonal(x_e, y_e, theta_e, v_r, w_r, 1.0, 4.0, 1.0,
                                                                                    1.0, 1.0, 0.05)
            else:
                expected = pure_pursuit_command(sampler, params, t, x, y, theta, 0.4, 1.0, 3.0 + 10.0, 0.01)[:2]
                assert (result["v_c"][i], result["w_c"][i]) == pytest.approx(expected, rel=1e-12, abs=1e-12)


@compiled_taking_functions
def _eq7_again(sampler, params, t, x, y, theta, v, w, settings):
    x_r, y_r, theta_r, v_r, w_r, _, _ = sampler(t, params)
    x_e, y_e, theta_e = pose_error(x, y, theta, x_r, y_r, theta_r)
    return backstepping_velocity(x_e, y_e, theta_e, v_r, w_r, settings[0], settings[1], settings[2])


@pytest.mark.slow
def test_a_tracker_registered_from_outside_runs_in_simulate_and_in_batches():
    register_tracker("eq7_again", _eq7_again, lower=lambda settings, scenario: [1.0, 2.0, 2.0], replace=True,
                     description="eq (7) with the paper's gains, its rate by difference")
    try:
        own = load_scenario("paper-sine", {**SHORT, "kinematic.kind": "eq7_again"})
        paper = load_scenario("paper-sine", SHORT)
        a, b = simulate(own), simulate(paper)
        # the same law: only the rate of V_c differs (difference against closed form), O(h^2)
        assert np.max(np.abs(a["x_e"] - b["x_e"])) < 1e-6
        # the NFTSM's fractional power (infinite slope at e = 0) magnifies the O(h^2) rate difference
        assert np.max(np.abs(a["tau1"] - b["tau1"])) < 1e-3
        rows = simulate_metrics([own, paper])
        assert rows[0]["itae_x_e"] == pytest.approx(rows[1]["itae_x_e"], rel=1e-4)
        assert rows[0]["itae_x_e"] != rows[1]["itae_x_e"]  # two different paths, not one result twice
    finally:
        TRACKERS._records.pop("eq7_again", None)


@pytest.mark.slow
def test_a_batch_of_mixed_trackers_equals_their_single_runs():
    scenarios = [load_scenario("paper-sine", {**SHORT, "kinematic.kind": kind}) for kind in ("backstepping", "pure_pursuit", "backstepping")]
    rows = simulate_metrics(scenarios)
    for scenario, row in zip(scenarios, rows, strict=True):
        single = simulate_metrics([scenario])[0]
        assert row["itae_x_e"] == single["itae_x_e"]
    assert rows[0]["itae_x_e"] == rows[2]["itae_x_e"] != rows[1]["itae_x_e"]


def test_the_c_export_refuses_a_tracker_other_than_eq7():
    from nftsm.embedded.compile import check_exportable

    with pytest.raises(ScenarioError, match="kinematic tracker 'lqr'"):
        check_exportable(load_scenario("paper-sine", {"kinematic.kind": "lqr"}))
    check_exportable(load_scenario("paper-sine"))
