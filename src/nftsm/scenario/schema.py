"""Scenarios: frozen, validated descriptions of one closed-loop simulation.

A scenario is a TOML file (or a dict, or these objects) with the tables ``[robot]``,
``[reference]``, ``[initial_error]``, ``[kinematic]``, ``[controller]``, ``[estimator]``,
``[disturbance]`` and ``[simulation]``. Every field has a default equal to the paper's value
where the paper gives one, is validated when the scenario is built, and bad input raises
:class:`ScenarioError` naming the field, the value and what is allowed.

Shipped scenarios are found by name (``paper-sine``, ``paper-circle``); see
:func:`list_scenarios`.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Literal

import tomli_w
from pydantic import Field, ValidationError, field_validator, model_validator

from nftsm.control.registry import LAWS
from nftsm.control.tracking import TRACKERS
from nftsm.dynamics.disturbances import DISTURBANCES
from nftsm.dynamics.presets import ROBOT_PRESETS
from nftsm.dynamics.references import REFERENCES
from nftsm.errors import ScenarioError
from nftsm.scenario.kinds import KindTable
from nftsm.sensing.observers import OBSERVERS
from nftsm.sensing.sensors import POSE_X, SENSORS, TICKS_1, timing_problems
from nftsm.validation import SettingsModel, finite_positive, format_validation_error, integer_in, shown


class _Settings(SettingsModel):
    """Base of every scenario table (see :class:`nftsm.validation.SettingsModel`)."""




class RobotSettings(_Settings):
    """The differential-drive robot (SI units; symbols of the paper).

    ``preset`` names a robot of :mod:`nftsm.dynamics.presets`; it fills ``R, r, m, I`` that the
    scenario does not give, and a field given explicitly wins over the preset.
    """

    R: float = Field(2.0, description="Half the distance between the drive wheels (m); paper: 2.")
    r: float = Field(1.0, description="Drive-wheel radius (m); paper: 1.")
    m: float = Field(1.0, description="Mass (kg); paper: 1.")
    I: float = Field(1.0, description="Yaw moment of inertia about the centre (kg m^2); paper: 1.")
    plant: Literal["reduced", "full", "mujoco"] = Field(
        "reduced",
        description="'reduced': eq (4) with (15); 'full': eq (26) corrected (x, y, theta and their rates); "
        "'mujoco': a MuJoCo physics model of the robot (optional extra nftsm[mujoco]; sampled control).",
    )
    constraint_force: Literal["corrected", "paper"] = Field(
        "corrected",
        description="Full plant only: 'corrected' lambda = +m v theta'; 'paper' the printed sign, under which the robot slides.",
    )
    preset: Literal[tuple(ROBOT_PRESETS)] = Field(
        "paper",
        description="Robot whose R, r, m, I fill the fields not given: 'paper' (R=2, r=1, m=1, I=1) or "
        "'turtlebot3_burger' (R=0.08, r=0.033, m=1, I=4.227e-3; sources in nftsm.dynamics.presets). An explicit field wins.",
    )

    @model_validator(mode="before")
    @classmethod
    def _fill_from_preset(cls, data):
        if isinstance(data, dict):
            preset = ROBOT_PRESETS.get(data.get("preset", "paper")) if isinstance(data.get("preset", "paper"), str) else None
            if preset is not None:
                data = {**preset.fields(), **data}  # an explicit field wins
        return data

    @field_validator("R", "r", "m", "I")
    @classmethod
    def _check_positive(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)


class ReferenceSettings(KindTable):
    """The reference path: ``kind`` and the table ``[reference.<kind>]`` of its fields
    (:mod:`nftsm.dynamics.references`: line, circle, sine, figure8, lemniscate, waypoints, csv)."""

    registry: ClassVar = REFERENCES
    section: ClassVar[str] = "reference"
    kind: str = Field("sine", description="The reference kind, a name of the reference registry (nftsm.dynamics.references): "
                      "line, circle, sine (the paper's x=t, y=sin t), figure8, lemniscate, waypoints, csv, or one registered. "
                      "Its fields are the table [reference.<kind>].")

    @property
    def record(self):
        """The chosen :class:`~nftsm.dynamics.references.Reference`."""
        return REFERENCES.get(self.kind)

    @property
    def settings(self):
        """The chosen kind's settings."""
        return self.settings_of(self.kind)


class InitialErrorSettings(_Settings):
    """Initial errors at t = 0 (docs/paper-decisions.md#d7)."""

    pose: tuple[float, float, float] = Field(
        (0.1, -0.2, -0.1), description="(x_e, y_e, theta_e) of eq (5) in the robot frame (m, m, rad)."
    )
    speed: tuple[float, float] = Field((0.1, 0.2), description="(e1, e2) of eq (13): V(0) = V_c(0) + speed (m/s, rad/s).")

    @field_validator("pose", "speed")
    @classmethod
    def _check_finite(cls, value, info):
        if not all(math.isfinite(v) for v in value):
            raise ValueError(f"must be finite; got {info.field_name}={list(value)!r}")
        return value


class KinematicSettings(KindTable):
    """The kinematic tracker (``kind``), the gains ``k1, k2, k3`` of eq (7), and each other tracker's table (``[kinematic.lqr]``, ...)."""

    registry: ClassVar = TRACKERS
    section: ClassVar[str] = "kinematic"

    kind: str = Field("backstepping", description="The kinematic tracker, a name in the tracker registry: 'backstepping' "
                      "(the paper's eq (7), gains k1-k3), 'pure_pursuit', 'regulated_pure_pursuit', 'lqr', or one registered "
                      "with nftsm.register_tracker. Its fields are the table [kinematic.<kind>].")
    k1: float = Field(1.0, description="Gain on x_e (1/s); paper: 1.")
    k2: float = Field(2.0, description="Gain on v_r y_e (1/m^2); paper: 2.")
    k3: float = Field(2.0, description="Gain on v_r sin(theta_e) (1/m); paper: 2.")

    @field_validator("k1", "k2", "k3")
    @classmethod
    def _check_positive(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)

    @property
    def tracker(self):
        """The selected :class:`~nftsm.control.tracking.Tracker`."""
        return TRACKERS.get(self.kind)

    @property
    def settings(self):
        """The selected tracker's settings."""
        return self.settings_of(self.kind)


class ControllerSettings(KindTable):
    """The speed-loop law: which one (``kind``), and the settings of each law in its own table.

    ``[controller]`` holds ``kind`` and ``vc_rate``; every other key is a table named after a
    registered law (``[controller.nftsm]``, ``[controller.pi_smc]``, ...) holding that law's
    fields only, validated by the law's settings model (:mod:`nftsm.control.registry`). A table
    may be given for a law that is not selected (so ``--set controller.kind=pi_smc`` switches
    laws without touching the tables); the selected law's table is filled with its defaults.
    """

    registry: ClassVar = LAWS
    section: ClassVar[str] = "controller"

    kind: str = Field(
        "nftsm",
        description="The speed-loop law, a name in the law registry: 'nftsm' (the paper's, eq (19)/(25)), 'nftsm_robust', "
        "'pi_smc' (the P-I comparison law; not defined by the paper: a standard form, docs/paper-decisions.md#d17), 'smc', 'super_twisting', 'tsm', 'ftsm', 'pid', 'kinematic_only', or a law "
        "registered with nftsm.register_law. Its fields are the table [controller.<kind>].",
    )
    vc_rate: Literal["exact", "paper"] = Field(
        "exact", description="'exact': V_c' with v_r', w_r' (first line of §4's formula); 'paper': the printed constant-reference form."
    )

    @property
    def law(self):
        """The selected :class:`~nftsm.control.registry.Law`."""
        from nftsm.control.registry import get_law

        return get_law(self.kind)

    @property
    def settings(self):
        """The selected law's settings (a model instance of ``law.settings``)."""
        return self.settings_of(self.kind)


class EstimatorSettings(_Settings):
    """RBF disturbance estimator, eqs (20)-(23) and (25)."""

    kind: Literal["rbf", "none"] = Field("rbf", description="'rbf': the paper's network on input e, its estimate subtracted by every law; 'none': no estimate.")
    nodes: int = Field(5, description="Basis functions per channel, >= 1; paper: 5.")
    width: float = Field(0.2, description="Basis width b (same unit as e), > 0; paper: 0.2.")
    centre_range: tuple[float, float] = Field((-2.0, 2.0), description="Centres drawn uniformly in (low, high); paper: (-2, 2).")
    gain: float = Field(1.0, description="Adaptation gain F_i of eq (25), > 0; paper: 1.")
    seed: int = Field(0, description="Seed of numpy.random.default_rng for the centres (row i for e_i).")
    kernel: Literal["gaussian", "literal"] = Field("gaussian", description="'gaussian': exp(-(x-c)^2/(2b^2)); 'literal': eq (21) as printed, exp(-|x-c|/(2b^2)).")
    inputs: tuple[Literal["e", "v", "w", "sin_theta", "cos_theta", "sin_t", "cos_t"], ...] = Field(
        ("e",), description="Network input vector, 1 to 8 of: e (the channel's speed error; the paper's), v, w, sin_theta, cos_theta, sin_t, cos_t."
    )

    @field_validator("inputs")
    @classmethod
    def _check_inputs(cls, value):
        if not 1 <= len(value) <= 8:
            raise ValueError(f"must list 1 to 8 inputs; got inputs={list(value)!r}")
        return value

    @field_validator("width", "gain")
    @classmethod
    def _check_positive(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)

    @field_validator("nodes")
    @classmethod
    def _check_nodes(cls, value: int) -> int:
        return integer_in("nodes", value, 1, 1000)

    @field_validator("seed")
    @classmethod
    def _check_seed(cls, value: int) -> int:
        return integer_in("seed", value, 0)

    @field_validator("centre_range")
    @classmethod
    def _check_range(cls, value):
        low, high = value
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"must be (low, high) with finite low < high; got centre_range={list(value)!r}")
        return value


Vector3 = tuple[float, float, float]


class DisturbanceSettings(KindTable):
    """The disturbance tau_d entering through E'(theta), eq (14): ``kind`` (one kind or a list,
    summed) and the table ``[disturbance.<kind>]`` of each (:mod:`nftsm.dynamics.disturbances`)."""

    registry: ClassVar = DISTURBANCES
    section: ClassVar[str] = "disturbance"
    many: ClassVar[bool] = True
    nothing: ClassVar[str] = "none"
    kind: str | tuple[str, ...] = Field(
        "none", description="'none', or a disturbance kind of the registry (nftsm.dynamics.disturbances): paper, constant, "
        "step, sinusoid, noise, or one registered; or a list of them (summed). The fields of each are the table [disturbance.<kind>]."
    )


class MismatchSettings(_Settings):
    """The controller's model of the robot: the plant's parameters times these factors."""

    m: float = Field(1.0, description="Factor on the mass the controller assumes, > 0.")
    I: float = Field(1.0, description="Factor on the yaw inertia the controller assumes, > 0.")
    r: float = Field(1.0, description="Factor on the wheel radius the controller assumes, > 0.")
    R: float = Field(1.0, description="Factor on the half axle the controller assumes, > 0.")

    @field_validator("m", "I", "r", "R")
    @classmethod
    def _check_positive(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)


class SensorSettings(KindTable):
    """What the controller measures (sampled control only): ``kind`` ``"ideal"`` (the true pose and
    speeds, with the Gaussian noise of ``pose_std`` and ``speed_std``), or sensor kinds of
    :mod:`nftsm.sensing.sensors` (one or a list: encoders, gyro, external_pose), each with its
    table ``[sensor.<kind>]``, whose raw readings the ``[observer]`` turns into a pose and speeds."""

    registry: ClassVar = SENSORS
    section: ClassVar[str] = "sensor"
    many: ClassVar[bool] = True
    nothing: ClassVar[str] = "ideal"
    kind: str | tuple[str, ...] = Field(
        "ideal", description="'ideal' (the true pose and speeds plus pose_std/speed_std noise), or a sensor kind of the "
        "registry (nftsm.sensing.sensors): encoders, gyro, external_pose, or one registered; or a list of them. "
        "The fields of each are the table [sensor.<kind>]."
    )

    pose_std: Vector3 = Field((0.0, 0.0, 0.0), description="Standard deviation of x, y, theta (m, m, rad), >= 0.")
    speed_std: tuple[float, float] = Field((0.0, 0.0), description="Standard deviation of v, w (m/s, rad/s), >= 0.")
    seed: int = Field(0, description="Seed of the noise; the same seed gives the same noise.")

    @field_validator("pose_std", "speed_std")
    @classmethod
    def _check_non_negative(cls, value, info):
        if not all(math.isfinite(v) and v >= 0 for v in value):
            raise ValueError(f"must be finite and >= 0; got {info.field_name}={list(value)!r}")
        return value

    @field_validator("seed")
    @classmethod
    def _check_seed(cls, value: int) -> int:
        return integer_in("seed", value, 0, 2**32 - 1)

    @property
    def enabled(self) -> bool:
        """Whether the ideal sensor's Gaussian noise is added."""
        return max(self.pose_std + self.speed_std) > 0

    @property
    def sensed(self) -> bool:
        """Whether the controller reads sensor kinds (not the ideal sensor)."""
        return bool(self.kinds)


class ObserverTable(KindTable):
    """How a sensed run's raw readings become the pose and speeds the laws read: ``kind`` (an
    observer of :mod:`nftsm.sensing.observers`: none, levant, eso, high_gain, kalman) and its table
    ``[observer.<kind>]`` (:mod:`nftsm.sensing.estimation`)."""

    registry: ClassVar = OBSERVERS
    section: ClassVar[str] = "observer"
    kind: str = Field("none", description="The observer kind (nftsm.sensing.observers): none (the readings and their "
                      "backward differences), levant, eso, high_gain, kalman, or one registered. Its fields are the table "
                      "[observer.<kind>]. Used by sensed runs (sensor.kind other than 'ideal').")

    @property
    def settings(self):
        """The chosen kind's settings."""
        return self.settings_of(self.kind)


class ActuatorSettings(_Settings):
    """What the robot accepts: wheel torques (limited), or wheel velocities through its motors' own loop."""

    torque_limit: float = Field(math.inf, description="|tau| at most this (N m), > 0; inf: none.")
    rate_limit: float = Field(math.inf, description="|d tau/dt| at most this (N m/s), > 0; inf: none. Sampled control only.")
    interface: Literal["torque", "velocity"] = Field(
        "torque", description="'torque': the controller commands wheel torques; 'velocity': it commands (v_c, w_c) of eq (7), "
        "which each wheel's motor tracks with its own PI velocity loop (servo_*), as on a stock TurtleBot3. Sampled control only.")
    servo_time_constant: float = Field(
        0.02, description="Time constant of each wheel's velocity loop (s), > 0: the proportional gain is the wheel's "
        "inertia over it. An estimate; a robot's own value depends on its motors' firmware.")
    servo_integral_time: float = Field(
        0.1, description="Integral time of the velocity loop (s), > 0 (inf: proportional only): integral gain = gain / it.")

    @field_validator("torque_limit", "rate_limit", "servo_integral_time")
    @classmethod
    def _check_positive(cls, value: float, info) -> float:
        if not value > 0:
            raise ValueError(f"must be > 0 (inf for no limit); got {info.field_name}={value!r}")
        return value

    @field_validator("servo_time_constant")
    @classmethod
    def _check_time_constant(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)


class SimulationSettings(_Settings):
    """Integration and control timing."""

    duration: float = Field(20.0, description="Simulated time (s), > 0.")
    dt: float = Field(1e-3, description="Integration step (s), > 0; also the output grid.")
    method: Literal["rk4", "solve_ivp"] = Field("rk4", description="'rk4': fixed-step, compiled; 'solve_ivp': scipy, continuous control only.")
    control: Literal["continuous", "sampled"] = Field(
        "continuous", description="'continuous': the law at every RK4 stage; 'sampled': evaluated every sample_time and held."
    )
    sample_time: float = Field(1e-3, description="Sampled control: period (s), a whole multiple of dt.")
    delay: float = Field(0.0, description="Sampled control: the torque computed at a sample is applied this much later (s), a whole number of samples.")
    ivp_method: str = Field("RK45", description="solve_ivp: scipy method name.")
    rtol: float = Field(1e-6, description="solve_ivp: relative tolerance.")
    atol: float = Field(1e-9, description="solve_ivp: absolute tolerance.")
    state_bound: float = Field(1e6, description="A state component beyond this magnitude stops the run as diverged.")
    math: Literal["libm", "fast"] = Field(
        "libm",
        description="Hot transcendentals: 'libm': the C library's; 'fast': the RBF's exponentials, the heading's and the"
        " error heading's sine and cosine, the paper disturbance's sines and the law's fractional powers from"
        " nftsm.jit.fastmath, each within 1.5 ulp,"
        " so a run differs from 'libm' by rounding. 'fast' is the quicker mode for batches run in lockstep (its loop has no"
        " call to vectorise around), 'libm' for one run at a time (docs/performance.md has the measured rates).",
    )

    @field_validator("duration", "dt", "sample_time", "rtol", "atol", "state_bound")
    @classmethod
    def _check_positive(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)

    @field_validator("delay")
    @classmethod
    def _check_delay(cls, value: float) -> float:
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"must be a finite number >= 0; got delay={value!r}")
        return value

    @field_validator("ivp_method")
    @classmethod
    def _check_ivp_method(cls, value: str) -> str:
        allowed = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")
        if value not in allowed:
            raise ValueError(f"must be one of {', '.join(allowed)}; got ivp_method={value!r}")
        return value

    @model_validator(mode="after")
    def _check_timing(self):
        steps = self.duration / self.dt
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise ValueError(f"duration must be a whole multiple of dt; got duration={self.duration}, dt={self.dt}")
        if round(steps) > 50_000_000:
            raise ValueError(f"duration/dt must be at most 5e7 steps; got {steps:.3g}")
        ratio = self.sample_time / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise ValueError(f"sample_time must be a whole multiple of dt (>= dt); got sample_time={self.sample_time}, dt={self.dt}")
        if self.method == "solve_ivp" and self.control == "sampled":
            raise ValueError("method='solve_ivp' supports control='continuous' only; use method='rk4' for sampled control")
        if self.delay > 0:
            samples = self.delay / self.sample_time
            if self.control != "sampled":
                raise ValueError(f"delay needs control='sampled'; got delay={self.delay} with control={self.control!r}")
            if abs(samples - round(samples)) > 1e-9 * max(1.0, samples):
                raise ValueError(
                    f"delay must be a whole number of samples; got delay={self.delay} = {samples:.6g} x sample_time={self.sample_time}"
                )
            if round(samples) > 1000:
                raise ValueError(f"delay must be at most 1000 samples; got {samples:.0f}")
        return self

    @property
    def delay_samples(self) -> int:
        """Delay in whole control samples."""
        return int(round(self.delay / self.sample_time))

    @property
    def n_steps(self) -> int:
        """Number of integration steps."""
        return int(round(self.duration / self.dt))

    @property
    def sample_every(self) -> int:
        """Integration steps per control sample."""
        return int(round(self.sample_time / self.dt))


KIND_TABLES = {"controller": ControllerSettings, "reference": ReferenceSettings, "disturbance": DisturbanceSettings,
               "sensor": SensorSettings, "observer": ObserverTable}
"""The scenario's tables that choose records of a registry by ``kind``, by name."""


class Scenario(_Settings):
    """One closed-loop simulation, fully described. Build with :func:`load_scenario`."""

    name: str = Field("custom", description="Short name of the scenario.")
    description: str = Field("", description="Free text.")
    robot: RobotSettings = RobotSettings()
    reference: ReferenceSettings = ReferenceSettings()
    initial_error: InitialErrorSettings = InitialErrorSettings()
    kinematic: KinematicSettings = KinematicSettings()
    controller: ControllerSettings = ControllerSettings()
    estimator: EstimatorSettings = EstimatorSettings()
    disturbance: DisturbanceSettings = DisturbanceSettings()
    mismatch: MismatchSettings = MismatchSettings()
    sensor: SensorSettings = SensorSettings()
    observer: ObserverTable = ObserverTable()
    actuator: ActuatorSettings = ActuatorSettings()
    simulation: SimulationSettings = SimulationSettings()

    @model_validator(mode="after")
    def _check_combinations(self):
        sampled = self.simulation.control == "sampled"
        if self.sensor.enabled and not sampled:
            raise ValueError("sensor noise needs simulation.control='sampled' (noise is drawn once per control sample)")
        if self.sensor.sensed:
            kinds = list(self.sensor.kinds)
            if not sampled:
                raise ValueError(f"sensor.kind={kinds!r} needs simulation.control='sampled' (sensors are read at the control samples)")
            if self.sensor.enabled:
                raise ValueError(f"sensor.pose_std and sensor.speed_std are the ideal sensor's noise; with sensor.kind={kinds!r} "
                                 "give each sensor's noise in its table (sensor.encoders.tick_noise, sensor.gyro.noise_density, "
                                 "sensor.external_pose.position_std)")
            writes = {index for name in kinds for index in SENSORS.get(name).writes}
            if not {TICKS_1, POSE_X} & writes:
                raise ValueError(f"sensor.kind={kinds!r}: the pose needs encoder ticks (odometry) or an external pose "
                                 "('encoders' or 'external_pose'); a yaw rate alone gives none")
            if self.robot.plant == "mujoco":
                raise ValueError(f"sensor.kind={kinds!r} runs on robot.plant='reduced' or 'full', not 'mujoco'")
            if self.controller.law.ideal_velocity:
                raise ValueError(f"sensor.kind={kinds!r} needs a speed-loop law; controller.kind={self.controller.kind!r} "
                                 "drives the kinematic model directly")
            problems = timing_problems(self.sensor.kinds, self.sensor.settings_of, self.simulation.sample_time)
            if problems:
                raise ValueError("; ".join(f"{field}: {message}" for field, message in problems))
        if self.actuator.interface == "velocity":
            if not sampled:
                raise ValueError("actuator.interface='velocity' needs simulation.control='sampled' (the commands are held between samples)")
            if self.robot.plant == "mujoco":
                raise ValueError("actuator.interface='velocity' runs on robot.plant='reduced' or 'full', not 'mujoco'")
            if self.controller.law.ideal_velocity:
                raise ValueError(f"actuator.interface='velocity' puts a motor velocity loop under eq (7); controller.kind="
                                 f"{self.controller.kind!r} drives the kinematic model directly: use a speed-loop law (its loop is "
                                 "bypassed) or actuator.interface='torque'")
            if math.isfinite(self.actuator.rate_limit):
                raise ValueError("actuator.rate_limit limits the controller's torque commands; with actuator.interface='velocity' "
                                 "the motors' loop makes the torques (actuator.torque_limit bounds them)")
        planning = self.kinematic.tracker.planning
        if planning is not None:
            kind = self.kinematic.kind
            if not sampled:
                raise ValueError(f"kinematic.kind={kind!r} plans at its own rate in the sampled loop: it needs "
                                 "simulation.control='sampled'")
            period = planning.period(self.kinematic.settings)
            sample_time = self.simulation.sample_time
            ratio = period / sample_time
            if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise ValueError(f"kinematic.{kind}.period={period!r} must be a whole number (>= 1) of "
                                 f"simulation.sample_time={sample_time!r}")
            if self.sensor.enabled:
                raise ValueError(f"kinematic.kind={kind!r} plans from the measurement it is given; the ideal sensor's noise "
                                 "(sensor.pose_std, sensor.speed_std) is drawn inside the compiled controller, after the plan: "
                                 "set it to zero, or use a sensor kind (sensor.kind = 'encoders', 'external_pose')")
        if not self.sensor.sensed and self.observer.kind != "none":
            raise ValueError(f"observer.kind={self.observer.kind!r} estimates from sensor readings; it needs a sensor.kind other "
                             "than 'ideal' (encoders, gyro, external_pose)")
        if math.isfinite(self.actuator.rate_limit) and not sampled:
            raise ValueError("actuator.rate_limit needs simulation.control='sampled' (a rate limit acts between samples)")
        if self.robot.plant == "mujoco" and not sampled:
            raise ValueError("robot.plant='mujoco' needs simulation.control='sampled' (the controller runs as a digital one)")
        if self.controller.law.ideal_velocity:
            kind = self.controller.kind
            if self.robot.plant != "reduced":
                raise ValueError(f"controller.kind={kind!r} drives the kinematic model (4): it needs robot.plant='reduced'")
            if math.isfinite(self.actuator.torque_limit) or math.isfinite(self.actuator.rate_limit):
                raise ValueError(f"controller.kind={kind!r} commands speeds, not torques: actuator limits do not apply")
        record = self.reference.record
        if record.span is not None:
            first, last = record.span(self.reference.settings)
            if first > 0 or last < self.simulation.duration:
                raise ValueError(
                    f"reference path covers t in [{first:g}, {last:g}] s; it must cover [0, simulation.duration={self.simulation.duration:g}]"
                )
        return self

    @property
    def in_python_loop(self) -> bool:
        """Whether a run steps through the sampled loop of :mod:`nftsm.simulation.sensed` rather than
        the compiled kernel: a sensed run, a velocity-driven robot, or a kinematic tracker that plans in
        Python (:class:`nftsm.control.tracking.Planning`) on a plant other than MuJoCo (whose runs
        are that loop already)."""
        planned = self.kinematic.tracker.planning is not None and self.robot.plant != "mujoco"
        return self.sensor.sensed or self.actuator.interface == "velocity" or planned

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (tuples as lists), the inverse of :func:`scenario_from_dict`."""
        return self.model_dump(mode="json")

    def to_toml(self) -> str:
        """TOML text of the fully resolved scenario."""
        return tomli_w.dumps(self.to_dict())

    def with_overrides(self, overrides: dict[str, Any] | list[str]) -> Scenario:
        """A copy with dotted-key overrides applied, e.g. ``{"controller.kind": "pi_smc"}``."""
        return scenario_from_dict(apply_overrides(self.to_dict(), overrides))


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Validate a scenario given as a (TOML-shaped) dict.

    Raises
    ------
    ScenarioError
        Naming every bad field, its value and what is allowed.
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"a scenario dict is a table of tables ([robot], [simulation], ...); got {type(data).__name__} {data!r:.80}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as error:
        raise ScenarioError(format_validation_error(error, "invalid scenario", Scenario)) from None


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``KEY=VALUE``; VALUE is read as a TOML value, or taken as a string if it is not one."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError(f"override must look like KEY=VALUE (e.g. controller.kind=pi_smc); got {text!r}")
    try:
        value = tomllib.loads(f"value = {raw.strip()}")["value"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key, value


def apply_overrides(data: dict[str, Any], overrides: dict[str, Any] | list[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with dotted-key overrides set (``"simulation.dt": 5e-4``)."""
    if isinstance(overrides, (list, tuple)):
        bad = [item for item in overrides if not isinstance(item, str)]
        if bad:
            raise ScenarioError(f"overrides given as a list must be 'KEY=VALUE' strings; got {shown(bad[0])} ({type(bad[0]).__name__})")
        overrides = dict(parse_override(item) for item in overrides)
    elif not isinstance(overrides, dict):
        raise ScenarioError(
            f"overrides must be a dict of dotted keys or a list of 'KEY=VALUE' strings; got {type(overrides).__name__} {overrides!r:.80}"
        )
    result = _deep_copy(data)
    for key, value in overrides.items():
        if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
            raise ScenarioError(f"an override key is a dotted field name such as 'simulation.dt'; got key {key!r}")
        parts = key.split(".")
        node = result
        for depth, part in enumerate(parts[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ScenarioError(f"{'.'.join(parts[:depth + 1])} is a value, not a table; cannot set {key}")
            node = child
        node[parts[-1]] = value
    return result


def field_value(data: dict[str, Any], key: str) -> Any:
    """The value at the dotted ``key`` of a scenario dict (``"robot.m"``), or None where there is none.

    A field of a kind table's record that the dict does not hold (``"disturbance.paper.amplitude"``
    when ``disturbance.kind`` is ``"none"``) is that record's default: setting it adds the table.
    """
    node: Any = data
    parts = key.split(".")
    for depth, part in enumerate(parts):
        if isinstance(node, dict) and part in node:
            node = node[part]
            continue
        table = KIND_TABLES.get(parts[0]) if depth == 1 else None
        if table is None or part not in table.registry:
            return None
        record = table.registry.get(part)
        if any(field.is_required() for field in record.settings.model_fields.values()):
            return None
        node = record.settings().model_dump(mode="json")
    return node


def _deep_copy(data):
    if isinstance(data, dict):
        return {k: _deep_copy(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_deep_copy(v) for v in data]
    return data


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    folder = resources.files("nftsm.scenario.shipped")
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scenario(source: str | Path | dict[str, Any] | Scenario, overrides: dict[str, Any] | list[str] | None = None) -> Scenario:
    """Load a scenario by shipped name, TOML path, dict or object, then apply overrides.

    Parameters
    ----------
    source : str, Path, dict or Scenario
        A shipped name (``"paper-sine"``), a path to a TOML file, a dict or a Scenario.
    overrides : dict or list of str, optional
        Dotted-key overrides (``{"disturbance.kind": "paper"}`` or ``["disturbance.kind=paper"]``).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Unknown name, unreadable file, or bad fields.
    """
    if overrides is not None and not (isinstance(overrides, dict) or (isinstance(overrides, (list, tuple)))):
        raise ScenarioError(
            f"overrides must be a dict of dotted keys ({{'simulation.dt': 5e-4}}) or a list of 'KEY=VALUE' strings; "
            f"got {type(overrides).__name__} {overrides!r:.80}"
        )
    if isinstance(source, Scenario):
        data = source.to_dict()
    elif isinstance(source, dict):
        data = source
    elif isinstance(source, (str, Path)):
        data = _read_scenario_toml(source)
    else:
        raise ScenarioError(
            f"a scenario is a shipped name, a TOML path, a dict or a Scenario; got {type(source).__name__} {source!r:.80}"
        )
    return scenario_from_dict(apply_overrides(data, overrides or {}))


def _read_scenario_toml(source: str | Path) -> dict[str, Any]:
    from nftsm.files import parse_toml, read_text

    text_source = str(source)
    if text_source in list_scenarios():
        text = (resources.files("nftsm.scenario.shipped") / f"{text_source}.toml").read_text()
        return parse_toml(text, ScenarioError, "scenario", text_source)
    path = Path(source)
    if path.is_file():
        return parse_toml(read_text(path, ScenarioError, "scenario"), ScenarioError, "scenario", str(path))
    if path.is_dir():
        raise ScenarioError(f"scenario {text_source!r} is a folder; name a TOML file or a shipped scenario ({', '.join(list_scenarios())})")
    raise ScenarioError(
        f"scenario {text_source!r} is neither a shipped scenario ({', '.join(list_scenarios())}) nor a readable file; check the path"
    )
