"""nftsm ros2 and nftsm ros2-sim over DDS on loopback: the loop is the sampled simulation, and the safety cases.

Every test keeps Cyclone DDS on the loopback interface (CYCLONEDDS_URI) and uses a DDS domain of
its own. The two participants run as two processes of the command line.
"""

from __future__ import annotations

import logging
import re
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

import nftsm  # noqa: E402
from ros2_loop_support import LOOPBACK, finish, next_domain, offline_loop, read_record, start, wait_for  # noqa: E402

SAMPLED = {"simulation.control": "sampled", "simulation.duration": 1.0}
TOLERANCE = 1e-9
"""simulate against the loop over DDS: the heading passes through a quaternion (a few ulps a sample); all else is exact."""


def overrides_args(overrides: dict) -> list[str]:
    return [item for key, value in overrides.items() for item in ("--set", f"{key}={value}")]


@pytest.fixture
def domain(monkeypatch):
    """A DDS domain of this test, Cyclone DDS on loopback (for participants made in this process too)."""
    monkeypatch.setenv("CYCLONEDDS_URI", LOOPBACK)
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    return next_domain()


def simulated(scenario, every_name_pairs):
    result = nftsm.simulate(scenario)
    every = scenario.simulation.sample_every
    return {name: np.asarray(result[name])[:-1:every] for name in every_name_pairs}


LOOPS = {
    "velocity-twist": ("velocity", ["--cmd-vel", "twist"], {}),
    "velocity-stamped": ("velocity", ["--cmd-vel", "stamped"], {}),
    "effort-disturbed": ("effort", [], {"disturbance.kind": "paper"}),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", LOOPS)
def test_lockstep_loop_over_dds_is_the_sampled_simulation(case, domain, tmp_path):
    """ros2-sim waits for each command: the trace is the loop without DDS bit for bit, and sampled
    simulate (velocity: of the scenario under kinematic_only) to 1e-9."""
    interface, variant, extra = LOOPS[case]
    overrides = {**SAMPLED, **extra}
    scenario = nftsm.load_scenario("paper-sine", overrides)
    n = 1000
    records, inputs = offline_loop(scenario, interface, n)  # also compiles what the processes load from the cache
    reference = scenario.with_overrides({"controller.kind": "kinematic_only"}) if interface == "velocity" else scenario
    expected = simulated(reference, ("x", "y", "theta", "v_c", "w_c", "tau1", "tau2"))

    common = ["paper-sine", "--interface", interface, "--domain", str(domain), *variant, *overrides_args(overrides)]
    controller = start("ros2", *common, cwd=tmp_path)
    sim = start("ros2-sim", *common, "--record", "run.csv", cwd=tmp_path)
    sim_status, sim_out, sim_err = finish(sim)
    status, out, err = finish(controller)
    assert sim_status == 0, sim_out + sim_err
    assert status == 0, out + err
    assert "1000 samples (duration)" in sim_out and "1000 steps (duration)" in out, out
    assert "0 command timeouts, 0 limited, 0 skipped samples" in out

    got_records, got_inputs, answered = read_record(tmp_path / "run.csv")
    assert np.array_equal(answered, np.arange(n))
    assert np.array_equal(got_records, records) and np.array_equal(got_inputs, inputs)  # DDS adds nothing
    for column, name in enumerate(("x", "y", "theta"), start=1):
        assert np.max(np.abs(got_records[:, column] - expected[name])) <= TOLERANCE, name
    applied = ("v_c", "w_c") if interface == "velocity" else ("tau1", "tau2")
    for column, name in enumerate(applied):
        assert np.max(np.abs(got_inputs[:, column] - expected[name])) <= TOLERANCE * max(1.0, np.max(np.abs(expected[name]))), name


@pytest.mark.slow
def test_realtime_loop_is_the_loop_of_its_recorded_schedule(domain, tmp_path):
    """--pacing realtime at 100 Hz: the plant holds the last command received before each sample.
    The recorded schedule (which odometry each applied command answered) replayed without DDS gives
    the same trace bit for bit, and nearly every command arrives within its sample (applied one
    sample late; sample 0 waits for its own command, so samples 0 and 1 hold the answer to 0)."""
    overrides = {**SAMPLED, "simulation.sample_time": 0.01, "simulation.duration": 2.0}
    scenario = nftsm.load_scenario("paper-sine", overrides)
    n = 200
    offline_loop(scenario, "effort", 2)
    common = ["paper-sine", "--interface", "effort", "--domain", str(domain), *overrides_args(overrides)]
    controller = start("ros2", *common, "--command-timeout", "5", cwd=tmp_path)
    sim = start("ros2-sim", *common, "--pacing", "realtime", "--record", "run.csv", cwd=tmp_path)
    sim_status, sim_out, sim_err = finish(sim)
    try:
        controller.wait(10)  # it ends with its 2 s of controller time, at the plant's last sample
    except subprocess.TimeoutExpired:
        controller.send_signal(signal.SIGINT)
    status, out, err = finish(controller)
    assert sim_status == 0 and status == 0, sim_out + sim_err + out + err
    got_records, got_inputs, answered = read_record(tmp_path / "run.csv")
    assert len(answered) == n and list(answered[:2]) == [0, 0] and np.all(answered[2:] <= np.arange(1, n - 1))
    # a loaded machine may keep the controller from reading an odometry message in time: it then
    # steps once for two samples and names the sample it skipped; the replay skips it too
    listed = re.search(r"skipped samples k = ([\d, ]+)", out)
    skipped = {int(k) for k in listed.group(1).split(",")} if listed else set()
    assert len(skipped) == int(re.search(r"(\d+) skipped samples", out).group(1))
    records, inputs = offline_loop(scenario, "effort", n, answered, skipped)
    assert np.array_equal(got_records, records) and np.array_equal(got_inputs, inputs)
    on_time = np.mean(answered[2:] == np.arange(1, n - 1))
    assert on_time > 0.9, f"only {on_time:.0%} of the commands arrived within their sample"


class Robot:
    """The test as a robot: writes /odom, reads the commands (its own DDS participant)."""

    def __init__(self, domain: int, command_type_name: str = "Twist", topic: str = "/cmd_vel"):
        from nftsm.ros2 import messages as m
        from nftsm.ros2 import qos
        from nftsm.ros2.dds import Node

        self.node = Node(domain)
        self.odom = self.node.writer("/odom", m.Odometry, qos.DEFAULT)
        self.commands = self.node.reader(topic, getattr(m, command_type_name), qos.DEFAULT)
        self.received = []

    def matched(self) -> bool:
        from nftsm.ros2.dds import matched_readers, matched_writers

        return matched_readers(self.odom) > 0 and matched_writers(self.commands) > 0

    def send(self, k: int, pose=(-0.2, 0.05, 0.88), speeds=(1.5, -0.8), sample_ns: int = 1_000_000) -> None:
        from nftsm.ros2 import convert

        self.odom.write(convert.odometry_message(k * sample_ns, pose, speeds))

    def collect(self) -> list:
        from nftsm.ros2 import convert
        from nftsm.ros2.dds import take_all

        for sample in take_all(self.commands):
            self.received.append((time.monotonic(), convert.speeds_of(sample)))
        return self.received

    def exchange(self, k: int, seconds: float = 10.0) -> tuple[float, float]:
        """Send odometry of sample k and wait for one more command."""
        before = len(self.collect())
        self.send(k)
        wait_for(lambda: len(self.collect()) > before, seconds, f"the command answering sample {k}")
        return self.received[-1][1]


def run_in_thread(participant, **kwargs):
    box = {}

    def target():
        try:
            box["summary"] = participant.run(**kwargs)
        except BaseException as error:  # noqa: BLE001 - reported by the test
            box["error"] = error

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread, box


@pytest.mark.slow
def test_command_timeout_writes_zero_and_warns_then_resumes(domain, caplog):
    from nftsm.ros2.participant import ControllerParticipant

    caplog.set_level(logging.INFO, logger="nftsm.ros2")
    scenario = nftsm.load_scenario("paper-sine", {**SAMPLED, "simulation.duration": 100.0})
    controller = ControllerParticipant(scenario, domain=domain, command_timeout=0.3)
    robot = Robot(domain)
    stop = threading.Event()
    thread, box = run_in_thread(controller, stop=stop)
    wait_for(robot.matched, 30, "the controller's reader and writer")
    answers = [robot.exchange(k) for k in range(5)]
    assert all(abs(v) > 0.1 for v, _ in answers)  # real commands
    last_odometry = time.monotonic()
    wait_for(lambda: any(u == (0.0, 0.0) for _, u in robot.collect()), 5, "a zero command after the timeout")
    zero_at = next(at for at, u in robot.received if u == (0.0, 0.0))
    assert 0.25 <= zero_at - last_odometry <= 1.0  # 0.3 s after the controller took the last odometry
    assert any("no odometry on /odom" in r.getMessage() and "zero command written" in r.getMessage() and r.levelno == logging.WARNING
               for r in caplog.records)
    time.sleep(0.7)  # the zero is written again every command_timeout while odometry stays away
    assert sum(u == (0.0, 0.0) for _, u in robot.collect()) >= 2
    resumed = robot.exchange(5)
    assert abs(resumed[0]) > 0.1
    assert any("resumed" in r.getMessage() for r in caplog.records)
    stop.set()
    thread.join(10)
    assert "error" not in box, box.get("error")
    summary = box["summary"]
    assert summary.reason == "stopped" and summary.timeouts == 1 and summary.steps == 6
    wait_for(lambda: robot.collect()[-1][1] == (0.0, 0.0), 5, "the final zero command")


def test_velocity_commands_are_limited_and_counted(domain, caplog):
    from nftsm.ros2.participant import ControllerParticipant

    caplog.set_level(logging.WARNING, logger="nftsm.ros2")
    scenario = nftsm.load_scenario("paper-sine", SAMPLED)
    controller = ControllerParticipant(scenario, domain=domain, max_speed=0.25, max_angular_speed=0.5)
    robot = Robot(domain)
    stop = threading.Event()
    thread, box = run_in_thread(controller, stop=stop)
    wait_for(robot.matched, 30, "the controller's reader and writer")
    answers = [robot.exchange(k) for k in range(5)]
    stop.set()
    thread.join(10)
    assert answers == [(0.25, -0.5)] * 5  # v_c about 1.5 m/s and w_c about -0.85 rad/s, limited
    assert box["summary"].limited == 5
    assert any("limited to the robot's |v| <= 0.25 m/s, |w| <= 0.5 rad/s" in r.getMessage() for r in caplog.records)


def test_no_first_odometry_is_a_clear_error(domain):
    from click.testing import CliRunner

    from nftsm.cli.main import main

    started = time.monotonic()
    result = CliRunner().invoke(main, ["ros2", "paper-sine", "--domain", str(domain), "--first-odom-timeout", "0.5"])
    assert result.exit_code == 2
    assert (f"Error: no odometry on /odom (nav_msgs/msg/Odometry) within first_odometry_timeout=0.5 s on DDS domain {domain} "
            "(0 writer(s) matched)") in result.output
    assert time.monotonic() - started < 60


def test_sim_without_controller_and_controller_gone_are_clear_errors(domain):
    from nftsm.ros2.dds import Ros2Error
    from nftsm.ros2.sim import SimParticipant

    scenario = nftsm.load_scenario("paper-sine", SAMPLED)
    sim = SimParticipant(scenario, domain=domain)
    with pytest.raises(Ros2Error, match=r"no controller within start_timeout=0.3 s on DDS domain \d+: /odom has 0 reader\(s\)"):
        sim.run(start_timeout=0.3)

    from nftsm.ros2 import messages as m
    from nftsm.ros2 import qos
    from nftsm.ros2.dds import Node, take_all

    fake = Node(domain)  # a controller that answers two samples, then stops answering
    odom = fake.reader("/odom", m.Odometry, qos.SENSOR_DATA)
    cmd = fake.writer("/cmd_vel", m.Twist, qos.DEFAULT)
    answered = []

    def answer():
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not answered:
            for sample in take_all(odom):
                if sample.header.stamp.nanosec > 1_000_000:  # samples 0 (and its repeats) and 1 only
                    answered.append(sample.header.stamp.nanosec)
                    break
                cmd.write(m.Twist())
            time.sleep(0.002)

    answering = threading.Thread(target=answer, daemon=True)
    answering.start()
    with pytest.raises(Ros2Error, match=r"no command on /cmd_vel \(Twist\) within command_wait=0.5 s for the odometry of t=0.002 s \(sample 2\)"):
        sim.run(command_wait=0.5, start_timeout=20)
    answering.join(5)


@pytest.mark.slow
@pytest.mark.parametrize("number", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_controller_with_a_zero_command(number, domain, tmp_path):
    scenario = nftsm.load_scenario("paper-sine", SAMPLED)
    nftsm.Controller(scenario).step(0.0, (0, 0, 0), (0, 0))  # compiled before the process starts
    controller = start("ros2", "paper-sine", "--domain", str(domain), "--duration", "100", "--command-timeout", "30",
                       *overrides_args(SAMPLED), cwd=tmp_path)
    robot = Robot(domain)
    try:
        wait_for(robot.matched, 60, "the controller process's reader and writer")
        answers = [robot.exchange(k) for k in range(5)]
        assert all(abs(v) > 0.1 for v, _ in answers)
        controller.send_signal(number)
        status, out, err = finish(controller, 30)
    finally:
        if controller.poll() is None:
            controller.kill()
    assert status == 0, out + err
    assert "5 steps (stopped)" in out
    wait_for(lambda: robot.collect()[-1][1] == (0.0, 0.0), 5, "the zero command written on the signal")
    assert len(robot.received) == 6


def test_user_errors_name_the_option_the_value_and_what_is_allowed():
    from click.testing import CliRunner

    from nftsm.cli.main import main

    runner = CliRunner()
    cases = [
        (["ros2", "paper-sine", "--rate", "0"], "--rate must be a finite number of Hz > 0; got --rate 0.0"),
        (["ros2", "paper-sine", "--rate", "300"], "--rate 300 Hz (simulation.sample_time = 0.00333333 s):"),
        (["ros2", "paper-sine", "--interface", "torque"], "'torque' is not one of 'velocity', 'effort'"),
        (["ros2", "paper-sine", "--command-timeout", "-1"], "--command-timeout must be a finite number > 0; got --command-timeout -1.0"),
        (["ros2", "paper-sine", "--effort-topic", "commands"], "--effort-topic must be an absolute ROS 2 topic name such as /odom; got --effort-topic 'commands'"),
        (["ros2-sim", "paper-sine", "--domain", "300"], "300 is not in the range 0<=x<=232"),
        (["ros2-sim", "paper-sine", "--interface", "effort", "--set", "robot.plant=mujoco", "--set", "simulation.control=sampled"], "robot.plant must be 'reduced' or 'full'"),
    ]
    for args, message in cases:
        result = runner.invoke(main, args)
        assert result.exit_code == 2, (args, result.output)
        assert message in " ".join(result.output.split()), (args, result.output)


def test_ros_domain_id_is_the_default_domain(monkeypatch):
    from nftsm.ros2.dds import Ros2Error, default_domain

    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert default_domain() == 42
    monkeypatch.setenv("ROS_DOMAIN_ID", "lots")
    with pytest.raises(Ros2Error, match="ROS_DOMAIN_ID must be an integer 0-232; got ROS_DOMAIN_ID='lots'"):
        default_domain()
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert default_domain() == 0


def test_without_the_extra_the_commands_name_it(monkeypatch):
    import sys

    from click.testing import CliRunner

    import nftsm.ros2
    from nftsm.cli.main import main

    for name in [n for n in sys.modules if n == "cyclonedds" or n.startswith(("cyclonedds.", "nftsm.ros2."))]:
        monkeypatch.delitem(sys.modules, name)
        if name.startswith("nftsm.ros2."):
            monkeypatch.delattr(nftsm.ros2, name.rsplit(".", 1)[1], raising=False)
    monkeypatch.setitem(sys.modules, "cyclonedds", None)  # import cyclonedds raises ImportError
    for command in ("ros2", "ros2-sim"):
        result = CliRunner().invoke(main, [command, "paper-sine"])
        assert result.exit_code == 2
        assert 'pip install "nftsm[ros2]"' in result.output
