"""Computed torque with PID on the speed error (derivative through a first-order filter), with
anti-windup: while a torque saturates its integrals are held unless they unwind
(:func:`nftsm.kernel.closed_loop.held_integral_rate`)."""

from __future__ import annotations

from pydantic import Field, StrictBool, field_validator

from nftsm.control.baselines import pid_error_rate
from nftsm.control.registry import register_law
from nftsm.control.settings import LawSettings, finite_non_negative, finite_positive
from nftsm.jit.compile import compiled


class PidSettings(LawSettings):
    """PID gains and the derivative filter's time constant."""

    kp: float = Field(5.0, description="Proportional gain (1/s), >= 0.")
    ki: float = Field(5.0, description="Integral gain (1/s^2), >= 0.")
    kd: float = Field(0.1, description="Derivative gain (-), >= 0.")
    derivative_filter: float = Field(0.01, description="Time constant of the derivative filter (s), > 0.")
    anti_windup: StrictBool = Field(
        True, description="Hold the integrals while a torque saturates, unless they unwind (conditional integration).")

    @field_validator("kp", "ki", "kd")
    @classmethod
    def _check_non_negative(cls, value: float, info) -> float:
        return finite_non_negative(info.field_name, value)

    @field_validator("derivative_filter")
    @classmethod
    def _check_positive(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)


def _lower(settings: PidSettings) -> list[float]:
    return [settings.kp, settings.ki, settings.kd, settings.derivative_filter]


@compiled
def pid_speed_loop(t, e1, e2, state, settings, state_rate, out):
    """PID per channel; the state is ``int e`` and the filtered error of each channel."""
    kp, ki, kd, filter_time = settings[0], settings[1], settings[2], settings[3]
    out[0], state_rate[2] = pid_error_rate(e1, state[0], state[2], kp, ki, kd, filter_time)
    out[1], state_rate[3] = pid_error_rate(e2, state[1], state[3], kp, ki, kd, filter_time)
    out[2] = 0.0
    out[3] = 0.0
    state_rate[0] = e1
    state_rate[1] = e2
    return 0.0


register_law(
    "pid", pid_speed_loop, PidSettings, lower=_lower, state_names=("int_e1", "int_e2", "filtered_e1", "filtered_e2"),
    anti_windup=lambda settings: settings.anti_windup,
    initial_state=lambda settings, e1, e2: [0.0, 0.0, e1, e2],  # the filter starts at e(0): no derivative kick
    description="Computed torque with PID on the speed error, derivative through a first-order filter, anti-windup.",
    compared_by_default=True,
)
