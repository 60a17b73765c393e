"""Executing a sweep: :func:`run_sweep` runs the chunks still to do, in process or on Dask.

It checks the options and every run's scenario first, then runs the chunks not yet in the
output folder, writes each as a part file when it finishes, and merges, summarises and plots.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nftsm.errors import BudgetError, SweepError, SweepInterrupted
from nftsm.files import write_atomic
from nftsm.folders import FolderLock, remove_leftovers
from nftsm.scenario.schema import ScenarioError
from nftsm.studies.cluster import check_workers_or_scheduler, dask_client
from nftsm.studies.sweep.chunks import METRIC_ALIASES, add_derived_metrics, plan_chunks, resolve_metric, run_chunk
from nftsm.studies.sweep.plan import INDEX_COLUMNS, Plan, Sweep, build_plan, load_sweep
from nftsm.studies.sweep.store import (
    LOCK_NAME,
    check_pyarrow,
    merge_parts,
    prepare_folder,
    scan_parts,
    write_parquet,
    write_part,
)
from nftsm.studies.sweep.summary import summarize, write_figures

DEFAULT_CHUNK_SIZE = 128  # two lockstep chunks of nftsm.jit.intrinsics.LANES robots, one per core of a 2-core machine


class _Progress:
    def __init__(self, total: int, done: int, enabled: bool, label: str):
        self.bar = None
        if not enabled:
            return
        try:
            from tqdm.auto import tqdm
        except ImportError:  # pragma: no cover - tqdm is part of the sweep extra
            tqdm = None
        if tqdm is not None:
            self.bar = tqdm(total=total, initial=done, unit="run", desc=label, dynamic_ncols=True, smoothing=0.1)

    def update(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _execute_in_process(jobs, task, on_done) -> None:
    for chunk, base, overrides in jobs:
        on_done(chunk, task(base, overrides))


def _execute_dask(jobs, task, on_done, *, workers: int | None, scheduler: str | None, retries: int, plan_hash: str) -> None:
    with dask_client(workers, scheduler, SweepError) as (distributed, client):
        futures = {}
        for chunk, base, overrides in jobs:
            future = client.submit(
                task, base, overrides, key=f"nftsm-chunk-{plan_hash[:12]}-{chunk[0]}-{chunk[1]}", retries=retries, pure=False
            )
            futures[future] = chunk
        for future in distributed.as_completed(futures):
            # forgotten once written: a held future keeps its rows in the worker's memory
            on_done(futures.pop(future), future.result())
            future.release()


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out : Path
    runs_path : Path
        The merged table ``runs.parquet``.
    n_runs : int
        Runs in the merged table (the requested ones).
    n_total : int
        Runs of the whole sweep.
    n_ran : int
        Runs simulated in this call (the rest were finished before).
    seconds : float
        Wall time of this call.
    summary : str
        The Markdown summary.
    files : list of Path
    """

    out: Path
    runs_path: Path
    n_runs: int
    n_total: int
    n_ran: int
    seconds: float
    summary: str
    files: list[Path]


def run_sweep(
    sweep: Sweep | str | Path | dict[str, Any],
    out: str | Path,
    *,
    limit: int | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    resume: bool = False,
    overwrite: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    retries: int = 2,
    progress: bool = True,
    figures: bool = True,
    objective: str | None = None,
    base_overrides: dict[str, Any] | Sequence[str] | None = None,
    _task: Callable[[dict, list], list] | None = None,
) -> SweepOutcome:
    """Run a sweep into ``out``: part files, merged ``runs.parquet``, summary and figures.

    Parameters
    ----------
    sweep : Sweep, str, Path or dict
        A loaded sweep, a shipped sweep name, a TOML path or a dict.
    out : str or Path
        Output folder (new, empty, or holding this sweep with ``resume``).
    limit : int, optional
        Run only the first ``limit`` runs.
    chunk_size : int
        Runs per task (one :func:`~nftsm.simulation.batch.simulate_metrics` call and one part file).
    resume : bool
        Continue a sweep in ``out``: finished chunks are kept and not redone.
    overwrite : bool
        Discard the sweep results in ``out`` first.
    workers : int, optional
        Run on a Dask ``LocalCluster`` of this many single-threaded worker processes.
    scheduler : str, optional
        Address of an existing Dask scheduler to run on (nftsm must be installed on its workers).
    retries : int
        Dask retries of a chunk whose task raised (a killed worker is retried by Dask anyway).
    progress : bool
        Show a progress bar (tqdm, on stderr).
    figures : bool
        Write ``figures/*.png``.
    objective : str, optional
        Overrides ``[summary] objective``.
    base_overrides : dict or list of str, optional
        Extra overrides of the base scenario (only when ``sweep`` is not already loaded).

    Returns
    -------
    SweepOutcome

    Raises
    ------
    SweepError
        Bad sweep or options, or ``out`` holding something else.
    SweepInterrupted
        On Ctrl-C; finished chunks stay in ``out/parts`` for ``resume``.
    """
    started = time.perf_counter()
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep, base_overrides)
    elif base_overrides:
        raise SweepError("base_overrides apply when loading; pass them to load_sweep")
    check_workers_or_scheduler(workers, scheduler, SweepError)
    if chunk_size < 1:
        raise SweepError(f"chunk size must be >= 1; got {chunk_size}")
    if limit is not None and limit < 1:
        raise SweepError(f"limit must be >= 1; got {limit}")
    check_pyarrow()  # the merge writes Parquet; not imported until then (parts are numpy archives)
    summary_spec = sweep.spec.summary
    if objective is not None:
        summary_spec = summary_spec.model_copy(update={"objective": objective})
    _check_metric_names([summary_spec.objective, *summary_spec.metrics])
    plan = build_plan(sweep)
    n_target = plan.n_runs if limit is None else min(limit, plan.n_runs)
    _validate_runs(plan, n_target)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} is a file, not a folder")
    with FolderLock(out / LOCK_NAME, out):
        return _run_locked(sweep, plan, out, n_target, summary_spec, started, chunk_size=chunk_size, resume=resume,
                           overwrite=overwrite, workers=workers, scheduler=scheduler, retries=retries, progress=progress,
                           figures=figures, task=_task)


def _run_locked(sweep, plan, out, n_target, summary_spec, started, *, chunk_size, resume, overwrite, workers, scheduler,
                retries, progress, figures, task) -> SweepOutcome:
    """:func:`run_sweep` once ``out`` is locked: prepare the folder, run the chunks still to do, merge."""
    for folder in (out, out / "figures"):
        remove_leftovers(folder)  # writes killed before they finished
    prepare_folder(out, plan, resume, overwrite)
    parts = out / "parts"
    finished = scan_parts(parts, plan.plan_hash)
    done = np.zeros(n_target, dtype=bool)
    for start, stop in finished:
        done[start:min(stop, n_target)] = True
    chunks = plan_chunks(np.flatnonzero(~done).tolist(), chunk_size)
    base_dict = sweep.base.to_dict()
    jobs = ((chunk, base_dict, [plan.overrides(r) for r in range(*chunk)]) for chunk in chunks)
    bar = _Progress(n_target, int(done.sum()), progress, sweep.spec.name)
    ran = 0

    def on_done(chunk: tuple[int, int], rows: list[dict[str, float]]) -> None:
        nonlocal ran
        write_part(parts, plan, chunk, rows)
        ran += chunk[1] - chunk[0]
        bar.update(chunk[1] - chunk[0])

    task = task or run_chunk
    try:
        if chunks:
            if workers is None and scheduler is None:
                _execute_in_process(jobs, task, on_done)
            else:
                _execute_dask(jobs, task, on_done, workers=workers, scheduler=scheduler, retries=retries, plan_hash=plan.plan_hash)
    except KeyboardInterrupt:
        bar.close()
        kept = int(done.sum()) + ran
        raise SweepInterrupted(
            f"interrupted: {kept} of {n_target} runs are finished and kept in {parts}; "
            f"run the same command with --resume to do the other {n_target - kept}"
        ) from None
    finally:
        bar.close()
    table = merge_parts(out, plan, n_target)
    runs_path = out / "runs.parquet"
    write_parquet(runs_path, table)
    summary = summarize(table, plan, summary_spec)
    write_atomic(out / "summary.md", summary)
    files = [out / "plan.json", runs_path, out / "summary.md"]
    if figures:
        files += write_figures(table, plan, summary_spec, out / "figures")
    return SweepOutcome(
        out=out, runs_path=runs_path, n_runs=table.num_rows, n_total=plan.n_runs, n_ran=ran,
        seconds=time.perf_counter() - started, summary=summary, files=files,
    )


def _validate_runs(plan: Plan, n_target: int) -> None:
    """Every run is a valid scenario whose run fits the memory budget (a metrics-only run keeps no trace)."""
    from nftsm.simulation.batch import check_metrics_memory

    bad = []
    for run in range(n_target):
        try:
            check_metrics_memory(plan.scenario(run))
        except (ScenarioError, BudgetError) as error:
            bad.append((run, error))
            if len(bad) >= 3:
                break
    if bad:
        lines = [f"run {run} {plan.overrides(run)}: {str(error).splitlines()[-1].strip()}" for run, error in bad]
        raise SweepError(
            "some runs are not valid scenarios (narrow the ranges or distributions):\n  " + "\n  ".join(lines)
        )


def _check_metric_names(names: Sequence[str]) -> None:
    """Fail early on an objective or summary metric that no run will have."""
    known = metric_columns()
    unknown = [n for n in names if resolve_metric(n) not in known]
    if unknown:
        raise SweepError(
            f"unknown metric {', '.join(map(repr, unknown))}; allowed: {', '.join(sorted(known))} "
            f"(aliases: {', '.join(f'{a}={m}' for a, m in METRIC_ALIASES.items())})"
        )


def metric_columns() -> list[str]:
    """The metric columns of every run's row: :data:`~nftsm.simulation.batch.METRIC_KEYS`, the
    derived metrics and the index columns. Known without simulating: the sweep's main process
    compiles and loads no kernel (with ``--workers`` it runs none)."""
    from nftsm.simulation.batch import METRIC_KEYS

    return list(add_derived_metrics(dict.fromkeys(METRIC_KEYS, 0.0))) + list(INDEX_COLUMNS)
