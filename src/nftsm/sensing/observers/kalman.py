r"""The ``kalman`` observer: a linear Kalman filter per channel, or an extended Kalman filter of the unicycle.

Kalman, R. E. (1960), "A new approach to linear filtering and prediction problems", Journal of
Basic Engineering 82(1), 35-45; the models, their exact discretisation and the consistency
tests follow Bar-Shalom, Y., Li, X. R. & Kirubarajan, T. (2001), "Estimation with Applications
to Tracking and Navigation", Wiley (sections 5.4, 6.2 and 10.3).

Linear models (``model = "constant_velocity"`` or ``"constant_acceleration"``), channel-wise
-------------------------------------------------------------------------------------------------
Each channel is a signal :math:`y` (a wheel angle, say) measured with white noise of standard
deviation ``measurement_std``. ``constant_velocity``: state :math:`(y, \dot y)`,
:math:`\ddot y = b_0 u + w` with :math:`w` continuous white noise of power spectral density
``process_noise`` :math:`q` (the white-noise acceleration model). ``constant_acceleration``:
state :math:`(y, \dot y, a)`, :math:`\ddot y = a + b_0 u`, :math:`\dot a = w` (the Wiener-process
acceleration model: :math:`a` is the unknown part of the acceleration, a lumped disturbance as
the ``eso``'s). Discretised exactly over each sample of length :math:`\tau` (input held):
:math:`F = e^{A\tau}` and

.. math:: Q_{ij} = q\,\frac{\tau^{a+b+1}}{a!\,b!\,(a+b+1)},\quad a = m-1-i,\ b = m-1-j

(:math:`Q = q[\tau^3/3, \tau^2/2; \tau^2/2, \tau]` for the constant-velocity model). The first
measurement initialises the signal (a diffuse prior on it: estimate :math:`y_0`, variance
:math:`r`), with the speed and acceleration priors zero-mean of standard deviations
``prior_std``. Layout per channel: ``state = [started, x (m), P (m x m, row-major), work (m)]``,
``estimate = x`` (:math:`y, \dot y` and, for the constant-acceleration model, :math:`a`);
``input[c]`` is channel ``c``'s :math:`u`.

The unicycle (``model = "unicycle"``), one fixed layout
------------------------------------------------------
State :math:`(x, y, \theta, v, \omega, b)`: the pose, the speeds and the gyro's bias, with
:math:`\dot v = a_v + w_v`, :math:`\dot\omega = a_\omega + w_\omega`, :math:`\dot b = w_b`
(white noises of densities ``acceleration_noise``, ``angular_acceleration_noise``,
``bias_noise``), :math:`a_v, a_\omega` the known accelerations (``input = [a_v, a_w]``, zeros if
unknown). The mean is propagated at the midpoint of the sample (second order), the covariance
with its Jacobian and the white-noise blocks of the (x, y, v) and (theta, w) chains. The
measurement vector has six entries, any of them NaN when absent this sample (an external pose at
a lower rate, a gyro dropout)::

    measurement = [wheel_1, wheel_2, gyro, x, y, theta]

``wheel_1`` and ``wheel_2`` are the encoders of the wheels of torques ``tau1`` and ``tau2``
(``(v + R w)/r`` and ``(v - R w)/r`` rad/s with ``encoders = "speeds"``; their increments over the
sample, divided by ``dt``, with ``"increments"``), ``gyro`` is :math:`\omega + b` (rad/s), the
pose is an external fix (m, m, rad; the heading innovation is wrapped). Every measurement is
linear in the state, so the entries are applied one at a time (exact for independent noises).
The first update applies the measurement to the prior ``initial_state``, ``initial_std``.
``state = [started, x (6), P (6 x 6, row-major), work (6)]``, ``estimate = x`` (heading
wrapped to [-pi, pi)).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from nftsm.dynamics.robot import wrap_angle
from nftsm.errors import ScenarioError
from nftsm.jit.compile import compiled
from nftsm.sensing.observers import (
    ObserverSettings,
    ObserverSizes,
    check_channels,
    per_channel_sizes,
    register_observer,
    standalone,
)
from nftsm.validation import finite_positive, finite_values

MODELS = {"constant_velocity": 0.0, "constant_acceleration": 1.0, "unicycle": 2.0}
ENCODERS = {"speeds": 0.0, "increments": 1.0}
UNICYCLE_STATES = 6
UNICYCLE_MEASUREMENTS = ("wheel_1", "wheel_2", "gyro", "x", "y", "theta")
UNICYCLE_ESTIMATES = ("x", "y", "theta", "v", "w", "gyro_bias")


def _positive_values(name, value):
    for entry in value:
        finite_positive(name, entry)
    return value


class KalmanSettings(ObserverSettings):
    """The model and its noises: the linear models' fields first, then the unicycle's."""

    model: Literal["constant_velocity", "constant_acceleration", "unicycle"] = Field(
        "constant_velocity", description="'constant_velocity' or 'constant_acceleration' (per channel), or 'unicycle' (EKF).")
    process_noise: float = Field(1.0, description="Linear models: q, density of the white acceleration (jerk) noise, > 0.")
    measurement_std: float = Field(0.01, description="Linear models: standard deviation of the measured signal, > 0.")
    b0: float = Field(1.0, description="Linear models: input gain b0 of the known input u (finite).")
    prior_std: tuple[float, float] = Field((1.0, 1.0), description="Linear models: prior standard deviations of the speed and acceleration, > 0.")
    R: float = Field(2.0, description="Unicycle: half the axle length (m), > 0.")
    r: float = Field(1.0, description="Unicycle: wheel radius (m), > 0.")
    encoders: Literal["speeds", "increments"] = Field("speeds", description="Unicycle: wheel speeds (rad/s) or angle increments (rad).")
    encoder_std: float = Field(0.01, description="Unicycle: encoder noise standard deviation (rad/s, or rad for increments), > 0.")
    gyro_std: float = Field(0.01, description="Unicycle: gyro noise standard deviation (rad/s), > 0.")
    pose_std: tuple[float, float, float] = Field((0.01, 0.01, 0.01), description="Unicycle: external pose noise (m, m, rad), > 0.")
    acceleration_noise: float = Field(0.1, description="Unicycle: density of the unknown forward acceleration (m^2/s^3), > 0.")
    angular_acceleration_noise: float = Field(0.1, description="Unicycle: density of the unknown angular acceleration (rad^2/s^3), > 0.")
    bias_noise: float = Field(1e-6, description="Unicycle: density of the gyro bias random walk (rad^2/s^3), > 0.")
    initial_state: tuple[float, float, float, float, float, float] = Field(
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), description="Unicycle: prior mean (x, y, theta, v, w, bias).")
    initial_std: tuple[float, float, float, float, float, float] = Field(
        (1.0, 1.0, 1.0, 1.0, 1.0, 0.1), description="Unicycle: prior standard deviations, > 0.")

    @field_validator("process_noise", "measurement_std", "R", "r", "encoder_std", "gyro_std", "acceleration_noise",
                     "angular_acceleration_noise", "bias_noise")
    @classmethod
    def _check_positive(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)

    @field_validator("prior_std", "pose_std", "initial_std")
    @classmethod
    def _check_positive_values(cls, value, info):
        return _positive_values(info.field_name, value)

    @field_validator("b0", "initial_state")
    @classmethod
    def _check_finite(cls, value, info):
        return finite_values(info.field_name, value)


def linear_states(settings: KalmanSettings) -> int:
    """States per channel of a linear model: 2 (constant velocity) or 3 (constant acceleration)."""
    return 2 if settings.model == "constant_velocity" else 3


def lower_kalman(settings: KalmanSettings) -> list[float]:
    """Linear: ``[model, m, q, r^2, b0, speed variance, acceleration variance]``; unicycle: ``[2, R, r,
    encoders, encoder variance, gyro variance, 3 pose variances, q_v, q_w, q_b, 6 prior means, 6 prior variances]``."""
    if settings.model != "unicycle":
        return [MODELS[settings.model], float(linear_states(settings)), settings.process_noise, settings.measurement_std**2,
                settings.b0, settings.prior_std[0] ** 2, settings.prior_std[1] ** 2]
    return [MODELS["unicycle"], settings.R, settings.r, ENCODERS[settings.encoders], settings.encoder_std**2,
            settings.gyro_std**2, *(s**2 for s in settings.pose_std), settings.acceleration_noise,
            settings.angular_acceleration_noise, settings.bias_noise, *settings.initial_state,
            *(s**2 for s in settings.initial_std)]


def kalman_sizes(settings: KalmanSettings, channels: int) -> ObserverSizes:
    """Linear: ``1 + 2m + m^2`` state and ``m`` estimate values per channel, one input per channel;
    unicycle: 49 state values, 6 measurements, 2 inputs, 6 estimates (``channels`` must be 1)."""
    channels = check_channels("kalman", channels)
    if settings.model != "unicycle":
        m = linear_states(settings)
        return per_channel_sizes(channels, 1 + 2 * m + m * m, m, inputs=True)
    if channels != 1:
        raise ScenarioError(f"observer.kalman: model = 'unicycle' has one fixed layout (6 measurements); channels must be 1; "
                            f"got channels={channels}")
    n = UNICYCLE_STATES
    return ObserverSizes(state=1 + 2 * n + n * n, measurement=6, input=2, estimate=n, per_channel=0)


def covariance(settings: KalmanSettings, state, channel: int = 0) -> np.ndarray:
    """The covariance ``P`` of ``channel`` (of the unicycle: ``channel = 0``) in a state array, a copy."""
    m = UNICYCLE_STATES if settings.model == "unicycle" else linear_states(settings)
    base = channel * (1 + 2 * m + m * m) + 1 + m
    return np.array(state[base:base + m * m]).reshape(m, m)


@compiled
def kalman_reset(block, state):
    """Every channel (the unicycle) not started."""
    for i in range(state.shape[0]):
        state[i] = 0.0


@compiled
def factorial(n):
    """``n!`` as a float, by products of whole numbers (exact up to ``n = 18``; libm has no factorial,
    and numba's ``math.gamma`` is a function of its own runtime, which a C export cannot link)."""
    total = 1.0
    for k in range(2, n + 1):
        total *= k
    return total


@compiled
def linear_predict(block, state, base, m, bu, dt):
    """Exact prediction of one linear channel over ``dt``: ``x = F x + G b0 u``, ``P = F P F' + Q``."""
    x = base + 1
    p = base + 1 + m
    q = block[2]
    for i in range(m):  # x <- F x, ascending (row i reads rows j >= i)
        total = state[x + i]
        power = 1.0
        for s in range(1, m - i):
            power *= dt / s
            total += power * state[x + i + s]
        state[x + i] = total
    state[x] += 0.5 * dt * dt * bu
    state[x + 1] += dt * bu
    for k in range(m):  # P <- F P (rows)
        for i in range(m):
            total = state[p + i * m + k]
            power = 1.0
            for s in range(1, m - i):
                power *= dt / s
                total += power * state[p + (i + s) * m + k]
            state[p + i * m + k] = total
    for i in range(m):  # P <- P F' (columns)
        for k in range(m):
            total = state[p + i * m + k]
            power = 1.0
            for s in range(1, m - k):
                power *= dt / s
                total += power * state[p + i * m + k + s]
            state[p + i * m + k] = total
    for i in range(m):
        a = m - 1 - i
        for j in range(m):
            b = m - 1 - j
            state[p + i * m + j] += q * dt ** (a + b + 1) / (factorial(a) * factorial(b) * (a + b + 1))


@compiled
def scalar_update(state, x, p, work, n, h0, c0, h1, c1, h2, c2, z, variance, angle):
    """Apply one scalar measurement ``z = c0 x[h0] + c1 x[h1] + c2 x[h2] + noise`` (indices, coefficients;
    a coefficient 0 drops its term) of noise ``variance`` to ``x`` and ``P`` (at offsets ``x``, ``p``;
    ``work`` holds ``P h'``); ``angle``: the innovation is wrapped."""
    predicted = c0 * state[x + h0] + c1 * state[x + h1] + c2 * state[x + h2]
    innovation = z - predicted
    if angle:
        innovation = wrap_angle(innovation)
    for i in range(n):
        state[work + i] = c0 * state[p + i * n + h0] + c1 * state[p + i * n + h1] + c2 * state[p + i * n + h2]
    s = c0 * state[work + h0] + c1 * state[work + h1] + c2 * state[work + h2] + variance
    for i in range(n):
        state[x + i] += state[work + i] / s * innovation
    for i in range(n):
        for j in range(n):
            state[p + i * n + j] -= state[work + i] * state[work + j] / s
    for i in range(n):  # keep P symmetric against round-off
        for j in range(i + 1, n):
            mean = 0.5 * (state[p + i * n + j] + state[p + j * n + i])
            state[p + i * n + j] = mean
            state[p + j * n + i] = mean


@compiled
def linear_update(measurement, input, block, state, estimate, dt):
    """Every channel of a linear model: predict over ``dt`` (unless starting), then apply its measurement."""
    m = int(block[1])
    per = 1 + 2 * m + m * m
    for c in range(measurement.shape[0]):
        base = c * per
        y = measurement[c]
        x = base + 1
        p = base + 1 + m
        if state[base] == 0.0:
            if math.isnan(y):
                for j in range(m):
                    estimate[c * m + j] = math.nan
                continue
            state[base] = 1.0
            for i in range(m):
                state[x + i] = 0.0
                for j in range(m):
                    state[p + i * m + j] = 0.0
            state[x] = y
            state[p] = block[3]
            state[p + m + 1] = block[5]
            if m == 3:
                state[p + 2 * m + 2] = block[6]
        else:
            linear_predict(block, state, base, m, block[4] * input[c], dt)
            if not math.isnan(y):
                scalar_update(state, x, p, base + 1 + m + m * m, m, 0, 1.0, 0, 0.0, 0, 0.0, y, block[3], False)
        for j in range(m):
            estimate[c * m + j] = state[x + j]


@compiled
def unicycle_predict(block, state, input, dt):
    """The unicycle's mean at the sample's midpoint and its covariance ``F P F' + Q`` over ``dt``."""
    n = 6
    x = 1
    p = 1 + n
    a_v = input[0]
    a_w = input[1]
    theta = state[x + 2]
    v = state[x + 3]
    w = state[x + 4]
    v_mid = v + 0.5 * a_v * dt
    theta_mid = theta + 0.5 * w * dt + 0.125 * a_w * dt * dt
    c = math.cos(theta_mid)
    s = math.sin(theta_mid)
    state[x] += dt * v_mid * c
    state[x + 1] += dt * v_mid * s
    state[x + 2] = wrap_angle(theta + w * dt + 0.5 * a_w * dt * dt)
    state[x + 3] = v + a_v * dt
    state[x + 4] = w + a_w * dt
    # F = I + E, E nonzero in rows 0, 1 (columns 2, 3, 4) and row 2 (column 4)
    e02 = -dt * v_mid * s
    e03 = dt * c
    e04 = -0.5 * dt * dt * v_mid * s
    e12 = dt * v_mid * c
    e13 = dt * s
    e14 = 0.5 * dt * dt * v_mid * c
    e24 = dt
    for k in range(n):  # P <- F P: rows 0 and 1 read the old row 2, so they go first
        r2 = state[p + 2 * n + k]
        r3 = state[p + 3 * n + k]
        r4 = state[p + 4 * n + k]
        state[p + k] += e02 * r2 + e03 * r3 + e04 * r4
        state[p + n + k] += e12 * r2 + e13 * r3 + e14 * r4
        state[p + 2 * n + k] = r2 + e24 * r4
    for i in range(n):  # P <- P F' (columns, the same order)
        c2 = state[p + i * n + 2]
        c3 = state[p + i * n + 3]
        c4 = state[p + i * n + 4]
        state[p + i * n] += e02 * c2 + e03 * c3 + e04 * c4
        state[p + i * n + 1] += e12 * c2 + e13 * c3 + e14 * c4
        state[p + i * n + 2] = c2 + e24 * c4
    # Q: the (position along the heading, v) and (theta, w) white-noise chains, the position across the
    # heading driven through theta (v times the integral of theta), and the bias's random walk
    qv = block[9] * dt
    qw = block[10] * dt
    h = (c, s)
    across = (-s, c)
    d2 = dt * dt
    for i in range(2):
        for j in range(2):
            state[p + i * n + j] += qv * d2 / 3.0 * h[i] * h[j] + qw * v_mid * v_mid * d2 * d2 / 20.0 * across[i] * across[j]
        state[p + i * n + 3] += qv * dt / 2.0 * h[i]
        state[p + 3 * n + i] += qv * dt / 2.0 * h[i]
        state[p + i * n + 2] += qw * v_mid * d2 * dt / 8.0 * across[i]
        state[p + 2 * n + i] += qw * v_mid * d2 * dt / 8.0 * across[i]
        state[p + i * n + 4] += qw * v_mid * d2 / 6.0 * across[i]
        state[p + 4 * n + i] += qw * v_mid * d2 / 6.0 * across[i]
    state[p + 3 * n + 3] += qv
    state[p + 2 * n + 2] += qw * d2 / 3.0
    state[p + 2 * n + 4] += qw * dt / 2.0
    state[p + 4 * n + 2] += qw * dt / 2.0
    state[p + 4 * n + 4] += qw
    state[p + 5 * n + 5] += block[11] * dt


@compiled
def unicycle_update(measurement, input, block, state, estimate, dt):
    """The unicycle: predict over ``dt`` (unless starting, from the prior), then apply every present entry."""
    n = 6
    x = 1
    p = 1 + n
    work = 1 + n + n * n
    first = state[0] == 0.0
    if first:
        state[0] = 1.0
        for i in range(n):
            state[x + i] = block[12 + i]
            for j in range(n):
                state[p + i * n + j] = block[18 + i] if i == j else 0.0
    else:
        unicycle_predict(block, state, input, dt)
    R = block[1]
    r = block[2]
    increments = block[3] == 1.0
    if not (increments and first):
        scale = 1.0 / dt if increments else 1.0
        if not math.isnan(measurement[0]):
            scalar_update(state, x, p, work, n, 3, 1.0 / r, 4, R / r, 0, 0.0, measurement[0] * scale, block[4] * scale * scale, False)
        if not math.isnan(measurement[1]):
            scalar_update(state, x, p, work, n, 3, 1.0 / r, 4, -R / r, 0, 0.0, measurement[1] * scale, block[4] * scale * scale, False)
    if not math.isnan(measurement[2]):
        scalar_update(state, x, p, work, n, 4, 1.0, 5, 1.0, 0, 0.0, measurement[2], block[5], False)
    for i in range(3):
        if not math.isnan(measurement[3 + i]):
            scalar_update(state, x, p, work, n, i, 1.0, 0, 0.0, 0, 0.0, measurement[3 + i], block[6 + i], i == 2)
    state[x + 2] = wrap_angle(state[x + 2])
    for i in range(n):
        estimate[i] = state[x + i]


@compiled
def kalman_update(t, dt, measurement, input, block, state, estimate):
    """The linear channels or the unicycle, by the block's model."""
    if block[0] == 2.0:
        unicycle_update(measurement, input, block, state, estimate, dt)
    else:
        linear_update(measurement, input, block, state, estimate, dt)


register_observer("kalman", KalmanSettings, lower_kalman, kalman_reset, kalman_update, kalman_sizes,
                  description="Kalman filter: linear per channel, or extended on the unicycle with encoders, gyro and pose.")


def observer(settings=None, channels: int = 1, **fields):
    """A standalone ``kalman`` filter (:meth:`nftsm.sensing.observers.Observer.standalone`)."""
    return standalone("kalman", settings, channels, **fields)
