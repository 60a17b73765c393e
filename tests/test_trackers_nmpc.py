"""The unicycle NMPC: it reaches a straight line from an offset start within every bound at every
call, its commanded rates are its plan's, the heading cost has no jump at +-pi, and a warm start
takes no more iterations than a cold one. Skipped without CasADi."""

from __future__ import annotations

import builtins
import math
from pathlib import Path

import numpy as np
import pytest

from nftsm.dynamics.references import sample_reference

FIELDS = ("x_r", "y_r", "theta_r", "v_r", "w_r", "v_r_dot", "w_r_dot")
TIGHT = dict(v_min=0.0, v_max=1.0, w_max=1.5, a_max=1.0, alpha_max=3.0)


@pytest.fixture(scope="module")
def nmpc():
    pytest.importorskip("casadi", reason='the NMPC tracker needs CasADi: pip install "nftsm[mpc]"')
    from nftsm.control.trackers import nmpc as module
    return module


def horizon_samples(kind, t, horizon, step, **shape):
    d = sample_reference(kind, t + step * np.arange(horizon + 1), **shape)
    return np.column_stack([d[name] for name in FIELDS])


def within(value, low, high, slack=1e-6):
    return np.all(value >= low - slack) and np.all(value <= high + slack)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["sqp", "ipopt"])
def test_it_reaches_a_line_from_an_offset_start_within_every_bound_at_every_call(nmpc, solver):
    """From rest, 0.4 m beside a line at 0.5 m/s and 0.5 rad off its heading, with tight bounds
    (so that some bind): 200 calls of 50 ms, the robot being the model itself (its RK4 step)."""
    bounds = nmpc.NmpcBounds(**TIGHT)
    controller = nmpc.UnicycleNmpc(20, 0.05, bounds=bounds, solver=solver)
    state = np.array([0.0, 0.4, -0.5, 0.0, 0.0])
    t = 0.0
    largest_a = 0.0
    for _ in range(200):
        command = controller.solve(t, state, horizon_samples("line", t, 20, 0.05, speed=0.5))
        assert command.success, command.status
        assert within(command.inputs[:, 0], -bounds.a_max, bounds.a_max)
        assert within(command.inputs[:, 1], -bounds.alpha_max, bounds.alpha_max)
        assert within(command.states[1:, 3], bounds.v_min, bounds.v_max)
        assert within(command.states[1:, 4], -bounds.w_max, bounds.w_max)
        largest_a = max(largest_a, abs(command.a))
        state = controller.predict(state, command.inputs[:1])[-1]
        t += 0.05
    assert largest_a == pytest.approx(bounds.a_max, abs=1e-6)  # the acceleration bound was active
    reference = sample_reference("line", np.array([t]), speed=0.5)
    assert math.hypot(state[0] - reference["x_r"][0], state[1] - reference["y_r"][0]) < 1e-3
    assert abs(state[2]) < 1e-2 and abs(state[3] - 0.5) < 1e-2
    timing = controller.timing()
    assert timing["calls"] == 200 and 0.0 < timing["median"] <= timing["p99"] <= timing["max"]


def test_the_commanded_rates_are_the_plans_first_inputs(nmpc):
    controller = nmpc.UnicycleNmpc(10, 0.1)
    state = np.array([0.0, 0.2, 0.1, 0.3, 0.0])
    command = controller.solve(0.0, state, horizon_samples("circle", 0.0, 10, 0.1, speed=0.5, angular_speed=1.0))
    assert (command.a, command.alpha) == tuple(command.inputs[0])
    # v' = a and w' = alpha exactly, so one step of constant inputs adds a h and alpha h
    assert command.v_next == pytest.approx(0.3 + 0.1 * command.a, abs=1e-7)
    assert command.w_next == pytest.approx(0.0 + 0.1 * command.alpha, abs=1e-7)
    assert command.states[0] == pytest.approx(state)
    assert np.allclose(controller.predict(state, command.inputs), command.states, atol=1e-7)  # the gaps are closed


def test_the_heading_cost_does_not_turn_the_robot_round_at_plus_minus_pi(nmpc):
    """A line heading pi (towards -x), the robot heading -pi + 0.01: the same direction, 0.01 rad
    off. A raw angle difference would see 2 pi - 0.01 and turn the robot a full circle."""
    controller = nmpc.UnicycleNmpc(20, 0.05)
    samples = horizon_samples("line", 0.0, 20, 0.05, speed=0.5, heading=math.pi)
    command = controller.solve(0.0, [0.0, 0.0, -math.pi + 0.01, 0.5, 0.0], samples)
    assert np.max(np.abs(command.states[:, 4])) < 0.2
    assert np.max(np.abs(np.diff(command.states[:, 2]))) < 0.05


@pytest.mark.parametrize("solver", ["sqp", "ipopt"])
def test_a_warm_start_takes_no_more_iterations_than_a_cold_one(nmpc, solver):
    """The same problem at t = 0.05 s, after one 50 ms step from 0.2 m beside a line at its speed:
    solved warm (from the shifted solution at t = 0) and cold (a fresh controller), to the same
    optimum. (From rest on the paper's circle, 2 m/s and 5 rad/s, the problem has two local
    optima, forwards and reversing, and a cold and a warm start can end in different ones.)"""
    warm = nmpc.UnicycleNmpc(20, 0.05, solver=solver)
    state = np.array([0.0, 0.2, 0.0, 0.5, 0.0])
    first = warm.solve(0.0, state, horizon_samples("line", 0.0, 20, 0.05, speed=0.5))
    state = warm.predict(state, first.inputs[:1])[-1]
    samples = horizon_samples("line", 0.05, 20, 0.05, speed=0.5)
    applied = first.inputs[0]
    warm_command = warm.solve(0.05, state, samples)  # its rate penalty starts from `applied` by default
    cold_command = nmpc.UnicycleNmpc(20, 0.05, solver=solver).solve(0.05, state, samples, previous_input=applied)
    assert warm_command.success and cold_command.success
    assert warm_command.iterations <= cold_command.iterations
    assert warm_command.states == pytest.approx(cold_command.states, abs=1e-5)  # the same optimum
    warm.reset()
    assert warm.solve(0.05, state, samples, previous_input=applied).iterations == cold_command.iterations  # reset is a cold start


def test_a_solve_that_needs_more_iterations_stops_at_the_budget(nmpc):
    """From far off the paper's circle (-5.2 m, 7.8 m, reversing, turning the other way), cold: with
    up to 100 iterations (its QPs within QP_MAX_ITERATIONS) the sqp solver takes 22 and does not
    converge; by default it stops after SQP_MAX_ITERATIONS, reporting no convergence, with a finite
    last iterate that starts at the measured state. (A solve that does not converge may end
    outside the bounds: only a converged one is held to them.)"""
    state = [-5.2, 7.8, -1.7, -0.5, -3.4]
    samples = horizon_samples("circle", 0.0, 20, 0.05, speed=2.0, angular_speed=5.0)
    longer = nmpc.UnicycleNmpc(20, 0.05, options={"max_iter": 100}).solve(0.0, state, samples)
    assert longer.iterations > nmpc.SQP_MAX_ITERATIONS
    command = nmpc.UnicycleNmpc(20, 0.05).solve(0.0, state, samples)
    assert command.iterations == nmpc.SQP_MAX_ITERATIONS and not command.success
    assert np.all(np.isfinite(command.states)) and np.all(np.isfinite(command.inputs))
    assert command.states[0] == pytest.approx(state)


@pytest.mark.parametrize(("arguments", "message"), [
    ({"horizon": 0}, "horizon must be an integer >= 1; got 0"),
    ({"step": -0.1}, "step must be positive; got -0.1"),
    ({"solver": "acados"}, "solver must be one of 'ipopt', 'sqp'; got 'acados'"),
])
def test_bad_settings_are_refused_by_name(nmpc, arguments, message):
    with pytest.raises(ValueError, match=message):
        nmpc.UnicycleNmpc(**arguments)


def test_bad_weights_bounds_and_samples_are_refused_by_name(nmpc):
    with pytest.raises(ValueError, match="weights.position must be >= 0; got -1.0"):
        nmpc.UnicycleNmpc(weights=nmpc.NmpcWeights(position=-1.0))
    with pytest.raises(ValueError, match=r"bounds.v_min \(2.0\) must be less than bounds.v_max \(1.0\)"):
        nmpc.UnicycleNmpc(bounds=nmpc.NmpcBounds(v_min=2.0, v_max=1.0))
    controller = nmpc.UnicycleNmpc(5, 0.1)
    with pytest.raises(ValueError, match=r"reference_samples must have shape \(horizon \+ 1, >= 5\) = \(6, >= 5\); got \(5, 7\)"):
        controller.solve(0.0, np.zeros(5), np.zeros((5, 7)))
    with pytest.raises(ValueError, match="state must be 5 finite values"):
        controller.solve(0.0, [0.0, 0.0, math.nan, 0.0, 0.0], np.zeros((6, 7)))
    assert math.isnan(controller.timing()["median"])


@pytest.fixture
def without_casadi(monkeypatch):
    """``import casadi`` fails, as on a machine without the ``mpc`` extra."""
    real_import = builtins.__import__

    def no_casadi(name, *args, **kwargs):
        if name == "casadi":
            raise ImportError("No module named 'casadi'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_casadi)


def test_without_casadi_building_a_controller_names_the_extra(without_casadi):
    from nftsm.control.trackers import nmpc as module

    with pytest.raises(ImportError, match=r'pip install "nftsm\[mpc\]"'):
        module.UnicycleNmpc()


# -- the NMPC as the registry tracker kinematic.kind = "nmpc": planned every period by the Controller

PLANNED = {"kinematic.kind": "nmpc", "controller.kind": "pid", "simulation.control": "sampled", "simulation.duration": 2.0}


@pytest.fixture(scope="module")
def planned_run(nmpc):
    """A 2 s paper-sine run under the NMPC over a PID speed loop, with every plan the Controller asked for."""
    import nftsm

    plans = []
    original = nmpc.NmpcPlanner.plan

    def recording(self, t, pose, speeds):
        block = original(self, t, pose, speeds)
        plans.append(block)
        return block

    patch = pytest.MonkeyPatch()
    patch.setattr(nmpc.NmpcPlanner, "plan", recording)
    try:
        result = nftsm.simulate("paper-sine", PLANNED)
    finally:
        patch.undo()
    return result, np.array(plans)


@pytest.mark.slow
def test_the_controller_plans_at_the_period_and_commands_the_plan_in_between(planned_run):
    """One plan every 50 samples of 1 ms from t = 0 (41 in 2 s), each starting from the speeds the
    previous plan commands at its time (the first from the reference's at t = 0); between plans
    v_c and w_c are the plan's line v0 + a (t - t0), w0 + alpha (t - t0): continuous."""
    result, plans = planned_run
    assert plans.shape == (41, 5)
    assert np.allclose(plans[:, 0], 0.05 * np.arange(41), rtol=0, atol=1e-12)
    t0, v0, w0, a, alpha = plans.T
    reference = result.scenario.reference
    first = reference.record.sample(0.0, reference.record.block(reference.settings))
    assert (v0[0], w0[0]) == (first[3], first[4])
    assert np.allclose(v0[1:], v0[:-1] + a[:-1] * 0.05, rtol=0, atol=1e-12)
    assert np.allclose(w0[1:], w0[:-1] + alpha[:-1] * 0.05, rtol=0, atol=1e-12)
    t, v_c, w_c = (np.asarray(result[name]) for name in ("t", "v_c", "w_c"))
    index = np.minimum(np.floor(t / 0.05 + 1e-9).astype(int), 40)
    t0, v0, w0, a, alpha = plans[index].T
    assert np.allclose(v_c, v0 + a * (t - t0), rtol=0, atol=1e-12)
    assert np.allclose(w_c, w0 + alpha * (t - t0), rtol=0, atol=1e-12)
    timing = result.provenance["planner"]
    assert timing["kind"] == "nmpc" and timing["calls"] == 41 and timing["failures"] == 0
    assert 0.0 < timing["median"] <= timing["p99"] <= timing["max"]


@pytest.mark.slow
def test_planned_from_measured_speeds_each_plan_starts_at_them_and_noisy_ones_break_the_solves(nmpc):
    """``initial_speeds = "measured"``: each plan starts from the measured speeds; from encoder speeds
    differenced at 1 kHz (1024 ticks, tick noise) solves fail, while from the commanded speeds none does."""
    import nftsm

    measured = nftsm.simulate("paper-sine", {**PLANNED, "simulation.duration": 0.5, "kinematic.nmpc.initial_speeds": "measured"})
    plans = []
    original = nmpc.NmpcPlanner.plan
    patch = pytest.MonkeyPatch()
    patch.setattr(nmpc.NmpcPlanner, "plan", lambda self, t, pose, speeds: plans.append(original(self, t, pose, speeds)) or plans[-1])
    try:
        again = nftsm.simulate("paper-sine", {**PLANNED, "simulation.duration": 0.5, "kinematic.nmpc.initial_speeds": "measured"})
    finally:
        patch.undo()
    assert np.array_equal(again["v_c"], measured["v_c"])
    v0 = np.array(plans)[:, 1]
    assert np.allclose(v0, np.asarray(measured["v"])[::50], rtol=0, atol=1e-12)
    noisy = {**PLANNED, "simulation.duration": 0.5, "sensor.kind": "encoders", "sensor.encoders.ticks_per_rev": 1024,
             "sensor.encoders.tick_noise": 0.45, "sensor.seed": 2894456500, "observer.kind": "none"}
    failures = {speeds: nftsm.simulate("paper-sine", {**noisy, "kinematic.nmpc.initial_speeds": speeds}).provenance["planner"]["failures"]
                for speeds in ("measured", "commanded")}
    assert failures["commanded"] == 0 and failures["measured"] >= 3, failures  # of 11 plans (4 here)


def test_after_a_failed_solve_the_next_plan_starts_cold(nmpc, monkeypatch):
    """A planner whose second solve does not converge: that plan is applied, counted as a failure,
    and the third solve starts from the measured state held over the horizon (as after reset), not
    from the failed iterate; after a converged solve the next one is warm."""
    import dataclasses

    import nftsm

    scenario = nftsm.load_scenario("paper-sine").with_overrides(PLANNED)
    planner = nmpc.NmpcPlanner(scenario.kinematic.settings, scenario)
    solve = planner.solver.solve
    outcomes = iter([True, False, True])
    starts = []

    def solving(t, state, references):
        starts.append(planner.solver._warm is None)
        command = solve(t, state, references)
        return dataclasses.replace(command, success=next(outcomes))

    monkeypatch.setattr(planner.solver, "solve", solving)
    pose, speeds = np.array([0.1, 0.2, 0.2]), np.array([0.0, 0.0])
    blocks = [planner.plan(0.05 * k, pose, speeds) for k in range(3)]
    assert starts == [True, False, True]  # cold, warm, cold after the failure
    assert planner.failures == 1 and planner.timing()["failures"] == 1
    assert blocks[1][0] == 0.05 and all(np.isfinite(blocks[1]))  # the failed plan is still applied


@pytest.mark.slow
def test_the_failed_plans_the_trackers_page_counts_on_the_paper_leagues_encoder_runs(nmpc):
    """docs/trackers.md and NmpcPlanner's docstring: planned from the measured speeds, 16 and 44 of
    the 101 plans of the paper league's second and third encoders runs fail; from the commanded
    speeds none does."""
    import nftsm
    from nftsm.studies.league.runner import family_runs
    from nftsm.studies.league.spec import load_league

    league = load_league("paper-league")
    entrant = next(e for e in league.entrants if e.name == "nmpc+pid")
    runs = family_runs(league, "encoders")[1:3]
    assert [run["sensor.encoders.ticks_per_rev"] for run in runs] == [1024, 1024]
    failures = {speeds: [nftsm.simulate(entrant.scenario.with_overrides({**run, "kinematic.nmpc.initial_speeds": speeds}))
                         .provenance["planner"]["failures"] for run in runs] for speeds in ("measured", "commanded")}
    assert failures == {"measured": [16, 44], "commanded": [0, 0]}
    text = open(Path(__file__).parents[1] / "docs" / "trackers.md").read()
    assert "16 and 44 of the 101 plans of the second and third 5 s runs" in " ".join(text.split())


@pytest.mark.slow
def test_the_nmpc_over_a_pid_tracks_the_paper_sine(planned_run):
    """From the paper's initial error (0.1 m, 0.2 m, 0.2 rad away) each pose error is under 2 cm (rad) in
    the last 0.5 s of 2 s and under 5 mm (mrad) at the end."""
    result, _ = planned_run
    for name in ("x_e", "y_e", "theta_e"):
        error = np.abs(np.asarray(result[name]))
        assert error[0] > 0.05
        assert error[-500:].max() < 2e-2 and error[-1] < 5e-3, name


@pytest.mark.slow
def test_a_users_own_loop_around_the_controller_plans_the_same(nmpc, planned_run):
    """Controller.step and Plant.advance in a loop of one's own reproduce simulate's samples to 1e-12:
    the plans live in the Controller, not in the simulation."""
    from nftsm import Controller, Plant

    result, _ = planned_run
    scenario = result.scenario
    controller, plant = Controller.from_scenario(scenario), Plant.from_scenario(scenario)
    records, _ = plant.run_sampled(controller.step)  # samples 0 .. 1999: the plan at 2 s is not asked for
    assert records.shape == (2000, 6) and controller.planner.timing()["calls"] == 40
    for column, name in zip(records.T[1:], ("x", "y", "theta", "v", "w")):
        assert np.allclose(column, np.asarray(result[name])[:2000], rtol=0, atol=1e-12), name


@pytest.mark.parametrize(("overrides", "message"), [
    ({"simulation.control": "continuous"}, r"kinematic.kind='nmpc' plans at its own rate.*simulation.control='sampled'"),
    ({"kinematic.nmpc.period": 0.0505}, r"kinematic.nmpc.period=0.0505 must be a whole number \(>= 1\) of simulation.sample_time=0.001"),
    ({"kinematic.nmpc.period": 0.0}, r"period"),
    ({"kinematic.nmpc.v_min": 4.0}, r"v_min \(4.0\) must be less than v_max \(3.0\)"),
    ({"kinematic.nmpc.horizon": 0}, r"horizon"),
    ({"sensor.pose_std": [0.01, 0.01, 0.0]}, r"kinematic.kind='nmpc' plans from the measurement it is given"),
])
def test_bad_nmpc_scenarios_are_refused_naming_the_field(overrides, message):
    from nftsm.errors import ScenarioError
    from nftsm.scenario.schema import load_scenario

    with pytest.raises(ScenarioError, match=message):
        load_scenario("paper-sine", {**PLANNED, **overrides})


def test_a_planned_tracker_runs_in_the_python_loop_not_the_compiled_batch():
    from nftsm.scenario.schema import load_scenario
    from nftsm.simulation.batch import on_compiled_path

    planned = load_scenario("paper-sine", PLANNED)
    assert planned.in_python_loop and not on_compiled_path(planned)
    lqr = load_scenario("paper-sine", {**PLANNED, "kinematic.kind": "lqr"})
    assert not lqr.in_python_loop and on_compiled_path(lqr)


@pytest.mark.slow
def test_the_step_cost_of_a_planned_entrant_times_its_plans(nmpc):
    """The timed steps hold PLANS plans; the mean step carries them, the median does not."""
    from nftsm.scenario.schema import load_scenario
    from nftsm.studies.league.compute import PLANS, step_cost

    cost = step_cost(load_scenario("paper-sine", PLANNED), steps=10, warmup=5)
    record = cost.record()
    assert record["plan_calls"] == PLANS
    assert 0.0 < record["plan_ms_median"] <= record["plan_ms_p99"]
    assert cost.mean_us > cost.median_us


def test_a_league_with_an_nmpc_entrant_stops_before_any_run_without_casadi(without_casadi, tmp_path):
    from nftsm.errors import LeagueError
    from nftsm.studies.league.runner import run_league

    with pytest.raises(LeagueError, match=r"entrant 'nmpc\+pid' \(kinematic.kind='nmpc'\): .*pip install \"nftsm\[mpc\]\""):
        run_league("quick-league", tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.partial").exists()


def test_a_planned_controller_refuses_bad_arguments_by_name_and_passes_the_planners_own_errors(nmpc):
    """Arguments that are not numbers are the Controller's message; a NaN pose reaches the NMPC, whose
    own message names the state."""
    from nftsm import Controller
    from nftsm.errors import ScenarioError

    controller = Controller.from_scenario("paper-sine", overrides=PLANNED)
    with pytest.raises(ScenarioError, match=r"Controller.step: pose must be 3 numbers"):
        controller.step(0.0, ("a", 0.0, 0.0), (0.0, 0.0))
    with pytest.raises(ValueError, match=r"state must be 5 finite values"):
        controller.step(0.0, (math.nan, 0.0, 0.0), (0.0, 0.0))
