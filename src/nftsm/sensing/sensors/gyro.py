r"""The ``gyro`` sensor: the yaw rate with white noise and a drifting bias.

A reading at a period :math:`\tau` (``1 / rate``, or the control sample) is

.. math:: g_k = \omega(t_k) + b_k + \frac{\sigma_g}{\sqrt{\tau}}\,n_k,\qquad b_{k+1} = b_k + \sigma_b\sqrt{\tau}\,m_k

with :math:`n_k, m_k` independent standard normal draws, :math:`\sigma_g` the rate noise
density ``noise_density`` (rad/s/sqrt(Hz)), :math:`\sigma_b` the bias random walk ``bias_walk``
(rad/s/sqrt(s)) and :math:`b_0` ``bias`` (IEEE Std 952-1997's angle random walk and rate random
walk, the two terms of a gyro's Allan variance that matter at control rates). Between readings
the gyro entry of the raw measurement is absent (NaN).
"""

from __future__ import annotations

import math

from pydantic import Field, field_validator

from nftsm.jit.compile import compiled
from nftsm.sensing.sensors import (
    B_EVERY,
    BLOCK_HEADER,
    GYRO,
    CompiledSensor,
    SensorSettings,
    check_rate,
    rate_period,
    register_sensor,
    samples_per_period,
    settings_period,
)
from nftsm.validation import finite_non_negative, finite_values


class GyroSettings(SensorSettings):
    """Rate, noise density and bias of the yaw-rate gyro."""

    rate: float = Field(math.inf, description="Readings per second (Hz), > 0; its period a whole number of control "
                        "samples; inf (the default): at every control sample.")
    noise_density: float = Field(0.0, description="White rate noise density (rad/s/sqrt(Hz)), >= 0.")
    bias: float = Field(0.0, description="Bias at t = 0 (rad/s), finite.")
    bias_walk: float = Field(0.0, description="Bias random walk (rad/s/sqrt(s)), >= 0.")

    @field_validator("rate")
    @classmethod
    def _check_rate(cls, value: float, info) -> float:
        return check_rate(info.field_name, value)

    @field_validator("noise_density", "bias_walk")
    @classmethod
    def _check_non_negative(cls, value: float, info) -> float:
        return finite_non_negative(info.field_name, value)

    @field_validator("bias")
    @classmethod
    def _check_bias(cls, value: float, info) -> float:
        return finite_values(info.field_name, value)


# The block: the header, then these fields; the state: the bias.
G_DENSITY, G_BIAS, G_WALK, G_PERIOD = range(BLOCK_HEADER, BLOCK_HEADER + 4)
G_BIAS_NOW = 0


def lower_gyro(settings: GyroSettings, robot, sample_time: float) -> list[float]:
    """The block: reading every ``samples_per_period(1 / rate)`` samples, a draw a reading for the
    white noise and one for the bias walk (each when it is on), the noise density, the initial
    bias, the bias walk and the reading period."""
    every = samples_per_period(rate_period(settings.rate), sample_time)
    draws = int(settings.noise_density > 0) + int(settings.bias_walk > 0)
    return [every, draws, 1, settings.noise_density, settings.bias, settings.bias_walk, every * sample_time]


@compiled
def gyro_reset(block, state, truth):
    """The bias at t = 0."""
    state[G_BIAS_NOW] = block[G_BIAS]


@compiled
def gyro_step(block, state, dt, truth):
    """Nothing follows the plant between readings."""


@compiled
def gyro_read(block, state, k, t, truth, raw, noise):
    """The yaw rate, its bias and white noise at a reading sample; then the bias's walk."""
    if k % int(block[B_EVERY]):
        return
    density = block[G_DENSITY]
    drawn = 0
    white = 0.0
    if density > 0:
        white = density / math.sqrt(block[G_PERIOD]) * noise[0]
        drawn = 1
    raw[GYRO] = truth[4] + state[G_BIAS_NOW] + white
    if block[G_WALK] > 0:
        state[G_BIAS_NOW] += block[G_WALK] * math.sqrt(block[G_PERIOD]) * noise[drawn]


GYRO_FORM = CompiledSensor(lower_gyro, gyro_reset, gyro_step, gyro_read)
"""The compiled form of the gyro."""


register_sensor("gyro", GyroSettings, (GYRO,), period=settings_period, compiled=GYRO_FORM,
                description="A yaw-rate gyro with white noise and a bias random walk.")
