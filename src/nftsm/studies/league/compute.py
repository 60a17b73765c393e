"""An entrant's compute cost per control step: the median wall time of :meth:`Controller.step <nftsm.simulation.component.Controller.step>`.

The controller of the entrant's scenario (sampled at its ``simulation.sample_time``) is stepped
along its reference, the measured pose offset from it by the scenario's initial pose error, after warm-up steps that compile and
load its kernel; each step is timed alone with :func:`time.perf_counter_ns`, and the median is
reported, so a few steps slowed by the machine do not move it. It is the cost of a call from
Python (the argument checks and the call into the compiled step included), which is what a
Python control loop pays; the compiled step alone is a fraction of it. The number depends on the
machine and its load: the league's ``provenance.json`` records both.
"""

from __future__ import annotations

import time

import numpy as np

from nftsm.kernel.lowering import build_parameters, reference_sample_at
from nftsm.scenario.schema import Scenario
from nftsm.simulation.component import Controller

DEFAULT_STEPS = 400
"""Timed steps per entrant."""

WARMUP_STEPS = 20
"""Untimed steps first (compilation, caches)."""


def step_cost_us(scenario: Scenario, steps: int = DEFAULT_STEPS, warmup: int = WARMUP_STEPS) -> float:
    """Median wall time of one :meth:`Controller.step` of ``scenario``'s controller, in microseconds.

    Parameters
    ----------
    scenario : Scenario
        An unsensed scenario (the entrant's own; the sensed families' estimation is not timed).
    steps : int
        Timed steps, >= 1.
    warmup : int
        Untimed steps before them, >= 0.

    Returns
    -------
    float
        Microseconds per step (median over the timed steps).

    Raises
    ------
    ValueError
        For ``steps < 1`` or ``warmup < 0``.
    """
    if steps < 1 or warmup < 0:
        raise ValueError(f"steps must be >= 1 and warmup >= 0; got steps={steps}, warmup={warmup}")
    if scenario.sensor.sensed:
        scenario = scenario.with_overrides({"sensor.kind": "ideal", "observer.kind": "none"})
    controller = Controller.from_scenario(scenario)
    params = build_parameters(scenario)
    dt = controller.sample_time
    offset = np.array(scenario.initial_error.pose, dtype=float)
    times = np.empty(steps)
    for k in range(warmup + steps):
        t = k * dt
        x_r, y_r, theta_r, v_r, w_r = reference_sample_at(scenario, params, t)[:5]
        pose = np.array((x_r, y_r, theta_r)) + offset
        speeds = np.array((v_r, w_r))
        start = time.perf_counter_ns()
        controller.step(t, pose, speeds)
        elapsed = time.perf_counter_ns() - start
        if k >= warmup:
            times[k - warmup] = elapsed
    return float(np.median(times)) / 1e3
