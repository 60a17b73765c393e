"""Size budgets, checked before memory or disk is touched.

A run holds its trace (one row per output time, :data:`~nftsm.kernel.layout.N_SIGNALS` signals
plus ``2 * estimator.nodes`` RBF weights, 8 bytes each) twice at its peak (the kernel's trace and
the Result's columns), and ``nftsm run`` writes about 24 bytes per value of CSV. Before a run
allocates, these estimates are compared with the budgets below; over budget the run is refused
with the estimate and the way out (for one RK4 run, streaming it to disk with ``nftsm run
--stream``; a shorter ``simulation.duration`` or a larger ``simulation.dt``). The CSV is
written in chunks, never built in memory. A streamed run
(:func:`nftsm.simulation.single.simulate_to_folder`) holds one chunk of rows and the eight
columns its metrics read. A batch of metrics only (:func:`nftsm.simulation.batch.simulate_metrics`:
sweeps, Monte Carlo, tuning) keeps no trace on the compiled path, so only its other runs are
checked (:func:`nftsm.simulation.batch.check_metrics_memory`).

Budgets (environment variables, in GiB, read at each check):

* ``NFTSM_MEMORY_BUDGET_GIB`` (default 4): the memory a run's (or a batch chunk's) traces may take.
* ``NFTSM_DISK_BUDGET_GIB`` (default 4): the size of one ``timeseries.csv``; also never more than
  the free space of the output folder's file system.

Sweeps have bounded counts instead: at most :data:`~nftsm.studies.sweep.spec.MAX_RUNS` runs and
:data:`~nftsm.studies.sweep.spec.MAX_GRID_NUM` values per ``{ low, high, num }`` axis; plans are
drawn lazily, so ``--limit`` bounds the work before anything is drawn.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from nftsm.errors import BudgetError

BYTES_PER_VALUE = 8
CSV_BYTES_PER_VALUE = 24
DEFAULT_BUDGET_GIB = 4.0


def _budget(variable: str) -> float:
    raw = os.environ.get(variable, "")
    if not raw:
        return DEFAULT_BUDGET_GIB * 2**30
    try:
        value = float(raw)
    except ValueError:
        raise BudgetError(f"environment variable {variable} must be a number of GiB; got {raw!r}") from None
    if not value > 0:
        raise BudgetError(f"environment variable {variable} must be > 0 GiB; got {raw!r}")
    return value * 2**30


def memory_budget() -> float:
    """The memory budget (bytes) of one run's traces."""
    return _budget("NFTSM_MEMORY_BUDGET_GIB")


def disk_budget() -> float:
    """The largest ``timeseries.csv`` (bytes) a run may write."""
    return _budget("NFTSM_DISK_BUDGET_GIB")


def output_rows(scenario) -> int:
    """Rows of a run's time series: one per ``simulation.dt`` (per ``sample_time`` for the MuJoCo plant), plus t = 0."""
    sim = scenario.simulation
    if scenario.robot.plant == "mujoco":
        return int(round(sim.duration / sim.sample_time)) + 1
    return sim.n_steps + 1


def output_columns(scenario) -> int:
    """Values per row: the signals and the two channels' RBF weights."""
    from nftsm.kernel.layout import N_SIGNALS

    return N_SIGNALS + 2 * scenario.estimator.nodes


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def _way_out(scenario, factor: float) -> str:
    sim = scenario.simulation
    return (f"use a shorter simulation.duration (at most about {sim.duration / factor:.4g} s) or a larger simulation.dt, "
            f"or raise the budget with {{}}")


STREAM_WAY_OUT = ("stream it to disk in chunks with nftsm run ... --stream "
                  "(nftsm.simulation.single.simulate_to_folder in Python), or ")


def check_memory(scenario, runs: int = 1, copies: int = 2) -> int:
    """The estimated peak bytes of ``runs`` traces of ``scenario``; :class:`BudgetError` over the budget.

    The message of a single run names the streamed path (``nftsm run --stream``) as a way out.
    """
    estimate = output_rows(scenario) * output_columns(scenario) * BYTES_PER_VALUE * runs * copies
    budget = memory_budget()
    if estimate > budget:
        what = "a run" if runs == 1 else f"a batch of {runs} runs"
        stream = STREAM_WAY_OUT if runs == 1 and scenario.robot.plant != "mujoco" and scenario.simulation.method == "rk4" else ""
        raise BudgetError(
            f"{what} of {output_rows(scenario) - 1} steps x {output_columns(scenario)} signals needs about {_gib(estimate)} "
            f"of memory; the budget is {_gib(budget)}: " + stream
            + _way_out(scenario, estimate / budget).format("NFTSM_MEMORY_BUDGET_GIB")
        )
    return estimate


def check_disk(scenario, folder: str | Path) -> int:
    """The estimated bytes of the run's ``timeseries.csv``; :class:`BudgetError` over the budget or the free space."""
    estimate = output_rows(scenario) * output_columns(scenario) * CSV_BYTES_PER_VALUE
    budget = disk_budget()
    if estimate > budget:
        raise BudgetError(
            f"timeseries.csv of {output_rows(scenario)} rows x {output_columns(scenario)} columns would be about {_gib(estimate)}; "
            f"the disk budget is {_gib(budget)}: " + _way_out(scenario, estimate / budget).format("NFTSM_DISK_BUDGET_GIB")
        )
    existing = Path(folder).absolute()
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    try:
        free = shutil.disk_usage(existing).free
    except OSError:
        return estimate
    if estimate > free:
        raise BudgetError(
            f"timeseries.csv would be about {_gib(estimate)} but {existing} has {_gib(free)} free: "
            "free some space, choose another --out, or " + _way_out(scenario, estimate / max(free, 1)).split(", or raise")[0]
        )
    return estimate
