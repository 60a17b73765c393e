"""The scenario's controller as a ROS 2 participant over DDS (``nftsm ros2``).

It reads ``/odom`` (and, optionally, the yaw rate of ``/imu`` and the time of ``/clock``) and
answers every odometry message with one command: ``/cmd_vel`` (``Twist`` or
``TwistStamped``, the kinematic law's ``(v_c, w_c)``) for a velocity-controlled base, or the
wheel torques as a ``Float64MultiArray`` for a ros2_control effort forward-command controller.
It also publishes the reference path once (``/nftsm/reference``, latched) and the controller's
signals after every step (``/nftsm/signals``) for Foxglove.

Timing. The controller is the scenario's sampled controller, of period
``simulation.sample_time``: the first odometry message starts the reference (t = 0), and a
message stamped ``s`` is the sample ``k = (s - s0) / sample_time`` (to the nearest whole
number), stepped at ``t = k * sample_time``. A message of the sample already answered is
answered again with the same command; an older one is dropped; a gap of more than one sample,
or a stamp off the sample grid by more than a quarter of a sample, is logged (odometry should
arrive at the controller's rate, ``--rate``). A ``TwistStamped`` command carries its
odometry's stamp.

Safety, as robot drivers do it:

* command timeout: when no odometry arrives for ``command_timeout`` seconds (wall time; the
  ``/clock`` time with ``use_sim_time``), a zero command is written and a warning logged, and
  the zero is written again every ``command_timeout`` while odometry stays away;
* limits: in velocity mode ``|v_c|`` and ``|w_c|`` are limited to the robot's maximum speeds
  (the preset's, or given), and every limited command is counted and logged (never silently);
  in effort mode the scenario's own torque and rate limits apply inside the controller;
* stop: on a stop request (SIGINT/SIGTERM in the CLI), at the end of ``duration`` and on any
  error, a zero command is written and its delivery awaited (up to 1 s);
* no first odometry within ``first_odometry_timeout`` seconds: :class:`~nftsm.ros2.dds.Ros2Error`
  naming the topic, the domain and the writers matched.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

from nftsm.ros2 import convert
from nftsm.ros2 import qos as Q
from nftsm.ros2.dds import LOGGER, Node, Ros2Error, matched_writers, percentiles_ns, take_all

INTERFACES = ("velocity", "effort")
"""What the controller commands: body speeds (``/cmd_vel``) or wheel torques (effort controller)."""
CMD_VEL_TYPES = {"twist": "geometry_msgs/msg/Twist", "stamped": "geometry_msgs/msg/TwistStamped"}
"""``--cmd-vel`` choices and their message types (Humble: ``twist``; Jazzy's Nav2, Gazebo bridge and ros2_control: ``stamped``)."""
REFERENCE_POSES = 2000
"""At most this many poses in ``/nftsm/reference``."""


def check_choice(name: str, value: str, allowed) -> str:
    """``value`` if it is one of ``allowed``, else a ``ValueError`` naming ``name``, the value and what is allowed.

    Parameters
    ----------
    name : str
    value : str
    allowed : iterable of str

    Returns
    -------
    str
    """
    allowed = tuple(allowed)
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(allowed)}; got {name}={value!r}")
    return value


def check_positive(name: str, value: float) -> float:
    """``value`` if it is a finite number > 0, else a ``ValueError`` naming it.

    Parameters
    ----------
    name : str
    value : float

    Returns
    -------
    float
    """
    if isinstance(value, bool) or not isinstance(value, int | float) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0; got {name}={value!r}")
    return float(value)


def robot_speed_limits(scenario) -> tuple[float, float]:
    """The maximum forward speed (m/s) and yaw rate (rad/s) of the scenario's robot preset (``inf``: none given).

    Parameters
    ----------
    scenario : nftsm.Scenario

    Returns
    -------
    tuple of float
    """
    from nftsm.dynamics.presets import ROBOT_PRESETS

    preset = ROBOT_PRESETS[scenario.robot.preset]
    return preset.max_speed, preset.max_angular_speed


def reference_path(scenario, duration: float):
    """The reference's ``(stamps_ns, x_r, y_r, theta_r)`` over ``duration``, at most :data:`REFERENCE_POSES` poses.

    Taken from ``simulate`` of the scenario under ``controller.kind = "kinematic_only"`` (the
    reference does not depend on the controller).

    Parameters
    ----------
    scenario : nftsm.Scenario
    duration : float
        Seconds.

    Returns
    -------
    tuple of numpy.ndarray
    """
    import numpy as np

    from nftsm import simulate

    result = simulate(scenario.with_overrides({"controller.kind": "kinematic_only", "simulation.duration": duration}))
    t = np.asarray(result["t"], dtype=float)
    index = np.unique(np.rint(np.linspace(0, t.size - 1, min(t.size, REFERENCE_POSES))).astype(int))
    stamps = np.rint(t[index] * 1e9).astype(np.int64)
    return stamps, np.asarray(result["x_r"])[index], np.asarray(result["y_r"])[index], np.asarray(result["theta_r"])[index]


@dataclass
class ControllerSummary:
    """What a :class:`ControllerParticipant` run did.

    Attributes
    ----------
    steps : int
        Controller steps taken (odometry messages answered with a new command).
    repeated : int
        Odometry messages of an already answered sample, answered again with the same command.
    dropped : int
        Odometry messages older than the last answered sample.
    skipped_samples : int
        Samples without odometry between two answered ones.
    skipped : list of int
        Those samples, in order.
    off_grid : int
        Odometry stamps more than a quarter sample off the controller's grid.
    timeouts : int
        Command timeouts (odometry stopped for longer than ``command_timeout``).
    zero_commands : int
        Zero commands written (timeouts and the final one).
    limited : int
        Velocity commands limited to the robot's maximum speeds.
    last_time : float
        The controller time ``t`` of the last step (s).
    reason : str
        Why the run ended: ``"duration"``, ``"stopped"`` or ``"error"``.
    latencies_ns : list of int
        Per step: odometry taken from the reader to command written (ns).
    """

    steps: int = 0
    repeated: int = 0
    dropped: int = 0
    skipped_samples: int = 0
    off_grid: int = 0
    timeouts: int = 0
    zero_commands: int = 0
    limited: int = 0
    last_time: float = float("nan")
    reason: str = ""
    latencies_ns: list = field(default_factory=list)
    skipped: list = field(default_factory=list)

    def latency(self) -> dict[str, float]:
        """Median and 99th percentile of :attr:`latencies_ns`, in microseconds."""
        return percentiles_ns(self.latencies_ns)


class ControllerParticipant:
    """The scenario's :class:`nftsm.Controller` behind ROS 2 topics (see the module docstring).

    Parameters
    ----------
    scenario : nftsm.Scenario
        Its ``simulation.sample_time`` is the controller's period.
    interface : {"velocity", "effort"}
        Command body speeds on ``/cmd_vel`` or wheel torques on ``effort_topic``.
    cmd_vel : {"twist", "stamped"}
        ``/cmd_vel`` as ``geometry_msgs/msg/Twist`` or ``TwistStamped``.
    domain : int
        DDS domain id (``ROS_DOMAIN_ID``).
    use_sim_time : bool
        Read ``/clock`` and measure the command timeout on it.
    imu : bool
        Take the yaw rate from ``/imu`` (``angular_velocity.z``, the latest message) instead of
        the odometry's twist.
    command_timeout : float
        Seconds without odometry before a zero command (> 0).
    first_odometry_timeout : float
        Seconds to wait for the first odometry message (> 0).
    effort_topic : str
        Topic of the effort command.
    wheel_order : {"left,right", "right,left"}
        Order of the torques in the effort command.
    max_speed, max_angular_speed : float, optional
        Velocity limits (m/s, rad/s); default the robot preset's (none for ``paper``).
    odom_topic : str
        Topic of the odometry.
    """

    def __init__(self, scenario, *, interface: str = "velocity", cmd_vel: str = "twist", domain: int = 0,
                 use_sim_time: bool = False, imu: bool = False, command_timeout: float = 0.5,
                 first_odometry_timeout: float = 10.0, effort_topic: str = Q.EFFORT_TOPIC, wheel_order: str = "left,right",
                 max_speed: float | None = None, max_angular_speed: float | None = None, odom_topic: str = "/odom"):
        from nftsm import Controller

        self.scenario = scenario
        self.interface = check_choice("interface", interface, INTERFACES)
        self.cmd_vel = check_choice("cmd_vel", cmd_vel, CMD_VEL_TYPES)
        self.domain = domain
        self.use_sim_time = bool(use_sim_time)
        self.imu = bool(imu)
        self.command_timeout = check_positive("command_timeout", command_timeout)
        self.first_odometry_timeout = check_positive("first_odometry_timeout", first_odometry_timeout)
        self.effort_topic = effort_topic
        self.odom_topic = odom_topic
        Q.dds_topic(effort_topic)
        Q.dds_topic(odom_topic)
        self.wheel_order = check_choice("wheel_order", wheel_order, convert.WHEEL_ORDERS)
        preset_speed, preset_angular = robot_speed_limits(scenario)
        self.max_speed = preset_speed if max_speed is None else check_positive("max_speed", max_speed)
        self.max_angular_speed = preset_angular if max_angular_speed is None else check_positive("max_angular_speed", max_angular_speed)
        self.sample_time = scenario.simulation.sample_time
        self.sample_ns = int(math.floor(self.sample_time * 1e9 + 0.5))
        self.controller = Controller(scenario, output="velocity" if self.interface == "velocity" else "torque")
        self.signal_names = tuple(self.controller.signals)
        pose = (0.0, 0.0, 0.0)
        self.controller.step(0.0, pose, (0.0, 0.0))  # compiled now, not on the first odometry
        self.controller.reset()

    # -- commands ---------------------------------------------------------------------------------
    def _command(self, stamp_ns: int, u):
        if self.interface == "effort":
            return convert.effort_command(u[0], u[1], self.wheel_order)
        if self.cmd_vel == "stamped":
            return convert.twist_stamped_command(stamp_ns, u[0], u[1])
        return convert.twist_command(u[0], u[1])

    def _limit(self, u, t: float, summary: ControllerSummary):
        if self.interface != "velocity":
            return u
        v, w = float(u[0]), float(u[1])
        limited_v = max(-self.max_speed, min(self.max_speed, v))
        limited_w = max(-self.max_angular_speed, min(self.max_angular_speed, w))
        if (limited_v, limited_w) != (v, w):
            if summary.limited == 0 or summary.limited % 1000 == 0:
                LOGGER.warning("t=%.3f s: command (v_c=%.4g m/s, w_c=%.4g rad/s) limited to the robot's |v| <= %g m/s, |w| <= %g rad/s "
                               "(%d limited so far)", t, v, w, self.max_speed, self.max_angular_speed, summary.limited + 1)
            summary.limited += 1
        return (limited_v, limited_w)

    # -- the loop ---------------------------------------------------------------------------------
    def run(self, duration: float | None = None, stop: threading.Event | None = None, on_ready=None) -> ControllerSummary:
        """Serve until ``duration`` seconds of controller time, a stop request or an error.

        Parameters
        ----------
        duration : float, optional
            Controller time (s) after which the run ends (default ``simulation.duration``).
        stop : threading.Event, optional
            Set it to stop (the CLI sets it on SIGINT/SIGTERM).
        on_ready : callable, optional
            Called with no argument once the readers and writers exist.

        Returns
        -------
        ControllerSummary

        Raises
        ------
        Ros2Error
            No first odometry in time, or a malformed message.
        nftsm.SingularControl
            The law met its singularity (a zero command was written first).
        """
        from nftsm.ros2 import messages as m

        duration = self.scenario.simulation.duration if duration is None else check_positive("duration", duration)
        last_k = max(0, int(math.floor(duration / self.sample_time + 1e-9)) - 1)
        stop = stop or threading.Event()
        summary = ControllerSummary()
        try:
            path = reference_path(self.scenario, duration)
        except Exception as error:  # noqa: BLE001 - the path is for display only
            path = None
            LOGGER.warning("no reference path for /nftsm/reference: %s", error)
        reader_odom = convert.OdometryReader(heading_hint=float(path[3][0]) if path is not None else 0.0)

        node = Node(self.domain)
        odom = node.reader(self.odom_topic, m.Odometry, Q.SENSOR_DATA)
        imu = node.reader("/imu", m.Imu, Q.SENSOR_DATA, wake=False) if self.imu else None
        clock = node.reader("/clock", m.Clock, Q.CLOCK, wake=False) if self.use_sim_time else None
        if self.interface == "effort":
            command_writer = node.writer(self.effort_topic, m.Float64MultiArray, Q.DEFAULT)
        else:
            command_writer = node.writer("/cmd_vel", m.TwistStamped if self.cmd_vel == "stamped" else m.Twist, Q.DEFAULT)
        signals = node.writer("/nftsm/signals", m.Float64MultiArray, Q.DEFAULT)
        if path is not None:
            node.writer("/nftsm/reference", m.Path, Q.LATCHED).write(convert.path_message(0, *path))
        if on_ready is not None:
            on_ready()

        state = {"k": -1, "first": None, "command": None, "yaw_rate": None, "clock_ns": None, "stamp_ns": 0}

        def now_s() -> float:
            if clock is not None:
                for sample in take_all(clock):
                    state["clock_ns"] = convert.nanoseconds(sample.clock)
                return math.nan if state["clock_ns"] is None else state["clock_ns"] * 1e-9
            return time.monotonic()

        def write_zero(why: str) -> None:
            command_writer.write(self._command(state["stamp_ns"], (0.0, 0.0)))
            summary.zero_commands += 1
            LOGGER.debug("zero command written (%s)", why)

        def handle(sample, taken_ns: int) -> bool:
            stamp, pose, speeds = reader_odom.read(sample)
            if state["first"] is None:
                state["first"] = stamp
                LOGGER.info("first odometry on %s (stamp %d ns): t = 0", self.odom_topic, stamp)
            elapsed = stamp - state["first"]
            k = int(math.floor(elapsed / self.sample_ns + 0.5))
            if k < state["k"] or k < 0:
                summary.dropped += 1
                return False
            if k == state["k"]:
                command_writer.write(state["command"])
                summary.repeated += 1
                return False
            if abs(elapsed - k * self.sample_ns) * 4 > self.sample_ns:
                if summary.off_grid == 0:
                    LOGGER.warning("odometry stamp %d ns is off the controller's %g s sample grid; does odometry arrive at --rate?",
                                   stamp, self.sample_time)
                summary.off_grid += 1
            if state["k"] >= 0 and k > state["k"] + 1:
                gap = k - state["k"] - 1
                if summary.skipped_samples == 0:
                    LOGGER.warning("odometry skipped %d sample(s) before t=%.4f s; the controller steps once per message", gap,
                                   k * self.sample_time)
                summary.skipped_samples += gap
                summary.skipped.extend(range(state["k"] + 1, k))
            if self.imu:
                for reading in take_all(imu):
                    state["yaw_rate"] = reading.angular_velocity.z
                if state["yaw_rate"] is not None:
                    speeds = (speeds[0], state["yaw_rate"])
            t = k * self.sample_time
            u = self._limit(self.controller.step(t, pose, speeds), t, summary)
            state["command"] = self._command(stamp, u)
            state["stamp_ns"] = stamp
            command_writer.write(state["command"])
            summary.latencies_ns.append(time.perf_counter_ns() - taken_ns)
            signals.write(convert.signals_message(self.signal_names, list(self.controller.signals.values())))
            state["k"] = k
            summary.steps += 1
            summary.last_time = t
            return k >= last_k

        try:
            deadline = time.monotonic() + self.first_odometry_timeout
            while state["first"] is None:
                if stop.is_set():
                    summary.reason = "stopped"
                    return summary
                if time.monotonic() >= deadline:
                    raise Ros2Error(
                        f"no odometry on {self.odom_topic} (nav_msgs/msg/Odometry) within first_odometry_timeout="
                        f"{self.first_odometry_timeout:g} s on DDS domain {self.domain} ({matched_writers(odom)} writer(s) matched); "
                        "is the robot (or nftsm ros2-sim) running on the same ROS_DOMAIN_ID and network interface?")
                node.wait(deadline - time.monotonic())
                now_s()
                taken = time.perf_counter_ns()
                for sample in take_all(odom):
                    if handle(sample, taken):
                        summary.reason = "duration"
                        return summary
            last_odometry = now_s()
            last_zero = math.nan
            timed_out = False
            while not stop.is_set():
                node.wait(self.command_timeout)
                taken = time.perf_counter_ns()
                samples = take_all(odom)
                now = now_s()
                if samples:
                    last_odometry = now
                    if timed_out:
                        LOGGER.warning("odometry on %s resumed", self.odom_topic)
                        timed_out = False
                    for sample in samples:
                        if handle(sample, taken):
                            summary.reason = "duration"
                            return summary
                elif now - last_odometry > self.command_timeout:
                    if not timed_out:
                        timed_out = True
                        summary.timeouts += 1
                        LOGGER.warning("no odometry on %s for %.3g s (> command_timeout=%g s): zero command written",
                                       self.odom_topic, now - last_odometry, self.command_timeout)
                        write_zero("command timeout")
                        last_zero = now
                    elif now - last_zero >= self.command_timeout:
                        write_zero("command timeout, repeated")
                        last_zero = now
            summary.reason = "stopped"
            return summary
        except BaseException:
            summary.reason = "error"
            raise
        finally:
            try:
                write_zero(f"end of the run ({summary.reason or 'error'})")
                command_writer.wait_for_acks(1_000_000_000)
            except Exception as error:  # noqa: BLE001 - never hide the run's own error
                LOGGER.warning("the final zero command may not have been delivered: %s", error)
