"""The league's tables and report: ``table.md`` (ranked tables per family) and ``report.html`` (the
same tables with Pareto plots, matplotlib PNGs embedded as base64).

Each family's table lists the entrants of one variant sorted by their shared rank, then their
point, of the median ``league_cost``; every cell is ``point [low, high]``.
"""

from __future__ import annotations

import html
import io
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from nftsm.outputs.report import STYLE, _figure_html
from nftsm.studies.league.statistics import pareto_front
from nftsm.studies.league.summary import SUMMARY_METRICS, VARIANTS

RANKED_BY = ("league_cost", "median")
"""The metric and statistic ordering each family's table."""


def fmt(value: float) -> str:
    """A number to four significant digits (``nan`` for NaN)."""
    return "nan" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.4g}"


def interval_text(row: dict[str, Any]) -> str:
    """``point [low, high]`` of a summary row."""
    return f"{fmt(row['point'])} [{fmt(row['low'])}, {fmt(row['high'])}]"


def index_summary(summary: Sequence[dict[str, Any]]) -> dict[tuple, dict[str, Any]]:
    """Summary rows by ``(variant, family, metric, statistic, entrant)``."""
    return {(r["variant"], r["family"], r["metric"], r["statistic"], r["entrant"]): r for r in summary}


def ranked_entrants(summary: Sequence[dict[str, Any]], variant: str, family: str, metric: str = RANKED_BY[0],
                    statistic: str = RANKED_BY[1]) -> list[dict[str, Any]]:
    """The summary rows of one variant, family, metric and statistic, sorted by (rank, point, entrant)."""
    cells = [r for r in summary if r["variant"] == variant and r["family"] == family and r["metric"] == metric
             and r["statistic"] == statistic]
    return sorted(cells, key=lambda r: (r["rank"], math.inf if math.isnan(r["point"]) else r["point"], r["entrant"]))


def family_table(summary: Sequence[dict[str, Any]], variant: str, family: str) -> list[list[str]]:
    """Header and rows of one family's ranked table (lists of cell texts)."""
    index = index_summary(summary)
    header = ["rank", "entrant", "league_cost median", "league_cost mean", "league_cost p95",
              *(f"{m} median" for m in SUMMARY_METRICS if m != "league_cost"), "diverged"]
    rows = []
    for cell in ranked_entrants(summary, variant, family):
        name = cell["entrant"]
        own = "" if cell["tuned_params"] or variant == "untuned" else " (own gains)"
        values = [index[(variant, family, "league_cost", s, name)] for s in ("median", "mean", "p95")]
        values += [index[(variant, family, m, "median", name)] for m in SUMMARY_METRICS if m != "league_cost"]
        rows.append([str(cell["rank"]), f"`{name}`{own}", *(interval_text(v) for v in values), f"{cell['n_diverged']}/{cell['n']}"])
    return [header, *rows]


def markdown_table(cells: list[list[str]]) -> list[str]:
    """Lines of a Markdown table (first row the header)."""
    header, *rows = cells
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" if i < 2 else "---:" for i in range(len(header))) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def tuning_table(tuning: dict[str, Any]) -> list[list[str]]:
    """Header and rows of the tuning table: trials, best objective, the own gains' objective, gains, compute cost."""
    header = ["entrant", "trials", "feasible trials", "best objective", "own gains' objective", "tuned gains",
              "µs per step (median / mean)", "plan ms (median / p99)"]
    rows = []
    for part in tuning["entrants"]:
        if part["trials"] == 0:
            gains, best = "not tuned (own gains)", "-"
        else:
            gains = ", ".join(f"{k}={v:.4g}" for k, v in part["gains"].items())
            gains = ("none feasible: own gains " if part["fallback"] else "") + gains
            best = fmt(part["best_objective"])
        own = fmt(part["baseline_objective"]) if part["trials"] else "-"
        mean = part.get("us_per_step_mean", math.nan)
        plan = f"{part['plan_ms_median']:.3g} / {part['plan_ms_p99']:.3g}" if "plan_ms_median" in part else "-"
        rows.append([f"`{part['entrant']}`", str(part["trials"]), str(part["feasible_trials"]), best, own, gains,
                     f"{part['us_per_step']:.3g} / {mean:.3g}", plan])
    return [header, *rows]


def table_markdown(summary: Sequence[dict[str, Any]], tuning: dict[str, Any], spec, command: str) -> str:
    """``table.md``: the league's settings, the tuning table and each family's ranked tables."""
    judging = spec.judging
    constraints = ", ".join(f"`{c}`" for c in spec.tuning.constraints) or "none"
    lines = [
        f"# League `{spec.name}`",
        "",
        f"Produced by `{command}`.",
        "",
        f"- tuning: {spec.tuning.trials} trials per entrant (trial 0: its own gains), {spec.tuning.aggregate} of "
        f"`{spec.tuning.objective}` over {spec.tuning.conditions} training conditions (training seed "
        f"{tuning['training_seed']}); `league_cost = itae_pose + {spec.tuning.torque_rate_weight:g} * torque_rate`, "
        "`torque_rate = chattering_tau1 + chattering_tau2` (N m/s); constraints in every condition: "
        f"{constraints}; a diverged run is infeasible",
        f"- judging: {judging.runs} runs per family unless stated, on held-out families drawn from seeds disjoint from "
        f"the training seed; cells are point [{judging.confidence:.0%} BCa bootstrap interval, {judging.resamples} resamples]; "
        "ranks are shared: one plus the number of entrants whose interval lies wholly below",
        "",
        "## Tuning",
        "",
        *markdown_table(tuning_table(tuning)),
        "",
    ]
    for family in spec.families:
        runs = judging.runs_of(family)
        duration = judging.duration_of(family)
        extra = f", simulation.duration = {duration:g} s" if duration is not None else ""
        own = judging.untuned_runs_of(family)
        for variant in VARIANTS:
            count = f"{runs} runs" if variant == "tuned" or own == runs else f"the first {own} runs of a tuned entrant, all {runs} of one that tunes nothing"
            lines += [f"## `{family}`, {variant} ({count}{extra})", "", *markdown_table(family_table(summary, variant, family)), ""]
    return "\n".join(lines)


def _html_table(cells: list[list[str]]) -> str:
    def cell(text: str) -> str:
        text = html.escape(text)
        while "`" in text:
            text = text.replace("`", "<code>", 1).replace("`", "</code>", 1)
        return text

    header, *rows = cells
    head = "".join(f"<th>{cell(c)}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{cell(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def pareto_figures(summary: Sequence[dict[str, Any]], tuning: dict[str, Any], families: Sequence[str]) -> list[tuple[bytes, str]]:
    """PNGs of the tuned entrants' medians: ITAE of the pose against the torque rate, and against the
    compute per step, one panel per family, the Pareto front (:func:`pareto_front`) joined by a line
    (the horizontal axis logarithmic when it spans more than a factor of 20)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    index = index_summary(summary)
    cost = {part["entrant"]: part.get("us_per_step_mean", part["us_per_step"]) for part in tuning["entrants"]}
    names = list(cost)
    figures = []
    for other, label in (("torque_rate", "torque rate (N m/s), median"), ("compute", "µs per controller step (mean)")):
        columns = min(4, len(families))
        rows_n = math.ceil(len(families) / columns)
        fig, axes = plt.subplots(rows_n, columns, figsize=(3.6 * columns, 3.2 * rows_n), squeeze=False)
        for ax, family in zip(axes.flat, families):
            x = np.array([index[("tuned", family, "itae_pose", "median", n)]["point"] for n in names])
            y = np.array([index[("tuned", family, "torque_rate", "median", n)]["point"] if other == "torque_rate" else cost[n]
                          for n in names])
            ok = np.isfinite(x) & np.isfinite(y)
            ax.scatter(y[ok], x[ok], color="tab:blue")
            for name, xi, yi, good in zip(names, x, y, ok):
                if good:
                    ax.annotate(name, (yi, xi), fontsize=7, xytext=(3, 3), textcoords="offset points")
            if ok.any():
                front = np.flatnonzero(ok)[pareto_front(np.column_stack([y[ok], x[ok]]))]
                order = front[np.argsort(y[front])]
                ax.plot(y[order], x[order], color="tab:red", lw=1, label="Pareto front")
                ax.legend(fontsize=7)
            if ok.any() and (y[ok] > 0).all() and y[ok].max() > 20 * y[ok].min():
                ax.set_xscale("log")  # torque rates of chattering laws lie decades above the others
            ax.set_title(family, fontsize=9)
            ax.set_xlabel(label, fontsize=8)
            ax.set_ylabel("itae_pose, median", fontsize=8)
        for ax in list(axes.flat)[len(families):]:
            ax.axis("off")
        fig.tight_layout()
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=80)
        plt.close(fig)
        caption = f"Tracking error against {'torque rate' if other == 'torque_rate' else 'compute per step'} (tuned entrants)"
        figures.append((buffer.getvalue(), caption))
    return figures


def report_html(summary: Sequence[dict[str, Any]], tuning: dict[str, Any], spec, command: str, table: str) -> str:
    """``report.html``: self-contained (figures as base64 PNG), nothing fetched from outside."""
    parts = [f"<h1>League <code>{html.escape(spec.name)}</code></h1>", f"<p>Produced by <code>{html.escape(command)}</code>.</p>"]
    for data, caption in pareto_figures(summary, tuning, spec.families):
        parts.append(_figure_html(data, caption))
    parts += ["<h2>Tuning</h2>", _html_table(tuning_table(tuning))]
    for family in spec.families:
        for variant in VARIANTS:
            parts += [f"<h2><code>{html.escape(family)}</code>, {variant}</h2>", _html_table(family_table(summary, variant, family))]
    parts.append(f"<h2>table.md</h2><pre>{html.escape(table)}</pre>")
    body = "\n".join(parts)
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>League {html.escape(spec.name)}</title>"
            f"<style>{STYLE}</style></head><body>{body}</body></html>\n")
