"""The digital controller and the plant of a scenario as objects a user's own loop can drive.

:class:`Controller` is the scenario's sampled controller (sensor noise, control law, rate
limit, delay, and the forward-Euler update of its own state) and :class:`Plant` the simulated
robot (reduced or full model, with the scenario's disturbance). Both call the compiled
functions of :mod:`nftsm.kernel.component`, the very functions the RK4 kernel's sampled mode
is built from, so a loop of :meth:`Controller.step` and :meth:`Plant.advance` every
``simulation.sample_time`` reproduces ``simulate`` with ``simulation.control = "sampled"``::

    controller = Controller.from_scenario("paper-sine")
    plant = Plant.from_scenario("paper-sine")
    state = plant.reset()
    for k in range(n_samples):
        t = k * sample_time
        u = controller.step(t, *plant.measure(state))
        state = plant.advance(state, u, t, sample_time)
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba.core.errors import TypingError

from nftsm.errors import ScenarioError, SimulationDiverged, SingularControl
from nftsm.kernel import layout as L
from nftsm.kernel.closed_loop import measure, start_sensor_noise
from nftsm.kernel.component import (
    MEMORY,
    OUTPUT_CODES,
    controller_move_on,
    controller_record_at,
    controller_step_at,
    controller_take_sample_at,
    plant_integrate_at,
    work_layout,
)
from nftsm.kernel.kinds import loop_addresses, loop_callbacks
from nftsm.kernel.lowering import build_parameters, initial_state, state_names
from nftsm.scenario.schema import Scenario, load_scenario
from nftsm.sensing.estimation import Estimation


def _scenario(scenario: Scenario | str | Path, overrides=None) -> Scenario:
    if isinstance(scenario, Scenario) and not overrides:
        return scenario
    return load_scenario(scenario, overrides)


def estimation_of(scenario: Scenario) -> Estimation:
    """The :class:`~nftsm.sensing.estimation.Estimation` of a sensed scenario: its sensors, observer,
    robot (the true ``r`` and ``R``, to which the encoders' calibration errors apply), initial pose
    and sample time."""
    state = initial_state(scenario, build_parameters(scenario))
    return Estimation(scenario.sensor.kinds, scenario.sensor.settings_of, scenario.observer.kind, scenario.observer.settings,
                      scenario.robot.r, scenario.robot.R, state[:3], scenario.simulation.sample_time)



class _RandomState(ctypes.Structure):
    """numba's per-thread generator state (``rnd_state_t`` of numba's ``_random.c``)."""

    _fields_ = [("index", ctypes.c_int), ("mt", ctypes.c_uint * 624), ("has_gauss", ctypes.c_int),
                ("gauss", ctypes.c_double), ("is_initialized", ctypes.c_int)]


def _thread_generator() -> int:
    from numba import _helperlib

    return _helperlib.rnd_get_np_state_ptr()


class Signals(Mapping):
    """Read-only, dict-like view of the named signals of a controller's last sample.

    Keys are the names of :data:`nftsm.kernel.layout.SIGNALS`; values are floats. The view
    follows the controller: after the next :meth:`Controller.step` it shows that sample.
    ``delta1``/``delta2`` (the true disturbance, which a controller cannot know) are NaN.

    Parameters
    ----------
    buffer : numpy.ndarray
        The controller's signals buffer.
    """

    def __init__(self, buffer: np.ndarray):
        self._buffer = buffer

    def __getitem__(self, name: str) -> float:
        try:
            index = _SIGNAL_INDEX[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; signals are {', '.join(L.SIGNALS)}") from None
        return float(self._buffer[index])

    def __iter__(self) -> Iterator[str]:
        return iter(L.SIGNALS)

    def __len__(self) -> int:
        return L.N_SIGNALS

    def __repr__(self) -> str:
        return "Signals(" + ", ".join(f"{name}={self[name]:.6g}" for name in L.SIGNALS) + ")"


_SIGNAL_INDEX = {name: i for i, name in enumerate(L.SIGNALS)}


class Controller:
    """The scenario's digital controller, holding its own state; one :meth:`step` per sample.

    Its state is everything the kernel's sampled mode keeps between samples: RBF weights,
    integrals and auxiliary (observer, filter) states, the queue of delayed commands, the
    applied input and last raw command, the number of samples taken and the sensor-noise
    generator (a copy of numba's generator state, seeded with ``sensor.seed``, swapped in
    for the step, so controllers do not draw from each other's noise).

    Build with :meth:`from_scenario`.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its ``simulation.sample_time`` is the controller's period).
    output : str
        ``"torque"`` (default): :meth:`step` returns the wheel torques ``(tau1, tau2)`` in N m
        to apply until the next sample, after the torque limit, rate limit and delay (the
        speeds ``(v_c, w_c)`` under ``controller.kind = "kinematic_only"``). ``"velocity"``:
        the kinematic law's ``(v_c, w_c)`` of eq (7) for this sample (m/s, rad/s), for a
        robot with its own speed loop; the controller's state still advances as in torque mode.

    Attributes
    ----------
    planner : nftsm.control.tracking.Planner or None
        The planner of a tracker that plans in Python at its own rate (``kinematic.kind =
        "nmpc"``): :meth:`step` and :meth:`sample` call it every ``period`` and write its plan
        into the tracker's block; its ``timing()`` gives the solve times. None otherwise.
    """

    def __init__(self, scenario: Scenario, output: str = "torque"):
        if output not in OUTPUT_CODES:
            raise ScenarioError(f"Controller: output must be one of {', '.join(repr(o) for o in OUTPUT_CODES)}; got output={output!r}")
        self.scenario = scenario
        self.output = output
        self.sample_time = scenario.simulation.sample_time
        self._output = OUTPUT_CODES[output]
        self._kinds = loop_callbacks(scenario)  # kept alive: the kernel calls them by address
        self._addresses = loop_addresses(self._kinds)
        self._params = build_parameters(scenario)
        self._dim = L.plant_dim(int(self._params[L.P_PLANT_KIND]))
        self._initial = initial_state(scenario, self._params)[self._dim:].copy()
        state, _, signals, length = work_layout(self._initial.shape[0])
        self._state_span = state
        self._work = np.zeros(length)
        self._state_view = self._work[state]
        self._queue = np.zeros((scenario.simulation.delay_samples + 1, 2))
        self._noisy = scenario.sensor.enabled
        self._record = np.zeros(L.SIGNAL_BUFFER)
        self._record_rate = np.zeros(self._initial.shape[0])
        self._generator = _RandomState()
        self._saved = _RandomState()
        self.signals = Signals(self._work[signals])
        self.estimation = None
        if scenario.sensor.sensed:
            self.estimation = estimation_of(scenario)
        self.estimate: tuple[np.ndarray, np.ndarray] | None = None
        self.planner = None
        planning = scenario.kinematic.tracker.planning
        if planning is not None:
            settings = scenario.kinematic.settings
            self.planner = planning.build(settings, scenario)
            start = int(self._params[L.P_TRACKER_OFFSET])
            self._plan_block = slice(start, start + int(self._params[L.P_TRACKER_LENGTH]))
            self._plan_lowered = self._params[self._plan_block].copy()
            self._plan_every = round(planning.period(settings) / self.sample_time)
        self.reset()

    @classmethod
    def from_scenario(cls, scenario: Scenario | str | Path, output: str = "torque", overrides=None) -> Controller:
        """The controller of a scenario.

        Parameters
        ----------
        scenario : Scenario, str or Path
            A scenario, or a shipped name / TOML path for :func:`~nftsm.scenario.schema.load_scenario`.
        output : str
            ``"torque"`` (default) or ``"velocity"`` (see :class:`Controller`).
        overrides : dict or list of str, optional
            Dotted-key scenario overrides applied first.

        Returns
        -------
        Controller

        Raises
        ------
        ScenarioError
            A bad scenario or ``output``.
        """
        return cls(_scenario(scenario, overrides), output=output)

    def reset(self) -> None:
        """Return to the state at t = 0: initial controller state, empty queue, zero input, reseeded noise."""
        self._work[:] = 0.0
        self._state_view[:] = self._initial
        self._queue[:] = 0.0
        if self.estimation is not None:
            self.estimation.reset()
            self.estimate = None
        if self.planner is not None:
            self.planner.reset()
            self._params[self._plan_block] = self._plan_lowered
            self._planned_at = -1
        if self._noisy:
            address = _thread_generator()
            ctypes.memmove(ctypes.addressof(self._saved), address, ctypes.sizeof(_RandomState))
            start_sensor_noise(self._params)
            ctypes.memmove(ctypes.addressof(self._generator), address, ctypes.sizeof(_RandomState))
            ctypes.memmove(address, ctypes.addressof(self._saved), ctypes.sizeof(_RandomState))

    @property
    def samples_taken(self) -> int:
        """Samples taken since the last :meth:`reset`."""
        return int(self._work[0])

    @property
    def state(self) -> np.ndarray:
        """A copy of the controller's own state: RBF weights ``W1, W2``, the observer's ``z1, z2``, the law's own states."""
        return self._state_view.copy()

    def step(self, t: float, pose, speeds) -> np.ndarray:
        """Take one sample: read the measured pose and speeds, return the output to hold until the next sample.

        The controller's state then advances by one forward-Euler step of
        ``simulation.sample_time``, as in the kernel's sampled mode (:meth:`sample` then
        :meth:`update`, in one compiled call).

        Parameters
        ----------
        t : float
            Time of the sample (s); the reference is evaluated there.
        pose : sequence of 3 floats
            Measured ``(x, y, theta)`` (m, m, rad; theta unwrapped, like the reference's heading).
        speeds : sequence of 2 floats
            Measured ``(v, w)``: forward speed (m/s) and yaw rate (rad/s).

        Returns
        -------
        numpy.ndarray
            Shape ``(2,)``: the wheel torques (``output="torque"``) or ``(v_c, w_c)`` (``"velocity"``).

        Raises
        ------
        ScenarioError
            ``pose`` or ``speeds`` of the wrong shape, or not numbers.
        SingularControl
            The law met its singularity (``tsm``/``ftsm``).
        """
        return self._sample(controller_step_at, t, pose, speeds)

    def sample(self, t: float, pose, speeds) -> np.ndarray:
        """The sample of :meth:`step` without the update of the controller's state, which
        :meth:`update` then makes; in between, :meth:`record` records the sample. Arguments,
        returns and errors as :meth:`step`."""
        return self._sample(controller_take_sample_at, t, pose, speeds)

    def step_measured(self, t: float, raw) -> np.ndarray:
        """Take one sample from the raw measurement of a sensed scenario (``sensor.kind`` other than ``"ideal"``).

        The estimation (:mod:`nftsm.sensing.estimation`: odometry from the encoder ticks, the
        ``[observer]``, the gyro, the external pose) turns ``raw`` into the pose and speeds,
        kept in :attr:`estimate`, and :meth:`step` runs on them. The estimation is the compiled
        :func:`~nftsm.sensing.estimation.estimation_update`, the function that
        ``nftsm export-controller`` compiles into ``nftsm_controller_step_measured``.

        Parameters
        ----------
        t : float
            Time of the sample (s), on the controller's grid.
        raw : sequence of 7 floats
            ``(ticks_1, ticks_2, gyro, x, y, theta, pose_stamp)`` of
            :data:`nftsm.sensing.sensors.RAW_FIELDS`, NaN where nothing was read this sample.

        Returns
        -------
        numpy.ndarray
            Shape ``(2,)``, as :meth:`step`.

        Raises
        ------
        ScenarioError
            The scenario is not sensed, ``raw`` is not 7 numbers, or the estimation refuses the
            reading (:data:`nftsm.sensing.estimation.STATUS_MESSAGES`: a time not later than the
            previous reading's, or not finite), changing nothing.
        """
        return self._measured(self.step, t, raw)

    def sample_measured(self, t: float, raw) -> np.ndarray:
        """:meth:`step_measured` without the update of the controller's state (:meth:`sample`)."""
        return self._measured(self.sample, t, raw)

    def _measured(self, entry, t, raw) -> np.ndarray:
        from nftsm.sensing.sensors import RAW_FIELDS

        if self.estimation is None:
            raise ScenarioError("Controller.step_measured: the scenario reads the ideal sensor (sensor.kind = 'ideal'); "
                                "call step(t, pose, speeds), or set sensor.kind to encoders, gyro or external_pose")
        try:
            values = np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            values = None
        if values is None or values.shape != (len(RAW_FIELDS),):
            raise ScenarioError(f"Controller.step_measured: raw must be {len(RAW_FIELDS)} numbers ({', '.join(RAW_FIELDS)}), "
                                f"NaN where absent; got raw={raw!r}")
        self.estimate = self.estimation.update(float(t), values)
        return entry(t, *self.estimate)

    def update(self) -> None:
        """After :meth:`sample`: the controller's state by one forward-Euler step of ``simulation.sample_time``."""
        controller_move_on(self._params, self._work)

    def record(self, t: float, pose, speeds) -> np.ndarray:
        """The signals of :data:`nftsm.kernel.layout.SIGNALS` at the last sample, evaluated on ``pose``
        and ``speeds`` (the true ones, in a simulation) with the controller's state of that sample
        (call it between :meth:`sample` and :meth:`update`): the record of a sampled run, as
        ``simulate`` writes it, with ``tau1, tau2`` the input applied, ``tau1_cmd, tau2_cmd`` the
        last raw command and ``delta1, delta2`` the scenario's disturbance at ``t``.

        Returns
        -------
        numpy.ndarray
            Shape ``(N_SIGNALS,)``, a new array.
        """
        x, y, theta = (float(value) for value in pose)
        v, w = (float(value) for value in speeds)
        controller_record_at(self._addresses, float(t), x, y, theta, v, w, self._params, self._work, self._record_rate,
                             self._record)
        return self._record[:L.N_SIGNALS].copy()

    def _sample(self, entry, t, pose, speeds) -> np.ndarray:
        try:
            # numpy scalars cost numba's dispatcher more to type than floats: unpack arrays as floats
            x, y, theta = pose.tolist() if type(pose) is np.ndarray else pose
            v, w = speeds.tolist() if type(speeds) is np.ndarray else speeds
        except (TypeError, ValueError):
            raise self._bad_input(t, pose, speeds) from None
        if self.planner is not None:
            try:
                numbers = [float(value) for value in (t, x, y, theta, v, w)]
            except (TypeError, ValueError):
                raise self._bad_input(t, pose, speeds) from None
            self._plan(*numbers)  # outside the argument checks: a planner's own errors are its own
        try:
            if self._noisy:
                out1, out2, event = self._with_own_noise(entry, t, x, y, theta, v, w)
            else:
                out1, out2, event = entry(self._addresses, t, x, y, theta, v, w, self._params, self._work, self._queue, self._output)
        except (TypeError, ValueError, TypingError):  # TypingError: arguments numba cannot take as numbers
            raise self._bad_input(t, pose, speeds) from None
        if event != 0.0:
            raise self.singularity(t)
        return np.array((out1, out2))

    def arrays(self) -> ControllerArrays:
        """The arrays this controller keeps (:class:`ControllerArrays`), for a compiled loop that steps it."""
        return ControllerArrays(self._addresses, self._params, self._work, self._queue, self._output, self._record_rate,
                                self._record, self._state_span, self._plan_every if self.planner is not None else 0)

    def plan(self, t: float, pose, speeds) -> None:
        """Let a planned tracker's planner plan on ``pose`` and ``speeds`` if this sample is one of its
        (every ``period``) and it has not planned at it yet, as :meth:`step` does before the law;
        nothing without a planner. For a loop that takes the law's sample elsewhere
        (:mod:`nftsm.kernel.sensed_loop`)."""
        if self.planner is not None:
            self._plan(float(t), *(float(value) for value in pose), *(float(value) for value in speeds))

    def _plan(self, t, x, y, theta, v, w) -> None:
        """A planned tracker's new plan into its block, at every ``period``-th sample (once per sample)."""
        k = self.samples_taken
        if k % self._plan_every or k == self._planned_at:
            return
        self._params[self._plan_block] = self.planner.plan(t, np.array((x, y, theta)), np.array((v, w)))
        self._planned_at = k

    def _with_own_noise(self, entry, t, x, y, theta, v, w):
        address = _thread_generator()
        size = ctypes.sizeof(_RandomState)
        ctypes.memmove(ctypes.addressof(self._saved), address, size)
        ctypes.memmove(address, ctypes.addressof(self._generator), size)
        try:
            return entry(self._addresses, t, x, y, theta, v, w, self._params, self._work, self._queue, self._output)
        finally:
            ctypes.memmove(ctypes.addressof(self._generator), address, size)
            ctypes.memmove(address, ctypes.addressof(self._saved), size)

    def _bad_input(self, t, pose, speeds) -> ScenarioError:
        for name, value, count, what in (("pose", pose, 3, "(x, y, theta)"), ("speeds", speeds, 2, "(v, w)")):
            try:
                items = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                return ScenarioError(f"Controller.step: {name} must be {count} numbers {what}; got {name}={value!r}")
            if items.shape != (count,):
                shown = " ".join(repr(value).split())
                return ScenarioError(
                    f"Controller.step: {name} must be {count} numbers {what}, shape ({count},); got {name}={shown} of shape {items.shape}"
                )
        return ScenarioError(f"Controller.step: t must be a number (s); got t={t!r}")

    def singularity(self, t: float) -> SingularControl:
        """The error of the law's singularity met at ``t``, with the controller's state."""
        names = state_names(self.scenario)[self._dim:]
        controller = self.scenario.controller
        return SingularControl(controller.law.singularity_message(controller.settings), float(t), self.state, names)


@dataclass(frozen=True)
class ControllerArrays:
    """The arrays a :class:`Controller` keeps, for a compiled loop that steps it
    (:mod:`nftsm.kernel.sensed_loop`): stepping them steps the Controller.

    Attributes
    ----------
    addresses : numpy.ndarray
        The addresses of the run's functions (:func:`nftsm.kernel.kinds.loop_addresses`).
    params : numpy.ndarray
        The parameter vector (a planner writes its plan into the tracker's block of it).
    work : numpy.ndarray
        Memory, state, rate and signals (:func:`nftsm.kernel.component.work_layout`).
    queue : numpy.ndarray
        The delayed commands.
    output : int
        The output code (:data:`nftsm.kernel.component.OUTPUT_CODES`).
    record_rate, record : numpy.ndarray
        Buffers of :meth:`Controller.record`.
    state : slice
        Where the controller's own state lies in ``work``.
    plan_every : int
        Samples between a planner's plans (0: no planner).
    """

    addresses: np.ndarray
    params: np.ndarray
    work: np.ndarray
    queue: np.ndarray
    output: int
    record_rate: np.ndarray
    record: np.ndarray
    state: slice
    plan_every: int


@dataclass(frozen=True)
class PlantArrays:
    """The arrays a :class:`Plant` integrates with, for a compiled loop: its parameter vector, the
    RK4 stages and a signals buffer."""

    params: np.ndarray
    stages: np.ndarray
    scratch: np.ndarray


def plant_diverged(state: np.ndarray, t: float, bound: float, names) -> SimulationDiverged:
    """The error of a plant state that went bad in a step ending at ``t``: NaN/Inf, or beyond ``bound``."""
    reason = "state is not finite (NaN or Inf)" if not np.all(np.isfinite(state)) else (
        f"a state component exceeds simulation.state_bound={bound:g}")
    return SimulationDiverged(reason, t, state, list(names))


class Plant:
    """The scenario's simulated robot (reduced or full model, its disturbance included), as a function of a held input.

    Build with :meth:`from_scenario`. The plant has no memory: :meth:`advance` maps a state to
    the next one.

    Parameters
    ----------
    scenario : Scenario
        The scenario; ``robot.plant`` must be ``"reduced"`` or ``"full"``.
    """

    def __init__(self, scenario: Scenario):
        if scenario.robot.plant not in ("reduced", "full"):
            raise ScenarioError(
                f"Plant: robot.plant must be 'reduced' or 'full'; got robot.plant={scenario.robot.plant!r} "
                "(the MuJoCo plant is driven by nftsm.simulation.mujoco)"
            )
        self.scenario = scenario
        self.dt = scenario.simulation.dt
        self._kinds = loop_callbacks(scenario)  # kept alive: the kernel calls them by address
        self._addresses = loop_addresses(self._kinds)
        self._params = build_parameters(scenario)
        self.dim = L.plant_dim(int(self._params[L.P_PLANT_KIND]))
        self._initial = initial_state(scenario, self._params)[:self.dim].copy()
        self._stages = np.zeros((5, self.dim))
        self._scratch = np.zeros(L.SIGNAL_BUFFER)

    @classmethod
    def from_scenario(cls, scenario: Scenario | str | Path, overrides=None) -> Plant:
        """The plant of a scenario.

        Parameters
        ----------
        scenario : Scenario, str or Path
            A scenario, or a shipped name / TOML path for :func:`~nftsm.scenario.schema.load_scenario`.
        overrides : dict or list of str, optional
            Dotted-key scenario overrides applied first.

        Returns
        -------
        Plant
        """
        return cls(_scenario(scenario, overrides))

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the plant state's components."""
        return ("x", "y", "theta", "x_dot", "y_dot", "theta_dot") if self.dim == L.PLANT_DIM_FULL else ("x", "y", "theta", "v", "w")

    def reset(self) -> np.ndarray:
        """The scenario's initial plant state (a new array).

        Returns
        -------
        numpy.ndarray
            ``(x, y, theta, v, w)`` (reduced) or ``(x, y, theta, x_dot, y_dot, theta_dot)`` (full).
        """
        return self._initial.copy()

    def _check_state(self, state) -> np.ndarray:
        try:
            array = np.array(state, dtype=float)
        except (TypeError, ValueError):
            array = None
        if array is None or array.shape != (self.dim,):
            raise ScenarioError(
                f"Plant: state must be {self.dim} numbers ({', '.join(self.state_names)}); got state={state!r}"
            )
        return array

    def advance(self, state, u, t: float, dt: float) -> np.ndarray:
        """Integrate from ``t`` to ``t + dt`` with the input ``u`` held: RK4 in ``simulation.dt`` steps.

        Parameters
        ----------
        state : array_like
            Plant state at ``t`` (not modified).
        u : array_like
            The held input: wheel torques ``(tau1, tau2)`` (N m), the speeds under ``kinematic_only``.
        t : float
            Start time (s). On the simulator's grid (a multiple of ``simulation.dt``) the steps
            are those of ``simulate``, bit for bit.
        dt : float
            Duration (s), a whole multiple of ``simulation.dt``.

        Returns
        -------
        numpy.ndarray
            The plant state at ``t + dt`` (a new array).

        Raises
        ------
        ScenarioError
            A bad ``state``, ``u``, ``t`` or ``dt``.
        SimulationDiverged
            NaN/Inf or a state beyond ``simulation.state_bound``.
        """
        array = self._check_state(state)
        try:
            u1, u2 = (float(value) for value in u)
        except (TypeError, ValueError):
            raise ScenarioError(f"Plant.advance: u must be 2 numbers (tau1, tau2); got u={u!r}") from None
        ratio = dt / self.dt if isinstance(dt, (int, float, np.floating)) else math.nan
        steps = round(ratio) if math.isfinite(ratio) else 0
        if steps < 1 or abs(ratio - steps) > 1e-9 * max(1.0, ratio):
            raise ScenarioError(f"Plant.advance: dt must be a whole multiple (>= 1) of simulation.dt={self.dt:g}; got dt={dt!r}")
        if not (isinstance(t, (int, float, np.floating)) and math.isfinite(t)):
            raise ScenarioError(f"Plant.advance: t must be a finite number (s); got t={t!r}")
        first = round(t / self.dt)
        if abs(first * self.dt - t) > 1e-9 * max(self.dt, abs(t)):
            first = -1  # off the grid: times t + k dt
        taken = plant_integrate_at(self._addresses, float(t), first, steps, array, self._params, u1, u2, self._stages, self._scratch)
        # plant_integrate stops after the step that left the bound, so a bad last step returns taken == steps
        bound = self.scenario.simulation.state_bound
        if taken < steps or not np.all(np.isfinite(array)) or np.max(np.abs(array)) > bound:
            raise plant_diverged(array, float(t) + taken * self.dt, bound, self.state_names)
        return array

    def arrays(self) -> PlantArrays:
        """The arrays this plant integrates with (:class:`PlantArrays`), for a compiled loop."""
        return PlantArrays(self._params, self._stages, self._scratch)

    def measure(self, state) -> tuple[np.ndarray, np.ndarray]:
        """The pose and speeds a sensor would read from a plant state (no noise; the controller adds it).

        Parameters
        ----------
        state : array_like
            A plant state.

        Returns
        -------
        tuple of numpy.ndarray
            ``pose = (x, y, theta)`` and ``speeds = (v, w)``.
        """
        x, y, theta, v, w = measure(self._check_state(state), self._params)
        return np.array((x, y, theta)), np.array((v, w))

    def run_sampled(self, step, duration: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Close the loop with ``step`` as the digital controller, from :meth:`reset`.

        Every ``simulation.sample_time`` seconds the plant is measured, ``step(t, pose, speeds)``
        gives the input and the plant advances with it held until the next sample, as the loop
        around :class:`Controller` in ``simulate``'s sampled mode (:class:`nftsm.simulation.loop.SampledLoop`). ``step`` may be
        :meth:`Controller.step` or any controller: one in C through ``ctypes``, one of another
        precision (:func:`nftsm.embedded.compile.in_process_controller`), your own.

        Parameters
        ----------
        step : callable
            ``step(t, pose, speeds) -> (u1, u2)``.
        duration : float, optional
            Seconds to run (default ``simulation.duration``), a whole number of samples.

        Returns
        -------
        tuple of numpy.ndarray
            ``records`` of shape ``(n, 6)``: ``t, x, y, theta, v, w`` measured at each sample,
            and ``inputs`` of shape ``(n, 2)``: what ``step`` returned.
        """
        from nftsm.simulation.loop import SampledLoop

        sample_time = self.scenario.simulation.sample_time
        duration = self.scenario.simulation.duration if duration is None else duration
        return SampledLoop(self, sample_time).run(step, round(duration / sample_time))


__all__ = ["Controller", "Plant", "Signals", "MEMORY"]
