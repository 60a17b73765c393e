"""The league's summary: per entrant, variant, family, metric and statistic, a bootstrap interval and a shared rank.

For each variant (``tuned``: the entrant's tuned gains, or its own gains when it tunes none;
``untuned``: its own gains), family and metric of :data:`SUMMARY_METRICS`, each entrant's runs
give the mean, median and 95th percentile with their BCa bootstrap intervals
(:func:`~nftsm.studies.league.statistics.bootstrap_interval`), and the entrants of that
variant are ranked per statistic by :func:`~nftsm.studies.league.statistics.shared_ranks`.

A diverged run has no metrics. It counts as the family's worst finished run of that metric
(the largest finite value any entrant of either variant reached in the family), so diverging is
never better than finishing; ``n_diverged`` says how many runs of the cell did. A cell whose runs
all diverged has NaN statistics and ranks last.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from nftsm.studies.league.seeds import bootstrap_generator
from nftsm.studies.league.statistics import STATISTICS, bootstrap_interval, shared_ranks

SUMMARY_METRICS = ("league_cost", "itae_pose", "torque_rate", "max_abs_tau")
"""The metrics the summary tabulates (all lower is better)."""

VARIANTS = ("tuned", "untuned")
"""The two gain sets judged."""

SUMMARY_COLUMNS = ("variant", "family", "metric", "statistic", "entrant", "point", "low", "high", "rank", "n", "n_diverged", "tuned_params")
"""The columns of ``summary.csv``, in order."""


def group_rows(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    """Run rows by ``(entrant, variant, family)``, each group sorted by run."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["entrant"], row["variant"], row["family"]), []).append(row)
    for cell in groups.values():
        cell.sort(key=lambda r: r["run"])
    return groups


def cell_samples(rows: Sequence[dict[str, Any]] | dict, entrant: str, variant: str, family: str, metric: str,
                 tuned_params: bool) -> tuple[np.ndarray, int]:
    """The metric values of one cell's runs (NaN where a run diverged) and the number that diverged.

    ``rows`` are the run rows or their :func:`group_rows`. The ``tuned`` variant of an entrant
    that tunes nothing is its ``untuned`` runs.
    """
    groups = rows if isinstance(rows, dict) else group_rows(rows)
    source = variant if tuned_params else "untuned"
    cell = groups.get((entrant, source, family), [])
    values = np.array([float(r.get(metric, math.nan)) if not r.get("diverged") else math.nan for r in cell], dtype=float)
    diverged = int(sum(1 for r in cell if r.get("diverged")))
    return values, diverged


def summarize(rows: Sequence[dict[str, Any]], entrants: Sequence[tuple[str, bool]], families: Sequence[str], *,
              seed: int, resamples: int = 2000, confidence: float = 0.95,
              metrics: Sequence[str] = SUMMARY_METRICS) -> list[dict[str, Any]]:
    """The summary rows (:data:`SUMMARY_COLUMNS`) of a league's run rows.

    Parameters
    ----------
    rows : sequence of dict
        One per run: ``entrant``, ``variant``, ``family``, ``run``, ``diverged`` and the metrics.
    entrants : sequence of (str, bool)
        Entrant names in the spec's order, and whether each tunes parameters.
    families : sequence of str
    seed : int
        ``[judging] seed``: each interval's resamples come from its own bootstrap branch.
    resamples : int
    confidence : float
    metrics : sequence of str

    Returns
    -------
    list of dict
    """
    out = []
    groups = group_rows(rows)
    for v, variant in enumerate(VARIANTS):
        for f, family in enumerate(families):
            in_family = [r for (_, _, name), cell in groups.items() if name == family for r in cell]
            for m, metric in enumerate(metrics):
                finite = [float(r[metric]) for r in in_family if not r.get("diverged") and math.isfinite(float(r.get(metric, math.nan)))]
                worst = max(finite) if finite else math.nan
                cells = []
                for e, (entrant, tuned) in enumerate(entrants):
                    values, diverged = cell_samples(groups, entrant, variant, family, metric, tuned)
                    values = np.where(np.isfinite(values), values, worst)
                    cells.append((entrant, tuned, values, diverged, e))
                for s, statistic in enumerate(STATISTICS):
                    intervals = []
                    for _entrant, _tuned, values, _diverged, e in cells:
                        if values.size >= 2 and np.isfinite(values).all():
                            rng = bootstrap_generator(seed, v, f, m, s, e)
                            interval = bootstrap_interval(values, statistic, confidence=confidence, resamples=resamples, rng=rng)
                        else:
                            interval = (math.nan, math.nan, math.nan)
                        intervals.append(tuple(float(x) for x in interval))
                    ranks = rank_cells(intervals)
                    for (entrant, tuned, values, diverged, _), (point, low, high), rank in zip(cells, intervals, ranks):
                        out.append({
                            "variant": variant, "family": family, "metric": metric, "statistic": statistic,
                            "entrant": entrant, "point": point, "low": low, "high": high, "rank": int(rank),
                            "n": int(values.size), "n_diverged": diverged, "tuned_params": int(tuned),
                        })
    return out


def rank_cells(intervals: Sequence[tuple[float, float, float]]) -> list[int]:
    """Shared ranks of ``(point, low, high)`` intervals (lower is better); a NaN interval ranks
    after every finite one (one more than the number of finite intervals)."""
    finite = [i for i, (p, lo, hi) in enumerate(intervals) if math.isfinite(p) and math.isfinite(lo) and math.isfinite(hi)]
    ranks = [len(finite) + 1] * len(intervals)
    if finite:
        points, lows, highs = (np.array([intervals[i][k] for i in finite]) for k in range(3))
        for i, rank in zip(finite, shared_ranks(points, lows, highs)):
            ranks[i] = int(rank)
    return ranks
