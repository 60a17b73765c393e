"""Probe (not package code): the lockstep metrics kernel at a forced vector width, on one and on all threads.

Run: ``NUMBA_CACHE_DIR=<a folder per width> python bench/lockstep_width.py [WIDTH] [MATH]`` (WIDTH 0,
LLVM's own, by default; MATH ``fast`` by default). WIDTH replaces
:func:`nftsm.kernel.lockstep.lane_vector_width` (LLVM's ``-force-vector-width`` while the lane
loops compile), so give each width its own empty ``NUMBA_CACHE_DIR``: the cached kernel does not
record the width it was compiled at.

It times :func:`nftsm.kernel.lockstep.rk4_lockstep_metrics` on 1024 paper-sine robots of 1 s
(``bench/bench_lockstep.py``'s robots), best of 5, on one thread and on numba's threads, and
saves the metrics to ``lockstep_width_<WIDTH>_<MATH>.npy`` in the working folder, so that two
widths can be compared bit for bit.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

import numba
import numpy as np

from nftsm.kernel import layout as L
from nftsm.kernel import lockstep
from nftsm.kernel.online_metrics import RUN_METRICS
from nftsm.metrics import run_settings
from nftsm.simulation import batch
from nftsm.studies.bench import best_time, machine

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_lockstep import robots  # noqa: E402


def forced_width(width: int):
    @contextlib.contextmanager
    def lane_vector_width(fast: bool):
        import llvmlite.binding as llvm

        if width:
            llvm.set_option("", f"-force-vector-width={width}")
        try:
            yield
        finally:
            if width:
                llvm.set_option("", "-force-vector-width=0")

    return lane_vector_width


def metrics_kernel_call(math_mode: str = "fast", count: int = 1024):
    """``(run, robot_steps)``: a call of :func:`nftsm.kernel.lockstep.rk4_lockstep_metrics` on
    ``count`` paper-sine robots of 1 s (``bench/bench_lockstep.py``'s) and the robot-steps it makes."""
    scenarios = robots(count, 1.0, {"simulation.math": math_mode})
    (key, members), = list(batch._compiled_groups(scenarios, lambda index, scenario: None))
    _, p_len, n_len, n_steps, _ = key
    params, states0 = batch._chunk_inputs(members, p_len, n_len)
    shape = lockstep.lane_shape(params[0], scenarios[0].controller.law)
    settings = np.array([run_settings(p[L.P_DT], 0.0, n_steps * p[L.P_DT], 1e-2, 1e-3, 1e-3, n_steps + 1)
                         for p in params]).reshape(count, 4)
    outputs = (np.empty((count, RUN_METRICS)), np.zeros(count, np.int64), np.zeros(count, np.int64), np.empty((count, n_len)))

    def run():
        lockstep.rk4_lockstep_metrics(shape, params, states0, n_steps, settings, *outputs)

    run.metrics = outputs[0]
    return run, count * n_steps


def main(argv: list[str]) -> None:
    width = int(argv[0]) if argv else 0
    math_mode = argv[1] if len(argv) > 1 else "fast"
    lockstep.lane_vector_width = forced_width(width)
    run, robot_steps = metrics_kernel_call(math_mode)
    started = time.perf_counter()
    run()
    print(f"first call (compile or cache load, and a run): {time.perf_counter() - started:.1f} s")
    for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        numba.set_num_threads(threads)
        rate = robot_steps / best_time(run, 5)
        print(f"width {width or 'LLVM'}, {math_mode}, {threads} thread(s): {rate / 1e6:.3f} M robot-steps/s, "
              f"{rate / threads / 1e6:.3f} M per core")
    np.save(f"lockstep_width_{width}_{math_mode}.npy", run.metrics)
    print(f"machine: {machine()}")


if __name__ == "__main__":
    main(sys.argv[1:])
