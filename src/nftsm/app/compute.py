"""What the web app computes, without Panel: the runs of both laws, the plotted data, the
metrics table, the downloads and the Monte Carlo draws."""

from __future__ import annotations

import io
import tempfile
import tomllib
from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

MAX_PLOT_POINTS = 2000
"""A line has at most this many points (every k-th sample); the torque zoom keeps every sample."""

ZOOM_SECONDS = 0.25
"""Length of the sampled-torque zoom, at the end of the run (where the chattering of a switching law shows)."""

METRIC_ROWS: tuple[tuple[str, str], ...] = (
    ("iae_x_e", "IAE x_e (m s)"),
    ("iae_y_e", "IAE y_e (m s)"),
    ("iae_theta_e", "IAE theta_e (rad s)"),
    ("settle_e1", "settle e1 (s)"),
    ("settle_e2", "settle e2 (s)"),
    ("settle_x_e", "settle x_e (s)"),
    ("residual_e1", "residual e1 (m/s)"),
    ("residual_e2", "residual e2 (rad/s)"),
    ("max_abs_tau", "max |tau| (N m)"),
    ("chattering_tau1", "chattering tau1"),
    ("chattering_tau2", "chattering tau2"),
)
"""Rows of the metrics table: a key of :func:`nftsm.summary_metrics` and its label."""

MONTE_CARLO_SWEEP = "paper-monte-carlo"
"""The shipped sweep whose distributions the app's Monte Carlo draws from, around the current settings."""

MONTE_CARLO_METRICS = ("iae_x_e", "settle_e1", "residual_e1", "max_abs_tau", "chattering_tau1")


def plot_data(result) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``(lines, zoom)``: the plotted signals every k-th sample, and the torques at every sample of the last
    :data:`ZOOM_SECONDS`."""
    t = result.t
    every = max(1, int(np.ceil(t.size / MAX_PLOT_POINTS)))
    names = ("x", "y", "x_r", "y_r", "x_e", "y_e", "theta_e", "e1", "e2", "tau1", "tau2")
    lines = {"t": t[::every], **{name: np.asarray(result[name])[::every] for name in names}}
    start = np.searchsorted(t, t[-1] - ZOOM_SECONDS)
    zoom = {"t": t[start:], "tau1": np.asarray(result["tau1"])[start:], "tau2": np.asarray(result["tau2"])[start:]}
    return lines, zoom


def metrics_html(laws: Sequence[str], metrics: Sequence[dict[str, float]], run: int) -> str:
    """The metrics table of both laws as HTML (``id="nftsm-metrics"``, ``data-run`` the run counter)."""
    head = "".join(f"<th>{law}</th>" for law in laws)
    rows = []
    for key, label in METRIC_ROWS:
        cells = "".join(f'<td data-law="{i}" data-metric="{key}">{m[key]:.6g}</td>' for i, m in enumerate(metrics))
        rows.append(f"<tr><th title='{key}'>{label}</th>{cells}</tr>")
    return (f'<table id="nftsm-metrics" data-run="{run}" class="nftsm-metrics"><thead><tr><th>metric</th>{head}</tr></thead>'
            f"<tbody>{''.join(rows)}</tbody></table>")


def timeseries_csv(results: Sequence, labels: Sequence[str]) -> str:
    """Both runs' signals in one CSV: ``t`` then ``<label>.<signal>`` columns (the runs share the grid)."""
    columns = {"t": results[0].t}
    for label, result in zip(labels, results):
        for name, values in result.signals.items():
            if name != "t":
                columns[f"{label}.{name}"] = values
    table = np.column_stack(list(columns.values()))
    buffer = io.StringIO()
    buffer.write(",".join(columns) + "\n")
    np.savetxt(buffer, table, delimiter=",", fmt="%.17g")
    return buffer.getvalue()


def labels_for(laws: Sequence[str]) -> list[str]:
    """Column labels of the laws: their names, ``_a``/``_b`` appended when both are the same law."""
    return [f"{law}_{'ab'[i]}" for i, law in enumerate(laws)] if len(set(laws)) < len(laws) else list(laws)


def monte_carlo_scenarios(scenario, n: int, seed: int | None = None) -> list:
    """``n`` scenarios drawn as the shipped sweep ``paper-monte-carlo`` draws them, around ``scenario``.

    The sweep's distributions (disturbance amplitude and phase, mass and inertia mismatch, initial
    errors) are kept, its base is ``scenario`` and its ``base_overrides`` are dropped, so the draws
    vary the current settings; the plan is expanded by :func:`nftsm.studies.sweep.load_sweep`.
    """
    from nftsm.studies.sweep import load_sweep

    text = resources.files("nftsm.scenario.shipped").joinpath("sweeps").joinpath(f"{MONTE_CARLO_SWEEP}.toml").read_text()
    data: dict[str, Any] = tomllib.loads(text)
    data.pop("base_overrides", None)
    data["monte_carlo"]["n"] = int(n)
    if seed is not None:
        data["seed"] = int(seed)
    with tempfile.TemporaryDirectory(prefix="nftsm-app-") as folder:
        base = Path(folder) / "base.toml"
        base.write_text(scenario.to_toml())
        data["base"] = str(base.resolve())
        plan = load_sweep(data).plan()
        return [plan.scenario(i) for i in range(plan.n_runs)]


def run_monte_carlo(scenarios_by_law: dict[str, list], chunk: int, progress: Callable[[int], None],
                    cancelled: Callable[[], bool]) -> dict[str, list[dict[str, float]]]:
    """:func:`nftsm.simulate_metrics` over each law's scenarios in chunks; stops between chunks when cancelled."""
    from nftsm.simulation.batch import simulate_metrics

    rows: dict[str, list[dict[str, float]]] = {law: [] for law in scenarios_by_law}
    done = 0
    for law, scenarios in scenarios_by_law.items():
        for start in range(0, len(scenarios), chunk):
            if cancelled():
                return rows
            part = simulate_metrics(scenarios[start:start + chunk])
            rows[law].extend(part)
            done += len(part)
            progress(done)
    return rows
