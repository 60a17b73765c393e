"""Simulation of the closed loop: compiled fixed-step RK4 (continuous or sampled control) and
scipy's ``solve_ivp`` (continuous control), both on the functions of :mod:`nftsm.kernel.closed_loop`.

Sampled control (a digital controller): every ``sample_time`` the law reads the state, its
torques are held until the next sample, and its own state (RBF weights, integrals) advances by
one forward-Euler step of its update law. Continuous control evaluates the law at every RK4
stage, as the paper's continuous-time analysis assumes (docs/paper-decisions.md#d15 and #d16 explain why
chattering must be judged under sampled control).

A run stops with :class:`SimulationDiverged`, giving the time and the state, as soon as a state
component is NaN/Inf or exceeds ``simulation.state_bound``.
"""

from __future__ import annotations

import importlib
import time

import numpy as np

from nftsm.budget import check_memory
from nftsm.errors import SimulationDiverged, SingularControl
from nftsm.kernel import layout as L
from nftsm.kernel.lowering import build_parameters, initial_state, state_names
from nftsm.kernel.rk4 import (
    STATUS_NOT_FINITE,
    STATUS_OK,
    STATUS_SINGULAR,
    continuous_rate,
    record_states,
    rk4_trajectory,
    state_status,
)
from nftsm.result import Result, package_versions, result_from_trace
from nftsm.scenario.schema import Scenario, load_scenario

__all__ = ["raise_for_status", "simulate", "state_names"]

PLANT_SIMULATORS = {"mujoco": "nftsm.simulation.mujoco:simulate_mujoco"}
"""Plants simulated outside the RK4 kernel: ``robot.plant`` -> ``"module:function"`` of a
``function(scenario) -> Result``, imported on first use (so this module imports none of them)."""


def raise_for_status(status: int, time_s: float, state: np.ndarray, scenario: Scenario) -> None:
    """Raise the error a kernel status (``STATUS_*`` of :mod:`nftsm.kernel.rk4`) stands for; nothing on success."""
    if status == STATUS_OK:
        return
    if status == STATUS_SINGULAR:
        message = scenario.controller.law.singularity_message(scenario.controller.settings)
        raise SingularControl(message, time_s, state, state_names(scenario))
    reason = "state is not finite (NaN or Inf)" if status == STATUS_NOT_FINITE else (
        f"a state component exceeds simulation.state_bound={scenario.simulation.state_bound:g}"
    )
    raise SimulationDiverged(reason, time_s, state, state_names(scenario))


def simulate(scenario: Scenario | str, overrides: dict | list[str] | None = None) -> Result:
    """Simulate one scenario.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario, or a shipped name / TOML path for :func:`~nftsm.scenario.schema.load_scenario`.
    overrides : dict or list of str, optional
        Dotted-key overrides applied first.

    Returns
    -------
    Result

    Raises
    ------
    SimulationDiverged
        NaN/Inf or a state beyond ``simulation.state_bound``, with the time and the state.
    ScenarioError
        The scenario does not validate (it is validated again here, whatever built it).
    BudgetError
        The run's trace would exceed the memory budget (:mod:`nftsm.budget`); nothing is allocated.
    """
    if not isinstance(scenario, Scenario) or overrides:
        scenario = load_scenario(scenario, overrides)
    else:  # a Scenario changed without validation (model_construct, object.__setattr__) must not run
        scenario = load_scenario(scenario)
    check_memory(scenario)
    if scenario.robot.plant in PLANT_SIMULATORS:
        module, function = PLANT_SIMULATORS[scenario.robot.plant].split(":")
        return getattr(importlib.import_module(module), function)(scenario)
    sim = scenario.simulation
    params = build_parameters(scenario)
    state0 = initial_state(scenario, params)
    nodes = scenario.estimator.nodes
    n_steps = sim.n_steps
    trace = np.empty((n_steps + 1, L.N_SIGNALS))
    weight_trace = np.empty((n_steps + 1, 2 * nodes))
    started = time.perf_counter()
    if sim.method == "rk4":
        status, step, state = rk4_trajectory(scenario.controller.law.function_pointer(), params, state0, n_steps, trace, weight_trace)
        raise_for_status(status, step * sim.dt, state, scenario)
    else:
        _solve_ivp(scenario, params, state0, trace, weight_trace)
    wall = time.perf_counter() - started
    provenance = {"versions": package_versions(), "seed": scenario.estimator.seed, "wall_time_s": wall}
    return result_from_trace(scenario, trace, weight_trace, provenance)


def _solve_ivp(scenario, params, state0, trace, weight_trace):
    from scipy.integrate import solve_ivp

    sim = scenario.simulation
    times = np.arange(sim.n_steps + 1) * sim.dt
    bound = sim.state_bound

    signals = np.zeros(L.SIGNAL_BUFFER)
    law = scenario.controller.law.function_pointer()

    def rate(t, y):
        value = continuous_rate(law.address, t, y, params, signals)
        if signals[L.S_EVENT] != 0.0:
            raise_for_status(STATUS_SINGULAR, t, y, scenario)
        return value

    def diverged(t, y):
        return 0.0 if state_status(y, bound) else 1.0

    diverged.terminal = True
    solution = solve_ivp(
        rate, (0.0, times[-1]), state0, method=sim.ivp_method, t_eval=times, rtol=sim.rtol, atol=sim.atol,
        events=diverged,
    )
    if solution.status != 0 or solution.y.shape[1] != times.size:
        t_fail = float(solution.t[-1]) if solution.t.size else 0.0
        y_fail = solution.y[:, -1] if solution.y.size else state0
        if solution.t_events and solution.t_events[0].size:
            t_fail, y_fail = float(solution.t_events[0][0]), solution.y_events[0][0]
        status = state_status(y_fail, bound) or STATUS_NOT_FINITE
        if solution.status == -1 and state_status(y_fail, bound) == 0:
            raise SimulationDiverged(f"solve_ivp failed ({solution.message})", t_fail, y_fail, state_names(scenario))
        raise_for_status(status, t_fail, y_fail, scenario)
    record_states(law, params, times, np.ascontiguousarray(solution.y.T), trace, weight_trace)
    events = np.flatnonzero(trace[:, L.S_EVENT])
    if events.size:
        raise_for_status(STATUS_SINGULAR, float(times[events[0]]), solution.y[:, events[0]], scenario)
