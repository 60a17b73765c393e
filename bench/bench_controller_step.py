"""Benchmark: the cost of one ``Controller.step`` from Python, against one sample of ``simulate``.

Run: ``python bench/bench_controller_step.py [--calls N]`` (default 10^5 calls).

Each call is timed on its own with ``time.perf_counter_ns`` and the median is reported, with the
median of an empty timed call (the timer's own cost) printed beside it and subtracted. For
context, the cost per control sample of a whole sampled ``simulate`` of paper-sine (1 ms
samples, ``dt = 1`` ms, best of 3), and of ``Controller.step`` + ``Plant.measure`` +
``Plant.advance`` in a Python loop, are printed too. The machine is printed.
"""

import json
import sys
import time

import numpy as np

import nftsm
from nftsm.studies.bench import machine


def _median_ns(function, calls: int) -> float:
    clock = time.perf_counter_ns
    samples = np.empty(calls)
    for i in range(calls):
        started = clock()
        function(i)
        samples[i] = clock() - started
    return float(np.median(samples))


def main(calls: int = 100_000) -> dict:
    """Measure and return the timings (µs), printing them as JSON."""
    scenario = nftsm.load_scenario("paper-sine", {"simulation.control": "sampled", "simulation.duration": 20.0})
    controller = nftsm.Controller.from_scenario(scenario)
    plant = nftsm.Plant.from_scenario(scenario)
    pose, speeds = plant.measure(plant.reset())
    pose_tuple, speeds_tuple = tuple(float(v) for v in pose), tuple(float(v) for v in speeds)
    controller.step(0.0, pose, speeds)  # compile / load the cache
    controller.reset()
    sample_time = scenario.simulation.sample_time

    empty = _median_ns(lambda i: None, calls)
    step_arrays = _median_ns(lambda i: controller.step(i * sample_time, pose, speeds), calls)
    controller.reset()
    step_tuples = _median_ns(lambda i: controller.step(i * sample_time, pose_tuple, speeds_tuple), calls)

    nftsm.simulate(scenario)  # compile / load the cache
    n_samples = scenario.simulation.n_steps // scenario.simulation.sample_every
    best = min(_timed(lambda: nftsm.simulate(scenario)) for _ in range(3))

    controller.reset()
    state = plant.reset()
    started = time.perf_counter()
    for k in range(n_samples):
        t = k * sample_time
        u = controller.step(t, *plant.measure(state))
        state = plant.advance(state, u, t, sample_time)
    loop = time.perf_counter() - started

    report = {
        "machine": machine(),
        "calls": calls,
        "timer_overhead_us": empty / 1e3,
        "controller_step_us (numpy pose/speeds, median, timer subtracted)": (step_arrays - empty) / 1e3,
        "controller_step_us (tuple pose/speeds, median, timer subtracted)": (step_tuples - empty) / 1e3,
        "simulate_us_per_sample (paper-sine sampled, 20000 samples, best of 3)": best / n_samples * 1e6,
        "python_loop_us_per_sample (step + measure + advance)": loop / n_samples * 1e6,
    }
    print(json.dumps(report, indent=2, ensure_ascii=False))
    return report


def _timed(function) -> float:
    started = time.perf_counter()
    function()
    return time.perf_counter() - started


if __name__ == "__main__":
    count = int(sys.argv[sys.argv.index("--calls") + 1]) if "--calls" in sys.argv else 100_000
    main(count)
