"""Batches in lockstep (nftsm.kernel.lockstep): the same robots, the same bits, a vectorised loop."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nftsm.jit.intrinsics import LANES, lane_column, stack_vector
from nftsm.kernel import layout as L
from nftsm.kernel.lockstep import driver
from nftsm.kernel.lockstep.codegen import kernel_module, module_source
from nftsm.kernel.lockstep.driver import compiled_lane_loops, lane_loop_ir
from nftsm.kernel.lockstep.shapes import KEY_FIELDS, lane_shape, lockstep_key, lockstep_keys
from nftsm.scenario.schema import load_scenario
from nftsm.simulation.batch import SHORT_GROUP, _lockstep_groups, simulate_metrics


def monte_carlo(count, seed=3, **overrides):
    """``count`` paper-sine runs of 0.5 s with random disturbance, mismatch and initial errors."""
    rng = np.random.default_rng(seed)
    scenarios = []
    for _ in range(count):
        scenarios.append(load_scenario("paper-sine", {
            "simulation.duration": 0.5, "disturbance.kind": "paper",
            "disturbance.paper.amplitude": [float(a) for a in rng.uniform(0.0, 2.0, 3)],
            "disturbance.paper.phase": [float(a) for a in rng.uniform(0.0, 2 * np.pi, 3)],
            "mismatch.m": float(rng.uniform(0.8, 1.2)), "mismatch.I": float(rng.uniform(0.8, 1.2)),
            "initial_error.pose": [float(v) for v in rng.normal([0.1, -0.2, -0.1], 0.1)],
            "initial_error.speed": [float(v) for v in rng.uniform([-0.1, 0.0], [0.3, 0.4])],
            **overrides,
        }))
    return scenarios


def shape_of(scenario, params=None):
    """The lane shape of a scenario (its lowered parameters, or ``params``)."""
    from nftsm.kernel.lowering import build_parameters

    params = build_parameters(scenario) if params is None else params
    return lane_shape(params, scenario.controller.law, scenario.reference.kind, scenario.disturbance.kinds)


def key_of(scenario, params):
    return lockstep_key(params, scenario.controller.law, scenario.reference.kind, scenario.disturbance.kinds)


def assert_rows_identical(rows, expected):
    assert len(rows) == len(expected)
    for row, reference in zip(rows, expected):
        assert row.keys() == reference.keys()
        for key in row:
            assert row[key] == reference[key] or (np.isnan(row[key]) and np.isnan(reference[key])), key


@pytest.mark.slow
@pytest.mark.parametrize("overrides", [
    {},  # the paper's law and networks, libm
    {"simulation.math": "fast"},
    # a law with its own state, under two disturbance kinds (evaluated robot by robot)
    {"controller.kind": "super_twisting", "disturbance.kind": ["paper", "step"],
     "disturbance.step.value": [0.2, -0.1, 0.05], "disturbance.step.start": 0.2},
    {"controller.kind": "smc", "estimator.kind": "none"},
    # the PID's anti-windup holding its integrals while the torque saturates
    {"controller.kind": "pid", "estimator.kind": "none", "actuator.torque_limit": 0.4},
], ids=["nftsm-libm", "nftsm-fast", "super_twisting-two-disturbances", "smc-no-estimator", "pid-saturated"])
def test_lockstep_rows_equal_the_one_by_one_rows_bit_for_bit(overrides):
    scenarios = monte_carlo(LANES + 9, **overrides)  # a full chunk and a padded one
    from nftsm.kernel.lowering import build_parameters

    groups = _lockstep_groups(np.array([build_parameters(s) for s in scenarios]), scenarios[0], True)
    assert [shape is not None for shape, _ in groups] == [True]  # they do run in lockstep
    assert_rows_identical(simulate_metrics(scenarios), simulate_metrics(scenarios, lockstep=False))


def test_a_robot_that_stops_keeps_its_time_and_the_others_run_on():
    scenarios = monte_carlo(LANES + 1, seed=5)
    scenarios[7] = scenarios[7].with_overrides({"simulation.state_bound": 0.5})  # |x| passes 0.5 m early
    scenarios[40] = scenarios[40].with_overrides({"mismatch.m": 1e-9})  # a controller that blows up
    rows = simulate_metrics(scenarios)
    assert_rows_identical(rows, simulate_metrics(scenarios, lockstep=False))
    assert rows[7]["diverged"] == 1.0 and 0.0 < rows[7]["diverged_time"] < 0.5
    assert sum(row["diverged"] for row in rows) >= 1 and rows[0]["diverged"] == 0.0


def test_robots_of_other_shapes_or_references_run_one_by_one():
    scenarios = monte_carlo(LANES) + monte_carlo(3, **{"reference.sine.amplitude": 0.5}) + [
        load_scenario("paper-sine", {"simulation.duration": 0.5, "simulation.control": "sampled", "disturbance.kind": "paper"})]
    from nftsm.kernel.lowering import build_parameters

    params = np.array([build_parameters(s) for s in scenarios])
    groups = _lockstep_groups(params, scenarios[0], True)
    assert len(groups) == 2
    assert groups[0][1].tolist() == list(range(LANES))
    assert groups[1][0] is None and groups[1][1].tolist() == [LANES, LANES + 1, LANES + 2, LANES + 3]
    assert key_of(scenarios[-1], params[-1]) is None  # sampled control
    assert key_of(scenarios[0], params[0]) != key_of(scenarios[0], params[LANES])
    assert_rows_identical(simulate_metrics(scenarios), simulate_metrics(scenarios, lockstep=False))


def test_lockstep_keys_are_the_keys_of_each_row_and_read_only_the_key_fields():
    from nftsm.kernel.lowering import build_parameters

    scenarios = monte_carlo(6) + monte_carlo(2, **{"reference.sine.amplitude": 0.5}) + monte_carlo(2, **{"simulation.math": "fast"}) + [
        load_scenario("paper-sine", {"simulation.duration": 0.5, "simulation.control": "sampled"}),
        load_scenario("paper-sine", {"simulation.duration": 0.5, "reference.kind": "waypoints",
                                     "reference.waypoints.points": [[0, 0], [1, 0.5], [2, 0]], "reference.waypoints.speed": 1.0}),
        load_scenario("paper-sine", {"simulation.duration": 0.5, "reference.kind": "waypoints",
                                     "reference.waypoints.points": [[0, 0], [1, 0.6], [2, 0]], "reference.waypoints.speed": 1.0})]
    law = scenarios[0].controller.law
    sines = [build_parameters(s) for s in scenarios[:-3]]  # the Monte Carlo rows (the paper disturbance)
    splines = [build_parameters(s) for s in scenarios[-2:]]
    for reference, params in (("sine", np.array(sines)), ("waypoints", np.array(splines))):
        assert lockstep_keys(params, law, reference, ("paper",)) == [lockstep_key(row, law, reference, ("paper",)) for row in params]
    assert len({repr(key) for key in lockstep_keys(np.array(splines), law, "waypoints", ())}) == 2  # the spline blocks differ
    # a change of any other field of the parameters leaves the key as it was
    row = sines[0]
    start = int(row[L.P_REFERENCE_OFFSET])
    reference_block = range(start, start + int(row[L.P_REFERENCE_LENGTH]))
    disturbance_header = range(int(row[L.P_DISTURBANCE_OFFSET]), int(row[L.P_DISTURBANCE_OFFSET]) + 2)
    for index in range(row.size):
        if index in KEY_FIELDS or index in reference_block or index in disturbance_header:
            continue
        changed = row.copy()
        changed[index] += 1.0
        assert lockstep_key(changed, law, "sine", ("paper",)) == lockstep_key(row, law, "sine", ("paper",)), index


@pytest.mark.parametrize("math_mode", ["libm", "fast"])
def test_a_short_group_runs_in_lockstep_once_its_kernel_ran_here(monkeypatch, math_mode):
    from nftsm.kernel.lowering import build_parameters

    monkeypatch.setattr(driver, "_LOADED", set())
    scenarios = monte_carlo(SHORT_GROUP[math_mode == "fast"], seed=8, **{"simulation.math": math_mode})
    law = scenarios[0].controller.law
    params = np.array([build_parameters(s) for s in scenarios])
    assert [shape for shape, _ in _lockstep_groups(params, scenarios[0], True)] == [None]  # its kernel has not run here
    simulate_metrics(monte_carlo(LANES, seed=9, **{"simulation.math": math_mode}))
    groups = _lockstep_groups(params, scenarios[0], True)
    assert [shape is not None for shape, _ in groups] == [True]
    assert_rows_identical(simulate_metrics(scenarios), simulate_metrics(scenarios, lockstep=False))
    # fewer run one by one, unless the one-by-one kernel would compile the law's fast twin first
    few = params[:SHORT_GROUP[math_mode == "fast"] - 1]
    monkeypatch.delitem(law._pointer, math_mode, raising=False)
    expected = [math_mode == "fast"]
    assert [shape is not None for shape, _ in _lockstep_groups(few, scenarios[0], True)] == expected
    law.function_pointer(math_mode)
    assert [shape is not None for shape, _ in _lockstep_groups(few, scenarios[0], True)] == [False]


@pytest.mark.slow
def test_the_fast_lane_loop_is_vectorised_and_calls_nothing_but_intrinsics():
    shape = shape_of(load_scenario("paper-sine", {"simulation.math": "fast", "disturbance.kind": "paper"}))
    ir = lane_loop_ir(shape)
    body = ir[ir.index("define"):]
    body = body[:body.index("\n}\n")]  # the lane loop function itself
    assert re.search(r"<[48] x double>", body), "the lane loop is no longer vectorised"
    called = set(re.findall(r"call [^@]*@([\w.$]+)", body))
    assert all(name.startswith("llvm.") for name in called), called
    assert "exp" not in "".join(called)  # the RBF's exponentials are inline polynomials under fast


@pytest.mark.slow
@pytest.mark.parametrize("name", ["metrics_update", "state_check"])
def test_the_metric_update_and_the_state_check_are_lane_loops_too(name):
    ir = lane_loop_ir(shape_of(load_scenario("paper-sine", {"simulation.math": "fast", "disturbance.kind": "paper"})), name)
    body = ir[ir.index("define"):]
    body = body[:body.index("\n}\n")]
    assert re.search(r"<[48] x double>", body), f"{name} is no longer vectorised"
    assert not re.search(r"call [^@]*@_ZN", body), "it calls a compiled function instead of inlining it"


@pytest.mark.slow
@pytest.mark.parametrize("keep_trace", [False, True], ids=["metrics", "trace"])
def test_each_chunk_kernel_calls_only_its_own_record_loop(keep_trace):
    """numba prunes the other branch of run_chunk: the metrics kernel links no trace loop (and
    compiles none), the trace kernel no metrics loop."""
    from numba import njit, types

    shape = shape_of(load_scenario("paper-sine", {"disturbance.kind": "paper"}))
    compiled_lane_loops(shape, keep_trace)
    module = kernel_module(shape)
    kernel = module.run_chunk_trace if keep_trace else module.run_chunk_metrics
    copy = njit(error_model="numpy")(kernel.py_func)  # compiled here: a kernel loaded from the cache keeps no IR
    f2, f3, i1 = (types.Array(types.float64, 2, "C"), types.Array(types.float64, 3, "C"), types.Array(types.int64, 1, "C"))
    copy.compile((f2, f2, types.int64, f2, f2, f3, f3, i1, i1, f2))
    ir = copy.inspect_llvm(copy.signatures[0])
    own, other = ("lanes_trace", "lanes_record") if keep_trace else ("lanes_record", "lanes_trace")
    assert own in ir and other not in ir
    assert ("metrics_update" in ir) is not keep_trace


def test_the_generated_source_unrolls_the_nodes_and_names_only_package_functions():
    shape = shape_of(load_scenario("paper-sine"))
    source = module_source(shape)
    assert source.count("rbf_activation(") == 3 * 2 * shape.nodes  # both channels, in lanes, lanes_record and lanes_trace
    assert "for j" not in source and "range(LANES)" in source
    assert "math." not in source  # no equation is written in the generated code


def test_shapes_the_lockstep_kernel_does_not_cover():
    for overrides in ({"simulation.control": "sampled"}, {"robot.plant": "full"}, {"controller.kind": "nftsm_robust"},
                      {"controller.kind": "kinematic_only"}, {"estimator.inputs": ["e", "v"]}):
        assert shape_of(load_scenario("paper-sine", overrides)) is None, overrides
    assert shape_of(load_scenario("paper-sine")) is not None


def test_stack_vector_holds_what_is_written():
    from numba import njit

    @njit
    def roundtrip(a, b):
        v = stack_vector(3)
        v[0] = a
        v[1] = b
        v[2] = a * b
        return v[0] + v[1] + v[2], v.shape[0]

    assert roundtrip(2.0, 5.0) == (17.0, 3)


def test_lane_column_views_one_lane_of_a_flat_block():
    from numba import njit

    @njit
    def column_of(block, lane):
        view = lane_column(block, lane, 3)
        view[1] = -1.0  # writes through to the block
        return view.copy(), view.shape[0]

    block = np.arange(3.0 * LANES)
    values, length = column_of(block, 5)
    assert length == 3 and values.tolist() == [5.0, -1.0, 2.0 * LANES + 5]
    assert block[LANES + 5] == -1.0 and np.count_nonzero(block == -1.0) == 1


def test_layout_offsets_in_the_generated_source_match_the_layout():
    shape = shape_of(load_scenario("paper-sine"))
    source = module_source(shape)
    assert "PT[L.P_K1 * LANES + i]" in source and "RATE[4 * LANES + i]" in source  # the layout's names, not numbers
    header = source.split("def lanes(")[0]
    assert f"CENTRES = {int(shape.centres_offset)}" in header and f"LAW_SETTINGS = {int(shape.law_offset)}" in header


@pytest.mark.slow
@given(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(-7.0, 7.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
@settings(max_examples=200, deadline=None)
def test_an_inlined_twin_computes_what_its_original_computes_bit_for_bit(x, y, theta, v, w):
    from nftsm.jit.mathmode import inlined_twin
    from nftsm.kernel.closed_loop import speed_errors

    reference = (0.1, 0.2, 0.3, 1.0, 0.5, 0.05, -0.02)
    arguments = (x, y, theta, math.cos(theta), math.sin(theta), v, w, reference, 2.0, 3.0, 4.0, 1.0, False, False)
    assert inlined_twin(speed_errors)(*arguments) == speed_errors(*arguments)


@pytest.mark.slow
def test_the_fast_twin_of_a_law_takes_fastmaths_power():
    from nftsm.control.nftsm import nftsm_reaching_law
    from nftsm.dynamics.powers import sig_power
    from nftsm.jit import fastmath
    from nftsm.jit.mathmode import fast_twin

    twin = fast_twin(nftsm_reaching_law)
    assert twin.py_func.__globals__["sig_power"] is fastmath.sig_power
    assert nftsm_reaching_law.py_func.__globals__["sig_power"] is sig_power  # the original is untouched
    for e in (0.3, -0.02, 1e-9, 0.0):
        assert twin(e, 1.0, 1.0, 7.0, 5.0, 1.0, 3.0) == pytest.approx(nftsm_reaching_law(e, 1.0, 1.0, 7.0, 5.0, 1.0, 3.0),
                                                                     rel=1e-14, abs=1e-300)


def test_the_sweep_commands_default_chunk_is_the_sweeps_default():
    from click.testing import CliRunner

    from nftsm.cli.main import main
    from nftsm.studies.sweep import DEFAULT_CHUNK_SIZE

    assert DEFAULT_CHUNK_SIZE % LANES == 0
    assert f"default: {DEFAULT_CHUNK_SIZE};" in CliRunner().invoke(main, ["sweep", "--help"]).output


def test_a_cache_folder_that_cannot_be_written_falls_back_to_the_temporary_directory(tmp_path):
    import os
    import tempfile

    from nftsm.jit.codegen import written

    blocked = tmp_path / "file-not-folder"
    blocked.write_text("")  # a file where the folder would be: mkdir fails whatever the user
    path = written(blocked / "lockstep", "lanes_test.py", "x = 1\n")
    assert path.parent == Path(tempfile.gettempdir()) / f"nftsm-lockstep-{os.getuid()}"
    assert path.read_text() == "x = 1\n"
    assert written(tmp_path / "ok", "lanes_test.py", "y = 2\n") == tmp_path / "ok" / "lanes_test.py"


def test_a_spline_reference_is_shared_by_its_points_and_a_law_gain_does_not_split_a_chunk():
    from nftsm.kernel.lowering import build_parameters

    def key(points, alpha=1.0):
        scenario = load_scenario("paper-sine", {"reference.kind": "waypoints", "reference.waypoints.points": points, "simulation.duration": 2.0,
                                                "controller.nftsm.alpha": alpha})
        return key_of(scenario, build_parameters(scenario))

    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert key(square) == key(square, alpha=2.0)  # the law's settings are per robot
    assert key(square) != key([[0, 0], [1, 0], [1, 1.5], [0, 1]])  # another path is another reference


def test_every_disturbance_kind_of_a_shape_is_summed_in_the_lane_loop():
    shapes = {kind: shape_of(load_scenario("paper-sine", {"disturbance.kind": kind})) for kind in ("paper", "step", "none")}
    both = shape_of(load_scenario("paper-sine", {"disturbance.kind": ["step", "paper"]}))
    assert [name for name, _, _ in shapes["paper"].disturbances] == ["paper"] and shapes["paper"].disturbed
    assert [name for name, _, _ in both.disturbances] == ["paper", "step"]  # the registry's order, whatever the list's
    assert not shapes["none"].disturbed
    lane_loop = module_source(both).split("def disturbances")[1].split("def state_check")[0]
    assert lane_loop.count("TORQUE_") == 2 and "for i in range(LANES)" in lane_loop
    assert "TORQUE_0 = inlined_twin(get_disturbance('paper').torque)" in module_source(both)
    assert "TORQUE_" not in module_source(shapes["none"]).split("def disturbances")[1].split("def state_check")[0]


def _same_bits(a, b):
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.slow
@pytest.mark.parametrize("overrides", [{}, {"simulation.math": "fast"}], ids=["libm", "fast"])
def test_simulate_batch_in_lockstep_gives_the_results_of_simulate_bit_for_bit(overrides):
    from nftsm.errors import SimulationDiverged
    from nftsm.kernel.lowering import build_parameters
    from nftsm.simulation.batch import simulate_batch
    from nftsm.simulation.single import simulate

    scenarios = monte_carlo(LANES + 5, seed=11, **overrides)
    scenarios[3] = scenarios[3].with_overrides({"simulation.state_bound": 0.5})  # stops early, out of bound
    scenarios[50] = scenarios[50].with_overrides({"mismatch.m": 1e-9})  # a controller that blows up
    groups = _lockstep_groups(np.array([build_parameters(s) for s in scenarios]), scenarios[0], True)
    assert [shape is not None for shape, _ in groups] == [True]
    batch = simulate_batch(scenarios, threads=2)
    diverged = 0
    for scenario, outcome in zip(scenarios, batch):
        try:
            single = simulate(scenario)
        except SimulationDiverged as error:
            assert isinstance(outcome, SimulationDiverged) and str(outcome) == str(error)
            diverged += 1
            continue
        assert outcome.signals.keys() == single.signals.keys()
        assert all(_same_bits(outcome[name], single[name]) for name in single.signals)
        assert _same_bits(outcome.weights, single.weights)
    assert diverged >= 1 and isinstance(batch[3], SimulationDiverged)


def test_a_batch_result_owns_its_arrays():
    """The lockstep batch reuses its trace buffers from call to call: a Result must not see the next call's robots."""
    from nftsm.simulation.batch import simulate_batch

    scenarios = monte_carlo(3 * LANES, seed=12)
    first, *_, last = simulate_batch(scenarios, threads=1)  # three calls of 64 robots, one buffer
    assert not np.shares_memory(first["x"], last["x"]) and not np.shares_memory(first.weights, last.weights)
    again = simulate_batch(scenarios[:1])[0]
    assert all(_same_bits(first[name], again[name]) for name in again.signals)
