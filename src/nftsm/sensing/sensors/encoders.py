r"""The ``encoders`` sensor: each wheel's angle as a count of ticks, read at a fixed rate.

The true wheel angles follow from the plant: with :math:`s = \int_0^t v\,dt` the distance
driven and :math:`\theta` the heading,

.. math:: \varphi_1 = \frac{s + R(\theta - \theta_0)}{r},\qquad \varphi_2 = \frac{s - R(\theta - \theta_0)}{r}

(the wheels of ``tau1`` and ``tau2``; :math:`v = r(\dot\varphi_1 + \dot\varphi_2)/2`,
:math:`\omega = r(\dot\varphi_1 - \dot\varphi_2)/(2R)`). :math:`s` is integrated by the trapezoidal
rule over the plant's steps of ``simulation.dt``; the heading is the plant's own. A reading is
:math:`\lfloor \varphi N / 2\pi + n \rfloor` ticks, ``N = ticks_per_rev``, with :math:`n` Gaussian
of standard deviation ``tick_noise`` ticks (0: none): the angle quantised to :math:`2\pi/N`.

The encoders are read every ``1 / rate`` seconds (``rate = inf``, the default: at every control sample); in
between, the ticks entries of the raw measurement are absent (NaN). ``radius_error`` and
``axle_error`` are the relative errors of the wheel radius and the half axle that the odometry
believes (:mod:`nftsm.sensing.estimation`): a real robot's calibration, under which its
odometry drifts.
"""

from __future__ import annotations

import math

from pydantic import Field, field_validator

from nftsm.jit.compile import compiled
from nftsm.sensing.sensors import (
    B_EVERY,
    BLOCK_HEADER,
    TICKS_1,
    TICKS_2,
    CompiledSensor,
    SensorSettings,
    check_rate,
    rate_period,
    register_sensor,
    samples_per_period,
    settings_period,
)
from nftsm.validation import finite_non_negative, integer_in


class EncoderSettings(SensorSettings):
    """Resolution, rate, noise and calibration of the wheel encoders."""

    ticks_per_rev: int = Field(4096, description="Ticks per wheel revolution, >= 1 (TurtleBot3's Dynamixel XL430: 4096).")
    rate: float = Field(math.inf, description="Readings per second (Hz), > 0; its period a whole number of control "
                        "samples; inf (the default): at every control sample.")
    tick_noise: float = Field(0.0, description="Standard deviation of Gaussian noise added before quantising (ticks), >= 0.")
    radius_error: float = Field(0.0, description="Relative error of the wheel radius the odometry assumes, > -1 "
                                "(0.01: it believes r 1 % larger).")
    axle_error: float = Field(0.0, description="Relative error of the half axle the odometry assumes, > -1.")

    @field_validator("ticks_per_rev")
    @classmethod
    def _check_ticks(cls, value: int, info) -> int:
        return integer_in(info.field_name, value, 1)

    @field_validator("rate")
    @classmethod
    def _check_rate(cls, value: float, info) -> float:
        return check_rate(info.field_name, value)

    @field_validator("tick_noise")
    @classmethod
    def _check_noise(cls, value: float, info) -> float:
        return finite_non_negative(info.field_name, value)

    @field_validator("radius_error", "axle_error")
    @classmethod
    def _check_error(cls, value: float, info) -> float:
        if not (math.isfinite(value) and value > -1.0):
            raise ValueError(f"must be a finite number > -1 (a relative error); got {info.field_name}={value!r}")
        return value


# The block: the header, then these fields; the state: the distance driven, the initial heading, the last speed.
E_SCALE, E_NOISE, E_AXLE, E_RADIUS = range(BLOCK_HEADER, BLOCK_HEADER + 4)
E_DISTANCE, E_THETA0, E_SPEED = range(3)


def lower_encoders(settings: EncoderSettings, robot, sample_time: float) -> list[float]:
    """The block: reading every ``samples_per_period(1 / rate)`` samples, two draws a reading when
    there is tick noise, the ticks per radian, the tick noise and the true half axle and radius."""
    every = samples_per_period(rate_period(settings.rate), sample_time)
    draws = 2 if settings.tick_noise > 0 else 0
    return [every, draws, 3, settings.ticks_per_rev / (2.0 * math.pi), settings.tick_noise, robot.R, robot.r]


@compiled
def encoders_reset(block, state, truth):
    """Nothing driven yet; the heading and speed at t = 0 remembered."""
    state[E_DISTANCE] = 0.0
    state[E_THETA0] = truth[2]
    state[E_SPEED] = truth[3]


@compiled
def encoders_step(block, state, dt, truth):
    """The distance driven over a plant step, by the trapezoidal rule on the speed."""
    speed = truth[3]
    state[E_DISTANCE] += 0.5 * dt * (state[E_SPEED] + speed)
    state[E_SPEED] = speed


@compiled
def encoders_read(block, state, k, t, truth, raw, noise):
    r"""The ticks of both wheels at a reading sample: :math:`\lfloor \varphi N/2\pi + n \rfloor`."""
    if k % int(block[B_EVERY]):
        return
    turn = block[E_AXLE] * (truth[2] - state[E_THETA0])
    scale = block[E_SCALE]
    std = block[E_NOISE]
    angle_1 = (state[E_DISTANCE] + turn) / block[E_RADIUS]
    angle_2 = (state[E_DISTANCE] - turn) / block[E_RADIUS]
    raw[TICKS_1] = float(math.floor(angle_1 * scale + (std * noise[0] if std > 0 else 0.0)))
    raw[TICKS_2] = float(math.floor(angle_2 * scale + (std * noise[1] if std > 0 else 0.0)))


ENCODERS = CompiledSensor(lower_encoders, encoders_reset, encoders_step, encoders_read)
"""The compiled form of the encoders."""


register_sensor("encoders", EncoderSettings, (TICKS_1, TICKS_2), period=settings_period, compiled=ENCODERS,
                description="Wheel encoders: angles quantised to ticks, read at a rate (odometry and speeds by the observer).")
