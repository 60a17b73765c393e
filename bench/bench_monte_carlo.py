"""Benchmark: the ``paper-monte-carlo`` sweep end to end, and where one run's time goes.

Run: ``python bench/bench_monte_carlo.py [--runs N] [--workers W] [--split-only]``
(default: all 10,000 runs, in process).

* **Sweep:** ``nftsm sweep paper-monte-carlo --limit N --no-figures --quiet [--workers W]`` in
  a fresh process, as ``nftsm bench`` runs it (:func:`nftsm.studies.bench.monte_carlo`: caches
  warmed by a 20-run sweep first; wall time, runs/s, the process's peak resident memory and the
  peak PSS of its process tree, Dask workers included).
* **Split:** one chunk of 100 runs of the sweep (``DEFAULT_CHUNK_SIZE``), on one thread, timed
  with ``time.process_time`` (best of 3): the compiled loop alone (no trace, no metrics), the
  same loop feeding the metric accumulator (``rk4_robots_metrics``), the loop writing traces
  (``rk4_robots``) plus ``summary_metrics`` of each, and the whole chunk task
  (``nftsm.studies.sweep.chunks.run_chunk``: scenarios, lowering, kernel, rows). The last minus
  the second is the Python overhead of the chunk.

``uptime`` is printed before each measurement so that a loaded machine is visible. The machine
is printed (``nftsm.studies.bench.machine()``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time

import numpy as np


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def sweep(runs: int | None, workers: int | None) -> dict:
    """``nftsm sweep paper-monte-carlo`` in a fresh process (:func:`nftsm.studies.bench.monte_carlo`)."""
    from nftsm.studies.bench import monte_carlo

    load = _uptime()
    return {**monte_carlo(runs or 10_000, workers=(workers,)), "uptime_before": load}


def split(runs: int = 100) -> dict:
    """Per-run cost of one sweep chunk on one thread: loop, metrics, traces, Python overhead (ms per run)."""
    import numba

    from nftsm.kernel import layout as L
    from nftsm.kernel.lowering import build_parameters, initial_state
    from nftsm.kernel.online_metrics import RUN_METRICS
    from nftsm.kernel.rk4 import _advance_span, _fresh_work, rk4_robots, rk4_robots_metrics
    from nftsm.metrics import run_settings, summary_metrics
    from nftsm.result import result_from_trace
    from nftsm.studies.bench import best_time
    from nftsm.studies.sweep import load_sweep
    from nftsm.studies.sweep.chunks import run_chunk
    from nftsm.studies.sweep.plan import build_plan

    sweep_spec = load_sweep("paper-monte-carlo")
    plan = build_plan(sweep_spec)
    overrides = [plan.overrides(r) for r in range(runs)]
    base = sweep_spec.base.to_dict()
    scenarios = [sweep_spec.base.with_overrides(item) for item in overrides]
    params = np.stack([build_parameters(s) for s in scenarios])
    states0 = np.stack([initial_state(s, p) for s, p in zip(scenarios, params)])
    law = scenarios[0].controller.law.function_pointer()
    n_steps = scenarios[0].simulation.n_steps
    nodes = scenarios[0].estimator.nodes
    settings = np.array([run_settings(p[L.P_DT], 0.0, n_steps * p[L.P_DT], samples=n_steps + 1) for p in params])
    metrics = np.empty((runs, RUN_METRICS))
    statuses, steps, finals = np.zeros(runs, np.int64), np.zeros(runs, np.int64), np.empty_like(states0)
    traces = np.zeros((runs, n_steps + 1, L.N_SIGNALS))  # faulted in before the timing
    weights = np.zeros((runs, n_steps + 1, 2 * nodes))
    empty2, empty1 = np.empty((0, 0)), np.empty(0)

    def loop_only():
        for i in range(runs):
            state = states0[i].copy()
            _advance_span(law, params[i], state, 0, n_steps + 1, n_steps, 0.0, 0.0, empty2, empty2, empty1,
                          *_fresh_work(params[i], state.shape[0]))

    def with_metrics():
        rk4_robots_metrics(law, params, states0, n_steps, settings, metrics, statuses, steps, finals)

    def with_traces():
        rk4_robots(law, params, states0, n_steps, traces, weights, statuses, steps, finals)

    def trace_metrics():
        for i in range(runs):
            summary_metrics(result_from_trace(scenarios[i], traces[i], weights[i], {}, copy=False))

    def chunk_task():
        run_chunk(base, overrides)

    previous = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        for function in (loop_only, with_metrics, with_traces, trace_metrics, chunk_task):  # compile / load caches
            function()
        load = _uptime()
        out = {name: 1e3 * best_time(function, 3, time.process_time) / runs for name, function in
               (("loop_only", loop_only), ("loop_with_metrics", with_metrics), ("loop_with_traces", with_traces),
                ("summary_metrics_of_traces", trace_metrics), ("chunk_task", chunk_task))}
    finally:
        numba.set_num_threads(previous)
    out = {f"{name}_ms_per_run": round(value, 3) for name, value in out.items()}
    out["python_overhead_ms_per_run"] = round(out["chunk_task_ms_per_run"] - out["loop_with_metrics_ms_per_run"], 3)
    out["uptime_before"] = load
    return out


def main(argv: list[str] | None = None) -> dict:
    """Run the measurements and print them as JSON."""
    from nftsm.studies.bench import machine

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=None, help="runs of the sweep (default: all 10,000)")
    parser.add_argument("--workers", type=int, default=None, help="Dask workers (default: in process)")
    parser.add_argument("--split-only", action="store_true", help="only the per-run split of one chunk")
    args = parser.parse_args(argv)
    report = {"machine": machine(), "cpu_count": os.cpu_count(), "split": split()}
    if not args.split_only:
        report["sweep"] = sweep(args.runs, args.workers)
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
