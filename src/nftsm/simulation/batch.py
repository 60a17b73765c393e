"""Many independent runs at once: one compiled call per chunk, parallel over robots.

Each chunk is one call of :func:`nftsm.kernel.rk4.rk4_robots`, which runs every robot's whole
trajectory in one ``prange`` iteration with the function a single run calls, so a robot's
result does not depend on the batch size, its place in the batch or the number of threads:
it is bit-identical to ``simulate`` of its scenario.

:func:`simulate_metrics` is the entry point of sweeps and Monte Carlo studies.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import groupby

import numpy as np

from nftsm.budget import check_memory
from nftsm.errors import SimulationDiverged
from nftsm.kernel import layout as L
from nftsm.kernel.lowering import build_parameters, initial_state
from nftsm.kernel.rk4 import STATUS_OK, rk4_robots
from nftsm.metrics import summary_metrics
from nftsm.result import Result, result_from_trace
from nftsm.scenario.schema import Scenario
from nftsm.simulation.single import raise_for_status, simulate

CHUNK = 32  # robots per compiled call: bounds the trace memory (about 5 MB per robot for 20 s at 1 ms)


def _batch_key(scenario: Scenario, params: np.ndarray):
    """Scenarios with the same key run in one compiled call: same law, array shapes and steps."""
    law = scenario.controller.law
    return (law.name, params.size, L.state_length(L.PLANT_CODES[scenario.robot.plant], scenario.estimator.nodes, len(law.state_names)),
            scenario.simulation.n_steps, scenario.estimator.nodes)


def simulate_batch(scenarios: Sequence[Scenario], threads: int | None = None) -> list[Result | SimulationDiverged]:
    """Simulate scenarios in compiled, parallel chunks; one Result (or the divergence) each, in order.

    Scenarios that need another path (``solve_ivp``, the MuJoCo plant) run one by one through
    :func:`~nftsm.simulation.single.simulate`. ``threads`` caps numba's threads for this call.
    """
    out: list = [None] * len(scenarios)

    def keep(index, outcome):
        if isinstance(outcome, Result) and outcome.provenance.get("batch"):  # views of reused buffers
            outcome = Result(signals={name: values.copy() for name, values in outcome.signals.items()},
                             weights=outcome.weights.copy(), scenario=outcome.scenario, provenance=outcome.provenance)
        out[index] = outcome

    _simulate_each(scenarios, threads, keep)
    return out


def _simulate_each(scenarios: Sequence[Scenario], threads: int | None, consume) -> None:
    """Simulate every scenario and call ``consume(index, outcome)`` for each (in no set order).

    ``outcome`` is a :class:`Result` or the :class:`SimulationDiverged`. A Result of the compiled
    path (``provenance["batch"]``) holds *views* of trace buffers that the next chunk
    overwrites: ``consume`` must use or copy it before returning.
    """
    import numba

    fast = []
    for index, scenario in enumerate(scenarios):
        if scenario.simulation.method == "rk4" and scenario.robot.plant != "mujoco":
            fast.append((index, scenario))
        else:
            try:
                consume(index, simulate(scenario))
            except SimulationDiverged as error:
                consume(index, error)
    # each scenario is lowered once: its parameters give the batch key and the chunk's rows
    lowered = [(index, scenario, build_parameters(scenario)) for index, scenario in fast]
    keyed = sorted(((_batch_key(s, p), i, s, p) for i, s, p in lowered), key=lambda item: (item[0], item[1]))
    previous_threads = numba.get_num_threads()
    if threads:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        for (_, p_len, n_len, n_steps, nodes), group in groupby(keyed, key=lambda item: item[0]):
            members = list(group)
            # one set of trace buffers per group, reused by its chunks: fresh ones cost a page
            # fault per 4 kB on first touch, which serialises the threads in the kernel
            size = min(CHUNK, len(members))
            check_memory(members[0][2], runs=size, copies=1)
            buffers = (np.empty((size, n_steps + 1, L.N_SIGNALS)), np.empty((size, n_steps + 1, 2 * nodes)))
            for start in range(0, len(members), CHUNK):
                _run_chunk(members[start:start + CHUNK], p_len, n_len, n_steps, nodes, buffers, consume)
    finally:
        numba.set_num_threads(previous_threads)


def _run_chunk(chunk, p_len, n_len, n_steps, nodes, buffers, consume):
    count = len(chunk)
    params = np.empty((count, p_len))
    states0 = np.empty((count, n_len))
    for row, (_, _, scenario, lowered) in enumerate(chunk):
        params[row] = lowered
        states0[row] = initial_state(scenario, params[row])
    traces = buffers[0][:count]
    weights = buffers[1][:count]
    statuses = np.zeros(count, dtype=np.int64)
    final_steps = np.zeros(count, dtype=np.int64)
    final_states = np.empty((count, n_len))
    law = chunk[0][2].controller.law.function_pointer()  # one law per batch key
    rk4_robots(law, params, states0, n_steps, traces, weights, statuses, final_steps, final_states)
    for row, (_, index, scenario, _) in enumerate(chunk):
        if statuses[row] != STATUS_OK:
            try:
                raise_for_status(int(statuses[row]), final_steps[row] * scenario.simulation.dt, final_states[row], scenario)
            except SimulationDiverged as error:
                consume(index, error)
            continue
        consume(index, result_from_trace(scenario, traces[row], weights[row], {"seed": scenario.estimator.seed, "batch": True},
                                         copy=False))


def simulate_metrics(scenarios: Sequence[Scenario], threads: int | None = None) -> list[dict[str, float]]:
    """Simulate each scenario (compiled, in parallel) and return its :func:`~nftsm.metrics.summary_metrics`.

    A run that diverges does not stop the batch: its row has ``diverged = 1.0``,
    ``diverged_time`` set, and NaN metrics. Every row has the same keys.

    Parameters
    ----------
    scenarios : sequence of Scenario
    threads : int, optional
        Cap on numba's threads (default: all).

    Returns
    -------
    list of dict
        One dict per scenario, in order.
    """
    rows: list = [None] * len(scenarios)

    def measure(index, outcome):
        if isinstance(outcome, SimulationDiverged):
            rows[index] = {"diverged": 1.0, "diverged_time": outcome.time}
        else:
            rows[index] = {**summary_metrics(outcome), "diverged": 0.0, "diverged_time": float("nan")}

    _simulate_each(scenarios, threads, measure)
    keys = list(_metric_keys())
    return [{key: row.get(key, float("nan")) for key in keys} for row in rows]


def _metric_keys():
    from nftsm.metrics import POSE_ERRORS, SPEED_ERRORS, TORQUES

    for name in POSE_ERRORS + SPEED_ERRORS:
        for prefix in ("iae", "ise", "itae", "rms", "residual", "settle"):
            yield f"{prefix}_{name}"
    for name in TORQUES:
        yield f"max_abs_{name}"
        yield f"chattering_{name}"
    yield from ("max_abs_tau", "effort", "chattering_grid_s", "pose_tolerance", "speed_tolerance", "diverged", "diverged_time")
