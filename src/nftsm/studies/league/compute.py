"""An entrant's compute cost per control step: the median and mean wall time of :meth:`Controller.step <nftsm.simulation.component.Controller.step>`.

The controller of the entrant's scenario (sampled at its ``simulation.sample_time``) is stepped
along its reference, the measured pose offset from it by the scenario's initial pose error, after warm-up steps that compile and
load its kernel; each step is timed alone with :func:`time.perf_counter_ns`, and the median is
reported, so a few steps slowed by the machine do not move it, beside the mean, which carries
the plans of a tracker that plans at its own rate (the NMPC's solve, one step in fifty at 20 Hz
over a 1 kHz loop) that the median leaves out. It is the cost of a call from
Python (the argument checks and the call into the compiled step included), which is what a
Python control loop pays; the compiled step alone is a fraction of it. The number depends on the
machine and its load: the league's ``provenance.json`` records both.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from nftsm.kernel.lowering import build_parameters, reference_sample_at
from nftsm.scenario.schema import Scenario
from nftsm.simulation.component import Controller

DEFAULT_STEPS = 400
"""Timed steps per entrant."""

WARMUP_STEPS = 20
"""Untimed steps first (compilation, caches)."""


PLANS = 50
"""Plans timed for an entrant whose tracker plans in Python (the timed steps are extended to hold them)."""


@dataclass(frozen=True)
class StepCost:
    """An entrant's compute cost (module docstring).

    Attributes
    ----------
    median_us, mean_us : float
        Median and mean wall time of one step (µs); the mean carries a planned tracker's plans
        (one step in ``period / sample_time``), the median does not.
    plan : dict or None
        A planned tracker's solver times over the timed steps (s; ``calls, median, p99, max,
        failures``), None for the others.
    """

    median_us: float
    mean_us: float
    plan: dict | None = None

    def record(self) -> dict:
        """The columns of an entrant's tuning part: ``us_per_step`` (the median), ``us_per_step_mean``
        and, for a planned tracker, ``plan_calls``, ``plan_ms_median``, ``plan_ms_p99``."""
        out = {"us_per_step": self.median_us, "us_per_step_mean": self.mean_us}
        if self.plan is not None:
            out.update({"plan_calls": int(self.plan["calls"]), "plan_ms_median": 1e3 * self.plan["median"],
                        "plan_ms_p99": 1e3 * self.plan["p99"]})
        return out


def step_cost(scenario: Scenario, steps: int = DEFAULT_STEPS, warmup: int = WARMUP_STEPS) -> StepCost:
    """Wall time of one :meth:`Controller.step` of ``scenario``'s controller.

    Parameters
    ----------
    scenario : Scenario
        An unsensed scenario (the entrant's own; the sensed families' estimation is not timed).
    steps : int
        Timed steps, >= 1; for a planned tracker at least enough for :data:`PLANS` plans.
    warmup : int
        Untimed steps before them, >= 0.

    Returns
    -------
    StepCost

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
    planning = scenario.kinematic.tracker.planning
    if planning is not None:
        steps = max(steps, PLANS * round(planning.period(scenario.kinematic.settings) / dt))
    offset = np.array(scenario.initial_error.pose, dtype=float)
    times = np.empty(steps)
    for k in range(warmup + steps):
        if k == warmup:  # the timed steps on a new controller from t = 0, its plans alone in its planner's times
            controller = Controller.from_scenario(scenario)
        t = (k - warmup if k >= warmup else k) * dt
        x_r, y_r, theta_r, v_r, w_r = reference_sample_at(scenario, params, t)[:5]
        pose = np.array((x_r, y_r, theta_r)) + offset
        speeds = np.array((v_r, w_r))
        start = time.perf_counter_ns()
        controller.step(t, pose, speeds)
        elapsed = time.perf_counter_ns() - start
        if k >= warmup:
            times[k - warmup] = elapsed
    plan = None
    if controller.planner is not None:
        plan = controller.planner.timing()
    return StepCost(float(np.median(times)) / 1e3, float(np.mean(times)) / 1e3, plan)
