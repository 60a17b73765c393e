"""Running chunks: the task that simulates one chunk of runs, and the metrics added to its rows.

:func:`run_chunk` is what a Dask worker executes (pickled by reference, so it must stay
importable as ``nftsm.studies.sweep.chunks.run_chunk``); it depends only on its arguments.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

#: Derived metrics added to every row: name -> (how, component metrics).
DERIVED_METRICS: dict[str, tuple[str, tuple[str, ...]]] = {
    "itae_pose": ("sum", ("itae_x_e", "itae_y_e", "itae_theta_e")),
    "iae_pose": ("sum", ("iae_x_e", "iae_y_e", "iae_theta_e")),
    "ise_pose": ("sum", ("ise_x_e", "ise_y_e", "ise_theta_e")),
    "itae_speed": ("sum", ("itae_e1", "itae_e2")),
    "settle_pose": ("max", ("settle_x_e", "settle_y_e", "settle_theta_e")),
    "settle_speed": ("max", ("settle_e1", "settle_e2")),
}

#: Short objective names accepted wherever a metric is named.
METRIC_ALIASES = {"itae": "itae_pose", "iae": "iae_pose", "ise": "ise_pose", "settle": "settle_pose"}


def run_chunk(base: dict[str, Any], overrides: Sequence[dict[str, Any]]) -> list[dict[str, float]]:
    """Metrics of one chunk of runs: one :func:`~nftsm.simulation.batch.simulate_metrics` call.

    This is the task a Dask worker executes; it depends only on its arguments. Inside a Dask
    worker the compiled batch uses as many threads as the worker has (one per worker in the
    ``--workers`` LocalCluster), so workers sharing a machine do not oversubscribe its cores.

    Parameters
    ----------
    base : dict
        The base scenario as a dict (``Scenario.to_dict()``).
    overrides : sequence of dict
        Dotted-key overrides, one per run.

    Returns
    -------
    list of dict
        Metrics of each run, in order.
    """
    from nftsm.scenario.schema import scenario_from_dict
    from nftsm.simulation.batch import simulate_metrics

    scenario = scenario_from_dict(base)
    return simulate_metrics([scenario.with_overrides(item) for item in overrides], threads=dask_worker_threads())


def dask_worker_threads() -> int | None:
    """Threads of the Dask worker running this task, or ``None`` outside a worker."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return None
    state = getattr(worker, "state", worker)
    return int(getattr(state, "nthreads", 0)) or None


def add_derived_metrics(row: dict[str, float]) -> dict[str, float]:
    """Return ``row`` with :data:`DERIVED_METRICS` added (NaN when a component is missing).

    ``itae_pose = itae_x_e + itae_y_e + itae_theta_e`` (mixed units, m s^2 and rad s^2, as is
    usual for a scalar tracking index); ``settle_pose`` is the largest pose settle time (NaN
    if any pose error never settles).
    """
    out = dict(row)
    for name, (how, parts) in DERIVED_METRICS.items():
        if name in out:
            continue
        values = [float(row.get(part, math.nan)) for part in parts]
        if any(math.isnan(v) for v in values):
            out[name] = math.nan
        else:
            out[name] = sum(values) if how == "sum" else max(values)
    return out


def resolve_metric(name: str) -> str:
    """Map an objective alias (``itae``) to its metric column (``itae_pose``)."""
    return METRIC_ALIASES.get(name, name)


def plan_chunks(todo: Iterable[int], chunk_size: int) -> list[tuple[int, int]]:
    """Cut run indices into contiguous ``(start, stop)`` chunks, aligned to ``chunk_size``.

    Parameters
    ----------
    todo : iterable of int
        Sorted run indices still to run.
    chunk_size : int

    Returns
    -------
    list of (int, int)
    """
    chunks: list[tuple[int, int]] = []
    start = previous = None
    for run in todo:
        if start is not None and (run != previous + 1 or run % chunk_size == 0):
            chunks.append((start, previous + 1))
            start = None
        if start is None:
            start = run
        previous = run
    if start is not None:
        chunks.append((start, previous + 1))
    return chunks
