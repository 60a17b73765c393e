r"""The ``external_pose`` sensor: the pose from a localiser (motion capture, a map-based
localiser) at a rate, with latency and noise.

A fix describes the pose at :math:`t_j = j / \text{rate}` and arrives ``latency`` seconds later:
it is in the raw measurement of the first control sample at or after :math:`t_j + \text{latency}`,
with its time :math:`t_j` in ``pose_stamp``; at other samples the pose entries are absent
(NaN). Each coordinate carries Gaussian noise (``position_std`` on x and y, ``heading_std`` on
theta), and theta is wrapped to [-pi, pi), as a localiser reports it.
"""

from __future__ import annotations

import math

from pydantic import Field, field_validator

from nftsm.jit.compile import compiled
from nftsm.sensing.sensors import (
    B_EVERY,
    BLOCK_HEADER,
    POSE_STAMP,
    POSE_THETA,
    POSE_X,
    POSE_Y,
    CompiledSensor,
    SensorSettings,
    register_sensor,
    samples_per_period,
    settings_period,
    wrap_pi,
)
from nftsm.validation import finite_non_negative, finite_positive


class ExternalPoseSettings(SensorSettings):
    """Rate, latency and noise of the external pose."""

    rate: float = Field(10.0, description="Fixes per second (Hz), > 0; its period a whole number of control samples.")
    latency: float = Field(0.0, description="Time from the pose a fix describes to its arrival (s), >= 0.")
    position_std: float = Field(0.0, description="Standard deviation of x and y (m), >= 0.")
    heading_std: float = Field(0.0, description="Standard deviation of theta (rad), >= 0.")

    @field_validator("rate")
    @classmethod
    def _check_rate(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)

    @field_validator("latency", "position_std", "heading_std")
    @classmethod
    def _check_non_negative(cls, value: float, info) -> float:
        return finite_non_negative(info.field_name, value)


# The block: the header, then these fields. The state: the fixes taken and not yet delivered, a
# ring of (arrival, stamp, x, y, theta) entries after its count and first index.
X_LATENCY, X_POSITION_STD, X_HEADING_STD, X_SAMPLE_TIME, X_CAPACITY = range(BLOCK_HEADER, BLOCK_HEADER + 5)
X_COUNT, X_FIRST, X_RING = range(3)
X_ENTRY = 5


def lower_external_pose(settings: ExternalPoseSettings, robot, sample_time: float) -> list[float]:
    """The block: a fix every ``samples_per_period(1 / rate)`` samples, a draw for each of x and y
    (with position noise) and one for theta (with heading noise), the latency, the noises, the
    sample time and the ring's capacity: the fixes that can be under way at once, and one spare."""
    every = samples_per_period(1.0 / settings.rate, sample_time)
    draws = 2 * int(settings.position_std > 0) + int(settings.heading_std > 0)
    capacity = math.ceil(settings.latency / (every * sample_time)) + 2
    return [every, draws, X_RING + X_ENTRY * capacity, settings.latency, settings.position_std, settings.heading_std,
            sample_time, capacity]


@compiled
def external_pose_reset(block, state, truth):
    """No fix under way."""
    state[X_COUNT] = 0.0
    state[X_FIRST] = 0.0


@compiled
def external_pose_step(block, state, dt, truth):
    """Nothing follows the plant between samples."""


@compiled
def external_pose_read(block, state, k, t, truth, raw, noise):
    """At a fix's sample, the noisy pose taken; at every sample, the newest fix that has arrived delivered
    (with its stamp), those before it dropped."""
    capacity = int(block[X_CAPACITY])
    if k % int(block[B_EVERY]) == 0:
        position_std, heading_std = block[X_POSITION_STD], block[X_HEADING_STD]
        drawn = 0
        noise_x = noise_y = noise_theta = 0.0
        if position_std > 0:
            noise_x = position_std * noise[0]
            noise_y = position_std * noise[1]
            drawn = 2
        if heading_std > 0:
            noise_theta = heading_std * noise[drawn]
        entry = X_RING + X_ENTRY * ((int(state[X_FIRST]) + int(state[X_COUNT])) % capacity)
        state[entry] = t + block[X_LATENCY]
        state[entry + 1] = t
        state[entry + 2] = truth[0] + noise_x
        state[entry + 3] = truth[1] + noise_y
        state[entry + 4] = wrap_pi(truth[2] + noise_theta)
        state[X_COUNT] += 1.0
    delivered = -1
    while state[X_COUNT] > 0 and state[X_RING + X_ENTRY * int(state[X_FIRST])] <= t + 1e-9 * block[X_SAMPLE_TIME]:
        delivered = X_RING + X_ENTRY * int(state[X_FIRST])
        state[X_FIRST] = float((int(state[X_FIRST]) + 1) % capacity)
        state[X_COUNT] -= 1.0
    if delivered >= 0:
        raw[POSE_X] = state[delivered + 2]
        raw[POSE_Y] = state[delivered + 3]
        raw[POSE_THETA] = state[delivered + 4]
        raw[POSE_STAMP] = state[delivered + 1]


EXTERNAL_POSE = CompiledSensor(lower_external_pose, external_pose_reset, external_pose_step, external_pose_read)
"""The compiled form of the external pose."""


register_sensor("external_pose", ExternalPoseSettings, (POSE_X, POSE_Y, POSE_THETA, POSE_STAMP), period=settings_period,
                compiled=EXTERNAL_POSE,
                description="The pose from a localiser at a rate, with latency and noise (theta wrapped).")
