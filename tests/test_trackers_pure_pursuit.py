"""Pure pursuit on a timed reference: the curvature and the carrot search against closed forms on
lines and circles, and the tracker converging onto a line with the reference's timing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nftsm.control.trackers.pure_pursuit import (
    along_track_error,
    carrot_time,
    crossing_time,
    pure_pursuit_command,
    pure_pursuit_curvature,
    robot_frame_point,
    timed_speed,
)
from nftsm.dynamics.references.circle import circle_sample
from nftsm.dynamics.references.line import line_sample
from nftsm.jit.compile import compiled


@compiled
def line(t, params):
    """A line through the origin: params = (speed, heading)."""
    return line_sample(t, params)


@compiled
def circle(t, params):
    """The circle of radius speed / angular_speed from the origin, centre (0, radius): params = (speed, angular_speed)."""
    return circle_sample(t, params)


@compiled
def counted_circle(t, params):
    """:func:`circle` of ``params[:2]``, counting its calls in ``params[2]``."""
    params[2] += 1.0
    return circle_sample(t, params[:2])


def on_circle(radius: float, phase: float) -> tuple[float, float, float]:
    """Pose on the counter-clockwise circle of :func:`circle` at ``phase``, heading along it."""
    return radius * math.sin(phase), radius * (1.0 - math.cos(phase)), phase


@given(st.floats(0.2, 20.0), st.floats(-math.pi, math.pi), st.floats(0.01, 0.99))
@settings(max_examples=200, deadline=None)
def test_the_curvature_to_a_carrot_on_the_robots_circle_is_that_circles(radius, phase, chord_fraction):
    """Coulter's arc through the robot, tangent to it, and the carrot is the circle both lie on."""
    chord = chord_fraction * 2.0 * radius
    x, y, theta = on_circle(radius, phase)
    x_c, y_c, _ = on_circle(radius, phase + 2.0 * math.asin(chord / (2.0 * radius)))
    assert pure_pursuit_curvature(x, y, theta, x_c, y_c) == pytest.approx(1.0 / radius, rel=1e-9)
    # the mirror image (clockwise circle): the same radius, turning right
    assert pure_pursuit_curvature(x, -y, -theta, x_c, -y_c) == pytest.approx(-1.0 / radius, rel=1e-9)


def test_the_curvature_of_straight_ahead_beside_and_on_the_robot():
    assert pure_pursuit_curvature(1.0, 2.0, 0.3, 1.0 + 2.0 * math.cos(0.3), 2.0 + 2.0 * math.sin(0.3)) == pytest.approx(0.0, abs=1e-15)
    # a carrot 1 m to the left is reached by a half circle of diameter 1 m
    assert pure_pursuit_curvature(0.0, 0.0, 0.0, 0.0, 1.0) == pytest.approx(2.0)
    assert pure_pursuit_curvature(0.0, 0.0, math.pi / 2, -1.0, 0.0) == pytest.approx(2.0)
    assert pure_pursuit_curvature(0.5, 0.5, 1.0, 0.5, 0.5) == 0.0


def test_the_robot_frame_is_eq_5s_rotation():
    x_l, y_l = robot_frame_point(1.0, 1.0, math.pi / 2, 1.0, 3.0)
    assert (x_l, y_l) == pytest.approx((2.0, 0.0), abs=1e-15)
    x_l, y_l = robot_frame_point(1.0, 1.0, math.pi / 2, 0.0, 1.0)
    assert (x_l, y_l) == pytest.approx((0.0, 1.0), abs=1e-15)


@pytest.mark.parametrize("heading", [0.0, 0.7, -2.5])
def test_the_carrot_on_a_line_ahead_of_a_robot_beside_it(heading):
    """Robot at along-track s0 and offset d beside a line of speed v: the nearest point is at
    s0 / v and the carrot where (v t - s0)^2 + d^2 = L^2 ahead of it."""
    speed, s0, d, lookahead = 0.5, 1.0, 0.3, 0.6
    c, s = math.cos(heading), math.sin(heading)
    x, y = s0 * c - d * s, s0 * s + d * c
    params = np.array([speed, heading])
    t_c, t_n = carrot_time(line, params, 0.0, x, y, lookahead, 100.0, 0.01)
    assert t_n == pytest.approx(s0 / speed, abs=0.01)
    assert t_c == pytest.approx((s0 + math.sqrt(lookahead ** 2 - d ** 2)) / speed, rel=1e-12)


def test_the_carrot_of_a_robot_lagging_far_behind_is_the_reference_now():
    params = np.array([1.0, 0.0])
    t_c, t_n = carrot_time(line, params, 5.0, 0.0, 0.0, 0.6, 100.0, 0.01)  # the reference is 5 m ahead
    assert (t_c, t_n) == (5.0, 5.0)


def test_the_carrot_of_a_robot_lagging_a_little_is_on_the_circle_of_the_lookahead():
    params = np.array([1.0, 0.0])
    t_c, t_n = carrot_time(line, params, 5.0, 4.8, 0.0, 0.6, 100.0, 0.01)  # 0.2 m behind
    assert t_n == 5.0 and t_c == pytest.approx(5.4, rel=1e-12)


def test_a_reference_ending_inside_the_lookahead_gives_its_end():
    params = np.array([1.0, 0.0])
    assert carrot_time(line, params, 0.0, 9.8, 0.0, 0.6, 10.0, 0.01) == pytest.approx((10.0, 9.8), abs=0.01)
    assert carrot_time(line, params, 12.0, 9.8, 0.0, 0.6, 10.0, 0.01) == (12.0, 12.0)


def test_a_bad_step_or_lookahead_gives_nan():
    params = np.array([1.0, 0.0])
    assert all(math.isnan(v) for v in carrot_time(line, params, 0.0, 0.0, 0.0, 0.6, 10.0, 0.0))
    assert all(math.isnan(v) for v in carrot_time(line, params, 0.0, 0.0, 0.0, -1.0, 10.0, 0.01))


@pytest.mark.parametrize(("speed", "angular_speed", "phase", "lookahead"), [(0.5, 1.25, 0.3, 0.3), (2.0, 5.0, 2.0, 0.7), (1.0, -0.5, 1.0, 1.5)])
def test_the_carrot_on_a_circle_from_a_robot_on_it_is_one_chord_ahead(speed, angular_speed, phase, lookahead):
    radius = abs(speed / angular_speed)
    t0 = phase / abs(angular_speed)
    params = np.array([speed, angular_speed])
    x, y, _, _, _, _, _ = circle(t0, params)
    t_c, t_n = carrot_time(circle, params, t0, x, y, lookahead, 1000.0, 0.001)
    assert t_n == t0
    assert t_c == pytest.approx(t0 + 2.0 * math.asin(lookahead / (2.0 * radius)) / abs(angular_speed), rel=1e-12)


def test_on_its_reference_circle_pure_pursuit_commands_the_references_speeds():
    speed, angular_speed, t = 0.5, 1.25, 0.8
    params = np.array([speed, angular_speed])
    x, y, theta, _, _, _, _ = circle(t, params)
    v, w, t_c = pure_pursuit_command(circle, params, t, x, y, theta, 0.4, 2.0, 1000.0, 0.001)
    assert v == pytest.approx(speed, rel=1e-12) and w == pytest.approx(angular_speed, rel=1e-9)
    assert t_c > t


def test_the_timed_speed_speeds_up_a_robot_that_lags():
    # the reference at (1, 0) heading +x, the robot 0.2 m behind and 0.1 m beside
    e_s = along_track_error(0.8, 0.1, 1.0, 0.0, 0.0)
    assert e_s == pytest.approx(0.2)
    assert timed_speed(0.5, e_s, 2.0) == pytest.approx(0.9)
    assert along_track_error(1.0, 0.0, 0.0, 1.0, math.pi / 2) == pytest.approx(1.0)


def test_pure_pursuit_converges_onto_a_line_and_catches_its_timing():
    """From 0.3 m beside and 0.5 m behind a line at 0.5 m/s, heading 0.4 rad off, with k_s = 1/s:
    after 20 s of the unicycle (4) driven by the commanded speeds (RK4, 10 ms) the lateral error
    and the lag are below 1 mm."""
    params = np.array([0.5, 0.0])
    dt = 0.01
    x, y, theta = -0.5, 0.3, -0.4
    t = 0.0
    for _ in range(2000):
        v, w, _ = pure_pursuit_command(line, params, t, x, y, theta, 0.5, 1.0, 1000.0, 0.005)

        def rate(theta_, v=v, w=w):
            return v * math.cos(theta_), v * math.sin(theta_), w

        k1 = rate(theta)
        k2 = rate(theta + 0.5 * dt * k1[2])
        k3 = rate(theta + 0.5 * dt * k2[2])
        k4 = rate(theta + dt * k3[2])
        x += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        y += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        theta += dt / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        t += dt
    assert abs(y) < 1e-3 and abs(x - 0.5 * t) < 1e-3 and abs(theta) < 1e-3


def test_the_crossing_is_found_to_rounding_in_a_few_samples_on_300_random_arcs():
    """crossing_time's docstring: d(t_c) = L to 4 ulp of L, d(t_c) >= L, inside the bracket, and
    on average 4 samples of the reference (at most 7) where bisection needs about 45."""
    rng = np.random.default_rng(0)
    counts = []
    for _ in range(300):
        speed, lookahead = rng.uniform(0.3, 2.0), rng.uniform(0.3, 1.5)
        angular = rng.choice([-1.0, 1.0]) * min(rng.uniform(0.05, 0.5), 2.0 * speed / (lookahead + 0.3))  # 2 r > L
        x, y = rng.uniform(-0.1, 0.1, 2)  # d(0) < 0.15 < L
        params = np.array([speed, angular, 0.0])

        def distance(t, arc=params[:2].copy(), x=x, y=y):
            x_r, y_r, *_ = circle_sample(t, arc)
            return math.hypot(x_r - x, y_r - y)

        a = 0.0
        while distance(a + 0.01) < lookahead:
            a += 0.01
        b = a + 0.01
        t_c = crossing_time(counted_circle, params, a, b, distance(a), distance(b), x, y, lookahead)
        counts.append(params[2])
        assert a < t_c <= b
        assert 0.0 <= distance(t_c) - lookahead <= 4 * np.finfo(float).eps * lookahead
    assert np.mean(counts) < 5 and max(counts) <= 7
