r"""Regulated Pure Pursuit (Macenski, Singh, Martín & Ginés 2023), following a timed reference.

Source: S. Macenski, S. Singh, F. Martín, J. Ginés, "Regulated Pure Pursuit for Robot Path
Tracking", Autonomous Robots 47 (2023), and its implementation, Nav2's
``nav2_regulated_pure_pursuit_controller``: the formulas below transcribe
``src/regulated_pure_pursuit_controller.cpp`` (``getLookAheadDistance``, ``calculateCurvature``,
``applyConstraints``, ``rotateToHeading``), ``include/.../regulation_functions.hpp``
(``curvatureConstraint``, ``approachVelocityScalingFactor``, ``approachVelocityConstraint``) and
the defaults of ``src/parameter_handler.cpp`` (:data:`NAV2_DEFAULTS`).

What is here, per control call, with :math:`\bar v` the desired speed:

1. look-ahead :math:`L = \mathrm{clamp}(|v| t_L, L_{min}, L_{max})` from the robot's measured
   speed :math:`v` when ``use_velocity_scaled_lookahead_dist``, else the fixed ``lookahead_dist``
   (:func:`rpp_lookahead`);
2. the carrot at :math:`L` (:func:`nftsm.control.trackers.pure_pursuit.carrot_time`) and its
   curvature :math:`\kappa = 2 y_L / (x_L^2 + y_L^2)`, 0 within :math:`\sqrt{0.001}` m of the
   robot (:func:`rpp_curvature`);
3. *rotate to heading*: if the carrot's bearing exceeds ``rotate_to_heading_min_angle``, turn
   in place (:func:`rotate_to_heading`);
4. otherwise the regulated speed (:func:`regulated_linear_speed`): the *curvature heuristic*
   :math:`v = \bar v\,r/r_{min}` when the radius :math:`r = 1/|\kappa|` is below
   ``regulated_linear_scaling_min_radius``, then at least
   ``regulated_linear_scaling_min_speed``; then the *approach heuristic*: within
   ``approach_velocity_scaling_dist`` of the path's end, scaled by the distance to the end over
   that distance, not below ``min_approach_linear_velocity``; finally within
   :math:`[0, \bar v]`. The turn rate is :math:`\omega = v\kappa`.

Not here: the *proximity (cost) heuristic* and collision checking, which need a costmap (there
is none: the league's conditions have no obstacles); rotation to the goal's heading at the end;
reversing; the cancel deceleration; the fixed curvature look-ahead. So Nav2's defaults of
``use_cost_regulated_linear_velocity_scaling`` and ``use_collision_detection`` (both true) have
no counterpart.

The desired speed :math:`\bar v`: Nav2 uses a constant ``desired_linear_vel``. To follow a timed
reference, :func:`rpp_command` can instead take :math:`\bar v = v_r(t) + k_s e_s`
(:func:`nftsm.control.trackers.pure_pursuit.timed_speed`, setting ``timed``), so the heuristics
only ever slow the robot below the reference's timing.

Settings are one float array (:func:`rpp_settings` builds and checks it; ``RPP_*`` are its
indices), so a compiled loop can carry them in its parameters.
"""

from __future__ import annotations

import math

import numpy as np

from nftsm.control.trackers.pure_pursuit import (
    along_track_error,
    carrot_time,
    compiled_taking_a_sampler,
    robot_frame_point,
    timed_speed,
)
from nftsm.jit.compile import compiled

NAV2_DEFAULTS = {
    "desired_linear_vel": 0.5,
    "lookahead_dist": 0.6,
    "min_lookahead_dist": 0.3,
    "max_lookahead_dist": 0.9,
    "lookahead_time": 1.5,
    "use_velocity_scaled_lookahead_dist": False,
    "use_regulated_linear_velocity_scaling": True,
    "regulated_linear_scaling_min_radius": 0.90,
    "regulated_linear_scaling_min_speed": 0.25,
    "min_approach_linear_velocity": 0.05,
    "approach_velocity_scaling_dist": 0.6,
    "use_rotate_to_heading": True,
    "rotate_to_heading_min_angle": 0.785,
    "rotate_to_heading_angular_vel": 1.8,
    "max_angular_accel": 3.2,
}
"""Nav2's defaults of the parameters used here (``src/parameter_handler.cpp``), SI units."""

MIN_CARROT_DISTANCE_SQUARED = 0.001
"""Nav2's ``calculateCurvature`` returns 0 for a carrot closer than this (m^2)."""

# indices of the settings array of rpp_command
RPP_DESIRED_LINEAR_VEL = 0
RPP_LOOKAHEAD_DIST = 1
RPP_MIN_LOOKAHEAD_DIST = 2
RPP_MAX_LOOKAHEAD_DIST = 3
RPP_LOOKAHEAD_TIME = 4
RPP_USE_VELOCITY_SCALED_LOOKAHEAD = 5
RPP_USE_REGULATED_SCALING = 6
RPP_MIN_RADIUS = 7
RPP_MIN_SPEED = 8
RPP_MIN_APPROACH_VEL = 9
RPP_APPROACH_DIST = 10
RPP_USE_ROTATE_TO_HEADING = 11
RPP_ROTATE_MIN_ANGLE = 12
RPP_ROTATE_ANGULAR_VEL = 13
RPP_MAX_ANGULAR_ACCEL = 14
RPP_TIMED = 15
RPP_ALONG_TRACK_GAIN = 16
RPP_CONTROL_PERIOD = 17
RPP_SEARCH_STEP = 18
RPP_T_MAX = 19
RPP_SIZE = 20

_FIELDS = {
    "desired_linear_vel": RPP_DESIRED_LINEAR_VEL, "lookahead_dist": RPP_LOOKAHEAD_DIST,
    "min_lookahead_dist": RPP_MIN_LOOKAHEAD_DIST, "max_lookahead_dist": RPP_MAX_LOOKAHEAD_DIST,
    "lookahead_time": RPP_LOOKAHEAD_TIME, "use_velocity_scaled_lookahead_dist": RPP_USE_VELOCITY_SCALED_LOOKAHEAD,
    "use_regulated_linear_velocity_scaling": RPP_USE_REGULATED_SCALING,
    "regulated_linear_scaling_min_radius": RPP_MIN_RADIUS, "regulated_linear_scaling_min_speed": RPP_MIN_SPEED,
    "min_approach_linear_velocity": RPP_MIN_APPROACH_VEL, "approach_velocity_scaling_dist": RPP_APPROACH_DIST,
    "use_rotate_to_heading": RPP_USE_ROTATE_TO_HEADING, "rotate_to_heading_min_angle": RPP_ROTATE_MIN_ANGLE,
    "rotate_to_heading_angular_vel": RPP_ROTATE_ANGULAR_VEL, "max_angular_accel": RPP_MAX_ANGULAR_ACCEL,
    "timed": RPP_TIMED, "along_track_gain": RPP_ALONG_TRACK_GAIN, "control_period": RPP_CONTROL_PERIOD,
    "search_step": RPP_SEARCH_STEP, "t_max": RPP_T_MAX,
}
_FLAGS = {"use_velocity_scaled_lookahead_dist", "use_regulated_linear_velocity_scaling", "use_rotate_to_heading", "timed"}
_POSITIVE = {"lookahead_dist", "min_lookahead_dist", "max_lookahead_dist", "regulated_linear_scaling_min_radius",
             "approach_velocity_scaling_dist", "rotate_to_heading_angular_vel", "max_angular_accel", "control_period", "search_step"}


def rpp_settings(*, t_max: float, **overrides) -> np.ndarray:
    """The settings array of :func:`rpp_command`: :data:`NAV2_DEFAULTS` with ``overrides``.

    Parameters
    ----------
    t_max : float
        The reference's end (s): the path ends there (the approach heuristic's goal).
    **overrides
        Any of :data:`NAV2_DEFAULTS` (Nav2's parameter names), and: ``timed`` (bool, default
        True: the desired speed is the reference's, corrected along track; False: Nav2's
        constant ``desired_linear_vel``), ``along_track_gain`` (1/s, default 0.0: the
        :math:`k_s` of :func:`~nftsm.control.trackers.pure_pursuit.timed_speed`),
        ``control_period`` (s, default 0.05: Nav2's 20 Hz ``controller_frequency``, for the
        angular acceleration limit of :func:`rotate_to_heading`), ``search_step`` (s, default
        0.01: the carrot search's step).

    Returns
    -------
    numpy.ndarray
        Shape ``(RPP_SIZE,)``, indexed by the ``RPP_*`` constants.

    Raises
    ------
    ValueError
        For an unknown name, a non-finite or negative value (Nav2 refuses negative ones too), a
        zero where a positive value is needed, or ``min_lookahead_dist > max_lookahead_dist``.
    """
    values = {**NAV2_DEFAULTS, "timed": True, "along_track_gain": 0.0, "control_period": 0.05, "search_step": 0.01,
              **overrides, "t_max": t_max}
    unknown = sorted(set(values) - set(_FIELDS))
    if unknown:
        raise ValueError(f"unknown Regulated Pure Pursuit setting(s) {unknown}; known: {sorted(_FIELDS)}")
    out = np.empty(RPP_SIZE)
    for name, value in values.items():
        if name in _FLAGS:
            if not isinstance(value, bool | np.bool_):
                raise ValueError(f"{name} must be True or False; got {value!r}")
        elif isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0.0:
            raise ValueError(f"{name} must be a finite number >= 0; got {value!r}")
        elif name in _POSITIVE and value == 0.0:
            raise ValueError(f"{name} must be positive; got {value!r}")
        out[_FIELDS[name]] = float(value)
    if out[RPP_MIN_LOOKAHEAD_DIST] > out[RPP_MAX_LOOKAHEAD_DIST]:
        raise ValueError(f"min_lookahead_dist ({values['min_lookahead_dist']!r}) must not exceed max_lookahead_dist "
                         f"({values['max_lookahead_dist']!r})")
    return out


@compiled
def rpp_lookahead(speed: float, lookahead_time: float, min_lookahead: float, max_lookahead: float) -> float:
    r"""Velocity-scaled look-ahead: :math:`L = \mathrm{clamp}(|v|\,t_L, L_{min}, L_{max})` (Nav2 ``getLookAheadDistance``).

    Parameters
    ----------
    speed : float
        The robot's measured forward speed :math:`v` (m/s).
    lookahead_time : float
        :math:`t_L` (s).
    min_lookahead, max_lookahead : float
        :math:`L_{min} \le L_{max}` (m).
    """
    return min(max(abs(speed) * lookahead_time, min_lookahead), max_lookahead)


@compiled
def rpp_curvature(x_l: float, y_l: float) -> float:
    r"""Nav2's ``calculateCurvature``: :math:`2 y_L / (x_L^2 + y_L^2)`, or 0 when :math:`x_L^2 + y_L^2 \le 0.001` m^2.

    ``(x_L, y_L)`` is the carrot in the robot frame (m); the result is in 1/m.
    """
    square = x_l * x_l + y_l * y_l
    if square > MIN_CARROT_DISTANCE_SQUARED:
        return 2.0 * y_l / square
    return 0.0


@compiled
def curvature_constraint(linear_vel: float, curvature: float, min_radius: float) -> float:
    r"""The curvature heuristic of Macenski et al. (2023), as Nav2's ``curvatureConstraint`` computes it.

    .. math::

        v' = \begin{cases} v\,\dfrac{r}{r_{min}} & r < r_{min}\\ v & \text{otherwise}\end{cases}
        \qquad r = 1/|\kappa|

    (Nav2 writes :math:`v(1 - |r - r_{min}|/r_{min})`, the same for :math:`r < r_{min}`.) A zero
    curvature is an infinite radius.
    """
    radius = abs(1.0 / curvature) if curvature != 0.0 else math.inf
    if radius < min_radius:
        return linear_vel * (1.0 - abs(radius - min_radius) / min_radius)
    return linear_vel


@compiled
def approach_scaling(remaining_length: float, goal_distance: float, scaling_dist: float) -> float:
    r"""Nav2's ``approachVelocityScalingFactor``: the slow-down factor near the path's end.

    .. math:: s = \begin{cases} d_g / d_a & \ell < d_a\\ 1 & \text{otherwise}\end{cases}

    with :math:`\ell` the length of the path left (integrated along it, so a curvy path that
    winds back near its end does not slow the robot early), :math:`d_g` the straight distance
    from the robot to the path's end and :math:`d_a` ``approach_velocity_scaling_dist`` (m).
    """
    if remaining_length < scaling_dist:
        return goal_distance / scaling_dist
    return 1.0


@compiled
def approach_constraint(linear_vel: float, scaling: float, min_approach_vel: float) -> float:
    r"""Nav2's ``approachVelocityConstraint``: :math:`\min(v, \max(v s, v_{a,min}))`.

    ``scaling`` is :func:`approach_scaling`'s factor :math:`s`, ``min_approach_vel`` Nav2's
    ``min_approach_linear_velocity`` (m/s).
    """
    return min(linear_vel, max(linear_vel * scaling, min_approach_vel))


@compiled
def regulated_linear_speed(
    desired_linear_vel: float, curvature: float, remaining_length: float, goal_distance: float,
    use_regulated_scaling: bool, min_radius: float, min_speed: float, min_approach_vel: float, approach_dist: float,
) -> float:
    r"""The linear speed of Nav2's ``applyConstraints`` without the cost heuristic (no costmap).

    .. math::

        v_1 &= \text{curvature\_constraint}(\bar v, \kappa, r_{min}) \text{ if use\_regulated\_scaling, else } \bar v\\
        v_2 &= \max(v_1, v_{min})\\
        v_3 &= \text{approach\_constraint}(v_2, \text{approach\_scaling}(\ell, d_g, d_a), v_{a,min})\\
        v &= \mathrm{clamp}(|v_3|, 0, \bar v)

    So the curvature heuristic never takes the speed below ``regulated_linear_scaling_min_speed``
    :math:`v_{min}`, the approach heuristic can (down to :math:`v_{a,min}`), and the result is
    never above the desired speed :math:`\bar v` (nor below 0: no reversing).

    Parameters
    ----------
    desired_linear_vel : float
        :math:`\bar v \ge 0` (m/s).
    curvature : float
        :math:`\kappa` of the carrot (1/m).
    remaining_length, goal_distance : float
        :math:`\ell` and :math:`d_g` of :func:`approach_scaling` (m).
    use_regulated_scaling : bool
        Nav2's ``use_regulated_linear_velocity_scaling``.
    min_radius, min_speed, min_approach_vel, approach_dist : float
        ``regulated_linear_scaling_min_radius`` (m), ``regulated_linear_scaling_min_speed``
        (m/s), ``min_approach_linear_velocity`` (m/s), ``approach_velocity_scaling_dist`` (m).
    """
    v = curvature_constraint(desired_linear_vel, curvature, min_radius) if use_regulated_scaling else desired_linear_vel
    v = max(v, min_speed)
    v = approach_constraint(v, approach_scaling(remaining_length, goal_distance, approach_dist), min_approach_vel)
    return min(max(abs(v), 0.0), desired_linear_vel)


@compiled
def rotate_to_heading(angle: float, angular_speed: float, rotate_angular_vel: float, max_angular_accel: float, dt: float) -> tuple[float, float]:
    r"""Nav2's ``rotateToHeading``: turn in place towards ``angle``, within the acceleration limit.

    .. math::

        \omega = \mathrm{sign}(\psi)\,\omega_{rot}\ \text{clamped to}\ [\omega_0 - \dot\omega_{max}\Delta t,\ \omega_0 + \dot\omega_{max}\Delta t],
        \quad\text{then}\ |\omega| \le \sqrt{2\dot\omega_{max}|\psi|}

    (the last bound so the robot can stop at the heading). ``angle`` :math:`\psi` (rad) is the
    heading to turn by, ``angular_speed`` :math:`\omega_0` the robot's (rad/s),
    ``rotate_angular_vel`` :math:`\omega_{rot}`, ``max_angular_accel`` :math:`\dot\omega_{max}`
    (rad/s^2) and ``dt`` the control period (s).

    Returns
    -------
    tuple of float
        ``(0.0, w)``: no forward speed, and the turn rate (rad/s).
    """
    sign = 1.0 if angle > 0.0 else -1.0
    w = sign * rotate_angular_vel
    w = min(max(w, angular_speed - max_angular_accel * dt), angular_speed + max_angular_accel * dt)
    stop = math.sqrt(2.0 * max_angular_accel * abs(angle))
    if abs(w) > stop:
        w = sign * stop
    return 0.0, w


@compiled_taking_a_sampler
def remaining_path_length(sampler, params, t_from: float, t_max: float, limit: float, step: float) -> float:
    """Length of the reference path from ``t_from`` to ``t_max`` (m), summed over chords of ``step`` (s).

    The march stops once the length reaches ``limit`` (returned then as the length so far, at
    least ``limit``): the approach heuristic only asks whether it is below its distance, so the
    cost is bounded by ``limit`` whatever the reference's length. NaN for a non-positive ``step``.
    """
    if not step > 0.0:
        return math.nan
    length = 0.0
    reference = sampler(t_from, params)
    x0 = reference[0]
    y0 = reference[1]
    tau = t_from
    while tau < t_max and length < limit:
        tau = min(tau + step, t_max)
        reference = sampler(tau, params)
        length += math.hypot(reference[0] - x0, reference[1] - y0)
        x0 = reference[0]
        y0 = reference[1]
    return length


@compiled_taking_a_sampler
def rpp_command(sampler, params, t: float, x: float, y: float, theta: float, v: float, w: float, settings) -> tuple[float, float, float]:
    r"""Commanded speeds of Regulated Pure Pursuit following a timed reference (module docstring, steps 1-4).

    Parameters
    ----------
    sampler, params
        The reference (:mod:`nftsm.control.trackers.pure_pursuit`'s module docstring).
    t : float
        Current time (s); the carrot search starts here.
    x, y, theta : float
        The robot's pose (m, m, rad).
    v, w : float
        The robot's measured speeds (m/s, rad/s): for the velocity-scaled look-ahead and the
        acceleration limit of the rotation in place.
    settings : numpy.ndarray
        :func:`rpp_settings`.

    Returns
    -------
    tuple of float
        ``(v_c, w_c, t_c)``: commanded speeds (m/s, rad/s) and the carrot's time (s).
    """
    if settings[RPP_USE_VELOCITY_SCALED_LOOKAHEAD] != 0.0:
        lookahead = rpp_lookahead(v, settings[RPP_LOOKAHEAD_TIME], settings[RPP_MIN_LOOKAHEAD_DIST], settings[RPP_MAX_LOOKAHEAD_DIST])
    else:
        lookahead = settings[RPP_LOOKAHEAD_DIST]
    t_max = settings[RPP_T_MAX]
    step = settings[RPP_SEARCH_STEP]
    t_c, t_n = carrot_time(sampler, params, t, x, y, lookahead, t_max, step)
    carrot = sampler(t_c, params)
    x_l, y_l = robot_frame_point(x, y, theta, carrot[0], carrot[1])
    curvature = rpp_curvature(x_l, y_l)
    angle = math.atan2(y_l, x_l)
    if settings[RPP_USE_ROTATE_TO_HEADING] != 0.0 and abs(angle) > settings[RPP_ROTATE_MIN_ANGLE]:
        v_c, w_c = rotate_to_heading(angle, w, settings[RPP_ROTATE_ANGULAR_VEL], settings[RPP_MAX_ANGULAR_ACCEL], settings[RPP_CONTROL_PERIOD])
        return v_c, w_c, t_c
    if settings[RPP_TIMED] != 0.0:
        x_r, y_r, theta_r, v_r, _, _, _ = sampler(t, params)
        desired = max(timed_speed(v_r, along_track_error(x, y, x_r, y_r, theta_r), settings[RPP_ALONG_TRACK_GAIN]), 0.0)
    else:
        desired = settings[RPP_DESIRED_LINEAR_VEL]
    approach = settings[RPP_APPROACH_DIST]
    remaining = remaining_path_length(sampler, params, t_n, t_max, approach, step)
    goal = sampler(t_max, params)
    v_c = regulated_linear_speed(
        desired, curvature, remaining, math.hypot(goal[0] - x, goal[1] - y), settings[RPP_USE_REGULATED_SCALING] != 0.0,
        settings[RPP_MIN_RADIUS], settings[RPP_MIN_SPEED], settings[RPP_MIN_APPROACH_VEL], approach,
    )
    return v_c, v_c * curvature, t_c


# --- the tracker of the registry ----------------------------------------------------------------

from pydantic import create_model, model_validator  # noqa: E402

from nftsm.control.settings import LawSettings  # noqa: E402
from nftsm.control.tracking import compiled_taking_functions, reference_end, register_tracker  # noqa: E402

TRACKER_DEFAULTS = {**NAV2_DEFAULTS, "timed": True, "along_track_gain": 1.0, "control_period": 0.05, "search_step": 0.01}
"""The defaults of ``[kinematic.regulated_pure_pursuit]``: Nav2's (:data:`NAV2_DEFAULTS`), the
reference's timing kept (``timed``) with an along-track gain of 1/s, Nav2's 20 Hz control period
for the acceleration limit, and a 10 ms carrot search step."""


class _RppBase(LawSettings):
    @model_validator(mode="after")
    def _check(self):
        try:
            rpp_settings(t_max=1.0, **self.model_dump())
        except ValueError as error:
            raise ValueError(str(error)) from None
        return self


RegulatedPurePursuitSettings = create_model(
    "RegulatedPurePursuitSettings", __base__=_RppBase, __doc__="The table ``[kinematic.regulated_pure_pursuit]``: "
    "Nav2's parameter names (:data:`TRACKER_DEFAULTS`), checked by :func:`rpp_settings`.",
    **{name: (type(value), value) for name, value in TRACKER_DEFAULTS.items()},
)


def lower_rpp(settings, scenario) -> list[float]:
    """:func:`rpp_settings` of the table, the path ending at :func:`nftsm.control.tracking.reference_end`."""
    return rpp_settings(t_max=reference_end(scenario), **settings.model_dump()).tolist()


@compiled_taking_functions
def rpp_tracker(sampler, params, t, x, y, theta, v, w, settings):
    """:func:`rpp_command` as a registry tracker (:mod:`nftsm.control.tracking`)."""
    v_c, w_c, _ = rpp_command(sampler, params, t, x, y, theta, v, w, settings)
    return v_c, w_c


register_tracker("regulated_pure_pursuit", rpp_tracker, RegulatedPurePursuitSettings, lower=lower_rpp,
                 description="Nav2's Regulated Pure Pursuit (curvature and approach speed regulation, velocity-scaled "
                 "look-ahead, rotation to heading) on the reference as a timed path.")
