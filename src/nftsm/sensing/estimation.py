r"""From raw measurements to the pose and speeds the laws read: odometry, observers, fixes.

:class:`Estimation` is the controller side of a sensed run. At every control sample it takes the
raw measurement of :mod:`nftsm.sensing.sensors` (NaN where nothing was read) and returns
``(pose, speeds)``, ``pose = (x, y, theta)`` with theta unwrapped and ``speeds = (v, w)``:

* **Encoders.** The tick counts give the wheel angles :math:`\varphi_i = 2\pi\,\text{ticks}_i/N`.
  Their increments drive the dead-reckoning odometry (midpoint rule):
  :math:`\Delta s = \hat r(\Delta\varphi_1 + \Delta\varphi_2)/2`,
  :math:`\Delta\theta = \hat r(\Delta\varphi_1 - \Delta\varphi_2)/(2\hat R)`,
  :math:`x \mathrel{+}= \Delta s\cos(\theta + \Delta\theta/2)`,
  :math:`y \mathrel{+}= \Delta s\sin(\theta + \Delta\theta/2)`, with the radius and half axle
  the odometry believes, :math:`\hat r = r(1 + \text{radius\_error})`,
  :math:`\hat R = R(1 + \text{axle\_error})`. The wheel speeds are the observer's
  derivative estimates of the two angles (``[observer]``, run at each reading with the time
  since the previous one; ``none``: the backward difference), and
  :math:`v = \hat r(\dot\varphi_1 + \dot\varphi_2)/2`, :math:`\omega = \hat r(\dot\varphi_1 - \dot\varphi_2)/(2\hat R)`.
  The kind that writes the ticks gives ``ticks_per_rev`` (and, if it has them, ``radius_error``
  and ``axle_error``) in its settings.
* **Gyro.** When present, :math:`\omega` is the latest gyro reading (bias included: nothing
  here knows it).
* **External pose.** A fix of the pose at ``pose_stamp`` corrects the odometry for its latency:
  the pose is :math:`T \circ o(t)` with :math:`T = f \circ o(t_s)^{-1}`, the rigid motion that
  maps the odometry :math:`o` at the fix's time :math:`t_s` onto the fix :math:`f` (so the
  odometry's motion since then is kept). Without encoders the pose is the latest fix, and the
  speeds come from the observer on ``(x, y, theta)`` at the fixes
  (:math:`v = \dot x\cos\theta + \dot y\sin\theta`, :math:`\omega = \dot\theta`, or the gyro).
* ``observer.kind = "kalman"`` with ``model = "unicycle"``: the extended Kalman filter fuses
  the wheel speeds (increments over the time since the previous reading), the gyro and the
  fixes (applied when they arrive, their latency not compensated); its estimate is the pose
  and the speeds. Its ``R`` and ``r`` are the odometry's :math:`\hat R, \hat r`, its prior the
  initial pose.

The pose starts at the scenario's initial pose (the robot is placed where the run says it
starts) and the speeds at zero until the first estimate.

One compiled step
-----------------
The estimation is one compiled function, :func:`estimation_update`, on two flat float64 arrays:
a read-only block (the flags, the calibration, the initial pose, the offsets of the parts of the
state, then the observer's lowered settings; :data:`BLOCK_FIELDS`) and the state (the odometry,
the correction, the estimate, the last angles and times, the odometry's history at the samples,
then the observer's state, estimate, measurement and input; :data:`STATE_FIELDS`). It neither
allocates nor raises: it returns a status (:data:`STATUS_MESSAGES`). :class:`Estimation`
(``Controller.step_measured``) and the C export (``nftsm_controller_step_measured`` of
:mod:`nftsm.embedded.compile`) both run it, with the scenario's observer kind's compiled
``update`` passed in.

The history is a ring of :func:`history_capacity` samples: the fix period plus the latency of
the scenario's external pose, plus two. A fix older than every sample kept (one that comes
later than the scenario's sensor says) is applied against the oldest one kept.
"""

from __future__ import annotations

import math

import numpy as np

from nftsm.errors import ScenarioError
from nftsm.jit.compile import compiled
from nftsm.jit.intrinsics import function_at
from nftsm.sensing.observers import RESET_SIGNATURE, UPDATE_SIGNATURE, callbacks, get_observer
from nftsm.sensing.sensors import (
    GYRO,
    POSE_STAMP,
    POSE_THETA,
    POSE_X,
    POSE_Y,
    RAW_FIELDS,
    SENSORS,
    TICKS_1,
    TICKS_2,
    wrap_pi,
)

BLOCK_FIELDS = (
    ("ENCODERS", "1: encoder ticks drive the odometry and the observer"),
    ("GYRO", "1: a gyro gives the yaw rate"),
    ("FIXES", "1: an external pose gives fixes"),
    ("UNICYCLE", "1: observer.kind = 'kalman' with model = 'unicycle' (the estimate is the filter's)"),
    ("RADIUS", "the wheel radius the odometry believes, r (1 + radius_error) (m)"),
    ("AXLE", "the half axle the odometry believes, R (1 + axle_error) (m)"),
    ("RADIANS_PER_TICK", "2 pi / ticks_per_rev (NaN without encoders)"),
    ("PER_CHANNEL", "estimate values per channel of the observer (0 for the unicycle)"),
    ("SAMPLE_TIME", "the control period (s)"),
    ("X0", "initial pose x (m)"),
    ("Y0", "initial pose y (m)"),
    ("THETA0", "initial pose theta (rad)"),
    ("HISTORY", "samples the history ring holds (history_capacity)"),
    ("OBSERVER_STATE", "offset of the observer's state in the state"),
    ("OBSERVER_STATE_LENGTH", "its length"),
    ("OBSERVER_ESTIMATE", "offset of the observer's estimate in the state"),
    ("OBSERVER_ESTIMATE_LENGTH", "its length"),
    ("MEASUREMENT", "offset of the observer's measurement in the state"),
    ("MEASUREMENT_LENGTH", "its length: 2 (wheel angles), 3 (fixes) or 6 (the unicycle)"),
    ("INPUT", "offset of the observer's input (zeros) in the state"),
    ("INPUT_LENGTH", "its length (at least 1)"),
    ("STATE_LENGTH", "length of the whole state"),
)
"""The fixed fields of the estimation's block, in order, ``(name, meaning)``; ``B_<NAME>`` is the
index; the observer's lowered settings follow, from :data:`B_OBSERVER_BLOCK`."""
STATE_FIELDS = (
    ("X", "estimated pose x (m)"), ("Y", "estimated pose y (m)"), ("THETA", "estimated heading (rad, unwrapped)"),
    ("V", "estimated forward speed (m/s)"), ("W", "estimated yaw rate (rad/s)"),
    ("ODOMETRY_X", "odometry x (m)"), ("ODOMETRY_Y", "odometry y (m)"), ("ODOMETRY_THETA", "odometry theta (rad)"),
    ("CORRECTION_X", "the rigid motion from the odometry to the fixes: x (m)"), ("CORRECTION_Y", "y (m)"),
    ("CORRECTION_THETA", "theta (rad)"),
    ("ANGLES", "1 once wheel angles were read"), ("ANGLE_1", "the last wheel angle 1 (rad)"),
    ("ANGLE_2", "the last wheel angle 2 (rad)"), ("LAST_READING", "the time of the last encoder reading (s)"),
    ("HAS_FIX", "1 once a fix was read (without encoders)"), ("LAST_FIX", "the stamp of the last fix (s)"),
    ("RATE", "the last gyro reading (rad/s)"),
    ("OBSERVER_STARTED", "1 once the observer was updated"), ("OBSERVER_TIME", "the time of its last update (s)"),
    ("HISTORY_START", "the oldest entry of the history ring"), ("HISTORY_COUNT", "entries in the ring"),
)
"""The fixed fields of the estimation's state, in order; ``S_<NAME>`` is the index. Then the history
ring (``B_HISTORY`` entries of ``(t, x, y, theta)`` of the odometry), the observer's state, estimate,
measurement and input."""
(
    B_ENCODERS, B_GYRO, B_FIXES, B_UNICYCLE, B_RADIUS, B_AXLE, B_RADIANS_PER_TICK, B_PER_CHANNEL, B_SAMPLE_TIME,
    B_X0, B_Y0, B_THETA0, B_HISTORY, B_OBSERVER_STATE, B_OBSERVER_STATE_LENGTH, B_OBSERVER_ESTIMATE,
    B_OBSERVER_ESTIMATE_LENGTH, B_MEASUREMENT, B_MEASUREMENT_LENGTH, B_INPUT, B_INPUT_LENGTH, B_STATE_LENGTH,
) = range(len(BLOCK_FIELDS))
(
    S_X, S_Y, S_THETA, S_V, S_W, S_ODOMETRY_X, S_ODOMETRY_Y, S_ODOMETRY_THETA, S_CORRECTION_X, S_CORRECTION_Y,
    S_CORRECTION_THETA, S_ANGLES, S_ANGLE_1, S_ANGLE_2, S_LAST_READING, S_HAS_FIX, S_LAST_FIX, S_RATE,
    S_OBSERVER_STARTED, S_OBSERVER_TIME, S_HISTORY_START, S_HISTORY_COUNT,
) = range(len(STATE_FIELDS))
B_OBSERVER_BLOCK = len(BLOCK_FIELDS)
S_HISTORY_RING = len(STATE_FIELDS)
HISTORY_ENTRY = 4

STATUS_OK, STATUS_TIME_NOT_INCREASING, STATUS_TIME_NOT_FINITE, STATUS_STAMP_NOT_FINITE = range(4)
STATUS_MESSAGES = {
    STATUS_TIME_NOT_INCREASING: "times must increase: a reading at t = {t!r} after one at t = {previous!r}",
    STATUS_TIME_NOT_FINITE: "t must be finite; got t={t!r}",
    STATUS_STAMP_NOT_FINITE: "pose_stamp must be finite where a fix is given; got pose_stamp={stamp!r}",
}
"""What a nonzero status of :func:`estimation_update` means (the state is then unchanged)."""
STATUS_NAMES = {STATUS_OK: "OK", STATUS_TIME_NOT_INCREASING: "TIME_NOT_INCREASING", STATUS_TIME_NOT_FINITE: "TIME_NOT_FINITE",
                STATUS_STAMP_NOT_FINITE: "STAMP_NOT_FINITE"}
"""The statuses' names (the C header's ``NFTSM_STATUS_<NAME>``)."""


@compiled
def unwrapped(angle, near):
    """``angle`` plus the multiple of 2 pi that brings it nearest to ``near``."""
    return near + wrap_pi(angle - near)


@compiled
def compose(a0, a1, a2, b0, b1, b2):
    """The rigid motion ``a`` after ``b`` (poses ``(x, y, theta)``): ``a ∘ b``."""
    c, s = math.cos(a2), math.sin(a2)
    return a0 + c * b0 - s * b1, a1 + s * b0 + c * b1, a2 + b2


@compiled
def inverse(a0, a1, a2):
    """The inverse rigid motion of ``a``."""
    c, s = math.cos(a2), math.sin(a2)
    return -c * a0 - s * a1, s * a0 - c * a1, -a2


@compiled
def _span(block, offset, length):
    """``(start, stop)`` of the part of the state at the block's fields ``offset`` and ``length``."""
    start = int(block[offset])
    return start, start + int(block[length])


@compiled
def estimation_reset(observer_reset, block, state):
    """Back to t = 0: the odometry and the pose at the initial pose, speeds zero, no reading, the observer reset.

    Parameters
    ----------
    observer_reset : function
        The observer kind's compiled ``reset(block, state)`` (:mod:`nftsm.sensing.observers`).
    block : numpy.ndarray
        The estimation's block (:func:`estimation_block`).
    state : numpy.ndarray
        The estimation's state, ``block[B_STATE_LENGTH]`` values; written.
    """
    for i in range(state.shape[0]):
        state[i] = 0.0
    for offset in (S_X, S_ODOMETRY_X):
        state[offset] = block[B_X0]
        state[offset + 1] = block[B_Y0]
        state[offset + 2] = block[B_THETA0]
    start, stop = _span(block, B_OBSERVER_STATE, B_OBSERVER_STATE_LENGTH)
    observer_reset(block[B_OBSERVER_BLOCK:], state[start:stop])


@compiled
def _observe(observer_update, time, block, state):
    """The observer's update at ``time`` on the measurement part of ``state`` (its time step from the last update)."""
    dt = 0.0 if state[S_OBSERVER_STARTED] == 0.0 else time - state[S_OBSERVER_TIME]
    m0, m1 = _span(block, B_MEASUREMENT, B_MEASUREMENT_LENGTH)
    i0, i1 = _span(block, B_INPUT, B_INPUT_LENGTH)
    s0, s1 = _span(block, B_OBSERVER_STATE, B_OBSERVER_STATE_LENGTH)
    e0, e1 = _span(block, B_OBSERVER_ESTIMATE, B_OBSERVER_ESTIMATE_LENGTH)
    observer_update(time, dt, state[m0:m1], state[i0:i1], block[B_OBSERVER_BLOCK:], state[s0:s1], state[e0:e1])
    state[S_OBSERVER_STARTED] = 1.0
    state[S_OBSERVER_TIME] = time


@compiled
def _observer_time_status(time, state):
    """The status of an observer update at ``time``: not finite, or not after the last one."""
    if not math.isfinite(time):
        return STATUS_TIME_NOT_FINITE
    if state[S_OBSERVER_STARTED] != 0.0 and not time > state[S_OBSERVER_TIME]:
        return STATUS_TIME_NOT_INCREASING
    return STATUS_OK


@compiled
def _status(t, raw, block, state):
    """What :func:`estimation_update` would refuse, checked before anything changes."""
    if block[B_UNICYCLE] != 0.0:
        return _observer_time_status(t, state)
    if block[B_ENCODERS] != 0.0:
        if not math.isnan(raw[TICKS_1]):
            return _observer_time_status(t, state)
        return STATUS_OK
    if block[B_FIXES] != 0.0 and not math.isnan(raw[POSE_X]):
        stamp = raw[POSE_STAMP]
        if not math.isfinite(stamp):
            return STATUS_STAMP_NOT_FINITE
        if state[S_HAS_FIX] == 0.0 or stamp > state[S_LAST_FIX]:
            return _observer_time_status(stamp, state)
    return STATUS_OK


@compiled
def _history_entry(block, state, i):
    """Offset in ``state`` of entry ``i`` (0: the oldest) of the history ring."""
    capacity = int(block[B_HISTORY])
    return S_HISTORY_RING + HISTORY_ENTRY * ((int(state[S_HISTORY_START]) + i) % capacity)


@compiled
def _remember(t, block, state):
    """Append ``(t, odometry)`` to the history ring (dropping the oldest entry when it is full)."""
    capacity = int(block[B_HISTORY])
    if int(state[S_HISTORY_COUNT]) == capacity:
        state[S_HISTORY_START] = float((int(state[S_HISTORY_START]) + 1) % capacity)
        state[S_HISTORY_COUNT] -= 1.0
    at = _history_entry(block, state, int(state[S_HISTORY_COUNT]))
    state[at] = t
    state[at + 1] = state[S_ODOMETRY_X]
    state[at + 2] = state[S_ODOMETRY_Y]
    state[at + 3] = state[S_ODOMETRY_THETA]
    state[S_HISTORY_COUNT] += 1.0


@compiled
def _encoders(observer_update, t, raw, block, state):
    """The odometry's midpoint step over the new wheel angles, the observer on them, and ``(v, w)`` from its rates."""
    radians = block[B_RADIANS_PER_TICK]
    r = block[B_RADIUS]
    R = block[B_AXLE]
    angle1 = raw[TICKS_1] * radians
    angle2 = raw[TICKS_2] * radians
    if state[S_ANGLES] != 0.0:
        d1 = angle1 - state[S_ANGLE_1]
        d2 = angle2 - state[S_ANGLE_2]
        ds = 0.5 * r * (d1 + d2)
        dtheta = 0.5 * r * (d1 - d2) / R
        theta = state[S_ODOMETRY_THETA]
        heading = theta + 0.5 * dtheta
        state[S_ODOMETRY_X] = state[S_ODOMETRY_X] + ds * math.cos(heading)
        state[S_ODOMETRY_Y] = state[S_ODOMETRY_Y] + ds * math.sin(heading)
        state[S_ODOMETRY_THETA] = theta + dtheta
    state[S_ANGLES] = 1.0
    state[S_ANGLE_1] = angle1
    state[S_ANGLE_2] = angle2
    measurement = int(block[B_MEASUREMENT])
    state[measurement] = angle1
    state[measurement + 1] = angle2
    _observe(observer_update, t, block, state)
    estimate = int(block[B_OBSERVER_ESTIMATE])
    k = int(block[B_PER_CHANNEL])
    rate1 = state[estimate + 1]
    rate2 = state[estimate + k + 1]
    return 0.5 * r * (rate1 + rate2), 0.5 * r * (rate1 - rate2) / R


@compiled
def _pose_speeds(observer_update, stamp, x, y, theta, block, state):
    """The observer on a fix and ``(v, w)`` from its rates (no encoders)."""
    measurement = int(block[B_MEASUREMENT])
    state[measurement] = x
    state[measurement + 1] = y
    state[measurement + 2] = theta
    _observe(observer_update, stamp, block, state)
    estimate = int(block[B_OBSERVER_ESTIMATE])
    k = int(block[B_PER_CHANNEL])
    x_rate = state[estimate + 1]
    y_rate = state[estimate + k + 1]
    theta_rate = state[estimate + 2 * k + 1]
    return x_rate * math.cos(theta) + y_rate * math.sin(theta), theta_rate


@compiled
def _unicycle(observer_update, t, raw, block, state):
    """The extended Kalman filter on the wheel speeds, the gyro and the fixes; its estimate is the estimate."""
    measurement = int(block[B_MEASUREMENT])
    for i in range(6):
        state[measurement + i] = math.nan
    if block[B_ENCODERS] != 0.0 and not math.isnan(raw[TICKS_1]):
        radians = block[B_RADIANS_PER_TICK]
        angle1 = raw[TICKS_1] * radians
        angle2 = raw[TICKS_2] * radians
        if state[S_ANGLES] != 0.0:
            elapsed = t - state[S_LAST_READING]
            state[measurement] = (angle1 - state[S_ANGLE_1]) / elapsed
            state[measurement + 1] = (angle2 - state[S_ANGLE_2]) / elapsed
        state[S_ANGLES] = 1.0
        state[S_ANGLE_1] = angle1
        state[S_ANGLE_2] = angle2
        state[S_LAST_READING] = t
    if block[B_GYRO] != 0.0:
        state[measurement + 2] = raw[GYRO]
    if block[B_FIXES] != 0.0 and not math.isnan(raw[POSE_X]):
        state[measurement + 3] = raw[POSE_X]
        state[measurement + 4] = raw[POSE_Y]
        state[measurement + 5] = raw[POSE_THETA]
    _observe(observer_update, t, block, state)
    estimate = int(block[B_OBSERVER_ESTIMATE])
    state[S_X] = state[estimate]
    state[S_Y] = state[estimate + 1]
    state[S_THETA] = unwrapped(state[estimate + 2], state[S_THETA])
    state[S_V] = state[estimate + 3]
    state[S_W] = state[estimate + 4]


@compiled
def estimation_update(observer_update, t, raw, block, state):
    """The pose and speeds at sample time ``t`` from the raw measurement ``raw`` (the module docstring).

    Parameters
    ----------
    observer_update : function
        The observer kind's compiled ``update(t, dt, measurement, input, block, state, estimate)``.
    t : float
        The sample time (s).
    raw : numpy.ndarray
        The raw measurement, the 7 values of :data:`nftsm.sensing.sensors.RAW_FIELDS`, NaN where absent.
    block : numpy.ndarray
        The estimation's block (:func:`estimation_block`), read only.
    state : numpy.ndarray
        The estimation's state; updated. ``state[S_X:S_W + 1]`` is then the estimate
        ``(x, y, theta, v, w)``, theta unwrapped.

    Returns
    -------
    int
        ``STATUS_OK`` (0), or a status of :data:`STATUS_MESSAGES`, with the state unchanged.
    """
    status = _status(t, raw, block, state)
    if status != STATUS_OK:
        return status
    if block[B_UNICYCLE] != 0.0:
        _unicycle(observer_update, t, raw, block, state)
        return STATUS_OK
    encoders = block[B_ENCODERS] != 0.0
    fixes = block[B_FIXES] != 0.0
    v = state[S_V]
    w = state[S_W]
    if encoders and not math.isnan(raw[TICKS_1]):
        v, w = _encoders(observer_update, t, raw, block, state)
    if encoders and fixes:
        _remember(t, block, state)
    if encoders:
        x, y, theta = compose(state[S_CORRECTION_X], state[S_CORRECTION_Y], state[S_CORRECTION_THETA],
                              state[S_ODOMETRY_X], state[S_ODOMETRY_Y], state[S_ODOMETRY_THETA])
    else:
        x, y, theta = state[S_X], state[S_Y], state[S_THETA]
    if fixes and not math.isnan(raw[POSE_X]):
        stamp = raw[POSE_STAMP]
        fix_x = raw[POSE_X]
        fix_y = raw[POSE_Y]
        fix_theta = unwrapped(raw[POSE_THETA], state[S_THETA])
        if encoders:
            tolerance = stamp + 1e-9 * block[B_SAMPLE_TIME]
            while state[S_HISTORY_COUNT] > 1.0 and state[_history_entry(block, state, 1)] <= tolerance:
                state[S_HISTORY_START] = float((int(state[S_HISTORY_START]) + 1) % int(block[B_HISTORY]))
                state[S_HISTORY_COUNT] -= 1.0
            oldest = _history_entry(block, state, 0)
            i0, i1, i2 = inverse(state[oldest + 1], state[oldest + 2], state[oldest + 3])
            c0, c1, c2 = compose(fix_x, fix_y, fix_theta, i0, i1, i2)
            state[S_CORRECTION_X] = c0
            state[S_CORRECTION_Y] = c1
            state[S_CORRECTION_THETA] = c2
            x, y, theta = compose(c0, c1, c2, state[S_ODOMETRY_X], state[S_ODOMETRY_Y], state[S_ODOMETRY_THETA])
        else:
            x, y, theta = fix_x, fix_y, fix_theta
            if state[S_HAS_FIX] == 0.0 or stamp > state[S_LAST_FIX]:
                v, w = _pose_speeds(observer_update, stamp, fix_x, fix_y, fix_theta, block, state)
            state[S_HAS_FIX] = 1.0
            state[S_LAST_FIX] = stamp
    if block[B_GYRO] != 0.0:
        if not math.isnan(raw[GYRO]):
            state[S_RATE] = raw[GYRO]
        w = state[S_RATE]
    state[S_THETA] = unwrapped(theta, state[S_THETA])
    state[S_X] = x
    state[S_Y] = y
    state[S_V] = v
    state[S_W] = w
    return STATUS_OK


observer_reset_at = function_at(RESET_SIGNATURE)
observer_update_at = function_at(UPDATE_SIGNATURE)


@compiled
def estimation_reset_at(addresses, block, state):
    """:func:`estimation_reset` with the observer's ``reset`` given by the address of its C callback
    (``addresses[0]``, :func:`nftsm.sensing.observers.callbacks`): for callers in Python, one
    compiled function for every observer kind."""
    estimation_reset(observer_reset_at(addresses[0]), block, state)


@compiled
def estimation_update_at(addresses, t, raw, block, state):
    """:func:`estimation_update` with the observer's ``update`` given by the address of its C callback (``addresses[1]``)."""
    return estimation_update(observer_update_at(addresses[1]), t, raw, block, state)


def history_capacity(kinds, sensor_tables, sample_time: float) -> int:
    """Samples of odometry the history ring keeps for latency-corrected fixes.

    A fix of stamp ``t_j`` arrives at the first sample at or after ``t_j + latency`` and is applied
    against the odometry at ``t_j``; until the next fix, one period later, the samples since
    ``t_j`` are kept: ``ceil(latency / sample_time) + period / sample_time + 1`` of them, one more
    kept spare.

    Parameters
    ----------
    kinds : tuple of str
        The sensor kinds of the run.
    sensor_tables : callable
        ``sensor_tables(name)``: the settings of sensor kind ``name``.
    sample_time : float
        The control period (s).

    Returns
    -------
    int
        The largest count over the kinds that write a pose fix (a kind without a ``latency``
        setting counts none), or 1 when none does.
    """
    capacity = 1
    for name in kinds:
        sensor = SENSORS.get(name)
        if POSE_X not in sensor.writes:
            continue
        settings = sensor_tables(name)
        period = sensor.period(settings, sample_time) or sample_time
        latency = float(getattr(settings, "latency", 0.0))
        capacity = max(capacity, math.ceil(latency / sample_time) + round(period / sample_time) + 2)
    return capacity


class Estimation:
    """The controller's estimate of the pose and speeds from raw measurements (the module docstring):
    :func:`estimation_update` on its own block and state.

    Parameters
    ----------
    kinds : tuple of str
        The sensor kinds of the run.
    sensor_tables : callable
        ``sensor_tables(name)``: the settings of sensor kind ``name``.
    observer_kind : str
        ``observer.kind``.
    observer_settings : pydantic.BaseModel
        Its settings.
    r, R : float
        Wheel radius and half axle (m) of the robot (the odometry applies the encoders' calibration errors).
    initial_pose : tuple of 3 floats
        The pose at t = 0.
    sample_time : float
        The control period (s).

    Attributes
    ----------
    observer : nftsm.sensing.observers.Observer
        The observer kind.
    observer_settings : pydantic.BaseModel
        The settings its block is lowered from (for the unicycle, with the odometry's ``R``, ``r``
        and the initial pose).
    block : numpy.ndarray
        The estimation's block (read only).
    state : numpy.ndarray
        The estimation's state.
    addresses : numpy.ndarray
        The addresses of the observer's C callbacks ``(reset, update)``, for compiled callers
        (:func:`estimation_update_at`).
    """

    def __init__(self, kinds, sensor_tables, observer_kind: str, observer_settings, r: float, R: float, initial_pose,
                 sample_time: float):
        self.kinds = tuple(kinds)
        self.sample_time = sample_time
        self.initial_pose = tuple(float(value) for value in initial_pose)
        writers = {index: name for name in self.kinds for index in SENSORS.get(name).writes}
        self.encoders = TICKS_1 in writers
        self.gyro = GYRO in writers
        self.fixes = POSE_X in writers
        if not (self.encoders or self.fixes):
            raise ScenarioError(f"sensor.kind={list(self.kinds)!r}: the pose needs encoder ticks (odometry) or an external "
                                "pose; a yaw rate alone gives none")
        encoders = sensor_tables(writers[TICKS_1]) if self.encoders else None
        self.r = r * (1.0 + getattr(encoders, "radius_error", 0.0))
        self.R = R * (1.0 + getattr(encoders, "axle_error", 0.0))
        self.radians_per_tick = 2.0 * math.pi / encoders.ticks_per_rev if encoders else math.nan
        self.observer = get_observer(observer_kind)
        self.unicycle = observer_kind == "kalman" and observer_settings.model == "unicycle"
        if self.unicycle:
            settings = observer_settings.model_copy(update={"R": self.R, "r": self.r, "encoders": "speeds",
                                                            "initial_state": (*self.initial_pose, 0.0, 0.0, 0.0)})
            channels = 1
        else:
            settings = observer_settings
            channels = 2 if self.encoders else 3
        self.observer_settings = settings
        sizes = self.observer.sizes(settings, channels)
        if not self.unicycle and sizes.per_channel < 2:
            raise ScenarioError(f"observer.kind={observer_kind!r} estimates no derivative with these settings; the speeds "
                                "need one (observer.none.order >= 1)")
        capacity = history_capacity(self.kinds, sensor_tables, sample_time) if self.encoders and self.fixes else 1
        offsets = {}
        end = S_HISTORY_RING + HISTORY_ENTRY * capacity
        for name, length in (("OBSERVER_STATE", sizes.state), ("OBSERVER_ESTIMATE", sizes.estimate),
                             ("MEASUREMENT", sizes.measurement), ("INPUT", max(sizes.input, 1))):
            offsets[name], offsets[f"{name}_LENGTH"] = end, length
            end += length
        fields = {"ENCODERS": float(self.encoders), "GYRO": float(self.gyro), "FIXES": float(self.fixes),
                  "UNICYCLE": float(self.unicycle), "RADIUS": self.r, "AXLE": self.R, "RADIANS_PER_TICK": self.radians_per_tick,
                  "PER_CHANNEL": float(sizes.per_channel), "SAMPLE_TIME": sample_time, "X0": self.initial_pose[0],
                  "Y0": self.initial_pose[1], "THETA0": self.initial_pose[2], "HISTORY": float(capacity), **offsets,
                  "STATE_LENGTH": end}
        self.block = np.concatenate((np.array([float(fields[name]) for name, _ in BLOCK_FIELDS]), self.observer.block(settings)))
        self.state = np.zeros(end)
        self._callbacks = callbacks(self.observer)  # kept alive: the compiled step calls them by address
        self.addresses = np.array([callback.address for callback in self._callbacks], dtype=np.int64)
        self.reset()

    def reset(self) -> None:
        """Back to t = 0: odometry at the initial pose, speeds zero, no reading yet."""
        estimation_reset_at(self.addresses, self.block, self.state)

    def initial_state(self) -> np.ndarray:
        """The state after :meth:`reset` (a new array; this estimation's state is not touched)."""
        state = np.zeros_like(self.state)
        estimation_reset_at(self.addresses, self.block, state)
        return state

    @property
    def pose(self) -> tuple[float, float, float]:
        """The last estimate's ``(x, y, theta)``."""
        return tuple(float(value) for value in self.state[S_X:S_THETA + 1])

    @property
    def speeds(self) -> tuple[float, float]:
        """The last estimate's ``(v, w)``."""
        return float(self.state[S_V]), float(self.state[S_W])

    def refusal(self, status: int, t: float, raw) -> ScenarioError:
        """The error of a reading at ``t`` that :func:`estimation_update` refused with ``status`` (the state unchanged)."""
        previous = float(self.state[S_OBSERVER_TIME])
        message = STATUS_MESSAGES[status].format(t=t, previous=previous, stamp=float(raw[POSE_STAMP]))
        return ScenarioError(f"Estimation.update: {message}")

    def update(self, t: float, raw) -> tuple[np.ndarray, np.ndarray]:
        """The pose and speeds at sample time ``t`` from the raw measurement ``raw``.

        Returns
        -------
        tuple of numpy.ndarray
            ``pose = (x, y, theta)`` and ``speeds = (v, w)`` (new arrays).

        Raises
        ------
        ScenarioError
            ``raw`` not 7 numbers, or a reading the estimation refuses (:data:`STATUS_MESSAGES`:
            a time that is not finite or not later than the previous reading's); the state is
            then unchanged.
        """
        values = np.ascontiguousarray(np.asarray(raw, dtype=np.float64).reshape(-1))
        if values.shape != (len(RAW_FIELDS),):
            raise ScenarioError(f"Estimation.update: raw must be {len(RAW_FIELDS)} numbers ({', '.join(RAW_FIELDS)}); got {raw!r}")
        t = float(t)
        status = estimation_update_at(self.addresses, t, values, self.block, self.state)
        if status != STATUS_OK:
            raise self.refusal(status, t, values)
        return self.state[S_X:S_THETA + 1].copy(), self.state[S_V:S_W + 1].copy()
