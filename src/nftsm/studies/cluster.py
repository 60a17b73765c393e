"""A study's Dask client: a local cluster of single-threaded worker processes, or an existing scheduler.

The sweeps (``nftsm sweep --workers N`` / ``--scheduler ADDRESS``) and the league's judging
(``nftsm league --workers N`` / ``--scheduler ADDRESS``) run their parts through
:func:`dask_client`. A local cluster listens on the loopback only, without a dashboard; an
existing scheduler is any Dask ``distributed`` scheduler the workers of which can import nftsm
and read the study's files (a shared folder, or the shipped scenarios).
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator


def require_distributed(error: type[Exception]):
    """The ``distributed`` module, or ``error`` naming the extra that installs it."""
    try:
        import distributed
    except ImportError:
        raise error("--workers and --scheduler need Dask: pip install 'nftsm[dask]' (dask[distributed])") from None
    return distributed


def check_workers_or_scheduler(workers, scheduler, error: type[Exception]) -> None:
    """Refuse ``workers`` that is not an integer >= 1, or both ``workers`` and ``scheduler``, with ``error``;
    with either, check that Dask is installed."""
    if workers is not None and scheduler is not None:
        raise error("choose one of --workers (a local Dask cluster) and --scheduler (an existing one)")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise error(f"workers must be an integer >= 1 (or None: in this process); got workers={workers!r}")
    if scheduler is not None and not (isinstance(scheduler, str) and scheduler):
        raise error(f"scheduler must be a Dask scheduler address such as 'tcp://127.0.0.1:8786'; got scheduler={scheduler!r}")
    if workers is not None or scheduler is not None:
        require_distributed(error)


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler: str | None, error: type[Exception]) -> Iterator[tuple]:
    """``(distributed, client)`` for the block: on a new local cluster of ``workers`` single-threaded
    processes (closed after it), or on the scheduler at ``scheduler``.

    Raises
    ------
    error
        Dask is not installed, or the scheduler cannot be reached within 10 s (naming its address).
    """
    distributed = require_distributed(error)
    cluster = None
    if scheduler is None:
        cluster = distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", silence_logs=logging.ERROR,
            # no dashboard, and the scheduler's HTTP endpoints on a free loopback port (not 8787)
            scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
        )
        client = distributed.Client(cluster)
    else:
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as reason:
            raise error(f"cannot reach the Dask scheduler at {scheduler!r}: {reason}") from None
    try:
        yield distributed, client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
