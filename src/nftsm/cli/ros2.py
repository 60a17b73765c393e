"""Command-line commands ``nftsm ros2`` (the controller) and ``nftsm ros2-sim`` (the plant) over DDS.

Add them to the ``main`` group of :mod:`nftsm.cli.main` with ``main.add_command``. ``cyclonedds``
is imported inside the commands, so ``nftsm --help`` stays fast and works without the extra;
without it the commands end with the message naming ``pip install "nftsm[ros2]"``. Both stop
on SIGINT or SIGTERM (the controller after writing a zero command).
"""

from __future__ import annotations

import contextlib
import logging
import signal
import sys
import threading
from pathlib import Path

import click

from nftsm.cli.boundary import UserError, run_user_code

INTERFACE = click.Choice(["velocity", "effort"])
CMD_VEL = click.Choice(["twist", "stamped"])
WHEEL_ORDER = click.Choice(["left,right", "right,left"])


def _shared(command):
    """The options both commands take: scenario, interface, message variant, domain, rate."""
    options = [
        click.argument("scenario"),
        click.option("--interface", type=INTERFACE, default="velocity", show_default=True,
                     help="velocity: /cmd_vel body speeds (a base with its own speed loop); effort: wheel torques for a ros2_control "
                          "effort forward-command controller."),
        click.option("--cmd-vel", "cmd_vel", type=CMD_VEL, default="twist", show_default=True,
                     help="/cmd_vel as geometry_msgs/msg/Twist (Humble) or TwistStamped (Jazzy's Nav2, Gazebo bridge, ros2_control)."),
        click.option("--domain", type=click.IntRange(0, 232), default=None, help="DDS domain id  [default: $ROS_DOMAIN_ID, else 0]"),
        click.option("--rate", type=float, default=None, metavar="HZ",
                     help="Control rate: sets simulation.sample_time = 1/HZ  [default: the scenario's]"),
        click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a scenario field by dotted key; repeatable."),
        click.option("--effort-topic", default="/effort_controller/commands", show_default=True, help="Topic of the effort command."),
        click.option("--wheel-order", type=WHEEL_ORDER, default="left,right", show_default=True,
                     help="Order of the two torques in the effort command (the forward-command controller's joints)."),
        click.option("--duration", type=float, default=None, help="Seconds to run  [default: simulation.duration]"),
    ]
    for option in reversed(options):
        command = option(command)
    return command


def _scenario(scenario: str, overrides: tuple[str, ...], rate: float | None):
    from nftsm.errors import NftsmError
    from nftsm.scenario.schema import load_scenario

    resolved = run_user_code(load_scenario, scenario, list(overrides))
    if rate is None:
        return resolved
    if not (0 < rate < float("inf")):
        raise UserError(f"--rate must be a finite number of Hz > 0; got --rate {rate}")
    try:
        return resolved.with_overrides({"simulation.sample_time": 1.0 / rate})
    except NftsmError as error:
        raise UserError(f"--rate {rate:g} Hz (simulation.sample_time = {1.0 / rate:g} s): {error}") from None


def _domain(domain: int | None) -> int:
    from nftsm.ros2.dds import default_domain

    return run_user_code(default_domain) if domain is None else domain


def _positive(option: str, value: float | None) -> None:
    if value is not None and not (0 < value < float("inf")):
        raise UserError(f"{option} must be a finite number > 0; got {option} {value}")


def _logging() -> None:
    logger = logging.getLogger("nftsm.ros2")
    if not any(getattr(h, "_nftsm", False) for h in logger.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("[%(levelname)s] [%(created).3f] [%(name)s]: %(message)s"))
        handler._nftsm = True
        logger.addHandler(handler)
    logger.setLevel(logging.INFO)


@contextlib.contextmanager
def _stop_on_signals():
    """A ``threading.Event`` set by SIGINT and SIGTERM while the block runs (main thread only)."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def handler(number, frame):
        stop.set()

    for number in previous:
        signal.signal(number, handler)
    try:
        yield stop
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


def _import(module: str):
    import importlib

    with _extra_needed():
        return importlib.import_module(module)


@contextlib.contextmanager
def _extra_needed():
    """An ImportError of cyclonedds in the block becomes the UserError naming the extra."""
    from nftsm.ros2 import MISSING_EXTRA_MESSAGE

    try:
        yield
    except ImportError as error:
        if "cyclonedds" in str(error) or "nftsm[ros2]" in str(error):
            raise UserError(MISSING_EXTRA_MESSAGE) from None
        raise


@click.command("ros2")
@_shared
@click.option("--use-sim-time", is_flag=True, help="Read /clock and measure the command timeout on it (ROS's use_sim_time).")
@click.option("--imu", is_flag=True, help="Take the yaw rate from /imu (angular_velocity.z) instead of the odometry's twist.")
@click.option("--odom-topic", default="/odom", show_default=True, help="Topic of the odometry (nav_msgs/msg/Odometry).")
@click.option("--command-timeout", type=float, default=0.5, show_default=True,
              help="Seconds without odometry before a zero command and a warning.")
@click.option("--first-odom-timeout", type=float, default=10.0, show_default=True, help="Seconds to wait for the first odometry message.")
@click.option("--max-speed", type=float, default=None, help="Limit |v_c| (m/s), velocity interface  [default: the robot preset's]")
@click.option("--max-angular-speed", type=float, default=None, help="Limit |w_c| (rad/s), velocity interface  [default: the robot preset's]")
def ros2(scenario, interface, cmd_vel, domain, rate, overrides, effort_topic, wheel_order, duration, use_sim_time, imu, odom_topic,
         command_timeout, first_odom_timeout, max_speed, max_angular_speed):
    """Run SCENARIO's controller as a ROS 2 participant: /odom in, a command out for every odometry message.

    The first odometry message starts the reference (t = 0). Writes a zero command when
    odometry stops for longer than --command-timeout, at the end and on SIGINT/SIGTERM. See
    docs/ros2.md for the topics, QoS and a TurtleBot3.
    """
    for option, value in (("--command-timeout", command_timeout), ("--first-odom-timeout", first_odom_timeout), ("--duration", duration),
                          ("--max-speed", max_speed), ("--max-angular-speed", max_angular_speed)):
        _positive(option, value)
    for option, topic in (("--effort-topic", effort_topic), ("--odom-topic", odom_topic)):
        if not topic.startswith("/") or len(topic) < 2:
            raise UserError(f"{option} must be an absolute ROS 2 topic name such as /odom; got {option} {topic!r}")
    resolved = _scenario(scenario, overrides, rate)
    participant = _import("nftsm.ros2.participant")
    _logging()
    controller = run_user_code(
        participant.ControllerParticipant, resolved, interface=interface, cmd_vel=cmd_vel, domain=_domain(domain),
        use_sim_time=use_sim_time, imu=imu, command_timeout=command_timeout, first_odometry_timeout=first_odom_timeout,
        effort_topic=effort_topic, wheel_order=wheel_order, max_speed=max_speed, max_angular_speed=max_angular_speed, odom_topic=odom_topic)
    command = effort_topic if interface == "effort" else f"/cmd_vel ({cmd_vel})"
    click.echo(f"nftsm ros2: {resolved.name}, {interface} on {command}, {1.0 / controller.sample_time:g} Hz, "
               f"DDS domain {controller.domain}; waiting for {odom_topic}", err=True)
    with _stop_on_signals() as stop, _extra_needed():
        summary = run_user_code(controller.run, duration=duration, stop=stop)
    latency = summary.latency()
    click.echo(f"nftsm ros2: {summary.steps} steps ({summary.reason}), t = {summary.last_time:.6g} s; {summary.timeouts} command timeouts, "
               f"{summary.limited} limited, {summary.skipped_samples} skipped samples, {summary.repeated} repeated; "
               f"odometry to command median {latency['median_us']:.0f} us, p99 {latency['p99_us']:.0f} us")
    if summary.skipped:
        click.echo("nftsm ros2: skipped samples k = " + ", ".join(map(str, summary.skipped)))


@click.command("ros2-sim")
@_shared
@click.option("--pacing", type=click.Choice(["lockstep", "realtime"]), default="lockstep", show_default=True,
              help="lockstep: each sample waits for its command; realtime: a sample every sample_time of wall time, the last command held.")
@click.option("--command-wait", type=float, default=5.0, show_default=True, help="Lockstep: seconds to wait for each command.")
@click.option("--start-timeout", type=float, default=60.0, show_default=True, help="Seconds to wait for a controller to be matched.")
@click.option("--record", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the run as CSV: t, x, y, theta, v, w, u1, u2, answered.")
def ros2_sim(scenario, interface, cmd_vel, domain, rate, overrides, effort_topic, wheel_order, duration, pacing, command_wait,
             start_timeout, record):
    """Run SCENARIO's plant as a ROS 2 participant: /clock, /odom, /joint_states and /imu out, the commands in.

    A robot on one machine, for nftsm ros2 or a ROS 2 stack of your own; velocity mode moves the
    robot at exactly the commanded speeds (docs/ros2.md).
    """
    for option, value in (("--command-wait", command_wait), ("--start-timeout", start_timeout), ("--duration", duration)):
        _positive(option, value)
    if not effort_topic.startswith("/") or len(effort_topic) < 2:
        raise UserError(f"--effort-topic must be an absolute ROS 2 topic name; got --effort-topic {effort_topic!r}")
    resolved = _scenario(scenario, overrides, rate)
    sim = _import("nftsm.ros2.sim")
    _logging()
    participant = run_user_code(sim.SimParticipant, resolved, interface=interface, cmd_vel=cmd_vel, domain=_domain(domain),
                                effort_topic=effort_topic, wheel_order=wheel_order)
    click.echo(f"nftsm ros2-sim: {resolved.name}, {interface}, {pacing}, {1.0 / participant.sample_time:g} Hz, "
               f"DDS domain {participant.domain}; waiting for a controller", err=True)
    with _stop_on_signals() as stop, _extra_needed():
        run = run_user_code(participant.run, duration=duration, pacing=pacing, command_wait=command_wait, start_timeout=start_timeout, stop=stop)
    if record is not None:
        run.save(record)
    latency = run.latency()
    final = run.records[-1] if len(run.records) else [float("nan")] * 6
    click.echo(f"nftsm ros2-sim: {len(run.records)} samples ({run.reason}); final x {final[1]:.6g} m, y {final[2]:.6g} m, "
               f"theta {final[3]:.6g} rad; odometry to command median {latency['median_us']:.0f} us, p99 {latency['p99_us']:.0f} us"
               + (f"; wrote {record}" if record is not None else ""))
