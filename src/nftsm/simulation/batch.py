"""Many independent runs at once: one compiled call per chunk, parallel over robots.

Each chunk is one call of :func:`nftsm.kernel.rk4.rk4_robots` (traces, for
:func:`simulate_batch`) or :func:`nftsm.kernel.rk4.rk4_robots_metrics` (metrics only, for
:func:`simulate_metrics`), which run every robot's whole trajectory in one ``prange`` iteration
with the loop a single run calls; or, for 64 or more robots of one lane shape (fewer once this
process has run that shape's kernel: :func:`_worth_lockstep`), of their lockstep forms
:func:`nftsm.kernel.lockstep.driver.rk4_lockstep` and :func:`~nftsm.kernel.lockstep.driver.rk4_lockstep_metrics`,
which do the same arithmetic. So a robot's result does not depend on the batch size, its place
in the batch or the number of threads: it is bit-identical to ``simulate`` of its scenario, and
its metrics equal :func:`~nftsm.metrics.summary_metrics` of that run.

:func:`simulate_metrics` is the entry point of sweeps, Monte Carlo studies and tuning. It
writes no trace: each robot's metrics are accumulated as it is integrated
(:mod:`nftsm.kernel.online_metrics`), so a chunk holds a few kB per robot instead of its trace.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator, Sequence
from itertools import groupby

import numpy as np

from nftsm.budget import check_memory
from nftsm.errors import SimulationDiverged
from nftsm.jit.intrinsics import LANES
from nftsm.kernel import layout as L
from nftsm.kernel.kinds import loop_callbacks
from nftsm.kernel.lockstep.driver import kernel_loaded, rk4_lockstep, rk4_lockstep_metrics
from nftsm.kernel.lockstep.shapes import lockstep_keys
from nftsm.kernel.lowering import build_parameters, initial_state
from nftsm.kernel.online_metrics import RUN_METRIC_NAMES, RUN_METRICS
from nftsm.kernel.rk4 import STATUS_OK, rk4_robots, rk4_robots_metrics
from nftsm.metrics import METRICS_DICT_EXTRAS, metrics_dict, run_settings, summary_metrics, uniform_grid_step
from nftsm.result import Result, result_from_trace
from nftsm.scenario.schema import Scenario
from nftsm.simulation.single import raise_for_status, simulate

CHUNK = 32  # robots per compiled call with traces: bounds the trace memory (about 5 MB per robot for 20 s at 1 ms)
METRICS_CHUNK = 1024  # robots per compiled call of metrics only: a few kB each (parameters, states, metrics)

#: The keys of every row of :func:`simulate_metrics`, in order: those of :func:`~nftsm.metrics.summary_metrics`, then the divergence.
METRIC_KEYS = RUN_METRIC_NAMES + METRICS_DICT_EXTRAS + ("diverged", "diverged_time")


def on_compiled_path(scenario: Scenario) -> bool:
    """Whether the scenario runs in the compiled batch (fixed-step RK4, not the MuJoCo plant, not in the
    Python loop: not sensed, torque-driven, its tracker planning nothing)."""
    return scenario.simulation.method == "rk4" and scenario.robot.plant != "mujoco" and not scenario.in_python_loop


def check_metrics_memory(scenario: Scenario) -> int:
    """Estimated peak trace bytes of one run of :func:`simulate_metrics`, checked against the memory budget.

    A run of the compiled path keeps no trace (0); the others simulate a whole Result
    (:func:`nftsm.budget.check_memory`, :class:`~nftsm.errors.BudgetError` over the budget).
    """
    return 0 if on_compiled_path(scenario) else check_memory(scenario)


def _batch_key(scenario: Scenario, params: np.ndarray):
    """Scenarios with the same key run in one compiled call: the same functions (law and maths mode, reference
    and disturbance kinds, :func:`nftsm.kernel.kinds.loop_callbacks`), array shapes and steps."""
    law = scenario.controller.law
    return ((law.name, scenario.simulation.math, scenario.reference.kind, scenario.disturbance.kinds, scenario.kinematic.kind), params.size, L.state_length(L.PLANT_CODES[scenario.robot.plant], scenario.estimator.nodes, len(law.state_names)),
            scenario.simulation.n_steps, scenario.estimator.nodes)


def simulate_batch(scenarios: Sequence[Scenario], threads: int | None = None,
                   lockstep: bool = True) -> list[Result | SimulationDiverged]:
    """Simulate scenarios in compiled, parallel chunks; one Result (or the divergence) each, in order.

    Scenarios that need another path (``solve_ivp``, the MuJoCo plant) run one by one through
    :func:`~nftsm.simulation.single.simulate`. ``threads`` caps numba's threads for this call.
    With ``lockstep``, robots that can run in lockstep (:mod:`nftsm.kernel.lockstep`: at least
    :data:`~nftsm.jit.intrinsics.LANES` of one shape, time step and reference, or fewer as
    :func:`_worth_lockstep` allows, whose traces for ``LANES`` robots per thread fit the memory
    budget) do, in calls of ``LANES`` robots per thread; their Results are the same bit for bit
    either way.
    """
    out: list = [None] * len(scenarios)

    _simulate_each(scenarios, threads, out.__setitem__, lockstep)
    return out


def _simulate_slow(scenario: Scenario) -> Result | SimulationDiverged:
    try:
        return simulate(scenario)
    except SimulationDiverged as error:
        return error


def _compiled_groups(scenarios: Sequence[Scenario], slow: Callable[[int, Scenario], None]) -> Iterator[tuple[tuple, list]]:
    """The scenarios of the compiled path, lowered and grouped by batch key: ``(key, [(key, index, scenario, params)])``.

    The others are passed to ``slow(index, scenario)`` first. Each scenario is lowered once: its
    parameters give the batch key and the chunk's rows.
    """
    fast = []
    for index, scenario in enumerate(scenarios):
        if on_compiled_path(scenario):
            fast.append((index, scenario))
        else:
            slow(index, scenario)
    lowered = [(index, scenario, build_parameters(scenario)) for index, scenario in fast]
    keyed = sorted(((_batch_key(s, p), i, s, p) for i, s, p in lowered), key=lambda item: (item[0], item[1]))
    for key, group in groupby(keyed, key=lambda item: item[0]):
        yield key, list(group)


@contextlib.contextmanager
def _numba_threads(threads: int | None):
    """Cap numba's threads to ``threads`` (if given) for the block."""
    import numba

    previous_threads = numba.get_num_threads()
    if threads:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        numba.set_num_threads(previous_threads)


def _simulate_each(scenarios: Sequence[Scenario], threads: int | None, consume, lockstep: bool = False) -> None:
    """Simulate every scenario and call ``consume(index, outcome)`` for each (in no set order).

    ``outcome`` is a :class:`Result` or the :class:`SimulationDiverged`. ``lockstep`` as
    :func:`simulate_batch`.
    """
    import numba

    with _numba_threads(threads):
        for (_, p_len, n_len, n_steps, nodes), members in _compiled_groups(scenarios, lambda i, s: consume(i, _simulate_slow(s))):
            params = np.array([member[3] for member in members])
            for shape, rows in _lockstep_groups(params, members[0][2], lockstep, traces=True):
                part = [members[row] for row in rows]
                chunk = CHUNK if shape is None else LANES * numba.get_num_threads()
                if shape is not None and not _fits_memory(part[0][2], chunk):
                    shape, chunk = None, CHUNK
                # one set of trace buffers per part, reused by its chunks: fresh ones cost a page
                # fault per 4 kB on first touch, which serialises the threads in the kernel
                size = min(chunk, len(part))
                check_memory(part[0][2], runs=size, copies=1)
                buffers = (np.empty((size, n_steps + 1, L.N_SIGNALS)), np.empty((size, n_steps + 1, 2 * nodes)))
                for start in range(0, len(part), chunk):
                    _run_chunk(part[start:start + chunk], p_len, n_len, n_steps, buffers, consume, shape)


def _fits_memory(scenario: Scenario, runs: int) -> bool:
    """Whether the traces of ``runs`` runs of ``scenario`` fit the memory budget (:func:`nftsm.budget.check_memory`)."""
    from nftsm.errors import BudgetError

    try:
        check_memory(scenario, runs=runs, copies=1)
    except BudgetError:
        return False
    return True


def _chunk_inputs(chunk, p_len: int, n_len: int):
    """The stacked parameters and initial states of a chunk."""
    params = np.empty((len(chunk), p_len))
    states0 = np.empty((len(chunk), n_len))
    for row, (_, _, scenario, lowered) in enumerate(chunk):
        params[row] = lowered
        states0[row] = initial_state(scenario, params[row])
    return params, states0


def _loop_callbacks(chunk):
    """The C callbacks of the chunk's functions (one set per batch key), for the one-by-one
    kernels. Only they take them: under fast maths the law's is compiled in each process
    (:meth:`~nftsm.control.registry.Law.function_pointer`), which a lockstep chunk never pays."""
    return loop_callbacks(chunk[0][2])


def _divergence(status: int, step: int, state: np.ndarray, scenario: Scenario) -> SimulationDiverged:
    """The error :func:`simulate` raises for a robot that stopped with ``status``."""
    try:
        raise_for_status(status, step * scenario.simulation.dt, state, scenario)
    except SimulationDiverged as error:
        return error
    raise AssertionError(f"status {status} is not a divergence")  # pragma: no cover - raise_for_status raises for every status != 0


def _chunk_outputs(count, n_len):
    """The kernel's per-robot outputs of a chunk: statuses, last steps, last states."""
    return np.zeros(count, dtype=np.int64), np.zeros(count, dtype=np.int64), np.empty((count, n_len))


def _run_chunk(chunk, p_len, n_len, n_steps, buffers, consume, shape=None):
    """The chunk's robots with traces: in lockstep for a ``shape`` (:func:`~nftsm.kernel.lockstep.driver.rk4_lockstep`),
    else one by one (:func:`~nftsm.kernel.rk4.rk4_robots`); ``consume`` of each one's outcome."""
    count = len(chunk)
    params, states0 = _chunk_inputs(chunk, p_len, n_len)
    traces = buffers[0][:count]
    weights = buffers[1][:count]
    statuses, final_steps, final_states = _chunk_outputs(count, n_len)
    if shape is None:
        rk4_robots(_loop_callbacks(chunk), params, states0, n_steps, traces, weights, statuses, final_steps, final_states)
    else:
        rk4_lockstep(shape, params, states0, n_steps, traces, weights, statuses, final_steps, final_states)
    for row, (_, index, scenario, _) in enumerate(chunk):
        if statuses[row] != STATUS_OK:
            consume(index, _divergence(int(statuses[row]), final_steps[row], final_states[row], scenario))
            continue
        # copies: the buffers are reused by the next chunk
        consume(index, result_from_trace(scenario, traces[row], weights[row].copy(), {"seed": scenario.estimator.seed, "batch": True}))


def simulate_metrics(scenarios: Sequence[Scenario], threads: int | None = None, pose_tolerance: float = 1e-2,
                     speed_tolerance: float = 1e-3, chattering_grid: float = 1e-3, lockstep: bool = True) -> list[dict[str, float]]:
    """Simulate each scenario (compiled, in parallel) and return its :func:`~nftsm.metrics.summary_metrics`.

    Runs of the compiled path keep no trace: their metrics are accumulated as they are
    integrated (:func:`nftsm.kernel.rk4.rk4_robots_metrics`) and equal ``summary_metrics`` of
    their :func:`simulate` run. The others (``solve_ivp``, the MuJoCo plant) are simulated
    whole and measured with ``summary_metrics``.

    A run that diverges does not stop the batch: its row has ``diverged = 1.0``,
    ``diverged_time`` set, and NaN metrics. Every row has the keys :data:`METRIC_KEYS`.

    Parameters
    ----------
    scenarios : sequence of Scenario
    threads : int, optional
        Cap on numba's threads (default: all).
    pose_tolerance, speed_tolerance, chattering_grid : float
        As :func:`~nftsm.metrics.summary_metrics`.
    lockstep : bool
        Run robots that can in lockstep (:mod:`nftsm.kernel.lockstep`): at least
        :data:`~nftsm.jit.intrinsics.LANES` of one shape, time step and reference, or fewer as
        :func:`_worth_lockstep` allows. Their rows are the same bit for bit either way; False
        runs every robot on its own (for comparisons).

    Returns
    -------
    list of dict
        One dict per scenario, in order.
    """
    tolerances = (pose_tolerance, speed_tolerance, chattering_grid)
    rows: list = [None] * len(scenarios)

    def slow(index, scenario):
        outcome = _simulate_slow(scenario)
        rows[index] = (_diverged_row(outcome.time) if isinstance(outcome, SimulationDiverged)
                       else _row(summary_metrics(outcome, *tolerances)))

    with _numba_threads(threads):
        for (_, p_len, n_len, n_steps, _), members in _compiled_groups(scenarios, slow):
            for start in range(0, len(members), METRICS_CHUNK):
                _run_metrics_chunk(members[start:start + METRICS_CHUNK], p_len, n_len, n_steps, tolerances, rows, lockstep)
    return rows


def _row(metrics: dict[str, float]) -> dict[str, float]:
    return {**metrics, "diverged": 0.0, "diverged_time": math.nan}


def _diverged_row(time: float) -> dict[str, float]:
    row = dict.fromkeys(METRIC_KEYS, math.nan)
    row["diverged"] = 1.0
    row["diverged_time"] = time
    return row


def _lockstep_groups(params: np.ndarray, scenario: Scenario, lockstep: bool, traces: bool = False) -> list[tuple]:
    """The chunk's rows as ``[(shape, row indices)]``: robots that share a
    :func:`~nftsm.kernel.lockstep.shapes.lockstep_key` run in lockstep (``shape``, a
    :class:`~nftsm.kernel.lockstep.shapes.LaneShape`) when there are enough of them
    (:func:`_worth_lockstep` of the kernel that keeps ``traces`` or metrics); the others one by
    one (``shape`` None). ``scenario`` is one of the rows' (they share a batch key: the law and the kinds)."""
    law = scenario.controller.law
    keys = lockstep_keys(params, law, scenario.reference.kind, scenario.disturbance.kinds) if lockstep else [None] * len(params)
    groups: dict = {}
    for row, key in enumerate(keys):
        groups.setdefault(key, []).append(row)
    scalar = groups.pop(None, [])
    out = []
    for key, members in groups.items():
        if _worth_lockstep(key[0], len(members), law, traces):
            out.append((key[0], np.array(members)))
        else:
            scalar += members
    if scalar:
        out.append((None, np.array(sorted(scalar))))
    return out


def _worth_lockstep(shape, count: int, law, traces: bool = False) -> bool:
    """Whether ``count`` robots of a lockstep ``shape`` run in lockstep rather than one by one.

    At least :data:`~nftsm.jit.intrinsics.LANES` do. Fewer (a chunk's padded lanes then repeat
    a robot) do when this process has run the shape's kernel, so nothing compiles: from
    :data:`SHORT_GROUP` robots, where a padded chunk costs about what they cost one by one
    (docs/design-notes.md), and at any count under fast maths while the law's fast twin, which
    the one-by-one kernel would compile or load from the disk cache first, is not made yet. A
    sweep's last, short chunk takes the kernel its other chunks loaded.
    """
    if count >= LANES:
        return True
    if not kernel_loaded(shape, traces):
        return False
    return count >= SHORT_GROUP[shape.fast] or (shape.fast and not law.pointer_compiled("fast"))


#: Robots from which a group shorter than :data:`~nftsm.jit.intrinsics.LANES` runs in lockstep
#: (its kernel loaded), by fast maths: about where a padded chunk costs what its robots cost one
#: by one, which is sooner under fast maths (docs/design-notes.md, "Sweeps and their memory").
SHORT_GROUP = {True: LANES // 4, False: LANES // 2}


def _run_metrics_chunk(chunk, p_len, n_len, n_steps, tolerances, rows, lockstep=True):
    """The chunk's robots in lockstep (:func:`~nftsm.kernel.lockstep.driver.rk4_lockstep_metrics`) where
    they can, else :func:`~nftsm.kernel.rk4.rk4_robots_metrics`; writes each robot's row into ``rows``."""
    count = len(chunk)
    pose_tolerance, speed_tolerance, chattering_grid = tolerances
    params, states0 = _chunk_inputs(chunk, p_len, n_len)
    dts = params[:, L.P_DT].tolist()
    # the kernel's times are step * dt: samples 0 .. n_steps * dt, known before the run
    settings = np.array([run_settings(dt, 0.0, n_steps * dt, pose_tolerance, speed_tolerance, chattering_grid, n_steps + 1)
                         for dt in dts]).reshape(count, 4)
    metrics = np.empty((count, RUN_METRICS))
    statuses, final_steps, final_states = _chunk_outputs(count, n_len)
    outputs = (metrics, statuses, final_steps, final_states)
    for shape, members in _lockstep_groups(params, chunk[0][2], lockstep):
        selected = [array[members] for array in (params, states0, settings)] + [array[members] for array in outputs]
        if shape is None:
            rk4_robots_metrics(_loop_callbacks(chunk), *selected[:2], n_steps, *selected[2:])
        else:
            rk4_lockstep_metrics(shape, *selected[:2], n_steps, *selected[2:])
        for array, result in zip(outputs, selected[3:]):
            array[members] = result
    for row, (_, index, scenario, _) in enumerate(chunk):
        if statuses[row] != STATUS_OK:
            rows[index] = _diverged_row(_divergence(int(statuses[row]), final_steps[row], final_states[row], scenario).time)
            continue
        grid_s = uniform_grid_step(dts[row], n_steps + 1, chattering_grid)
        rows[index] = _row(metrics_dict(metrics[row], grid_s, pose_tolerance, speed_tolerance))
