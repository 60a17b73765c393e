"""Parameter sweeps and Monte Carlo studies: sweep files, run expansion, execution, resume, summary.

A *sweep file* (TOML) names a base scenario and the scenario fields to vary. Every run is the
base scenario plus dotted-key overrides; its row (run index, the values varied, and every metric
of :func:`nftsm.simulation.batch.simulate_metrics`) goes into a Parquet table.

The package, in the order a sweep goes through it:

- :mod:`~nftsm.studies.sweep.spec`: the sweep-file schema (the file format is described there).
- :mod:`~nftsm.studies.sweep.plan`: loading a sweep and expanding it into runs (runs and seeds).
- :mod:`~nftsm.studies.sweep.chunks`: the task that simulates a chunk of runs (a Dask task), and
  the derived metrics of its rows.
- :mod:`~nftsm.studies.sweep.store`: the output folder (``plan.json``, part files, ``runs.parquet``).
- :mod:`~nftsm.studies.sweep.execute`: :func:`run_sweep`, in process or on Dask, with resume.
- :mod:`~nftsm.studies.sweep.summary`: ``summary.md`` and the figures.

The names below are re-exported here, so ``from nftsm.studies.sweep import run_sweep`` works.
"""

from nftsm.errors import SweepError, SweepInterrupted
from nftsm.studies.sweep.chunks import (
    DERIVED_METRICS,
    METRIC_ALIASES,
    add_derived_metrics,
    plan_chunks,
    resolve_metric,
    run_chunk,
)
from nftsm.studies.sweep.execute import DEFAULT_CHUNK_SIZE, SweepOutcome, run_sweep
from nftsm.studies.sweep.plan import (
    FORMAT_VERSION,
    INDEX_COLUMNS,
    ParamColumn,
    Plan,
    Sweep,
    build_plan,
    check_axes,
    list_sweeps,
    load_sweep,
)
from nftsm.studies.sweep.spec import (
    KEY_METRICS,
    MAX_RUNS,
    Choice,
    Distribution,
    GridRangeSpec,
    Integers,
    LatinHypercubeSpec,
    LogUniform,
    MonteCarloSpec,
    Normal,
    RandomSpec,
    RangeSpec,
    SummarySpec,
    SweepSpec,
    Uniform,
    parse_sweep,
)
from nftsm.studies.sweep.store import merge_parts, read_runs
from nftsm.studies.sweep.summary import summarize, write_figures

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DERIVED_METRICS",
    "FORMAT_VERSION",
    "INDEX_COLUMNS",
    "KEY_METRICS",
    "MAX_RUNS",
    "METRIC_ALIASES",
    "Choice",
    "Distribution",
    "GridRangeSpec",
    "Integers",
    "LatinHypercubeSpec",
    "LogUniform",
    "MonteCarloSpec",
    "Normal",
    "ParamColumn",
    "Plan",
    "RandomSpec",
    "RangeSpec",
    "SummarySpec",
    "Sweep",
    "SweepError",
    "SweepInterrupted",
    "SweepOutcome",
    "SweepSpec",
    "Uniform",
    "add_derived_metrics",
    "build_plan",
    "check_axes",
    "list_sweeps",
    "load_sweep",
    "merge_parts",
    "parse_sweep",
    "plan_chunks",
    "read_runs",
    "resolve_metric",
    "run_chunk",
    "run_sweep",
    "summarize",
    "write_figures",
]
