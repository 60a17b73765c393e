"""Lockstep against one-by-one: the same robots through both metrics kernels, checked bit for bit.

Run: ``python bench/bench_lockstep.py [ROBOTS] [SECONDS] [KEY=VALUE ...] [--traces]`` (default 256
robots of 2 s; ``KEY=VALUE`` overrides every scenario, e.g. ``simulation.math=fast`` or
``controller.kind=super_twisting``; ``--traces`` compares the trace kernels instead,
:func:`nftsm.kernel.rk4.rk4_robots` and :func:`nftsm.kernel.lockstep.rk4_lockstep`, on their
traces, weight traces, statuses, last steps and last states).

The robots are paper-sine under the paper's disturbance with ``paper-monte-carlo``'s kind of
spread (mass and inertia mismatch, initial pose error; seeded). Both kernels get the same
prepared arrays: :func:`nftsm.kernel.rk4.rk4_robots_metrics` (each robot's whole run in one
``prange`` iteration) and :func:`nftsm.kernel.lockstep.rk4_lockstep_metrics` (chunks of
``LANES`` robots in lockstep). It prints whether their metrics, statuses, last steps and last
states are identical, the best of 3 wall times with robot-steps per second on all numba
threads, and the vector types and called functions in the optimised IR of the lane loop.
"""

from __future__ import annotations

import functools
import re
import sys
import time

import numpy as np

from nftsm import load_scenario
from nftsm.kernel import layout as L
from nftsm.kernel.lockstep import lane_loop_ir, lane_shape, rk4_lockstep, rk4_lockstep_metrics
from nftsm.kernel.online_metrics import RUN_METRICS
from nftsm.kernel.rk4 import rk4_robots, rk4_robots_metrics
from nftsm.metrics import run_settings
from nftsm.simulation import batch
from nftsm.studies.bench import best_time, machine


def robots(count: int, seconds: float, overrides: dict) -> list:
    rng = np.random.default_rng(1)
    return [load_scenario("paper-sine", {
        "simulation.duration": seconds, "disturbance.kind": "paper", "mismatch.m": float(rng.uniform(0.8, 1.2)),
        "mismatch.I": float(rng.uniform(0.8, 1.2)),
        "initial_error.pose": [float(v) for v in rng.normal([0.1, -0.2, -0.1], 0.1)], **overrides,
    }) for _ in range(count)]


def main(argv: list[str]) -> None:
    traces = "--traces" in argv
    argv = [arg for arg in argv if arg != "--traces"]
    count = int(argv[0]) if argv else 256
    seconds = float(argv[1]) if len(argv) > 1 else 2.0
    overrides = dict(item.split("=", 1) for item in argv[2:])
    scenarios = robots(count, seconds, overrides)
    (key, members), = list(batch._compiled_groups(scenarios, lambda index, scenario: None))
    _, p_len, n_len, n_steps, _ = key
    params, states0 = batch._chunk_inputs(members, p_len, n_len)
    pointer = batch._law_pointer(members)
    law = scenarios[0].controller.law
    shape = lane_shape(params[0], law)
    settings = np.array([run_settings(p[L.P_DT], 0.0, n_steps * p[L.P_DT], 1e-2, 1e-3, 1e-3, n_steps + 1)
                         for p in params]).reshape(count, 4)

    if traces:
        nodes = scenarios[0].estimator.nodes
        names = ("traces", "weight traces", "statuses", "last steps", "last states")
        kernels = (lambda o: rk4_robots(pointer, params, states0, n_steps, *o), lambda o: rk4_lockstep(shape, params, states0, n_steps, *o))

        def outputs():  # zeros: a stopped robot's trace rows are left as they were, in both kernels
            return (np.zeros((count, n_steps + 1, L.N_SIGNALS)), np.zeros((count, n_steps + 1, 2 * nodes)),
                    np.zeros(count, np.int64), np.zeros(count, np.int64), np.empty((count, n_len)))
    else:
        names = ("metrics", "statuses", "last steps", "last states")
        kernels = (lambda o: rk4_robots_metrics(pointer, params, states0, n_steps, settings, *o),
                   lambda o: rk4_lockstep_metrics(shape, params, states0, n_steps, settings, *o))

        def outputs():
            return (np.empty((count, RUN_METRICS)), np.zeros(count, np.int64), np.zeros(count, np.int64),
                    np.empty((count, n_len)))

    results = []
    for name, run in zip(("one by one", "lockstep"), kernels):
        results.append(outputs())
        started = time.perf_counter()
        run(results[-1])
        print(f"{name}: first call (compile or cache load, and a run) {time.perf_counter() - started:.2f} s")
    for name, a, b in zip(names, *results):
        print(f"{name}: {'identical' if np.array_equal(a, b, equal_nan=True) else 'DIFFERENT'}")
    for name, run, out in zip(("one by one", "lockstep"), kernels, results):  # reuse the written outputs: no page faults timed
        elapsed = best_time(functools.partial(run, out), 3)
        print(f"{name}: {elapsed:.3f} s, {count * n_steps / elapsed / 1e6:.2f} M robot-steps/s")
    ir = lane_loop_ir(shape)
    called = sorted(set(re.findall(r"call [^@]*@(llvm\.[\w.]+)", ir)))
    print(f"lane loop: {sorted(set(re.findall(r'<[0-9]+ x double>', ir)))}, intrinsics called: {called}")
    print(f"shape: {shape}; machine: {machine()}")


if __name__ == "__main__":
    main(sys.argv[1:])
