"""A user's own control loop: nftsm's digital controller driving a robot at 1 kHz.

The plant is a MuJoCo model of the TurtleBot3 Burger (``nftsm.simulation.mujoco.build_mjcf``)
when MuJoCo is installed, else nftsm's reduced model (:class:`nftsm.Plant`). Every millisecond
the loop reads the pose and speeds, calls :meth:`nftsm.Controller.step` and applies the wheel
torques it returns until the next sample. It prints the final and the largest late position error.

Run: ``python examples/own_loop.py [--reduced]``
"""

import math
import sys

import numpy as np

import nftsm

SCENARIO = "turtlebot3-sine"
DURATION = 30.0  # s


class MujocoRobot:
    """The MuJoCo robot read and driven in the paper's variables (pose, forward speed, yaw rate)."""

    def __init__(self, scenario, timestep=5e-4):
        import mujoco

        from nftsm.simulation.mujoco import build_mjcf

        self.mujoco = mujoco
        # sliding friction only: torsional/rolling resistance is a yaw torque the paper's model lacks
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(scenario.robot, friction=(1.0, 0.0, 0.0), timestep=timestep))
        self.data = mujoco.MjData(self.model)
        self.R, self.r = scenario.robot.R, scenario.robot.r
        self.substeps = round(scenario.simulation.sample_time / timestep)
        self.heading = 0.0

    def place(self, x, y, theta, v, w):
        """Put the robot at a pose with its speeds, wheels rolling."""
        qpos, qvel = self.data.qpos, self.data.qvel
        qpos[0:3] = (x, y, self.r)
        qpos[3:7] = (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))
        qvel[:] = 0.0
        qvel[0:2] = (v * math.cos(theta), v * math.sin(theta))
        qvel[5] = w
        qvel[self.model.joint("right_wheel").dofadr[0]] = (v + self.R * w) / self.r
        qvel[self.model.joint("left_wheel").dofadr[0]] = (v - self.R * w) / self.r
        self.heading = theta
        self.mujoco.mj_forward(self.model, self.data)

    def measure(self):
        """Pose (unwrapped heading) and speeds, as a robot's odometry would give them."""
        w_, x_, y_, z_ = self.data.qpos[3:7]
        yaw = math.atan2(2 * (w_ * z_ + x_ * y_), 1 - 2 * (y_ * y_ + z_ * z_))
        self.heading += (yaw - self.heading + math.pi) % (2 * math.pi) - math.pi
        c, s = math.cos(self.heading), math.sin(self.heading)
        qvel = self.data.qvel
        v = qvel[0] * c + qvel[1] * s
        w = float(np.array([2 * (x_ * z_ - w_ * y_), 2 * (y_ * z_ + w_ * x_), 1 - 2 * (x_ * x_ + y_ * y_)]) @ qvel[3:6])
        return (float(self.data.qpos[0]), float(self.data.qpos[1]), self.heading), (float(v), w)

    def apply(self, torques):
        """Hold the wheel torques (right, left) for one controller period."""
        self.data.ctrl[:] = torques
        for _ in range(self.substeps):
            self.mujoco.mj_step(self.model, self.data)


def main(use_mujoco: bool) -> float:
    """Run the loop; return the largest position error over the last 10 s (m)."""
    scenario = nftsm.load_scenario(SCENARIO, {"simulation.duration": DURATION})
    controller = nftsm.Controller.from_scenario(scenario)
    plant = nftsm.Plant.from_scenario(scenario)
    state = plant.reset()
    if use_mujoco:
        robot = MujocoRobot(scenario)
        pose, speeds = plant.measure(state)
        robot.place(*pose, *speeds)
    sample_time = scenario.simulation.sample_time
    late = []
    for k in range(round(DURATION / sample_time)):
        t = k * sample_time
        pose, speeds = robot.measure() if use_mujoco else plant.measure(state)
        torques = controller.step(t, pose, speeds)
        error = math.hypot(controller.signals["x_e"], controller.signals["y_e"])
        if t >= DURATION - 10.0:
            late.append(error)
        if use_mujoco:
            robot.apply(torques)
        else:
            state = plant.advance(state, torques, t, sample_time)
    print(f"plant: {'mujoco' if use_mujoco else 'reduced model'}; {k + 1} samples at {1 / sample_time:.0f} Hz")
    print(f"final position error: {error:.3e} m")
    print(f"max position error over the last 10 s: {max(late):.3e} m")
    return max(late)


if __name__ == "__main__":
    try:
        import mujoco  # noqa: F401

        with_mujoco = "--reduced" not in sys.argv
    except ImportError:
        with_mujoco = False
    main(with_mujoco)
