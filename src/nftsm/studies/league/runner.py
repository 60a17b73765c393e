"""Running a league: :func:`run_league` tunes every entrant, judges it on every family, and writes the results.

The work is cut into parts: one per entrant's tuning (its best gains and its compute cost per
step) and one per entrant and family's judging (the runs of its tuned and untuned gains). Each
part is written atomically into the staging folder ``OUT.partial/`` (locked while a league
writes it) as soon as it is done, so an interrupted league, run again, does only the parts
still missing. Once every part is there, the output folder ``OUT`` is written whole or not
at all (:func:`nftsm.folders.staged_folder`), and ``OUT.partial/`` is removed.

``OUT`` holds:

``league.parquet``
    One row per run: entrant, variant (``tuned``/``untuned``), family, run, seed, the run's overrides and every metric.
``summary.csv``
    Per variant, family, metric, statistic and entrant: the interval and the shared rank (:mod:`nftsm.studies.league.summary`).
``table.md``, ``report.html``
    The ranked tables; the report adds Pareto plots (tracking error against torque rate and against compute per step).
``spec.toml``, ``tuning.json``, ``provenance.json``
    The league file; per entrant the trials, best gains and objective; machine, versions and wall time.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nftsm.errors import LeagueError
from nftsm.files import write_atomic
from nftsm.folders import FolderLock, check_output_target, remove_leftovers, staged_folder
from nftsm.studies.cluster import check_workers_or_scheduler, dask_client
from nftsm.studies.league.compute import step_cost
from nftsm.studies.league.families import get_family
from nftsm.studies.league.parts import judge_part_path, judge_part_text, league_json, read_part, tune_part_path
from nftsm.studies.league.recompute import finished_provenance, parse_parts, part_name, seed_parts
from nftsm.studies.league.seeds import check_disjoint, family_seed, training_seed
from nftsm.studies.league.spec import Entrant, League, LeagueSpec, add_league_metrics, load_league
from nftsm.studies.league.summary import SUMMARY_COLUMNS, summarize

PART_FORMAT = 1
"""Version of the part files; part of the staging folder's identity."""

COMMAND = "league"
"""The output-folder kind of :func:`nftsm.folders.staged_folder`."""


@dataclass(frozen=True)
class LeagueOutcome:
    """What :func:`run_league` did.

    Attributes
    ----------
    out : Path
    parts_done : int
        Parts computed in this call.
    parts_reused : int
        Parts found finished in ``OUT.partial/``.
    seconds : float
        Wall time of this call.
    table : str
        ``table.md``.
    files : list of Path
    """

    out: Path
    parts_done: int
    parts_reused: int
    seconds: float
    table: str
    files: list[Path]


def partial_folder(out: str | Path) -> Path:
    """The staging folder of the league written to ``out``: ``OUT.partial`` beside it."""
    out = Path(out)
    return out.with_name(out.name + ".partial")




class _Bar:
    def __init__(self, total: int, enabled: bool, label: str):
        self.bar = None
        if enabled:
            try:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=total, unit="part", desc=label, dynamic_ncols=True)
            except ImportError:  # pragma: no cover - tqdm is part of the sweep extra
                self.bar = None

    def update(self, label: str) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(label)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def training_conditions(league: League) -> tuple[int, list[dict[str, Any]]]:
    """The training seed and the tuning's conditions (:func:`nftsm.studies.tune.default_conditions`), the same for every entrant."""
    from nftsm.studies.tune import default_conditions

    seed = training_seed(league.spec.tuning.seed)
    return seed, default_conditions(league.base, league.spec.tuning.conditions, seed)


def judging_seeds(league: League) -> dict[str, int]:
    """Family name -> the seed of its draws (:func:`nftsm.studies.league.seeds.family_seed`)."""
    return {name: family_seed(league.spec.judging.seed, get_family(name).code) for name in league.spec.families}


def family_runs(league: League, family: str) -> list[dict[str, Any]]:
    """The overrides of the runs of ``family`` (its duration, if the spec sets one, included)."""
    spec = league.spec
    base = league.family_scenario(league.base, family)
    rng = np.random.default_rng(judging_seeds(league)[family])
    duration = spec.judging.duration_of(family)
    extra = {} if duration is None else {"simulation.duration": duration}
    return [{**extra, **item} for item in get_family(family).draw(base, rng, spec.judging.runs_of(family))]


def tune_part(league: League, entrant: Entrant, conditions: list[dict[str, Any]], seed: int, progress: bool) -> dict[str, Any]:
    """Tune one entrant (or, with no parameters, only measure it): the content of its tuning part.

    Every entrant gets the spec's trials, objective, aggregate, constraints and the same
    training conditions and seed. With no feasible trial the entrant's own gains are kept and
    ``fallback`` is set.
    """
    from nftsm.studies.tune import tune_gains

    tuning = league.spec.tuning
    weight = tuning.torque_rate_weight
    record: dict[str, Any] = {"entrant": entrant.name, "index": entrant.index, "params": list(entrant.spec.params)}
    if entrant.tuned:
        result = tune_gains(
            entrant.scenario, entrant.spec.param_names, objective=tuning.objective, constraints=list(tuning.constraints),
            trials=tuning.trials, conditions=conditions, aggregate=tuning.aggregate, ranges=entrant.spec.ranges,
            seed=seed, progress=progress, derive=lambda row: add_league_metrics(row, weight),
        )
        best = result.best
        record.update({
            "trials": len(result.trials),
            "baseline_gains": result.baseline.gains,
            "baseline_objective": result.baseline.objective,
            "baseline_feasible": result.baseline.feasible,
            "gains": best.gains if best is not None else result.baseline.gains,
            "best_objective": best.objective if best is not None else math.nan,
            "fallback": best is None,
            "feasible_trials": sum(1 for t in result.trials if t["feasible"]),
        })
        scenario = entrant.scenario.with_overrides(record["gains"])
    else:
        record.update({"trials": 0, "baseline_gains": {}, "baseline_objective": math.nan, "baseline_feasible": None,
                       "gains": {}, "best_objective": math.nan, "fallback": False, "feasible_trials": 0})
        scenario = entrant.scenario
    record.update(step_cost(scenario).record())
    return record


def judge_part(league: League, entrant: Entrant, family: str, gains: dict[str, float],
               simulate: Callable | None = None) -> list[dict[str, Any]]:
    """The runs of one entrant on one family: its tuned gains (when it tunes any) and its own gains, one batch.

    The tuned gains run every run of the family; the own gains of an entrant that tunes its
    gains run the first ``[judging] untuned_runs`` of them (all of them for an entrant that
    tunes nothing: they are its ranked runs).

    Returns
    -------
    list of dict
        One row per run: ``entrant``, ``variant``, ``family``, ``run``, ``seed``, ``overrides``
        (JSON text) and the metrics (:func:`~nftsm.studies.league.spec.add_league_metrics`).
    """
    from nftsm.simulation.batch import simulate_metrics

    simulate = simulate or simulate_metrics
    runs = family_runs(league, family)
    seed = judging_seeds(league)[family]
    own_runs = league.spec.judging.untuned_runs_of(family) if entrant.tuned else len(runs)
    variants = [("untuned", {}, own_runs)] + ([("tuned", gains, len(runs))] if entrant.tuned else [])
    scenarios, labels = [], []
    for variant, chosen, count in variants:
        for run, overrides in enumerate(runs[:count]):
            scenarios.append(entrant.scenario.with_overrides({**overrides, **chosen}))
            labels.append((variant, run, overrides))
    weight = league.spec.tuning.torque_rate_weight
    rows = []
    for (variant, run, overrides), metrics in zip(labels, simulate(scenarios)):
        row = {"entrant": entrant.name, "variant": variant, "family": family, "run": run, "seed": seed,
               "overrides": json.dumps(overrides, sort_keys=True)}
        row.update(add_league_metrics(metrics, weight))
        rows.append(row)
    return rows


def run_league(
    spec: League | LeagueSpec | str | Path | dict[str, Any],
    out: str | Path,
    *,
    resume: bool = True,
    overwrite: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    command: str | None = None,
    recompute: tuple[str, ...] | list[str] = (),
) -> LeagueOutcome:
    """Run a league into ``out``.

    Parameters
    ----------
    spec : League, LeagueSpec, str, Path or dict
        A loaded league, a spec, a shipped league name, a TOML path or a dict.
    out : str or Path
        Output folder: absent, empty, or (with ``overwrite``) an earlier league's.
    resume : bool
        Keep the finished parts of an interrupted run of the same league in ``OUT.partial/``
        (False: discard them first).
    overwrite : bool
        Replace an earlier league output in ``out``.
    workers : int, optional
        Judge the parts on a local Dask cluster of this many single-threaded worker processes
        (tuning runs in this process).
    scheduler : str, optional
        Judge the parts on the existing Dask cluster of this scheduler address (e.g.
        ``tcp://10.0.0.2:8786``) instead; its workers need nftsm and the spec's scenario file.
        Not with ``workers``.
    progress : bool
        Progress bars (tqdm, on stderr).
    command : str, optional
        The command line that ran the league, recorded beside its numbers.
    recompute : sequence of str, optional
        ``ENTRANT/FAMILY`` judging parts to compute again; every other part is kept from the
        finished league of the same spec in ``out``, which is replaced
        (:mod:`nftsm.studies.league.recompute`).

    Returns
    -------
    LeagueOutcome

    Raises
    ------
    LeagueError
        A bad spec or option, an entrant whose planner cannot be built (CasADi missing for the NMPC),
        ``OUT.partial/`` holding another league's parts with ``resume``, or ``recompute`` naming a
        part the spec does not have or without a finished league of the spec in ``out``.
    ResultFolderError
        ``out`` holds something else, or an earlier league without ``overwrite``.
    """
    started = time.perf_counter()
    load_start = os.getloadavg() if hasattr(os, "getloadavg") else None
    league = spec if isinstance(spec, League) else load_league(spec)
    check_workers_or_scheduler(workers, scheduler, LeagueError)
    from nftsm.studies.sweep.store import check_pyarrow

    check_pyarrow()
    check_planners(league)
    out = Path(out)
    recomputed = parse_parts(league, list(recompute))
    if recomputed:
        finished_provenance(league, out)
        overwrite = True  # the recomputed league replaces the one it keeps the other parts of
    check_output_target(out, overwrite, COMMAND)
    partial = partial_folder(out)
    if partial.exists() and not partial.is_dir():
        raise LeagueError(f"{partial} is a file; the league stages its parts in that folder: move the file away")
    with FolderLock(partial / ".nftsm.lock", partial):
        return _run_locked(league, out, partial, resume=resume, overwrite=overwrite, workers=workers, scheduler=scheduler,
                           progress=progress, command=command, started=started, load_start=load_start,
                           recomputed=recomputed)


def check_planners(league: League) -> None:
    """Build the planner of every entrant whose tracker plans in Python (the NMPC), so that a missing
    optional dependency stops the league before any run (:class:`LeagueError` naming the entrant)."""
    for entrant in league.entrants:
        kinematic = entrant.scenario.kinematic
        if kinematic.tracker.planning is not None:
            try:
                kinematic.tracker.planning.build(kinematic.settings, entrant.scenario)
            except ImportError as error:
                raise LeagueError(f"entrant {entrant.name!r} (kinematic.kind={kinematic.kind!r}): {error}") from None


def _prepare_partial(league: League, partial: Path, resume: bool) -> None:
    from nftsm import __version__

    identity = {"format": PART_FORMAT, "spec_hash": league.spec_hash, "league": league.spec.name, "nftsm": __version__}
    marker = partial / "league.json"
    remove_leftovers(partial)
    existing = read_part(marker) if marker.is_file() else None
    if existing is not None and existing != identity:
        if resume:
            raise LeagueError(
                f"{partial} holds the parts of another league spec (league {existing.get('league')!r}); run with "
                "--no-resume to discard them, or choose another --out"
            )
    if not resume or existing != identity:
        for path in partial.iterdir():
            if path.name != ".nftsm.lock":
                shutil.rmtree(path) if path.is_dir() else path.unlink()
        write_atomic(marker, league_json(identity))


def _run_locked(league, out, partial, *, resume, overwrite, workers, scheduler, progress, command, started, load_start,
                recomputed=()) -> LeagueOutcome:
    _prepare_partial(league, partial, resume)
    kept_from = seed_parts(league, out, partial, list(recomputed)) if recomputed else None
    seed, conditions = training_conditions(league)
    seeds = judging_seeds(league)
    check_disjoint(seed, seeds.values())
    entrants = league.entrants
    families = league.spec.families
    total = len(entrants) * (1 + len(families))
    bar = _Bar(total, progress, league.spec.name)
    done = reused = 0
    tunings: dict[int, dict] = {}
    try:
        for entrant in entrants:
            path = tune_part_path(partial, entrant)
            part = read_part(path)
            if part is None:
                text = league_json(tune_part(league, entrant, conditions, seed, progress))
                write_atomic(path, text)
                part = json.loads(text)  # as a resumed league reads it back: the same keys in the same order
                done += 1
            else:
                reused += 1
            tunings[entrant.index] = part
            bar.update(f"tuned {entrant.name}")
        jobs = []
        rows: dict[tuple[int, str], list] = {}
        for entrant in entrants:
            for family in families:
                path = judge_part_path(partial, entrant, family)
                part = read_part(path)
                if part is None:
                    jobs.append((entrant, family, path))
                else:
                    rows[(entrant.index, family)] = part["rows"]
                    reused += 1
                    bar.update(f"{entrant.name} on {family} (kept)")

        def finished(entrant, family, path, part_rows):
            nonlocal done
            text = judge_part_text(entrant, family, part_rows)
            write_atomic(path, text)
            rows[(entrant.index, family)] = json.loads(text)["rows"]
            done += 1
            bar.update(f"{entrant.name} on {family}")

        if workers is None and scheduler is None:
            for entrant, family, path in jobs:
                finished(entrant, family, path, judge_part(league, entrant, family, tunings[entrant.index]["gains"]))
        else:
            _judge_on_dask(league, jobs, tunings, finished, workers, scheduler)
    finally:
        bar.close()
    all_rows = [row for entrant in entrants for family in families for row in rows[(entrant.index, family)]]
    recompute = {"recomputed": [part_name(league, part) for part in recomputed], "kept_from": kept_from} if recomputed else {}
    outcome = _write_output(league, out, all_rows, tunings, seed, seeds, conditions, overwrite=overwrite, command=command,
                            started=started, load_start=load_start, done=done, reused=reused, recompute=recompute)
    shutil.rmtree(partial, ignore_errors=True)
    return outcome


def _dask_judge(league_source: dict, entrant_index: int, family: str, gains: dict) -> list[dict]:
    """The Dask task of one judging part: the league rebuilt from its spec (pickled by value as a dict)."""
    league = load_league(league_source)
    return judge_part(league, league.entrants[entrant_index], family, gains)


def submission_order(jobs: list[tuple]) -> list[tuple]:
    """The judging parts ``(entrant, family, path)`` in the order they are given to Dask: those of
    entrants whose tracker plans in Python (the NMPC, every run one by one) first, the rest after,
    each group in the spec's order. The slowest parts start first, so that the workers do not
    end with one of them running alone (a part's rows do not depend on the order)."""
    return sorted(jobs, key=lambda job: job[0].scenario.kinematic.tracker.planning is None)


def _judge_on_dask(league, jobs, tunings, finished, workers, scheduler) -> None:
    source = league.spec.model_dump(mode="json", exclude_none=True)
    source["scenario"] = _scenario_path_for_workers(league)
    with dask_client(workers, scheduler, LeagueError) as (distributed, client):
        futures = {}
        ordered = submission_order(jobs)
        for rank, (entrant, family, path) in enumerate(ordered):
            future = client.submit(_dask_judge, source, entrant.index, family, tunings[entrant.index]["gains"], pure=False,
                                   retries=2, priority=len(ordered) - rank)  # Dask starts the higher priority first
            futures[future] = (entrant, family, path)
        for future in distributed.as_completed(futures):
            entrant, family, path = futures.pop(future)
            finished(entrant, family, path, future.result())
            future.release()


def _scenario_path_for_workers(league: League) -> str:
    """The spec's scenario as an absolute path or shipped name, so a worker in another folder finds it."""
    from nftsm.scenario.schema import list_scenarios

    name = league.spec.scenario
    if name in list_scenarios() or Path(name).is_absolute():
        return name
    folder = Path(league.source).resolve().parent if league.source not in ("<dict>", "<spec>") else Path.cwd()
    return str(folder / name)


def _write_output(league, out, rows, tunings, seed, seeds, conditions, *, overwrite, command, started, load_start,
                  done, reused, recompute=None) -> LeagueOutcome:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from nftsm.studies.league.report import report_html, table_markdown

    spec = league.spec
    entrants = [(e.name, e.tuned) for e in league.entrants]
    summary = summarize(rows, entrants, spec.families, seed=spec.judging.seed, resamples=spec.judging.resamples,
                        confidence=spec.judging.confidence)
    command = command or f"nftsm league {league.source} --out {out}"
    tuning = {
        "objective": spec.tuning.objective, "aggregate": spec.tuning.aggregate, "constraints": list(spec.tuning.constraints),
        "torque_rate_weight": spec.tuning.torque_rate_weight, "trials_per_entrant": spec.tuning.trials,
        "training_seed": seed, "training_conditions": conditions, "judging_seeds": seeds,
        "entrants": [tunings[e.index] for e in league.entrants],
    }
    table = table_markdown(summary, tuning, spec, command)
    with staged_folder(out, overwrite, COMMAND) as stage:
        columns: dict[str, list] = {}
        first = ["entrant", "variant", "family", "run", "seed", "overrides"]
        keys = first + sorted({key for row in rows for key in row} - set(first)) if rows else []
        for key in keys:
            columns[key] = [row.get(key) for row in rows]
        pq.write_table(pa.table(columns), stage / "league.parquet")
        write_atomic(stage / "summary.csv", summary_csv(summary))
        write_atomic(stage / "table.md", table)
        write_atomic(stage / "report.html", report_html(summary, tuning, spec, command, table))
        write_atomic(stage / "spec.toml", league.text)
        write_atomic(stage / "tuning.json", league_json(tuning))
        seconds = time.perf_counter() - started
        provenance = {**_provenance(command, seconds, load_start, done, reused, league), **(recompute or {})}
        write_atomic(stage / "provenance.json", league_json(provenance))
    files = [out / name for name in ("league.parquet", "summary.csv", "table.md", "report.html", "spec.toml", "tuning.json",
                                     "provenance.json")]
    return LeagueOutcome(out=out, parts_done=done, parts_reused=reused, seconds=time.perf_counter() - started, table=table, files=files)


def summary_csv(summary: list[dict[str, Any]]) -> str:
    """``summary.csv``: the summary rows, columns :data:`~nftsm.studies.league.summary.SUMMARY_COLUMNS` (floats as ``repr``)."""
    import csv
    import io

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(SUMMARY_COLUMNS)
    for row in summary:
        writer.writerow([repr(row[c]) if isinstance(row[c], float) else row[c] for c in SUMMARY_COLUMNS])
    return buffer.getvalue()


def _provenance(command, seconds, load_start, done, reused, league) -> dict[str, Any]:
    from importlib import metadata

    versions = {}
    for package in ("nftsm", "numpy", "numba", "optuna", "pyarrow", "scipy", "pydantic"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return {
        "command": command,
        "league": league.spec.name,
        "spec_hash": league.spec_hash,
        "wall_time_s": seconds,
        "parts_computed": done,
        "parts_reused": reused,
        "load_average_start": list(load_start) if load_start else None,
        "load_average_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "machine": platform.machine(),
                    "cpus": os.cpu_count(), "python": platform.python_version(), "host": platform.node()},
        "versions": versions,
    }
