r"""Sensors: the registry of sensor kinds, one module per kind, and the raw measurement they fill.

A scenario names its sensors in ``sensor.kind`` (one name or a list: ``["encoders", "gyro"]``),
each with its table ``[sensor.<kind>]``. ``"ideal"``, the default, is no record: the controller
reads the true pose and speeds, with the Gaussian noise of ``sensor.pose_std`` and
``sensor.speed_std`` (drawn in the compiled kernel). Any other kind makes the run *sensed*: the
plant side produces a raw measurement, the controller side turns it into a pose and speeds
(:mod:`nftsm.sensing.estimation`, with the scenario's ``[observer]``), and the run goes through
the sampled loop (:func:`nftsm.simulation.sensed.simulate_sensed`).

The raw measurement
-------------------
One vector of :data:`RAW_FIELDS`, written afresh at every control sample; an entry no sensor
wrote this sample is NaN (absent):

``ticks_1``, ``ticks_2``
    The encoder counts of the wheels of ``tau1`` and ``tau2`` (whole numbers, as floats).
``gyro``
    The yaw rate a gyro reads (rad/s).
``x``, ``y``, ``theta``
    An external pose fix (m, m, rad; ``theta`` wrapped to [-pi, pi)).
``pose_stamp``
    The time the fix describes (s): the fix arrives ``latency`` after it.

The contract of a kind
----------------------
A kind is a :class:`Sensor`: its name, its settings model, the raw entries it writes, a
``period(settings, sample_time)`` (the time between its readings, or ``None`` when it reads at
every sample) and ``model(settings, robot, sample_time, rng) -> model``. The model is the
sensor's state over a run::

    model.reset(truth)          # at t = 0; truth = (x, y, theta, v, w), the true pose and speeds
    model.step(t, dt, truth)    # after each plant step of simulation.dt, truth at its end
    model.read(k, t, truth, raw)  # at control sample k (t = k sample_time): write its entries

``robot`` is :class:`RobotGeometry` (the true wheel radius and half axle); ``rng`` a
:class:`numpy.random.Generator` of its own, seeded from ``sensor.seed`` and the kind's name, so
one kind's noise does not change when another kind is added.

A compiled kind
---------------
A kind registered with ``compiled=`` (:class:`CompiledSensor`; the shipped ``encoders``,
``gyro`` and ``external_pose`` are) is three compiled functions on flat arrays, its model is
:class:`CompiledModel` and a run of it steps in compiled code
(:mod:`nftsm.kernel.sensed_loop`)::

    reset(block, state, truth)
    step(block, state, dt, truth)
    read(block, state, k, t, truth, raw, noise)

``block`` is ``lower(settings, robot, sample_time)``: its first entries are :data:`B_EVERY` (the
samples between readings), :data:`B_DRAWS` (the standard normal draws a reading takes) and
:data:`B_STATE` (the length of ``state``). ``read`` is called at every sample; at a reading
sample (``k % every == 0``) ``noise`` holds the reading's ``draws`` standard normal draws, at
others it is empty. The draws come from the kind's generator in order, so a kind's readings are
the same whether its run steps in Python or in compiled code.
"""

from __future__ import annotations

import functools
import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import types
from pydantic import BaseModel

from nftsm.errors import RegistrationError
from nftsm.jit.compile import compiled, is_numba_function
from nftsm.records import Registry, check_record
from nftsm.validation import SettingsModel

RAW_FIELDS = ("ticks_1", "ticks_2", "gyro", "x", "y", "theta", "pose_stamp")
"""The entries of the raw measurement, in order."""
TICKS_1, TICKS_2, GYRO, POSE_X, POSE_Y, POSE_THETA, POSE_STAMP = range(len(RAW_FIELDS))

B_EVERY, B_DRAWS, B_STATE = range(3)
"""The header of a compiled kind's block: samples between readings, draws per reading, state length."""
BLOCK_HEADER = 3
"""Entries of that header: a kind's own fields start here."""

_ARRAY = types.float64[::1]
RESET_SIGNATURE = types.void(_ARRAY, _ARRAY, _ARRAY)
"""numba signature of a compiled kind's ``reset(block, state, truth)``."""
STEP_SIGNATURE = types.void(_ARRAY, _ARRAY, types.float64, _ARRAY)
"""numba signature of ``step(block, state, dt, truth)``."""
READ_SIGNATURE = types.void(_ARRAY, _ARRAY, types.int64, types.float64, _ARRAY, _ARRAY, _ARRAY)
"""numba signature of ``read(block, state, k, t, truth, raw, noise)``."""


class SensorSettings(SettingsModel):
    """Base of a sensor kind's settings model: frozen, unknown fields refused, every field with a default."""


@dataclass(frozen=True)
class RobotGeometry:
    """The true geometry the sensors see: wheel radius ``r`` and half axle ``R`` (m)."""

    r: float
    R: float


@dataclass(frozen=True)
class CompiledSensor:
    """The compiled form of a sensor kind (the module docstring, "A compiled kind").

    Attributes
    ----------
    lower : callable
        ``lower(settings, robot, sample_time) -> sequence of float``: the block, starting with
        ``every, draws, state_length`` (:data:`BLOCK_HEADER` entries).
    reset, step, read : callable
        numba-compiled functions of :data:`RESET_SIGNATURE`, :data:`STEP_SIGNATURE` and
        :data:`READ_SIGNATURE`.
    """

    lower: Callable[..., Any]
    reset: Callable[..., Any]
    step: Callable[..., Any]
    read: Callable[..., Any]

    def callbacks(self, name: str) -> tuple:
        """``(reset, step, read)`` as C callbacks (:func:`nftsm.jit.intrinsics.c_callbacks`), for
        the compiled loop, which takes them by address."""
        from nftsm.jit.compile import python_function
        from nftsm.jit.intrinsics import c_callbacks

        functions = tuple(python_function(f) for f in (self.reset, self.step, self.read))
        return c_callbacks(("sensor", name, *functions), (RESET_SIGNATURE, STEP_SIGNATURE, READ_SIGNATURE), functions)


class CompiledModel:
    """The model of a compiled kind over one run (the module docstring's contract), on its
    :class:`CompiledSensor`'s block and state: the noise of a reading drawn from ``rng``."""

    def __init__(self, form: CompiledSensor, settings, robot, sample_time: float, rng):
        self.form = form
        self.block = np.array(form.lower(settings, robot, sample_time), dtype=np.float64)
        self.state = np.zeros(int(self.block[B_STATE]))
        self.every = int(self.block[B_EVERY])
        self.draws = int(self.block[B_DRAWS])
        self.rng = rng
        self._none = np.empty(0)

    def reset(self, truth) -> None:
        self.form.reset(self.block, self.state, _truth(truth))

    def step(self, t: float, dt: float, truth) -> None:
        self.form.step(self.block, self.state, float(dt), _truth(truth))

    def read(self, k: int, t: float, truth, raw) -> None:
        reading = self.draws and k % self.every == 0
        noise = self.rng.standard_normal(self.draws) if reading else self._none
        self.form.read(self.block, self.state, int(k), float(t), _truth(truth), raw, noise)


def _truth(truth) -> np.ndarray:
    return np.ascontiguousarray(truth, dtype=np.float64)


@dataclass(frozen=True)
class Sensor:
    """One sensor kind of the registry.

    Attributes
    ----------
    name : str
        The name in ``sensor.kind``.
    settings : type of pydantic.BaseModel
        Its settings model, the table ``[sensor.<name>]``; every field has a default.
    writes : tuple of int
        The indices of :data:`RAW_FIELDS` it writes.
    model : callable
        ``model(settings, robot, sample_time, rng)``: the sensor's state over one run (the module
        docstring).
    period : callable
        ``period(settings, sample_time) -> float or None``: the time between its readings (s),
        ``None`` for every sample; checked to be a whole number of samples.
    description : str
        One line for the docs.
    compiled : CompiledSensor or None
        Its compiled form (a run of it steps in compiled code), or None.
    """

    name: str
    settings: type[BaseModel]
    writes: tuple[int, ...]
    model: Callable[..., Any]
    period: Callable[[Any, float], float | None]
    description: str = ""
    compiled: CompiledSensor | None = None


SENSORS: Registry[Sensor] = Registry(
    "sensor kind", "sensor.kind", "nftsm.sensing.sensors", "nftsm.sensors",
    first=tuple(f"nftsm.sensing.sensors.{name}" for name in ("encoders", "gyro", "external_pose")),
)


def register_sensor(name: str, settings: type[BaseModel], writes: tuple[int, ...], model: Callable[..., Any] | None = None,
                    period: Callable[[Any, float], float | None] | None = None, *, description: str = "",
                    compiled: CompiledSensor | None = None, replace: bool = False) -> Sensor:
    """Add a sensor kind, selectable in ``sensor.kind``.

    Parameters
    ----------
    name : str
        Lower-case identifier: the name in ``sensor.kind`` and the table ``[sensor.<name>]``.
    settings : type of pydantic.BaseModel
        Its settings model (subclass :class:`SensorSettings`); every field needs a default.
    writes : tuple of int
        Indices of :data:`RAW_FIELDS` its model writes.
    model : callable, optional
        ``model(settings, robot, sample_time, rng)`` returning an object with ``reset``, ``step``
        and ``read`` (the module docstring); by default, with ``compiled``, its :class:`CompiledModel`.
    period : callable, optional
        ``period(settings, sample_time)``: seconds between readings, or ``None`` (every sample,
        the default).
    description : str, optional
        One line for the docs.
    compiled : CompiledSensor, optional
        The kind's compiled form (the module docstring, "A compiled kind").
    replace : bool
        Allow replacing a registered kind of the same name.

    Returns
    -------
    Sensor

    Raises
    ------
    RegistrationError
        A bad or taken name, neither ``model`` nor ``compiled``, a compiled form whose functions
        are not compiled, or settings whose defaults fail.
    """
    if model is None:
        if compiled is None:
            raise RegistrationError(f"sensor kind {name!r}: give its model, its compiled form (compiled=), or both")
        model = functools.partial(CompiledModel, compiled)
    record = Sensor(name, settings, tuple(int(i) for i in writes), model, period or every_sample, description, compiled)
    check_record(record, "sensor kind", lowering=False)
    if compiled is not None:
        for attribute in ("reset", "step", "read"):
            if not is_numba_function(getattr(compiled, attribute)):
                raise RegistrationError(f"sensor kind {name!r}: compiled.{attribute} must be a numba-compiled function "
                                        f"(@numba.njit or nftsm.jit.compile.compiled); got {getattr(compiled, attribute)!r}")
    return SENSORS.add(record, replace=replace)


def every_sample(settings, sample_time: float) -> None:
    """The period of a sensor read at every control sample."""
    return None


def rate_period(rate: float) -> float | None:
    """``1 / rate`` (s), or ``None`` for ``rate = inf`` (every sample)."""
    return None if math.isinf(rate) else 1.0 / rate


def settings_period(settings, sample_time: float) -> float | None:
    """The period of a kind whose settings have a ``rate`` (Hz; inf: every sample): :func:`rate_period`."""
    return rate_period(settings.rate)


def check_rate(name: str, value: float) -> float:
    """``value`` if it is a rate > 0 (inf: every control sample), else ``ValueError`` naming ``name``."""
    if not value > 0:
        raise ValueError(f"must be > 0 (inf: every control sample); got {name}={value!r}")
    return value


def samples_per_period(period: float | None, sample_time: float) -> int | None:
    """The whole number of control samples in ``period``, or ``None`` when it is not one (or ``period`` is None: 1)."""
    if period is None:
        return 1
    ratio = period / sample_time
    whole = round(ratio)
    return whole if whole >= 1 and abs(ratio - whole) <= 1e-9 * max(1.0, ratio) else None


def timing_problems(kinds: tuple[str, ...], tables, sample_time: float) -> list[tuple[str, str]]:
    """``(dotted field, message)`` for each chosen kind whose period is not a whole number of samples."""
    problems = []
    for name in kinds:
        sensor = SENSORS.get(name)
        period = sensor.period(tables(name), sample_time)
        if samples_per_period(period, sample_time) is None:
            problems.append((f"sensor.{name}.rate", f"its period 1/rate = {period:g} s must be a whole number (>= 1) of "
                             f"simulation.sample_time={sample_time:g} s; got rate={1.0 / period:g} Hz; rates that fit: "
                             f"{', '.join(f'{1.0 / (n * sample_time):g}' for n in (1, 2, 5, 10))} Hz"))
    return problems


def kind_generator(seed: int, name: str) -> np.random.Generator:
    """The noise generator of sensor kind ``name`` in a run seeded ``seed``."""
    return np.random.default_rng([int(seed), zlib.crc32(name.encode())])


@compiled
def wrap_pi(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi): ``(angle + pi) % (2 pi) - pi`` with Python's ``%``, compiled (the
    sensors and the estimation's compiled step call it alike)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class SensorSuite:
    """The chosen sensor kinds of a run, on one raw measurement.

    Parameters
    ----------
    kinds : tuple of str
        Sensor kinds (registry order).
    tables : callable
        ``tables(name)``: the settings of kind ``name``.
    robot : RobotGeometry
        The true geometry.
    sample_time : float
        The control period (s).
    seed : int
        ``sensor.seed``.
    """

    def __init__(self, kinds: tuple[str, ...], tables: Callable[[str], Any], robot: RobotGeometry, sample_time: float,
                 seed: int):
        self.kinds = kinds
        self.models = [SENSORS.get(name).model(tables(name), robot, sample_time, kind_generator(seed, name)) for name in kinds]
        self.raw = np.full(len(RAW_FIELDS), math.nan)

    def reset(self, truth) -> None:
        """Every sensor at t = 0 with the true ``(x, y, theta, v, w)``."""
        for model in self.models:
            model.reset(truth)

    def step(self, t: float, dt: float, truth) -> None:
        """After a plant step of ``dt`` ending at ``t``."""
        for model in self.models:
            model.step(t, dt, truth)

    def read(self, k: int, t: float, truth) -> np.ndarray:
        """The raw measurement of sample ``k`` (a new array; NaN where nothing was read)."""
        self.raw[:] = math.nan
        for model in self.models:
            model.read(k, t, truth, self.raw)
        return self.raw.copy()


__all__ = ["RAW_FIELDS", "SENSORS", "CompiledModel", "CompiledSensor", "RobotGeometry", "Sensor", "SensorSettings", "SensorSuite",
           "register_sensor"]
