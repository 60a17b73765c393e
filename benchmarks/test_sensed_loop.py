"""A sensed run: the compiled sensed loop against the same loop closed in Python.

Group ``sensed-loop``: paper-sine under sampled control (1 ms samples, ``dt`` = 1 ms, 20 s:
20,000 samples) behind 1024-tick encoders with tick noise, the speeds by the ESO. nftsm's path is
:func:`nftsm.simulation.sensed.simulate_sensed` in compiled code
(:mod:`nftsm.kernel.sensed_loop`); the baseline is the same function through
:class:`nftsm.simulation.loop.SampledLoop` (a Python call of the sensors, the estimation, the
controller and the plant per sample), the path of a sensor kind without a compiled form. A
robot-step is one sample. Both must give the same Result bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

import nftsm
from benchmarks.conftest import quick
from nftsm.simulation import sensed

DURATION = quick(20.0, 0.5)
GROUP = "sensed-loop"
SENSED = {"simulation.control": "sampled", "sensor.kind": "encoders", "sensor.encoders.ticks_per_rev": 1024,
          "sensor.encoders.tick_noise": 0.3, "observer.kind": "eso"}


@pytest.fixture(scope="module")
def scenario():
    scenario = nftsm.load_scenario("paper-sine", {**SENSED, "simulation.duration": DURATION})
    sensed.simulate_sensed(scenario)  # compile or load the caches
    return scenario


@pytest.fixture(scope="module")
def results():
    return {}


def test_compiled_loop(measure, scenario, results):
    samples = round(DURATION / scenario.simulation.sample_time) + 1
    results["compiled"] = measure(lambda: sensed.simulate_sensed(scenario), group=GROUP, path="simulate_sensed, compiled loop",
                                  role="nftsm", robot_steps=samples, rounds=5)


def test_python_loop(measure, scenario, results, monkeypatch):
    samples = round(DURATION / scenario.simulation.sample_time) + 1
    monkeypatch.setattr(sensed, "compiled_loop_runs", lambda scenario: False)
    python = measure(lambda: sensed.simulate_sensed(scenario), group=GROUP, path="simulate_sensed, SampledLoop in Python",
                     role="baseline", robot_steps=samples, rounds=2)
    compiled = results.get("compiled")
    if compiled is not None:
        for name, values in python.signals.items():
            assert np.array_equal(compiled.signals[name], values, equal_nan=True), name
