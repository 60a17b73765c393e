"""The closed loop assembled from the paper's equations: measurement, control law, plant.

Everything here is compiled by numba on first use and called by every simulation path (the
fixed-step kernel, ``solve_ivp``, batches, the MuJoCo plant), so each equation exists once.
Parameters and state are flat arrays laid out by :mod:`nftsm.kernel.layout`; ``signals`` buffers have
length :data:`nftsm.kernel.layout.SIGNAL_BUFFER`; ``kinds`` is the run's tuple of functions
``(law, reference, disturbance, tracker)`` of :mod:`nftsm.kernel.kinds`.
"""

from __future__ import annotations

import math

import numpy as np

from nftsm.control.baselines import disturbance_observer, disturbance_observer_rate
from nftsm.control.kinematic import backstepping_velocity_rate_with_trig, backstepping_velocity_with_trig, kinematic_lyapunov
from nftsm.control.rbf import rbf_activations, rbf_estimate_and_rate, rbf_output_and_rates
from nftsm.dynamics.robot import (
    disturbance_acceleration,
    disturbance_acceleration_with_trig,
    full_model_acceleration_with_trig,
    kinematics_with_trig,
    pose_error_rate_with_trig,
    pose_error_with_trig,
    speed_acceleration,
    torque_for_acceleration,
)
from nftsm.jit.compile import compiled
from nftsm.jit.intrinsics import stack_vector_like
from nftsm.jit.mathmode import mode_sincos
from nftsm.jit.precision import standard_normal_like
from nftsm.kernel import layout as L


@compiled
def reference_at(kinds, t, params):
    """Reference sample ``(x_r, y_r, theta_r, v_r, w_r, v_r', w_r')`` of the scenario at ``t``
    (``kinds``: the run's functions, :mod:`nftsm.kernel.kinds`)."""
    return reference_of(kinds[1], t, params)


@compiled
def reference_of(reference, t, params):
    """``(x_r, y_r, theta_r, v_r, w_r, v_r', w_r')`` of the reference function ``reference`` at ``t``."""
    out = stack_vector_like(7, t)
    reference(t, params, out)
    return out[0], out[1], out[2], out[3], out[4], out[5], out[6]


@compiled
def heading_trig(theta, params):
    """``(cos theta, sin theta)`` by the scenario's maths: the C library's, or
    :func:`nftsm.jit.fastmath.sincos` (one range reduction, no call) under ``simulation.math = "fast"``
    (:func:`nftsm.jit.mathmode.mode_sincos`)."""
    sin_theta, cos_theta = mode_sincos(theta, params[L.P_MATH] == L.MATH_FAST)
    return cos_theta, sin_theta


@compiled
def measure(state, params):
    """Pose and speeds ``(x, y, theta, v, w)`` of the robot from its plant state."""
    if params[L.P_PLANT_KIND] == L.PLANT_FULL:
        cos_theta, sin_theta = heading_trig(state[2], params)
        return measure_with_trig(state, params, cos_theta, sin_theta)
    return state[0], state[1], state[2], state[3], state[4]


@compiled
def measure_with_trig(state, params, cos_theta, sin_theta):
    """:func:`measure` given the cosine and sine of the plant's heading ``state[2]``."""
    if params[L.P_PLANT_KIND] == L.PLANT_FULL:
        v = state[3] * cos_theta + state[4] * sin_theta
        return state[0], state[1], state[2], v, state[5]
    return state[0], state[1], state[2], state[3], state[4]


@compiled
def disturbance_at(kinds, t, params):
    """``tau_d(t)`` of the scenario's disturbance (the sum of its kinds, :mod:`nftsm.kernel.kinds`)."""
    return disturbance_of(kinds[2], t, params)


@compiled
def disturbance_of(disturbance, t, params):
    """``(tau_d1, tau_d2, tau_d3)`` of the disturbance function ``disturbance`` at ``t``."""
    out = stack_vector_like(3, t)
    disturbance(t, params, out)
    return out[0], out[1], out[2]


@compiled
def plant_rate(tau_d, state, u1, u2, params, rate):
    """Write the plant part of the state derivative under inputs ``u1, u2`` and disturbance ``tau_d``.

    The inputs are the wheel torques ``tau1, tau2`` (N m): reduced plant eq (4) with eq (15),
    full plant eq (26) corrected. Under the ``kinematic_only`` law they are the speeds
    ``(v, w)`` themselves and the plant is eq (4) alone (ideal velocity tracking). ``tau_d`` is
    :func:`disturbance_at` of the time. This is :func:`plant_rate_with_trig` of the heading's
    :func:`heading_trig`.
    """
    cos_theta, sin_theta = heading_trig(state[2], params)
    plant_rate_with_trig(tau_d, state, cos_theta, sin_theta, u1, u2, params, rate)


@compiled
def plant_rate_with_trig(tau_d, state, cos_theta, sin_theta, u1, u2, params, rate):
    """:func:`plant_rate` given the cosine and sine of the heading ``state[2]``."""
    if params[L.P_IDEAL_VELOCITY] != 0.0:
        rate[0], rate[1], rate[2] = kinematics_with_trig(cos_theta, sin_theta, u1, u2)
        rate[3] = 0.0
        rate[4] = 0.0
        return
    R = params[L.P_R]
    r = params[L.P_WHEEL_RADIUS]
    m = params[L.P_MASS]
    I = params[L.P_INERTIA]
    tau_d1, tau_d2, tau_d3 = tau_d
    if params[L.P_PLANT_KIND] == L.PLANT_FULL:
        x_ddot, y_ddot, theta_ddot = full_model_acceleration_with_trig(
            cos_theta, sin_theta, state[3], state[4], state[5], u1, u2, tau_d1, tau_d2, tau_d3, R, r, m, I,
            params[L.P_CONSTRAINT_SIGN],
        )
        rate[0] = state[3]
        rate[1] = state[4]
        rate[2] = state[5]
        rate[3] = x_ddot
        rate[4] = y_ddot
        rate[5] = theta_ddot
        return
    rate[0], rate[1], rate[2], rate[3], rate[4] = reduced_plant_rate_with_trig(
        cos_theta, sin_theta, state[3], state[4], u1, u2, tau_d1, tau_d2, tau_d3, R, r, m, I, params[L.P_DISTURBED] != 0.0
    )


@compiled
def reduced_plant_rate_with_trig(cos_theta, sin_theta, v, w, u1, u2, tau_d1, tau_d2, tau_d3, R, r, m, I, disturbed):
    """Rate ``(x', y', theta', v', w')`` of the reduced plant, eq (4) with eqs (14)-(15), under the
    torques ``u1, u2`` and the disturbance ``tau_d`` (added only when ``disturbed``), given the
    heading's cosine and sine."""
    x_rate, y_rate, theta_rate = kinematics_with_trig(cos_theta, sin_theta, v, w)
    a_v, a_w = speed_acceleration(u1, u2, R, r, m, I)
    if disturbed:
        d_v, d_w = disturbance_acceleration_with_trig(cos_theta, sin_theta, tau_d1, tau_d2, tau_d3, m, I)
        a_v += d_v
        a_w += d_w
    return x_rate, y_rate, theta_rate, a_v, a_w


@compiled
def _estimator_features(params, error, v, w, cos_theta, sin_theta, t, features):
    """Fill the estimator's input vector (``estimator.inputs``) for one channel (the paper's
    network, input ``e`` alone, takes the one-loop path of :func:`_rbf_estimates` instead)."""
    for k in range(features.shape[0]):
        code = int(params[L.P_EST_INPUT_0 + k])
        if code == L.INPUT_E:
            features[k] = error
        elif code == L.INPUT_V:
            features[k] = v
        elif code == L.INPUT_W:
            features[k] = w
        elif code == L.INPUT_SIN_THETA:
            features[k] = sin_theta
        elif code == L.INPUT_COS_THETA:
            features[k] = cos_theta
        elif code == L.INPUT_SIN_T:
            features[k] = math.sin(t)
        else:
            features[k] = math.cos(t)


@compiled
def _rbf_estimates(params, e1, e2, v, w, cos_theta, sin_theta, t, controller_state, controller_rate, signals):
    """RBF estimates of both channels, eqs (20)-(23), writing the weight rates of eq (25)."""
    nodes = int(params[L.P_NODES])
    d = int(params[L.P_EST_INPUTS])
    width = params[L.P_WIDTH]
    kernel = int(params[L.P_KERNEL])
    c0 = int(params[L.P_CENTRES_OFFSET])
    fast = params[L.P_MATH] == L.MATH_FAST
    if d == 1 and params[L.P_EST_INPUT_0] == L.INPUT_E:  # the paper's networks: both channels in one node loop
        gain1 = params[L.P_GAIN1]
        gain2 = params[L.P_GAIN2]
        weights = controller_state[:2 * nodes]
        rates = controller_rate[:2 * nodes]
        rbf_activations(e1, e2, nodes, params[c0:c0 + 2 * nodes], width, kernel, fast, rates)
        return (rbf_output_and_rates(weights, rates, 0, nodes, e1, gain1),
                rbf_output_and_rates(weights, rates, nodes, 2 * nodes, e2, gain2))
    features = signals[L.N_SIGNALS:L.N_SIGNALS + d]
    _estimator_features(params, e1, v, w, cos_theta, sin_theta, t, features)
    estimate1 = rbf_estimate_and_rate(
        features, e1, controller_state[:nodes], params[c0:c0 + nodes * d], width, params[L.P_GAIN1], kernel,
        controller_rate[:nodes], fast,
    )
    _estimator_features(params, e2, v, w, cos_theta, sin_theta, t, features)
    estimate2 = rbf_estimate_and_rate(
        features, e2, controller_state[nodes:2 * nodes], params[c0 + nodes * d:c0 + 2 * nodes * d], width,
        params[L.P_GAIN2], kernel, controller_rate[nodes:2 * nodes], fast,
    )
    return estimate1, estimate2


@compiled
def _saturate(value, limit):
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


@compiled
def speed_errors(x, y, theta, cos_theta, sin_theta, v, w, reference, k1, k2, k3, exact, ideal_velocity, fast):
    """The kinematic loop at one instant: pose error (5), kinematic law (7), speed error (13) and
    the rate of ``V_c`` with eq (6).

    ``reference`` is :func:`reference_at` of the time; ``exact`` (1 or 0) keeps or drops the
    reference's own rates in ``V_c'`` (docs/paper-decisions.md#d6); under ``ideal_velocity``
    the robot moves at the commanded speeds; ``fast`` (``simulation.math = "fast"``) takes the
    error heading's sine and cosine from :mod:`nftsm.jit.fastmath`. Returns ``(x_e, y_e,
    theta_e, v_c, w_c, v, w, e1, e2, v_c', w_c')``, ``v, w`` the speeds the loop runs on.
    """
    x_r, y_r, theta_r, v_r, w_r, v_r_rate, w_r_rate = reference
    x_e, y_e, theta_e = pose_error_with_trig(x, y, theta, cos_theta, sin_theta, x_r, y_r, theta_r)
    sin_theta_e, cos_theta_e = mode_sincos(theta_e, fast)  # once, for eqs (6), (7) and the rate of (7)
    v_c, w_c = backstepping_velocity_with_trig(x_e, y_e, cos_theta_e, sin_theta_e, v_r, w_r, k1, k2, k3)
    if ideal_velocity:
        v = v_c  # ideal velocity tracking: the robot moves at the commanded speeds
        w = w_c
    e1 = v - v_c
    e2 = w - w_c
    x_e_rate, y_e_rate, theta_e_rate = pose_error_rate_with_trig(x_e, y_e, cos_theta_e, sin_theta_e, v, w, v_r, w_r)
    v_c_rate, w_c_rate = backstepping_velocity_rate_with_trig(
        x_e, y_e, cos_theta_e, sin_theta_e, x_e_rate, y_e_rate, theta_e_rate, v_r, exact * v_r_rate, exact * w_r_rate,
        k1, k2, k3,
    )
    return x_e, y_e, theta_e, v_c, w_c, v, w, e1, e2, v_c_rate, w_c_rate


@compiled
def tracked_speed_errors(tracker, t, x, y, theta, cos_theta, sin_theta, v, w, reference, params, ideal_velocity):
    """:func:`speed_errors` with the command and its rate from the run's tracker function
    (``kinds[3]``, :mod:`nftsm.kernel.kinds`) instead of eq (7): pose error (5), the tracker's
    ``(v_c, w_c, v_c', w_c')`` at the measured pose and speeds, and the speed error (13)."""
    x_r, y_r, theta_r, v_r, w_r, v_r_rate, w_r_rate = reference
    x_e, y_e, theta_e = pose_error_with_trig(x, y, theta, cos_theta, sin_theta, x_r, y_r, theta_r)
    measured = stack_vector_like(5, t)
    measured[0] = x
    measured[1] = y
    measured[2] = theta
    measured[3] = v
    measured[4] = w
    out = stack_vector_like(4, t)
    tracker(t, measured, params, out)
    v_c = out[0]
    w_c = out[1]
    if ideal_velocity:
        v = v_c
        w = w_c
    return x_e, y_e, theta_e, v_c, w_c, v, w, v - v_c, w - w_c, out[2], out[3]


@compiled
def commanded_torques(acc1, acc2, delta_hat1, delta_hat2, R, r, m, I, limit):
    """The model inversion of eq (19), ``tau = E^-1 (V_c' + e*' - delta_hat)``, then the torque
    limit: returns ``(tau1_cmd, tau2_cmd, tau1, tau2)``, the commanded and the applied torques.

    ``acc1, acc2`` are ``V_c' + e*'``; ``R, r, m, I`` the controller's model of the robot."""
    tau1_cmd, tau2_cmd = torque_for_acceleration(acc1 - delta_hat1, acc2 - delta_hat2, R, r, m, I)
    return tau1_cmd, tau2_cmd, _saturate(tau1_cmd, limit), _saturate(tau2_cmd, limit)


@compiled
def held_integral_rate(rate, integral, anti_windup, tau1_cmd, tau2_cmd, tau1, tau2):
    r"""The rate of a speed-loop integral under anti-windup by conditional integration.

    With ``anti_windup`` nonzero (the law's ``anti_windup``, :mod:`nftsm.control.registry`) and
    either torque saturated (``tau != tau_cmd``), the integral is held unless its rate brings
    it towards zero, :math:`\dot\varepsilon\,\varepsilon < 0`: it may unwind, never wind up
    (Astrom & Hagglund, *Advanced PID Control*, ISA 2006, on integrator windup). Both channels are held
    together, because each wheel's torque mixes both channels' commands (eq (19)). Otherwise
    ``rate`` unchanged: a run whose torques never saturate is the run without anti-windup, bit
    for bit.
    """
    if anti_windup != 0.0 and (tau1 != tau1_cmd or tau2 != tau2_cmd) and rate * integral >= 0.0:
        return 0.0
    return rate


@compiled
def control_law(kinds, t, reference, x, y, theta, v, w, controller_state, params, controller_rate, signals):
    """:func:`control_law_with_trig` with the measured heading's :func:`heading_trig` computed here."""
    cos_theta, sin_theta = heading_trig(theta, params)
    return control_law_with_trig(kinds, t, reference, x, y, theta, cos_theta, sin_theta, v, w, controller_state, params, controller_rate, signals
    )


@compiled
def control_law_with_trig(kinds, t, reference, x, y, theta, cos_theta, sin_theta, v, w, controller_state, params,
                          controller_rate, signals):
    """Evaluate the scenario's control law at one instant.

    Reference sample, pose error (5), kinematic law (7) (or the scenario's kinematic tracker,
    :func:`tracked_speed_errors`), speed error (13), the rate of ``V_c`` with eq (6), the estimator (20)-(23)/(25), the speed-loop law of the scenario (the paper's
    NFTSM (17) or any law of :mod:`nftsm.control.registry`), the disturbance observer when the
    law runs with one, the model inversion ``E^-1`` of eq (19), the torque limit and the law's
    anti-windup (:func:`held_integral_rate`).

    Parameters
    ----------
    kinds : tuple
        The run's functions ``(law, reference, disturbance, tracker)`` (:mod:`nftsm.kernel.kinds`); the
        speed-loop law is ``kinds[0]``, the kinematic tracker ``kinds[3]`` (called unless it is eq (7)).
    t : float
        Time (s).
    reference : tuple of float
        :func:`reference_at` of ``t``.
    x, y, theta, v, w : float
        Measured pose and speeds.
    cos_theta, sin_theta : float
        Cosine and sine of ``theta`` (:func:`heading_trig`), shared with the plant.
    controller_state : numpy.ndarray
        RBF weights ``W1 (n), W2 (n)``, the observer's ``z1, z2``, then the law's own states.
    params : numpy.ndarray
        Parameter vector (:mod:`nftsm.kernel.layout`).
    controller_rate : numpy.ndarray
        Written with the derivative of ``controller_state``.
    signals : numpy.ndarray
        Shape ``(SIGNAL_BUFFER,)``, written with the named signals of :data:`nftsm.kernel.layout.SIGNALS`
        (``event`` is nonzero when the law met a singularity).

    Returns
    -------
    tuple of float
        The plant inputs: the torques ``(tau1, tau2)`` in N m (the speeds ``(v_c, w_c)`` under
        ``kinematic_only``).
    """
    x_r, y_r, theta_r, v_r, w_r, v_r_rate, w_r_rate = reference
    ideal_velocity = params[L.P_IDEAL_VELOCITY] != 0.0
    if params[L.P_TRACKER] == L.TRACKER_CLOSED_FORM:
        x_e, y_e, theta_e, v_c, w_c, v, w, e1, e2, v_c_rate, w_c_rate = speed_errors(
            x, y, theta, cos_theta, sin_theta, v, w, reference, params[L.P_K1], params[L.P_K2], params[L.P_K3],
            params[L.P_VC_RATE_EXACT], ideal_velocity, params[L.P_MATH] == L.MATH_FAST,
        )
    else:
        x_e, y_e, theta_e, v_c, w_c, v, w, e1, e2, v_c_rate, w_c_rate = tracked_speed_errors(
            kinds[3], t, x, y, theta, cos_theta, sin_theta, v, w, reference, params, ideal_velocity)

    nodes = int(params[L.P_NODES])
    z = 2 * nodes  # the disturbance observer's states
    law_start = z + L.OBSERVER_STATES
    law_end = law_start + int(params[L.P_LAW_STATES])
    for i in range(controller_rate.shape[0]):
        controller_rate[i] = 0.0
    delta_hat1 = 0.0
    delta_hat2 = 0.0
    if params[L.P_EST_KIND] == L.EST_RBF:
        delta_hat1, delta_hat2 = _rbf_estimates(params, e1, e2, v, w, cos_theta, sin_theta, t, controller_state,
                                                controller_rate, signals)
    observer_gain = params[L.P_OBSERVER_GAIN]
    observer1 = 0.0
    observer2 = 0.0
    if observer_gain != 0.0:
        observer1 = disturbance_observer(controller_state[z], v, observer_gain)
        observer2 = disturbance_observer(controller_state[z + 1], w, observer_gain)

    settings_start = int(params[L.P_LAW_OFFSET])
    out = signals[L.LAW_OUTPUT:L.LAW_OUTPUT + 4]
    event = kinds[0](
        t, e1, e2, controller_state[law_start:law_end], params[settings_start:settings_start + int(params[L.P_LAW_LENGTH])],
        controller_rate[law_start:law_end], out,
    )
    acc1 = v_c_rate + out[0]
    acc2 = w_c_rate + out[1]
    s1 = out[2]
    s2 = out[3]

    model_R = params[L.P_MODEL_R]
    model_r = params[L.P_MODEL_WHEEL_RADIUS]
    model_m = params[L.P_MODEL_MASS]
    model_I = params[L.P_MODEL_INERTIA]
    delta_hat1 += observer1
    delta_hat2 += observer2
    tau1_cmd, tau2_cmd, tau1, tau2 = commanded_torques(acc1, acc2, delta_hat1, delta_hat2, model_R, model_r, model_m, model_I,
                                                       params[L.P_TORQUE_LIMIT])
    anti_windup = params[L.P_ANTI_WINDUP]
    if anti_windup != 0.0:
        for k in range(law_start, law_start + 2):
            controller_rate[k] = held_integral_rate(controller_rate[k], controller_state[k], anti_windup, tau1_cmd, tau2_cmd,
                                                    tau1, tau2)
    if observer_gain != 0.0:
        applied1, applied2 = speed_acceleration(tau1, tau2, model_R, model_r, model_m, model_I)
        controller_rate[z] = disturbance_observer_rate(observer1, applied1, observer_gain)
        controller_rate[z + 1] = disturbance_observer_rate(observer2, applied2, observer_gain)

    signals[L.S_T] = t
    signals[L.S_X] = x
    signals[L.S_Y] = y
    signals[L.S_THETA] = theta
    signals[L.S_X_R] = x_r
    signals[L.S_Y_R] = y_r
    signals[L.S_THETA_R] = theta_r
    signals[L.S_V_R] = v_r
    signals[L.S_W_R] = w_r
    signals[L.S_X_E] = x_e
    signals[L.S_Y_E] = y_e
    signals[L.S_THETA_E] = theta_e
    signals[L.S_V] = v
    signals[L.S_W] = w
    signals[L.S_V_C] = v_c
    signals[L.S_W_C] = w_c
    signals[L.S_E1] = e1
    signals[L.S_E2] = e2
    signals[L.S_TAU1] = tau1
    signals[L.S_TAU2] = tau2
    signals[L.S_TAU1_CMD] = tau1_cmd
    signals[L.S_TAU2_CMD] = tau2_cmd
    signals[L.S_DELTA_HAT1] = delta_hat1
    signals[L.S_DELTA_HAT2] = delta_hat2
    signals[L.S_S1] = s1
    signals[L.S_S2] = s2
    signals[L.S_EVENT] = event
    if ideal_velocity:
        return v_c, w_c
    return tau1, tau2


@compiled
def record_disturbance(tau_d, theta, params, signals):
    """Complete a record: the true speed disturbance ``delta = E'(theta) tau_d`` (eq (14)) and
    the kinematic Lyapunov function ``xi1`` of the proof (signals only a record needs)."""
    signals[L.S_XI1] = kinematic_lyapunov(signals[L.S_X_E], signals[L.S_Y_E], signals[L.S_THETA_E], params[L.P_K2])
    tau_d1, tau_d2, tau_d3 = tau_d
    d_v, d_w = disturbance_acceleration(theta, tau_d1, tau_d2, tau_d3, params[L.P_MASS], params[L.P_INERTIA])
    signals[L.S_DELTA1] = d_v
    signals[L.S_DELTA2] = d_w


@compiled
def closed_loop_rate(kinds, t, state, params, held, u1_held, u2_held, rate, signals):
    """Derivative of the whole state vector at time ``t``.

    With ``held = False`` (continuous control) the law is evaluated here and the controller's
    state moves with it; with ``held = True`` (sampled control between samples) the inputs are
    the held ones and the controller's state is frozen.

    Returns
    -------
    tuple of float
        The plant inputs applied.
    """
    return closed_loop_rate_given(kinds, t, reference_at(kinds, t, params), disturbance_at(kinds, t, params), state, params, held, u1_held, u2_held, rate, signals
    )


@compiled
def closed_loop_rate_given(kinds, t, reference, tau_d, state, params, held, u1_held, u2_held, rate, signals):
    """:func:`closed_loop_rate` given the time's :func:`reference_at` and :func:`disturbance_at`.

    The integrator evaluates those once per distinct time (an RK4 step has three: its start,
    middle and end, the end being the next step's start) instead of once per stage.
    ``reference`` is not read when ``held``.
    """
    dim = L.PLANT_DIM_FULL if params[L.P_PLANT_KIND] == L.PLANT_FULL else L.PLANT_DIM_REDUCED
    cos_theta, sin_theta = heading_trig(state[2], params)  # once, for the measurement, the law and the plant
    if held:
        u1 = u1_held
        u2 = u2_held
        for i in range(dim, state.shape[0]):
            rate[i] = 0.0
    else:
        x, y, theta, v, w = measure_with_trig(state, params, cos_theta, sin_theta)
        u1, u2 = control_law_with_trig(kinds, t, reference, x, y, theta, cos_theta, sin_theta, v, w, state[dim:], params,
                                       rate[dim:], signals)
    plant_rate_with_trig(tau_d, state, cos_theta, sin_theta, u1, u2, params, rate)
    return u1, u2


@compiled
def start_sensor_noise(params):
    """Seed the sensor-noise generator of a run (numba's per-thread generator; call once per run)."""
    np.random.seed(int(params[L.P_SENSOR_SEED]))


@compiled
def _limit_rate(command, previous, max_change):
    change = command - previous
    if change > max_change:
        return previous + max_change
    if change < -max_change:
        return previous - max_change
    return command


@compiled
def sample_control(kinds, t, reference, x, y, theta, v, w, controller_state, params, controller_rate, scratch, queue, samples_taken, u1, u2):
    """One sample of the digital controller: measurement noise, law, rate limit and delay.

    The true pose and speeds get seeded Gaussian noise (``sensor.*``), the law runs on them,
    the command is rate-limited against the previous one, and enters a queue that releases it
    ``DELAY_SAMPLES`` samples later (until then the previous input stays applied; zero at the
    start). The caller holds the returned input until the next sample and advances the
    controller's state by ``sample_time * controller_rate``.

    Parameters
    ----------
    reference : tuple of float
        :func:`reference_at` of ``t``.
    queue : numpy.ndarray
        Shape ``(DELAY_SAMPLES + 1, 2)``, the commands in flight (the caller keeps it).
    samples_taken : int
        Samples taken before this one.
    u1, u2 : float
        The input applied until now.

    Returns
    -------
    tuple
        ``(u1, u2, command1, command2, event)``: the input to apply from now, the law's raw
        torque command, and the law's event flag.
    """
    std = params[L.P_SENSOR_STD_X:L.P_SENSOR_STD_W + 1]
    if std[0] > 0.0 or std[1] > 0.0 or std[2] > 0.0 or std[3] > 0.0 or std[4] > 0.0:
        x += std[0] * standard_normal_like(x)
        y += std[1] * standard_normal_like(y)
        theta += std[2] * standard_normal_like(theta)
        v += std[3] * standard_normal_like(v)
        w += std[4] * standard_normal_like(w)
    c1, c2 = control_law(kinds, t, reference, x, y, theta, v, w, controller_state, params, controller_rate, scratch)
    delay = queue.shape[0] - 1
    if samples_taken > 0:
        max_change = params[L.P_RATE_LIMIT] * params[L.P_SAMPLE_EVERY] * params[L.P_DT]
        previous = (samples_taken - 1) % (delay + 1)
        c1 = _limit_rate(c1, queue[previous, 0], max_change)
        c2 = _limit_rate(c2, queue[previous, 1], max_change)
    slot = samples_taken % (delay + 1)
    queue[slot, 0] = c1
    queue[slot, 1] = c2
    if samples_taken >= delay:
        oldest = (samples_taken - delay) % (delay + 1)
        u1 = queue[oldest, 0]
        u2 = queue[oldest, 1]
    return u1, u2, scratch[L.S_TAU1_CMD], scratch[L.S_TAU2_CMD], scratch[L.S_EVENT]


@compiled
def record_sampled(kinds, t, reference, tau_d, x, y, theta, v, w, controller_state, params, dummy_rate, signals, u1, u2, command1, command2):
    """Signals of a sampled-control run at one time: the true state, the applied input, the last command.

    ``reference`` and ``tau_d`` are :func:`reference_at` and :func:`disturbance_at` of ``t``.
    """
    control_law(kinds, t, reference, x, y, theta, v, w, controller_state, params, dummy_rate, signals)
    if params[L.P_IDEAL_VELOCITY] == 0.0:
        signals[L.S_TAU1] = u1
        signals[L.S_TAU2] = u2
        signals[L.S_TAU1_CMD] = command1
        signals[L.S_TAU2_CMD] = command2
    record_disturbance(tau_d, theta, params, signals)
