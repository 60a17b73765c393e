"""Runs of the robot as a real one: behind its sensors, behind its motors' velocity loop, in the sampled loop.

A scenario whose ``sensor.kind`` names sensor kinds (not ``"ideal"``), whose
``actuator.interface`` is ``"velocity"``, or whose kinematic tracker plans in Python at its own
rate (``kinematic.kind = "nmpc"``; :class:`nftsm.control.tracking.Planning`) runs here
(:attr:`Scenario.in_python_loop <nftsm.scenario.schema.Scenario.in_python_loop>`). :class:`SensedPlant` steps the plant one
``simulation.dt`` at a time, lets every sensor follow the true state (the encoders integrate the
distance driven) and reads the raw measurement at each control sample; the
:class:`~nftsm.Controller` turns it into a pose and speeds
(:class:`nftsm.sensing.estimation.Estimation`, with the ``[observer]``) and runs its law on
them. :class:`VelocityServoPlant` is a robot that takes ``(v_c, w_c)``: each wheel's motor tracks
its share with a PI loop on the wheel speed, which makes the torques of the dynamics.
:class:`nftsm.simulation.loop.SampledLoop` closes the loop. The Result records the true signals
at each sample (the errors are the true tracking errors; under the velocity interface ``tau1,
tau2`` are the motors' torques at the sample) and, in its provenance, how far the estimate was
from the truth.

When the robot takes torques and every sensor kind has a compiled form (the shipped ones do),
the loop runs in compiled code (:mod:`nftsm.kernel.sensed_loop`, :func:`compiled_loop_runs`),
stopping only where a tracker plans in Python: the same functions in the same order, so the
Result is the same bit for bit as through :class:`~nftsm.simulation.loop.SampledLoop`, which
runs the others (a velocity-driven robot, a sensor kind registered without a compiled form).
"""

from __future__ import annotations

import time

import numpy as np

from nftsm.kernel import layout as L
from nftsm.kernel import sensed_loop as K
from nftsm.kernel.lowering import state_names
from nftsm.result import package_versions, result_from_trace
from nftsm.scenario.schema import Scenario, load_scenario
from nftsm.sensing.estimation import S_THETA, S_V, S_W, S_X
from nftsm.sensing.sensors import B_DRAWS, B_EVERY, B_STATE, SENSORS, RobotGeometry, SensorSuite, kind_generator
from nftsm.simulation.component import Controller, Plant, plant_diverged
from nftsm.simulation.loop import SampledLoop, check_bounded


def sensor_suite(scenario: Scenario) -> SensorSuite:
    """The scenario's sensors on the true robot, seeded with ``sensor.seed``."""
    return SensorSuite(scenario.sensor.kinds, scenario.sensor.settings_of, RobotGeometry(scenario.robot.r, scenario.robot.R),
                       scenario.simulation.sample_time, scenario.sensor.seed)


class SensedPlant:
    """A plant behind the scenario's sensors: its measurement is the raw one, ``(raw,)``.

    Parameters
    ----------
    plant : nftsm.Plant
        The plant.
    suite : nftsm.sensing.sensors.SensorSuite
        The sensors.
    sample_time : float
        The control period (s), a whole number of the plant's ``dt``.
    """

    def __init__(self, plant, suite: SensorSuite, sample_time: float):
        self.plant = plant
        self.suite = suite
        self.sample_time = sample_time
        self.dt = plant.dt
        self.k = 0
        self._read_at = -1
        self._raw = None

    @classmethod
    def from_scenario(cls, scenario: Scenario):
        """The scenario's :class:`~nftsm.Plant` behind its sensors."""
        return cls(Plant(scenario), sensor_suite(scenario), scenario.simulation.sample_time)

    def truth(self, state) -> np.ndarray:
        """The true ``(x, y, theta, v, w)`` of a plant state."""
        pose, speeds = self.plant.measure(state)
        return np.concatenate((pose, speeds))

    def reset(self) -> np.ndarray:
        """The initial plant state, every sensor reset on it, at sample 0."""
        state = self.plant.reset()
        self.suite.reset(self.truth(state))
        self.k = 0
        self._read_at = -1
        return state

    def advance(self, state, u, t: float, dt: float) -> np.ndarray:
        """The plant from ``t`` to ``t + dt`` with ``u`` held, one ``simulation.dt`` at a time, the sensors following."""
        steps = round(dt / self.dt)
        for i in range(steps):
            start = t + i * self.dt if i else t
            state = self.plant.advance(state, u, start, self.dt)
            self.suite.step(start + self.dt, self.dt, self.truth(state))
        self.k = round((t + dt) / self.sample_time)
        return state

    def measure(self, state) -> tuple[np.ndarray]:
        """``(raw,)``: the raw measurement at the current sample (read once per sample)."""
        if self._read_at != self.k:
            self._raw = self.suite.read(self.k, self.k * self.sample_time, self.truth(state))
            self._read_at = self.k
        return (self._raw.copy(),)


class VelocityServoPlant:
    r"""A plant that takes body velocity commands ``(v_c, w_c)``: each wheel's motor runs a PI velocity loop.

    The commanded wheel speeds are :math:`\dot\varphi_{c,1,2} = (v_c \pm R\,\omega_c)/r`; each motor
    applies :math:`\tau_i = k_p e_i + k_i \int e_i\,dt`, :math:`e_i = \dot\varphi_{c,i} -
    \dot\varphi_i`, limited to ``actuator.torque_limit`` (the integral held while the torque is
    limited), updated at every ``simulation.dt`` with the torque held over the step. The gain is
    the wheel's own inertia over the loop's time constant,
    :math:`k_p = r^2 (m/4 + I/(4R^2)) / T_s` (the diagonal of the robot's inertia in wheel
    coordinates), and :math:`k_i = k_p / T_i`. Proportional alone, the forward speed's error then
    decays at the rate :math:`(1 + I/(mR^2))/(2T_s)` and the yaw rate's at
    :math:`(1 + mR^2/I)/(2T_s)`: both :math:`1/T_s` when :math:`I = mR^2`, otherwise one faster
    and one slower (the motors see the robot through the coupling of the two wheels).

    Parameters
    ----------
    plant : nftsm.Plant
        The torque-driven plant.
    scenario : Scenario
        Its ``robot`` and ``actuator`` settings.
    """

    def __init__(self, plant, scenario: Scenario):
        robot, actuator = scenario.robot, scenario.actuator
        self.plant = plant
        self.dt = plant.dt
        self.R, self.r = robot.R, robot.r
        self.gain = robot.r**2 * (robot.m / 4.0 + robot.I / (4.0 * robot.R**2)) / actuator.servo_time_constant
        self.integral_gain = self.gain / actuator.servo_integral_time
        self.limit = actuator.torque_limit
        self.torques = np.zeros(2)

    def measure(self, state):
        return self.plant.measure(state)

    def reset(self) -> np.ndarray:
        self.integrals = np.zeros(2)
        self.torques = np.zeros(2)
        self.first_torques = []  # the torque of the first step after each sample
        return self.plant.reset()

    def advance(self, state, u, t: float, dt: float) -> np.ndarray:
        """The plant from ``t`` to ``t + dt`` under the velocity command ``u = (v_c, w_c)``, the motors' loop at every ``simulation.dt``."""
        v_c, w_c = (float(value) for value in u)
        command = np.array(((v_c + self.R * w_c) / self.r, (v_c - self.R * w_c) / self.r))
        for i in range(round(dt / self.dt)):
            start = t + i * self.dt if i else t
            _, (v, w) = self.plant.measure(state)
            error = command - np.array(((v + self.R * w) / self.r, (v - self.R * w) / self.r))
            torques = self.gain * error + self.integral_gain * self.integrals
            limited = np.clip(torques, -self.limit, self.limit)
            self.integrals += np.where(limited == torques, error * self.dt, 0.0)
            self.torques = limited
            if i == 0:
                self.first_torques.append(limited.copy())
            state = self.plant.advance(state, limited, start, self.dt)
        return state


class MeasuredController:
    """A :class:`~nftsm.Controller` of a sensed scenario in the loop: ``sample(t, raw)`` and ``update()``."""

    def __init__(self, controller):
        self.controller = controller

    def sample(self, t: float, raw) -> np.ndarray:
        return self.controller.sample_measured(t, raw)

    def update(self) -> None:
        self.controller.update()


def compiled_loop_runs(scenario: Scenario) -> bool:
    """Whether :func:`simulate_sensed` runs ``scenario`` in compiled code: a torque-driven robot whose
    sensor kinds all have a compiled form (:class:`nftsm.sensing.sensors.CompiledSensor`)."""
    if scenario.actuator.interface == "velocity" or scenario.sensor.enabled:
        return False
    return not scenario.sensor.sensed or all(SENSORS.get(name).compiled is not None for name in scenario.sensor.kinds)


class CompiledLoop:
    """A run of :func:`simulate_sensed` in compiled code (:mod:`nftsm.kernel.sensed_loop`), on the
    arrays of its :class:`~nftsm.Controller` (whose planner plans between the compiled stretches) and
    :class:`~nftsm.Plant`, the sensors' blocks and states, and their noise drawn before the run.

    Parameters
    ----------
    scenario : Scenario
        A scenario for which :func:`compiled_loop_runs` holds.
    controller : nftsm.Controller
        Its controller, torque output.
    plant : nftsm.Plant
        Its plant.
    """

    def __init__(self, scenario: Scenario, controller: Controller, plant: Plant):
        self.scenario = scenario
        self.controller = controller
        self.plant = plant
        sim = scenario.simulation
        self.sample_time = sim.sample_time
        self.steps_per_sample = round(sim.sample_time / sim.dt)
        kinds = scenario.sensor.kinds if scenario.sensor.sensed else ()
        geometry = RobotGeometry(scenario.robot.r, scenario.robot.R)
        forms = [SENSORS.get(name).compiled for name in kinds]
        blocks = [np.array(form.lower(scenario.sensor.settings_of(name), geometry, sim.sample_time), dtype=np.float64)
                  for name, form in zip(kinds, forms, strict=True)]
        self._callbacks = [form.callbacks(name) for name, form in zip(kinds, forms, strict=True)]  # kept alive: called by address
        self.sensors = np.array([[c.address for c in made] for made in self._callbacks], dtype=np.int64).reshape(-1, 3)
        self.blocks = np.concatenate(blocks) if blocks else np.zeros(0)
        self.states = np.zeros(int(sum(block[B_STATE] for block in blocks)))
        self.spans = np.zeros((len(blocks), 5), dtype=np.int64)
        block_at = state_at = 0
        for i, block in enumerate(blocks):
            self.spans[i, :4] = block_at, block_at + block.size, state_at, state_at + int(block[B_STATE])
            block_at, state_at = block_at + block.size, state_at + int(block[B_STATE])
        self.kinds = kinds
        self.raw = np.full(7, np.nan)
        self.truth = np.zeros(5)
        self.info = np.zeros(K.INFO_LENGTH)
        estimation = controller.estimation
        self.estimation = estimation.addresses if estimation is not None else np.zeros(2, dtype=np.int64)
        self.estimation_block = estimation.block if estimation is not None else np.zeros(1)
        self.estimation_state = estimation.state if estimation is not None else np.zeros(1)

    def _noise(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Each kind's draws for its readings at samples ``0 .. n_samples``, from its generator, and the cursors."""
        streams = []
        for i, name in enumerate(self.kinds):
            block = self.blocks[self.spans[i, 0]:self.spans[i, 1]]
            readings = n_samples // int(block[B_EVERY]) + 1
            rng = kind_generator(self.scenario.sensor.seed, name)
            streams.append(rng.standard_normal(readings * int(block[B_DRAWS])))
        starts = np.cumsum([0] + [stream.size for stream in streams])[:-1]
        self.spans[:, 4] = starts
        return (np.concatenate(streams) if streams else np.zeros(0)), self.spans[:, 4].copy()

    def run(self, n_samples: int, trace, weights, errors, commands) -> None:
        """Samples ``0 .. n_samples`` into the rows of ``trace``, ``weights``, ``errors`` and ``commands``.

        Raises
        ------
        nftsm.errors.SimulationDiverged
            As the Python loop: a state NaN/Inf or beyond the bound at a sample (plant and
            controller) or after a plant step (the plant).
        nftsm.errors.SingularControl
            The law met its singularity.
        ScenarioError
            The estimation refused a reading.
        """
        controller, plant = self.controller, self.plant
        controller.reset()
        noise, cursors = self._noise(n_samples)
        state = plant.reset()
        held, integrated = controller.arrays(), plant.arrays()
        span = held.state
        arrays = (self.sensors, self.spans, self.blocks, self.states, noise, cursors, self.estimation, self.estimation_block,
                  self.estimation_state, state, integrated.params)
        status = K.loop_start(*arrays, held.work, span.start, span.stop, self.truth, self.raw, self.info)
        every = held.plan_every or n_samples + 1
        k = 0
        while status == K.STATUS_OK:
            if held.plan_every:
                pose, speeds = self._measured()
                controller.plan(k * self.sample_time, pose, speeds)
            stop = min(k + every, n_samples + 1)
            status = K.run_samples(k, stop, n_samples, self.sample_time, self.steps_per_sample, held.addresses, *arrays,
                                   integrated.stages, integrated.scratch, held.params, held.work, held.queue, held.output,
                                   span.start, span.stop, held.record_rate, held.record, self.truth, self.raw, trace, weights,
                                   errors, commands, self.info)
            if stop > n_samples:
                break
            k = stop
        self._raise_for(status, state)

    def _measured(self) -> tuple[np.ndarray, np.ndarray]:
        """The pose and speeds the controller reads at the current sample: the estimate, or the truth."""
        if self.kinds:
            return self.estimation_state[S_X:S_THETA + 1], self.estimation_state[S_V:S_W + 1]
        return self.truth[:3], self.truth[3:]

    def _raise_for(self, status: int, state: np.ndarray) -> None:
        """The error of the Python loop for a stop of the compiled loop with ``status``."""
        if status == K.STATUS_OK:
            return
        scenario, controller = self.scenario, self.controller
        bound = scenario.simulation.state_bound
        if status == K.STATUS_PLANT_DIVERGED:
            raise plant_diverged(state, float(self.info[K.I_TIME]), bound, self.plant.state_names)
        t = int(self.info[K.I_SAMPLE]) * self.sample_time
        if status == K.STATUS_SINGULAR:
            raise controller.singularity(t)
        if status == K.STATUS_ESTIMATION:
            raise controller.estimation.refusal(int(self.info[K.I_DETAIL]), t, self.raw)
        check_bounded(t, np.concatenate([state, controller.state]), bound, state_names(scenario))


def simulate_sensed(scenario: Scenario | str, overrides=None):
    """Simulate a sensed scenario (``sensor.kind`` other than ``"ideal"``), one of a velocity-driven
    robot (``actuator.interface = "velocity"``) or one whose tracker plans in Python through the sampled loop.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario, or a shipped name / TOML path.
    overrides : dict or list of str, optional
        Dotted-key scenario overrides applied first.

    Returns
    -------
    Result
        One row per control sample, ``t = k * sample_time`` for ``k = 0 .. duration/sample_time``:
        the true signals of :data:`nftsm.kernel.layout.SIGNALS` (under the velocity interface
        ``tau1, tau2`` are the motors' torques at the sample, ``tau1_cmd, tau2_cmd`` the commanded
        wheel speeds in rad/s), the RBF weights, and in the provenance of a sensed run
        ``"estimation"``: the RMS over the run of the estimate's errors (``pose_rms`` of x, y,
        theta; ``speed_rms`` of v, w); under a planned tracker ``"planner"``: its kind and its
        solver's wall times (s) per plan, ``calls, median, p99, max`` and ``failures``.

    Raises
    ------
    nftsm.errors.SimulationDiverged
        A NaN/Inf or out-of-bound plant or controller state, with the time and the state.
    nftsm.errors.SingularControl
        The law met its singularity.
    """
    if not isinstance(scenario, Scenario) or overrides:
        scenario = load_scenario(scenario, overrides)
    sim = scenario.simulation
    sample_time = sim.sample_time
    n_samples = round(sim.duration / sample_time)
    velocity = scenario.actuator.interface == "velocity"
    sensed = scenario.sensor.sensed
    robot = Plant(scenario)
    servo = VelocityServoPlant(robot, scenario) if velocity else None
    driven = servo if velocity else robot
    plant = SensedPlant(driven, sensor_suite(scenario), sample_time) if sensed else driven
    controller = Controller(scenario, output="velocity" if velocity else "torque")
    names = state_names(scenario)
    nodes = scenario.estimator.nodes
    bound = sim.state_bound
    trace = np.empty((n_samples + 1, L.N_SIGNALS))
    weight_trace = np.empty((n_samples + 1, 2 * nodes))
    errors = np.zeros((n_samples + 1, 5))
    commands = np.zeros((n_samples + 1, 2))
    loop = SampledLoop(plant, sample_time)

    def truth():
        pose, speeds = robot.measure(loop.state)
        return pose, speeds

    def inspect(k, t, *measurement):
        check_bounded(t, np.concatenate([loop.state, controller.state]), bound, names)

    def observe(k, t, *measurement_and_input):
        pose, speeds = truth()
        trace[k, :] = controller.record(t, pose, speeds)
        weight_trace[k, :] = controller.state[:2 * nodes]
        commands[k] = measurement_and_input[-1]
        if sensed:
            estimated_pose, estimated_speeds = controller.estimate
            errors[k, :3] = estimated_pose - pose
            errors[k, 3:] = estimated_speeds - speeds

    started = time.perf_counter()
    if compiled_loop_runs(scenario):
        CompiledLoop(scenario, controller, robot).run(n_samples, trace, weight_trace, errors, commands)
    else:
        loop.run(MeasuredController(controller) if sensed else controller, n_samples + 1, observe=observe, inspect=inspect)
    wall = time.perf_counter() - started
    provenance = {"versions": package_versions(), "seed": scenario.estimator.seed, "wall_time_s": wall}
    if sensed:
        rms = np.sqrt(np.mean(errors**2, axis=0))
        provenance.update({"sensors": list(scenario.sensor.kinds), "observer": scenario.observer.kind,
                           "estimation": {"pose_rms": rms[:3].tolist(), "speed_rms": rms[3:].tolist()}})
    if controller.planner is not None:
        provenance["planner"] = {"kind": scenario.kinematic.kind, **controller.planner.timing()}
    if velocity:
        index = {name: i for i, name in enumerate(L.SIGNALS)}
        torques = np.array(servo.first_torques + [servo.torques])
        trace[:, index["tau1"]], trace[:, index["tau2"]] = torques[:, 0], torques[:, 1]
        R, r = scenario.robot.R, scenario.robot.r
        trace[:, index["tau1_cmd"]] = (commands[:, 0] + R * commands[:, 1]) / r
        trace[:, index["tau2_cmd"]] = (commands[:, 0] - R * commands[:, 1]) / r
        provenance["actuator"] = {"interface": "velocity", "servo_gain": servo.gain, "servo_integral_gain": servo.integral_gain}
    return result_from_trace(scenario, trace, weight_trace, provenance)
