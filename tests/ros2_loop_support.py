"""What the ROS 2 loop tests share: loopback DDS, a domain per test, the CLI as a process, the offline loop.

Not a test module (no ``test_`` prefix); the ROS 2 test modules import it.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import time

import numpy as np

import nftsm

LOOPBACK = '<CycloneDDS><Domain><General><Interfaces><NetworkInterface name="lo"/></Interfaces></General></Domain></CycloneDDS>'
"""Cyclone DDS on the loopback interface only: no test traffic leaves the machine."""

_COUNT = itertools.count()


def next_domain() -> int:
    """A DDS domain id of this process and test (1-200), so that parallel test workers do not see each other."""
    return 1 + (os.getpid() * 7 + next(_COUNT)) % 200


def environment() -> dict:
    """The environment of a participant process: loopback only, this package importable."""
    env = dict(os.environ, CYCLONEDDS_URI=LOOPBACK)
    env.pop("ROS_DOMAIN_ID", None)
    return env


def start(*args: str, cwd=None) -> subprocess.Popen:
    """``nftsm ARGS`` as a process (stdout and stderr piped)."""
    return subprocess.Popen([sys.executable, "-m", "nftsm.cli.main", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=environment(), cwd=cwd)


def finish(process: subprocess.Popen, timeout: float = 120.0) -> tuple[int, str, str]:
    """Wait for ``process`` (killed after ``timeout`` s); its exit status, stdout and stderr."""
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
        raise AssertionError(f"process did not end within {timeout} s:\n{out}\n{err}") from None
    return process.returncode, out, err


def wait_for(condition, seconds: float, what: str) -> None:
    """Poll ``condition()`` until true, at most ``seconds``; AssertionError naming ``what`` otherwise."""
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {seconds} s waiting for {what}")
        time.sleep(0.01)


def offline_loop(scenario, interface: str, n: int, answered=None, skipped=()):
    """The loop of ``nftsm ros2`` + ``nftsm ros2-sim`` without DDS: the same messages, serialised and decoded.

    Each sample's odometry goes through CDR bytes and :class:`~nftsm.ros2.convert.OdometryReader`,
    each command through CDR bytes; ``answered[k]`` (default ``k``, lockstep) is the sample
    whose command the plant holds over sample ``k`` (-1: zero); the controller takes no step at
    the samples ``skipped`` (whose odometry it never read, as ``nftsm ros2`` reports them). Returns ``records`` ``(n, 6)``
    and ``inputs`` ``(n, 2)`` as :class:`~nftsm.ros2.sim.SimRun` has them.
    """
    from nftsm.ros2 import convert
    from nftsm.ros2 import messages as m
    from nftsm.ros2.participant import reference_path
    from nftsm.ros2.sim import plant_scenario

    controller = nftsm.Controller(scenario, output="velocity" if interface == "velocity" else "torque")
    plant = nftsm.Plant(plant_scenario(scenario, interface))
    reader = convert.OdometryReader(heading_hint=float(reference_path(scenario, scenario.simulation.sample_time * n)[3][0]))
    sample_time = scenario.simulation.sample_time
    sample_ns = int(np.rint(sample_time * 1e9))
    answered = np.arange(n) if answered is None else answered
    records, inputs, commands = np.zeros((n, 6)), np.zeros((n, 2)), {}
    state = plant.reset()
    for k in range(n):
        t = k * sample_time
        pose, speeds = plant.measure(state)
        if interface == "velocity" and k > 0:
            speeds = tuple(inputs[k - 1])
        records[k] = (t, *pose, *speeds)
        if k in skipped:
            inputs[k] = commands[answered[k]] if answered[k] >= 0 else (0.0, 0.0)
            state = plant.advance(state, inputs[k], t, sample_time)
            continue
        wire = m.Odometry.deserialize(convert.odometry_message(k * sample_ns, pose, speeds).serialize())
        _, measured_pose, measured_speeds = reader.read(wire)
        u = controller.step(t, measured_pose, measured_speeds)
        if interface == "velocity":
            commands[k] = convert.speeds_of(m.Twist.deserialize(convert.twist_command(*u).serialize()))
        else:
            commands[k] = convert.torques_of(m.Float64MultiArray.deserialize(convert.effort_command(*u).serialize()))
        inputs[k] = commands[answered[k]] if answered[k] >= 0 else (0.0, 0.0)
        state = plant.advance(state, inputs[k], t, sample_time)
    return records, inputs


def read_record(path):
    """The CSV of ``nftsm ros2-sim --record``: ``records`` ``(n, 6)``, ``inputs`` ``(n, 2)``, ``answered`` ``(n,)``."""
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return table[:, :6], table[:, 6:8], table[:, 8].astype(int)
