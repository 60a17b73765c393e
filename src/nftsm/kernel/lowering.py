"""Lowering a :class:`~nftsm.scenario.schema.Scenario` into the kernel's flat arrays.

This is the only place that knows both the scenario's field names and the kernel's layout
(:mod:`nftsm.kernel.layout`).
"""

from __future__ import annotations

import math

import numpy as np

from nftsm.control.kinematic import backstepping_velocity
from nftsm.control.rbf import KERNEL_CODES
from nftsm.dynamics.disturbances import get_disturbance
from nftsm.kernel import layout as L
from nftsm.kernel.kinds import disturbance_block, disturbance_module, tracker_module
from nftsm.scenario.schema import Scenario


def state_names(scenario: Scenario) -> list[str]:
    """Names of the state vector's components (plant, RBF weights, observer, the law's own states)."""
    plant = ["x", "y", "theta", "x_dot", "y_dot", "theta_dot"] if scenario.robot.plant == "full" else ["x", "y", "theta", "v", "w"]
    n = scenario.estimator.nodes
    weights = [f"W1_{j + 1}" for j in range(n)] + [f"W2_{j + 1}" for j in range(n)]
    return plant + weights + ["observer_z1", "observer_z2", *scenario.controller.law.state_names]


def rbf_centres(scenario: Scenario) -> np.ndarray:
    """RBF centres, shape ``(2, nodes, inputs)``: ``default_rng(seed).uniform(low, high, size)``.

    Row ``i`` holds the centres of the network for ``e_i`` (docs/paper-decisions.md#d11); with the
    paper's single input this is ``default_rng(seed).uniform(-2, 2, size=(2, nodes))``.
    """
    est = scenario.estimator
    low, high = est.centre_range
    size = (2, est.nodes) if len(est.inputs) == 1 else (2, est.nodes, len(est.inputs))
    return np.random.default_rng(est.seed).uniform(low, high, size=size).reshape(2, est.nodes, len(est.inputs))


def parameter_blocks(scenario: Scenario) -> dict[str, np.ndarray]:
    """The variable-length blocks of :data:`nftsm.kernel.layout.BLOCKS` of one scenario, by name."""
    dist = scenario.disturbance
    law = scenario.controller.law
    return {
        "CENTRES": rbf_centres(scenario).ravel(),
        "REFERENCE": scenario.reference.record.block(scenario.reference.settings),
        "DISTURBANCE": disturbance_block([get_disturbance(kind).block(dist.settings_of(kind)) for kind in dist.kinds]),
        "LAW": np.asarray(law.lower(scenario.controller.settings), dtype=float).reshape(-1),
        "TRACKER": scenario.kinematic.tracker.block(scenario.kinematic.settings, scenario),
    }


def build_parameters(scenario: Scenario) -> np.ndarray:
    """Parameter vector of one robot (:mod:`nftsm.kernel.layout`)."""
    robot = scenario.robot
    mismatch = scenario.mismatch
    ctrl = scenario.controller
    est = scenario.estimator
    sensor = scenario.sensor
    sim = scenario.simulation
    law = ctrl.law

    blocks = parameter_blocks(scenario)
    params = np.zeros(L.P_FIXED + sum(block.size for block in blocks.values()))
    offset = L.P_FIXED
    for name, _ in L.BLOCKS:
        block = blocks[name]
        params[getattr(L, f"P_{name}_OFFSET")] = offset
        params[getattr(L, f"P_{name}_LENGTH")] = block.size
        params[offset:offset + block.size] = block
        offset += block.size

    values = {
        L.P_PLANT_KIND: L.PLANT_CODES[robot.plant],
        L.P_R: robot.R,
        L.P_WHEEL_RADIUS: robot.r,
        L.P_MASS: robot.m,
        L.P_INERTIA: robot.I,
        L.P_CONSTRAINT_SIGN: 1.0 if robot.constraint_force == "corrected" else -1.0,
        L.P_MODEL_R: robot.R * mismatch.R,
        L.P_MODEL_WHEEL_RADIUS: robot.r * mismatch.r,
        L.P_MODEL_MASS: robot.m * mismatch.m,
        L.P_MODEL_INERTIA: robot.I * mismatch.I,
        L.P_K1: scenario.kinematic.k1,
        L.P_K2: scenario.kinematic.k2,
        L.P_K3: scenario.kinematic.k3,
        L.P_VC_RATE_EXACT: 1.0 if ctrl.vc_rate == "exact" else 0.0,
        L.P_IDEAL_VELOCITY: 1.0 if law.ideal_velocity else 0.0,
        L.P_OBSERVER_GAIN: law.observer_gain(ctrl.settings) if law.observer_gain else 0.0,
        L.P_LAW_STATES: len(law.state_names),
        L.P_ANTI_WINDUP: 1.0 if law.anti_windup and law.anti_windup(ctrl.settings) else 0.0,
        L.P_EST_KIND: L.ESTIMATOR_CODES[est.kind],
        L.P_NODES: est.nodes,
        L.P_WIDTH: est.width,
        L.P_GAIN1: est.gain,
        L.P_GAIN2: est.gain,
        L.P_KERNEL: KERNEL_CODES[est.kernel],
        L.P_EST_INPUTS: len(est.inputs),
        L.P_DISTURBED: 1.0 if scenario.disturbance.kinds else 0.0,
        L.P_SENSOR_SEED: sensor.seed,
        L.P_TORQUE_LIMIT: scenario.actuator.torque_limit,
        L.P_RATE_LIMIT: scenario.actuator.rate_limit,
        L.P_DT: sim.dt,
        L.P_CONTROL_SAMPLED: 1.0 if sim.control == "sampled" else 0.0,
        L.P_SAMPLE_EVERY: sim.sample_every,
        L.P_DELAY_SAMPLES: sim.delay_samples,
        L.P_STATE_BOUND: sim.state_bound,
        L.P_MATH: L.MATH_CODES[sim.math],
        L.P_TRACKER: L.TRACKER_CLOSED_FORM if scenario.kinematic.tracker.closed_form_rate else L.TRACKER_FUNCTION,
    }
    for i, code in enumerate(est.inputs):
        values[L.P_EST_INPUT_0 + i] = L.ESTIMATOR_INPUT_CODES[code]
    sensor_std = sensor.pose_std + sensor.speed_std
    for index, value in zip((L.P_SENSOR_STD_X, L.P_SENSOR_STD_Y, L.P_SENSOR_STD_THETA, L.P_SENSOR_STD_V, L.P_SENSOR_STD_W),
                            sensor_std, strict=True):
        values[index] = value
    for index, value in values.items():
        params[index] = value
    return params


def disturbance_sample_at(scenario: Scenario, params: np.ndarray, t: float) -> tuple[float, float, float]:
    """The scenario's ``tau_d(t)`` from Python: the sum of its disturbance kinds, as the kernel evaluates it."""
    out = np.empty(3)
    disturbance_module(scenario.disturbance.kinds).disturbance(float(t), params, out)
    return float(out[0]), float(out[1]), float(out[2])


def reference_sample_at(scenario: Scenario, params: np.ndarray, t: float) -> tuple[float, ...]:
    """The scenario's reference sample at ``t`` from Python: its kind's ``sample`` on its block of ``params``."""
    start = int(params[L.P_REFERENCE_OFFSET])
    return scenario.reference.record.sample(float(t), params[start:start + int(params[L.P_REFERENCE_LENGTH])])


def initial_state(scenario: Scenario, params: np.ndarray) -> np.ndarray:
    """State at t = 0 reproducing the scenario's initial errors (docs/paper-decisions.md#d7).

    The pose error ``(x_e, y_e, theta_e)`` is in the robot frame of eq (5): the robot's heading
    is ``theta = theta_r - theta_e`` and its position ``p = p_r - Rot(theta) (x_e, y_e)``. Its
    speeds are ``V(0) = V_c(0) + (e1, e2)`` with ``V_c`` of eq (7) (an ``ideal_velocity`` law:
    ``V_c(0)``); under another kinematic tracker, ``V_c(0)`` is that tracker's command at the
    initial pose with the reference's speeds as the measured ones. Weights start at zero, the disturbance observer at a zero estimate, and the
    law's own states where its ``initial_state`` puts them given ``(e1, e2)``.
    """
    x_e, y_e, theta_e = scenario.initial_error.pose
    e1, e2 = scenario.initial_error.speed
    law = scenario.controller.law
    if law.ideal_velocity:
        e1 = e2 = 0.0
    x_r, y_r, theta_r, v_r, w_r, _, _ = reference_sample_at(scenario, params, 0.0)
    theta = theta_r - theta_e
    c, s = math.cos(theta), math.sin(theta)
    x = x_r - (c * x_e - s * y_e)
    y = y_r - (s * x_e + c * y_e)
    k = scenario.kinematic
    if k.tracker.closed_form_rate:
        v_c, w_c = backstepping_velocity(x_e, y_e, theta_e, v_r, w_r, k.k1, k.k2, k.k3)
    else:
        out = np.empty(4)
        tracker_module(k.kind, scenario.reference.kind).tracker(0.0, np.array([x, y, theta, v_r, w_r]), params, out)
        v_c, w_c = float(out[0]), float(out[1])
    v, w = v_c + e1, w_c + e2
    plant_kind = L.PLANT_CODES[scenario.robot.plant]
    nodes = scenario.estimator.nodes
    state = np.zeros(L.state_length(plant_kind, nodes, len(law.state_names)))
    if plant_kind == L.PLANT_FULL:
        state[:6] = (x, y, theta, v * c, v * s, w)
    else:
        state[:5] = (x, y, theta, v, w)
    observer = L.plant_dim(plant_kind) + 2 * nodes
    gain = params[L.P_OBSERVER_GAIN]
    state[observer:observer + 2] = (-gain * v, -gain * w)  # a zero estimate: z = -L V
    state[observer + L.OBSERVER_STATES:] = law.initial_state(scenario.controller.settings, e1, e2)
    return state
