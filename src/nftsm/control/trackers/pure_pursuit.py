r"""Pure pursuit (Coulter 1992) following a timed reference as a path.

Source: R. C. Coulter, "Implementation of the Pure Pursuit Path Tracking Algorithm",
CMU-RI-TR-92-01, Carnegie Mellon University, 1992, §2: the arc through the robot, tangent to its
heading, that reaches a look-ahead ("carrot") point at distance :math:`L` has curvature

.. math:: \kappa = \frac{2\,y_L}{L^2},\qquad L^2 = x_L^2 + y_L^2,

with :math:`(x_L, y_L)` the point in the robot frame (:math:`x_L` ahead, :math:`y_L` to the left;
Coulter's report names the lateral offset :math:`x` in a frame turned by 90 degrees); the
commanded turn rate is :math:`\omega = v\kappa`.

Following a timed reference as a path
    The carrot is the reference's position at the *carrot time*: the first time, searching
    forwards, at which the reference is :math:`L` away from the robot (:func:`carrot_time`).
    The speed keeps the reference's timing: :math:`v = v_r(t) + k_s e_s` (:func:`timed_speed`)
    with the along-track error :math:`e_s` of :func:`along_track_error`; :math:`k_s = 0` is
    the reference's speed alone.

The reference sampler
    The search functions take the reference as a compiled function ``sampler(t, params)``
    returning the 7-tuple ``(x_r, y_r, theta_r, v_r, w_r, v_r', w_r')`` of
    :mod:`nftsm.dynamics.references` (as :func:`nftsm.kernel.closed_loop.reference_at` does),
    and ``params`` its float array. Numba passes a compiled function as a first-class
    argument, but it cannot cache a function *called from Python* with one: its cache key
    holds the callee's identity, new in every process, so each process would compile it again
    and append one more entry to the cache on disk. These functions are therefore compiled
    like :func:`nftsm.jit.compile.compiled` but not cached (``compiled_taking_a_sampler``); a
    cached compiled caller that names its sampler as a global (``carrot_time(reference_at,
    params, ...)`` inside the kernel) is cached with them, and called from Python they compile
    once per process.
"""

from __future__ import annotations

import math

from numba import njit

from nftsm.jit.compile import compiled

compiled_taking_a_sampler = njit(error_model="numpy", _nrt=False)
"""``compiled`` without the disk cache, for functions that take the reference sampler (module docstring)."""

ROOT_STEPS = 200
"""Most steps of the carrot's root search (:func:`crossing_time`); it stops earlier when the
bracket cannot shrink or the distance equals the look-ahead to rounding."""


@compiled
def robot_frame_point(x: float, y: float, theta: float, x_p: float, y_p: float) -> tuple[float, float]:
    r"""A point ``(x_p, y_p)`` in the frame of the robot at pose ``(x, y, theta)``.

    .. math::

        x_L = \cos\theta\,(x_p - x) + \sin\theta\,(y_p - y),\qquad
        y_L = -\sin\theta\,(x_p - x) + \cos\theta\,(y_p - y)

    The rotation of eq (5) (:func:`nftsm.dynamics.robot.pose_error`).

    Returns
    -------
    tuple of float
        ``(x_L, y_L)`` in m: ahead of the robot, and to its left.
    """
    dx = x_p - x
    dy = y_p - y
    c = math.cos(theta)
    s = math.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy


@compiled
def pure_pursuit_curvature(x: float, y: float, theta: float, x_c: float, y_c: float) -> float:
    r"""Curvature of the arc from the robot to the carrot ``(x_c, y_c)``, Coulter (1992) §2.

    .. math:: \kappa = \frac{2\,y_L}{x_L^2 + y_L^2}

    with :math:`(x_L, y_L)` the carrot in the robot frame (:func:`robot_frame_point`). Positive
    for a carrot on the left (a counter-clockwise turn). A carrot behind the robot gives the arc
    that turns it round. A carrot on the robot itself has no arc: the curvature is then 0.

    Returns
    -------
    float
        :math:`\kappa` in 1/m.
    """
    x_l, y_l = robot_frame_point(x, y, theta, x_c, y_c)
    square = x_l * x_l + y_l * y_l
    if square == 0.0:
        return 0.0
    return 2.0 * y_l / square


@compiled
def along_track_error(x: float, y: float, x_r: float, y_r: float, theta_r: float) -> float:
    r"""How far the reference point is ahead of the robot along the reference's own heading.

    .. math:: e_s = \cos\theta_r\,(x_r - x) + \sin\theta_r\,(y_r - y)

    Positive when the robot lags the reference (m).
    """
    return math.cos(theta_r) * (x_r - x) + math.sin(theta_r) * (y_r - y)


@compiled
def timed_speed(v_r: float, e_s: float, k_s: float) -> float:
    r"""Speed that keeps a path follower on the reference's timing: :math:`v = v_r + k_s e_s`.

    With :math:`k_s > 0` the along-track error obeys :math:`\dot e_s \approx -k_s e_s` while the
    robot heads along the path (it then moves at :math:`v` along the reference's tangent, which
    moves at :math:`v_r`), so a lag decays at the rate :math:`k_s` (1/s).

    Parameters
    ----------
    v_r : float
        The reference's speed at the current time (m/s).
    e_s : float
        :func:`along_track_error` (m).
    k_s : float
        Along-track gain (1/s); 0 keeps :math:`v = v_r`.
    """
    return v_r + k_s * e_s


@compiled_taking_a_sampler
def _distance(sampler, params, t, x, y):
    reference = sampler(t, params)
    return math.hypot(reference[0] - x, reference[1] - y)


@compiled_taking_a_sampler
def crossing_time(sampler, params, a: float, b: float, d_a: float, d_b: float, x: float, y: float, lookahead: float) -> float:
    r"""The time in ``(a, b]`` where the distance :math:`d(\tau)` from ``(x, y)`` to the reference
    reaches ``lookahead``, given ``d_a`` :math:`= d(a) < L \le d(b) =` ``d_b``: a root of
    :math:`f = d - L` to rounding.

    The Illinois variant of regula falsi (M. Dowell and P. Jarratt, "A modified regula falsi
    method for computing the root of an equation", BIT 11, 1971): the secant through the
    bracket's ends, the value kept at an end that stays twice in a row halved, so that both ends
    close in (order about 1.44 against bisection's 1 bit per step); a secant point outside the
    open bracket is replaced by its midpoint. It keeps :math:`f(a) < 0 \le f(b)` and returns
    ``b`` once the bracket cannot shrink (adjacent floats), :math:`|f(b)|` is within 4 units in
    the last place of ``lookahead``, or after :data:`ROOT_STEPS` steps. On circular arcs with
    0.01 s brackets it samples the reference 4 times on average and at most 7 (300 random arcs,
    ``tests/test_trackers_pure_pursuit.py``), where bisection to machine precision takes about 45.
    """
    f_a = d_a - lookahead
    f_b = d_b - lookahead
    tolerance = 4.0 * 2.220446049250313e-16 * lookahead
    kept = 0  # +1: b was kept in the last step, -1: a was
    for _ in range(ROOT_STEPS):
        if f_b <= tolerance:
            break
        m = b - f_b * (b - a) / (f_b - f_a)
        if not (a < m < b):
            m = 0.5 * (a + b)
            if m <= a or m >= b:
                break
        f_m = _distance(sampler, params, m, x, y) - lookahead
        if f_m >= 0.0:
            b, f_b = m, f_m
            if kept == -1:
                f_a *= 0.5
            kept = -1
        else:
            a, f_a = m, f_m
            if kept == 1:
                f_b *= 0.5
            kept = 1
    return b


@compiled_taking_a_sampler
def carrot_time(sampler, params, t: float, x: float, y: float, lookahead: float, t_max: float, step: float) -> tuple[float, float]:
    r"""The carrot's time on a timed reference: where the reference is ``lookahead`` from the robot.

    Two marches forward in reference time from ``t``, each in steps of ``step``:

    1. *Nearest point ahead*: from ``t`` while the distance from the robot :math:`d(\tau) =
       |p_r(\tau) - p|` decreases; :math:`t_n` is the last such sample (the first local
       minimum of :math:`d` after ``t``, to within one step). This is the pruning of the path
       to the point nearest the robot that Nav2's path handler does, limited to the future.
    2. *Carrot*: from :math:`t_n`, the first step over which :math:`d` reaches ``lookahead``;
       that crossing is then located to rounding (:func:`crossing_time`): the carrot time
       :math:`t_c` has :math:`d(t_c) = L` up to rounding, and :math:`d < L` at the samples
       before it.

    If the reference is already ``lookahead`` or more away at :math:`t_n` (the robot is far off
    the path), the carrot is the nearest point itself, :math:`t_c = t_n` (as Nav2's
    ``getLookAheadPoint`` takes the first pose at or beyond the distance). If the reference
    ends (``t_max``) inside the circle, the carrot is its end, :math:`t_c = t_{max}` (Nav2
    likewise takes the path's last pose).

    ``step`` must be short enough that :math:`d` does not cross ``lookahead`` twice within one
    step (e.g. a tenth of ``lookahead / max v_r``); the cost is one sample per step from ``t``
    to :math:`t_c`, plus the root search.

    Parameters
    ----------
    sampler : compiled function
        ``sampler(tau, params) -> (x_r, y_r, theta_r, v_r, w_r, v_r', w_r')`` (module docstring).
    params : numpy.ndarray
        The sampler's parameters, passed through.
    t : float
        Where the search starts (s): the current time to keep the reference's timing, or the
        previous call's :math:`t_n` to follow it as a path whatever its timing.
    x, y : float
        The robot's position (m).
    lookahead : float
        :math:`L` (m), positive.
    t_max : float
        The reference's end (s); the search never passes it.
    step : float
        Search step (s), positive.

    Returns
    -------
    tuple of float
        ``(t_c, t_n)``: the carrot's time and the nearest point's time, in ``[t, t_max]``
        (both NaN for a non-positive ``step`` or ``lookahead``; ``(t, t)`` when ``t >= t_max``).
    """
    if not (step > 0.0 and lookahead > 0.0):
        return math.nan, math.nan
    t_near = t
    d_near = _distance(sampler, params, t_near, x, y)
    while t_near < t_max:
        t_next = min(t_near + step, t_max)
        d_next = _distance(sampler, params, t_next, x, y)
        if not d_next < d_near:
            break
        t_near = t_next
        d_near = d_next
    if d_near >= lookahead:
        return t_near, t_near
    a = t_near
    d_a = d_near
    while a < t_max:
        b = min(a + step, t_max)
        d_b = _distance(sampler, params, b, x, y)
        if d_b >= lookahead:
            return crossing_time(sampler, params, a, b, d_a, d_b, x, y, lookahead), t_near
        a = b
        d_a = d_b
    return t_max, t_near


@compiled_taking_a_sampler
def pure_pursuit_command(
    sampler, params, t: float, x: float, y: float, theta: float, lookahead: float, k_s: float, t_max: float, step: float
) -> tuple[float, float, float]:
    r"""Commanded speeds of pure pursuit following a timed reference.

    .. math::

        v = v_r(t) + k_s\,e_s(t),\qquad \omega = v\,\kappa(t_c)

    with :math:`e_s` of :func:`along_track_error` and :func:`timed_speed` at the current time,
    the carrot time :math:`t_c` of :func:`carrot_time` searched from ``t``, and :math:`\kappa`
    of :func:`pure_pursuit_curvature` to the reference's position at :math:`t_c`. Arguments as
    :func:`carrot_time`'s; ``theta`` the robot's heading (rad), ``k_s`` the along-track gain
    (1/s).

    Returns
    -------
    tuple of float
        ``(v_c, w_c, t_c)`` in m/s, rad/s and s.
    """
    x_r, y_r, theta_r, v_r, _, _, _ = sampler(t, params)
    v = timed_speed(v_r, along_track_error(x, y, x_r, y_r, theta_r), k_s)
    t_c, _ = carrot_time(sampler, params, t, x, y, lookahead, t_max, step)
    carrot = sampler(t_c, params)
    return v, v * pure_pursuit_curvature(x, y, theta, carrot[0], carrot[1]), t_c


# --- the tracker of the registry ----------------------------------------------------------------

from pydantic import Field, field_validator  # noqa: E402

from nftsm.control.settings import LawSettings, finite_non_negative, finite_positive  # noqa: E402
from nftsm.control.tracking import compiled_taking_functions, reference_end, register_tracker  # noqa: E402


class PurePursuitSettings(LawSettings):
    """The table ``[kinematic.pure_pursuit]``."""

    lookahead: float = Field(0.6, description="Look-ahead distance L (m), > 0 (Nav2's lookahead_dist default).")
    along_track_gain: float = Field(1.0, description="Along-track gain k_s (1/s), >= 0: v = v_r + k_s e_s keeps the reference's timing.")
    search_step: float = Field(0.01, description="Step (s) of the carrot search along the reference, > 0.")

    @field_validator("lookahead", "search_step")
    @classmethod
    def _positive(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)

    @field_validator("along_track_gain")
    @classmethod
    def _non_negative(cls, value: float, info) -> float:
        return finite_non_negative(info.field_name, value)


def lower_pure_pursuit(settings: PurePursuitSettings, scenario) -> list[float]:
    """The block ``(lookahead, k_s, t_max, search_step)`` of :func:`pure_pursuit_tracker`."""
    return [settings.lookahead, settings.along_track_gain, reference_end(scenario), settings.search_step]


@compiled_taking_functions
def pure_pursuit_tracker(sampler, params, t, x, y, theta, v, w, settings):
    """:func:`pure_pursuit_command` as a registry tracker (:mod:`nftsm.control.tracking`)."""
    v_c, w_c, _ = pure_pursuit_command(sampler, params, t, x, y, theta, settings[0], settings[1], settings[2], settings[3])
    return v_c, w_c


register_tracker("pure_pursuit", pure_pursuit_tracker, PurePursuitSettings, lower=lower_pure_pursuit,
                 description="Pure pursuit (Coulter 1992) on the reference as a timed path: the arc to the carrot L ahead.")
