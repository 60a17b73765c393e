"""Simulation of the closed loop: compiled fixed-step RK4 (continuous or sampled control) and
scipy's ``solve_ivp`` (continuous control), both on the functions of :mod:`nftsm.kernel.closed_loop`.

Sampled control (a digital controller): every ``sample_time`` the law reads the state, its
torques are held until the next sample, and its own state (RBF weights, integrals) advances by
one forward-Euler step of its update law. Continuous control evaluates the law at every RK4
stage, as the paper's continuous-time analysis assumes (docs/paper-decisions.md#d15 and #d16 explain why
chattering must be judged under sampled control).

A run stops with :class:`SimulationDiverged`, giving the time and the state, as soon as a state
component is NaN/Inf or exceeds ``simulation.state_bound``.
"""

from __future__ import annotations

import importlib
import time

import numpy as np

from nftsm.budget import check_memory
from nftsm.errors import SimulationDiverged, SingularControl
from nftsm.kernel import layout as L
from nftsm.kernel.kinds import loop_addresses, loop_callbacks
from nftsm.kernel.lowering import build_parameters, initial_state, state_names
from nftsm.kernel.rk4 import (
    STATUS_NOT_FINITE,
    STATUS_OK,
    STATUS_SINGULAR,
    continuous_rate,
    record_states,
    rk4_span,
    rk4_trajectory,
    span_work,
    state_status,
)
from nftsm.result import Result, csv_rows, package_versions, result_from_trace
from nftsm.scenario.schema import Scenario, load_scenario

__all__ = ["raise_for_status", "simulate", "simulate_to_folder", "state_names"]

PLANT_SIMULATORS = {"mujoco": "nftsm.simulation.mujoco:simulate_mujoco"}
"""Plants simulated outside the RK4 kernel: ``robot.plant`` -> ``"module:function"`` of a
``function(scenario) -> Result``, imported on first use (so this module imports none of them)."""


def raise_for_status(status: int, time_s: float, state: np.ndarray, scenario: Scenario) -> None:
    """Raise the error a kernel status (``STATUS_*`` of :mod:`nftsm.kernel.rk4`) stands for; nothing on success."""
    if status == STATUS_OK:
        return
    if status == STATUS_SINGULAR:
        message = scenario.controller.law.singularity_message(scenario.controller.settings)
        raise SingularControl(message, time_s, state, state_names(scenario))
    reason = "state is not finite (NaN or Inf)" if status == STATUS_NOT_FINITE else (
        f"a state component exceeds simulation.state_bound={scenario.simulation.state_bound:g}"
    )
    raise SimulationDiverged(reason, time_s, state, state_names(scenario))


def simulate(scenario: Scenario | str, overrides: dict | list[str] | None = None) -> Result:
    """Simulate one scenario.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario, or a shipped name / TOML path for :func:`~nftsm.scenario.schema.load_scenario`.
    overrides : dict or list of str, optional
        Dotted-key overrides applied first.

    Returns
    -------
    Result

    Raises
    ------
    SimulationDiverged
        NaN/Inf or a state beyond ``simulation.state_bound``, with the time and the state.
    ScenarioError
        The scenario does not validate (it is validated again here, whatever built it).
    BudgetError
        The run's trace would exceed the memory budget (:mod:`nftsm.budget`); nothing is allocated.
        :func:`simulate_to_folder` streams such a run to disk instead.
    """
    if not isinstance(scenario, Scenario) or overrides:
        scenario = load_scenario(scenario, overrides)
    else:  # a Scenario changed without validation (model_construct, object.__setattr__) must not run
        scenario = load_scenario(scenario)
    check_memory(scenario)
    if scenario.in_python_loop:
        from nftsm.simulation.sensed import simulate_sensed

        return simulate_sensed(scenario)
    if scenario.robot.plant in PLANT_SIMULATORS:
        module, function = PLANT_SIMULATORS[scenario.robot.plant].split(":")
        return getattr(importlib.import_module(module), function)(scenario)
    sim = scenario.simulation
    params = build_parameters(scenario)
    state0 = initial_state(scenario, params)
    nodes = scenario.estimator.nodes
    n_steps = sim.n_steps
    trace = np.empty((n_steps + 1, L.N_SIGNALS))
    weight_trace = np.empty((n_steps + 1, 2 * nodes))
    started = time.perf_counter()
    if sim.method == "rk4":
        status, step, state = rk4_trajectory(loop_callbacks(scenario), params, state0, n_steps, trace, weight_trace)
        raise_for_status(status, step * sim.dt, state, scenario)
    else:
        _solve_ivp(scenario, params, state0, trace, weight_trace)
    wall = time.perf_counter() - started
    provenance = {"versions": package_versions(), "seed": scenario.estimator.seed, "wall_time_s": wall}
    return result_from_trace(scenario, trace, weight_trace, provenance)


def _solve_ivp(scenario, params, state0, trace, weight_trace):
    from scipy.integrate import solve_ivp

    sim = scenario.simulation
    times = np.arange(sim.n_steps + 1) * sim.dt
    bound = sim.state_bound

    signals = np.zeros(L.SIGNAL_BUFFER)
    kinds = loop_callbacks(scenario)
    addresses = loop_addresses(kinds)

    def rate(t, y):
        value = continuous_rate(addresses, t, y, params, signals)
        if signals[L.S_EVENT] != 0.0:
            raise_for_status(STATUS_SINGULAR, t, y, scenario)
        return value

    def diverged(t, y):
        return 0.0 if state_status(y, bound) else 1.0

    diverged.terminal = True
    solution = solve_ivp(
        rate, (0.0, times[-1]), state0, method=sim.ivp_method, t_eval=times, rtol=sim.rtol, atol=sim.atol,
        events=diverged,
    )
    if solution.status != 0 or solution.y.shape[1] != times.size:
        t_fail = float(solution.t[-1]) if solution.t.size else 0.0
        y_fail = solution.y[:, -1] if solution.y.size else state0
        if solution.t_events and solution.t_events[0].size:
            t_fail, y_fail = float(solution.t_events[0][0]), solution.y_events[0][0]
        status = state_status(y_fail, bound) or STATUS_NOT_FINITE
        if solution.status == -1 and state_status(y_fail, bound) == 0:
            raise SimulationDiverged(f"solve_ivp failed ({solution.message})", t_fail, y_fail, state_names(scenario))
        raise_for_status(status, t_fail, y_fail, scenario)
    record_states(kinds, params, times, np.ascontiguousarray(solution.y.T), trace, weight_trace)
    events = np.flatnonzero(trace[:, L.S_EVENT])
    if events.size:
        raise_for_status(STATUS_SINGULAR, float(times[events[0]]), solution.y[:, events[0]], scenario)


STREAM_CHUNK_ROWS = 50_000
"""Most rows a streamed run holds at once (:func:`simulate_to_folder`)."""
STREAM_BYTES_PER_VALUE = 80
"""Bytes per value a chunk takes at its peak: its trace, the stacked block and its CSV text."""
METRIC_SIGNALS = ("t", "x_e", "y_e", "theta_e", "e1", "e2", "tau1", "tau2")
"""The columns :func:`nftsm.metrics.summary_metrics` reads: all a streamed run keeps whole."""


def stream_chunk_rows(scenario: Scenario) -> int:
    """Rows per chunk of a streamed run: :data:`STREAM_CHUNK_ROWS`, fewer if a chunk would take
    more than a quarter of the memory budget (at least 100)."""
    from nftsm.budget import memory_budget, output_columns, output_rows

    fitting = int(memory_budget() / 4 / (output_columns(scenario) * STREAM_BYTES_PER_VALUE))
    return max(1, min(output_rows(scenario), STREAM_CHUNK_ROWS, max(100, fitting)))


class _Unwrap:
    """:func:`numpy.unwrap` of a series given in consecutive chunks, bit-identical to one call."""

    def __init__(self):
        self.last = None
        self.total = None

    def __call__(self, q: np.ndarray) -> np.ndarray:
        x = q if self.last is None else np.concatenate(([self.last], q))
        dd = np.diff(x)
        ddmod = np.mod(dd + np.pi, 2 * np.pi) - np.pi
        np.copyto(ddmod, np.pi, where=(ddmod == -np.pi) & (dd > 0))
        correction = ddmod - dd
        np.copyto(correction, 0, where=abs(dd) < np.pi)
        total = np.cumsum(correction) if self.total is None else np.cumsum(np.concatenate(([self.total], correction)))[1:]
        up = np.array(q, copy=True)
        if self.last is None:
            up[1:] = q[1:] + total
        else:
            up[:] = q + total
        if q.size:
            self.last = q[-1]
        if total.size:
            self.total = total[-1]
        return up


def simulate_to_folder(scenario: Scenario | str, out, overwrite: bool = False, overrides: dict | list[str] | None = None,
                       chunk_rows: int | None = None) -> dict[str, float]:
    """Simulate one scenario streamed to the run folder ``out``, for runs too long to hold.

    The RK4 kernel integrates ``chunk_rows`` grid times at a time (:func:`stream_chunk_rows` by
    default), resumed between chunks with its state, work arrays and held input
    (:func:`nftsm.kernel.rk4.rk4_span`), and each chunk's rows are appended to ``timeseries.csv``.
    The folder holds what :meth:`Result.save` and ``nftsm run`` write (``timeseries.csv``
    byte-identical to that of :func:`simulate`'s Result, ``metrics.json`` equal; the
    provenance adds ``stream``), whole or absent (:func:`nftsm.folders.staged_folder`). Only the
    columns the metrics read (:data:`METRIC_SIGNALS`) are kept whole, so the memory is about
    ``8 x 8`` bytes per row plus one chunk, against ``2 x 8 x`` all columns for :func:`simulate`.

    Parameters
    ----------
    scenario : Scenario or str
        As for :func:`simulate`; ``simulation.method = "rk4"`` and the analytic plant.
    out : str or Path
        The run folder.
    overwrite : bool
        Replace a run already in ``out``.
    overrides : dict or list of str, optional
        Dotted-key overrides applied first.
    chunk_rows : int, optional
        Rows per chunk.

    Returns
    -------
    dict
        :func:`nftsm.metrics.summary_metrics` of the run (also written as ``metrics.json``).

    Raises
    ------
    ScenarioError
        The scenario does not validate, or is not simulated by the RK4 kernel.
    BudgetError
        The metric columns exceed the memory budget, or the CSV the disk budget.
    SimulationDiverged
        As for :func:`simulate`; nothing is written.
    ResultFolderError
        As for :meth:`Result.save`.
    """
    import json
    from pathlib import Path

    from nftsm.budget import BYTES_PER_VALUE, check_disk, memory_budget, output_rows
    from nftsm.errors import BudgetError, ScenarioError
    from nftsm.folders import check_run_target, staged_folder
    from nftsm.metrics import summary_metrics
    from nftsm.result import _write_named, expected_columns

    scenario = load_scenario(scenario, overrides) if (not isinstance(scenario, Scenario) or overrides) else load_scenario(scenario)
    sim = scenario.simulation
    if scenario.robot.plant in PLANT_SIMULATORS or sim.method != "rk4":
        raise ScenarioError(
            f"a streamed run needs simulation.method = \"rk4\" and an analytic robot.plant; got method {sim.method!r}, "
            f"plant {scenario.robot.plant!r}: run it without streaming"
        )
    rows = output_rows(scenario)
    kept = rows * len(METRIC_SIGNALS) * BYTES_PER_VALUE
    if kept > memory_budget():
        raise BudgetError(
            f"a streamed run of {rows - 1} steps keeps {len(METRIC_SIGNALS)} columns for its metrics, about "
            f"{kept / 2**30:.3g} GiB; the memory budget is {memory_budget() / 2**30:.3g} GiB: use a shorter "
            "simulation.duration or a larger simulation.dt, or raise the budget with NFTSM_MEMORY_BUDGET_GIB"
        )
    out = Path(out)
    check_run_target(out, overwrite)
    check_disk(scenario, out)
    chunk = int(chunk_rows) if chunk_rows is not None else stream_chunk_rows(scenario)
    if chunk < 1:
        raise ValueError(f"chunk_rows must be >= 1; got {chunk_rows!r}")
    chunk = min(chunk, rows)
    params = build_parameters(scenario)
    state = initial_state(scenario, params)
    nodes = scenario.estimator.nodes
    n_steps = sim.n_steps
    kinds = loop_callbacks(scenario)
    work = span_work(params, state)
    held = np.zeros(2)
    trace = np.empty((chunk, L.N_SIGNALS))
    weight_trace = np.empty((chunk, 2 * nodes))
    index = {name: L.SIGNALS.index(name) for name in METRIC_SIGNALS}
    kept_columns = {name: np.empty(rows) for name in METRIC_SIGNALS}
    unwrap = _Unwrap()
    theta_r = L.SIGNALS.index("theta_r")
    stream = {"chunk_rows": chunk, "chunks": 0}

    def csv_chunks():
        yield ",".join(expected_columns(scenario)) + "\n"
        for first in range(0, rows, chunk):
            count = min(chunk, rows - first)
            status, step = rk4_span(kinds, params, state, first, count, n_steps, held, trace, weight_trace, work)
            raise_for_status(status, step * sim.dt, state, scenario)
            block = np.column_stack((trace[:count], weight_trace[:count]))
            block[:, theta_r] = unwrap(trace[:count, theta_r])
            for name, i in index.items():
                kept_columns[name][first:first + count] = block[:, i]
            stream["chunks"] += 1
            yield csv_rows(block)

    started = time.perf_counter()
    with staged_folder(out, overwrite) as stage:
        _write_named(stage, out, "timeseries.csv", csv_chunks())
        wall = time.perf_counter() - started
        provenance = {"versions": package_versions(), "seed": scenario.estimator.seed, "wall_time_s": wall, "stream": stream}
        metrics = summary_metrics(Result(signals=kept_columns, weights=np.empty((rows, 2, 0)), scenario=scenario))
        _write_named(stage, out, "scenario.toml", [scenario.to_toml()])
        _write_named(stage, out, "provenance.json", [json.dumps(provenance, indent=2, sort_keys=True) + "\n"])
        _write_named(stage, out, "metrics.json", [json.dumps(metrics, indent=2, allow_nan=True) + "\n"])
    return metrics
