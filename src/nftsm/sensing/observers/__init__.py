r"""Observers and differentiators: the registry of observer kinds, one module per kind.

An observer estimates what the laws need (speeds, derivatives, a lumped disturbance, the pose)
from what the sensors give (wheel angles, speeds, a gyro, an external pose). A scenario names
one kind in ``observer.kind``, with its table ``[observer.<kind>]``; each kind is also usable on
its own (:meth:`Observer.standalone`, :class:`StandaloneObserver`).

The contract of a kind
----------------------
A kind is an :class:`Observer`: its name, its settings model, ``lower(settings)`` giving its
parameter block (a list of floats), ``sizes(settings, channels)`` giving the lengths of its
arrays (:class:`ObserverSizes`) and two compiled functions, called once per sample with arrays
the caller owns (1-D, C-contiguous, float64)::

    observer_reset(block, state)
    observer_update(t, dt, measurement, input, block, state, estimate)

``observer_reset`` writes the initial state into ``state``. ``observer_update`` advances the
state by one sample and writes the estimate at ``t`` into ``estimate``:

``t`` (s)
    The time of the measurement.
``dt`` (s)
    The time since the previous update (the sample length); the first update after a reset
    ignores it (it starts the observer at ``t`` and propagates nothing).
``measurement``
    What the sensors give at ``t``. An entry that is NaN is absent this sample: the observer
    propagates its model without that entry's correction (how a slower sensor, such as an
    external pose at a lower rate, is passed).
``input``
    The known input held over the sample that ends at ``t`` (``b0 u`` of the observer's model:
    the commanded acceleration); kinds that use none ignore it (pass an empty array). Entries
    are used as given: pass zeros when the input is unknown.
``block``
    The kind's lowered settings (``lower(settings)``).
``state``
    The observer's state, ``sizes(...).state`` values, owned by the caller between calls.
``estimate``
    Written by the update: ``sizes(...).estimate`` values.

Neither function allocates (both are compiled with :func:`nftsm.jit.compile.compiled`), so the
closed loop can call them at every control sample.

Channels
--------
A *channel-wise* kind (``none``, ``levant``, ``eso``, ``high_gain``, and ``kalman`` with a linear
model) works on each entry of the measurement vector independently: channel ``c`` is a signal
:math:`y_c` (a wheel angle, a pose coordinate, a speed), with ``input[c]`` its known input when
the kind takes one. The number of channels is the length of ``measurement``. The estimate is
channel-major: channel ``c``'s ``k`` values (``sizes(...).per_channel``) are
``estimate[c k:(c + 1) k]``, the signal first, then its derivatives in increasing order (and, for
an extended-state kind, the lumped disturbance last). The state is channel-major too, ``state[0]``
of each channel's slice being 1.0 once the channel has started (0.0 after a reset). A kind with
a fixed layout (``kalman`` with ``model = "unicycle"``) documents its own vectors and takes one
"channel".

Built-in kinds: ``none`` (the measurement, optionally backward differences), ``levant``
(Levant's arbitrary-order robust exact differentiator), ``eso`` (the linear extended state
observer, bandwidth-parametrised), ``high_gain`` (Khalil's high-gain observer with the estimates
saturated against peaking) and ``kalman`` (a linear Kalman filter per channel, or an extended
Kalman filter of the unicycle with encoders, a biased gyro and an external pose).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import types
from pydantic import BaseModel, ValidationError

from nftsm.errors import ScenarioError
from nftsm.records import Registry, check_record
from nftsm.validation import SettingsModel, format_validation_error

RESET_SIGNATURE = types.void(types.float64[::1], types.float64[::1])
"""numba signature of ``observer_reset(block, state)``, for a C callback of it."""

UPDATE_SIGNATURE = types.void(types.float64, types.float64, types.float64[::1], types.float64[::1],
                              types.float64[::1], types.float64[::1], types.float64[::1])
"""numba signature of ``observer_update(t, dt, measurement, input, block, state, estimate)``."""


class ObserverSettings(SettingsModel):
    """Base of an observer kind's settings model: frozen, unknown fields refused, every field
    with a default (:class:`nftsm.validation.SettingsModel`)."""


@dataclass(frozen=True)
class ObserverSizes:
    """The lengths of an observer's arrays for given settings and channels.

    Attributes
    ----------
    state : int
        Length of ``state``.
    measurement : int
        Length of ``measurement``.
    input : int
        Length of ``input`` the kind reads (0: it reads none).
    estimate : int
        Length of ``estimate``.
    per_channel : int
        Estimate values per channel of a channel-wise kind; 0 for a fixed layout.
    """

    state: int
    measurement: int
    input: int
    estimate: int
    per_channel: int


@dataclass(frozen=True)
class Observer:
    """One observer kind of the registry.

    Attributes
    ----------
    name : str
        The name in ``observer.kind``.
    settings : type of pydantic.BaseModel
        Its settings model, the table ``[observer.<name>]``; every field has a default.
    lower : callable
        ``lower(settings) -> sequence of float``: the block its functions receive.
    reset : callable
        The compiled ``observer_reset(block, state)`` of the module contract.
    update : callable
        The compiled ``observer_update(t, dt, measurement, input, block, state, estimate)``.
    sizes : callable
        ``sizes(settings, channels) -> ObserverSizes``.
    description : str
        One line for the docs.
    """

    name: str
    settings: type[BaseModel]
    lower: Callable[[Any], Sequence[float]]
    reset: Callable
    update: Callable
    sizes: Callable[[Any, int], ObserverSizes]
    description: str = ""

    def block(self, settings: BaseModel) -> np.ndarray:
        """The lowered settings as a float64 array."""
        return np.ascontiguousarray(np.asarray(self.lower(settings), dtype=np.float64).reshape(-1))

    def validated(self, settings: BaseModel | dict | None = None) -> BaseModel:
        """``settings`` as the kind's settings model: a model as it is, a dict validated, None the defaults.

        Raises
        ------
        ScenarioError
            A bad field; the message names ``observer.<name>.<field>``, the value and what is allowed.
        """
        if isinstance(settings, self.settings):
            return settings
        if settings is None:
            settings = {}
        if not isinstance(settings, dict):
            raise ScenarioError(f"observer.{self.name}: settings must be a {self.settings.__name__} or a dict of its "
                                f"fields ({', '.join(self.settings.model_fields)}); got {settings!r}")
        try:
            return self.settings.model_validate(settings)
        except ValidationError as error:
            raise ScenarioError(format_validation_error(error, f"invalid [observer.{self.name}]", self.settings)) from None

    def state_size(self, settings: BaseModel, channels: int = 1) -> int:
        """Length of the state array for ``settings`` and ``channels``."""
        return self.sizes(settings, channels).state

    def estimate_size(self, settings: BaseModel, channels: int = 1) -> int:
        """Length of the estimate array for ``settings`` and ``channels``."""
        return self.sizes(settings, channels).estimate

    def standalone(self, settings: BaseModel | dict | None = None, channels: int = 1, **fields) -> StandaloneObserver:
        """This kind on its own: a :class:`StandaloneObserver` with ``settings`` (a model, a dict, or
        ``fields`` given as keywords) on ``channels`` channels."""
        if fields:
            if settings is not None:
                raise ScenarioError(f"observer.{self.name}: give the settings either as a model/dict or as keywords, not both")
            settings = fields
        return StandaloneObserver(self, self.validated(settings), channels)


OBSERVERS: Registry[Observer] = Registry(
    "observer kind", "observer.kind", "nftsm.sensing.observers", "nftsm.observers",
    first=tuple(f"nftsm.sensing.observers.{name}" for name in ("none", "levant", "eso", "high_gain", "kalman")),
)


def check_channels(name: str, channels: int) -> int:
    """``channels`` if it is an integer >= 1, else :class:`ScenarioError` naming the value."""
    if isinstance(channels, bool) or not isinstance(channels, int | np.integer) or channels < 1:
        raise ScenarioError(f"observer.{name}: channels must be an integer >= 1; got channels={channels!r}")
    return int(channels)


def register_observer(name: str, settings: type[BaseModel], lower: Callable[[Any], Sequence[float]], reset: Callable,
                      update: Callable, sizes: Callable[[Any, int], ObserverSizes], *, description: str = "",
                      replace: bool = False) -> Observer:
    """Add an observer kind, selectable in ``observer.kind``.

    Parameters
    ----------
    name : str
        Lower-case identifier: the name in ``observer.kind`` and the table ``[observer.<name>]``.
    settings : type of pydantic.BaseModel
        Its settings model (subclass :class:`ObserverSettings`); every field needs a default.
    lower : callable
        ``lower(settings) -> list of float``: the block.
    reset, update : callable
        The numba-compiled functions of the module contract.
    sizes : callable
        ``sizes(settings, channels) -> ObserverSizes``.
    description : str, optional
        One line for the docs.
    replace : bool
        Allow replacing a registered kind of the same name.

    Returns
    -------
    Observer

    Raises
    ------
    RegistrationError
        A bad or taken name, a function that is not compiled, or settings whose defaults fail.
    """
    record = Observer(name, settings, lower, reset, update, sizes, description)
    check_record(record, "observer kind", compiled=("reset", "update"))
    return OBSERVERS.add(record, replace=replace)


def get_observer(name: str) -> Observer:
    """The registered observer kind ``name`` (:class:`~nftsm.errors.ScenarioError` naming the
    registered ones if there is none)."""
    return OBSERVERS.get(name)


def callbacks(observer: Observer) -> tuple:
    """``(reset, update)`` of ``observer`` as C callbacks of :data:`RESET_SIGNATURE` and
    :data:`UPDATE_SIGNATURE` (:func:`nftsm.jit.intrinsics.c_callbacks`): compiled code called
    from Python takes them as their addresses, so it is compiled once for every observer kind."""
    from nftsm.jit.compile import python_function
    from nftsm.jit.intrinsics import c_callbacks

    functions = (python_function(observer.reset), python_function(observer.update))
    return c_callbacks(("observer", observer.name, *functions), (RESET_SIGNATURE, UPDATE_SIGNATURE), functions)


def standalone(kind: str, settings: BaseModel | dict | None = None, channels: int = 1, **fields) -> StandaloneObserver:
    """The observer kind ``kind`` on its own (:meth:`Observer.standalone`)."""
    return get_observer(kind).standalone(settings, channels, **fields)


_RUNNER_SOURCE = '''\
# Generated by nftsm.sensing.observers: a batch of updates of the observer kind {name!r}; do not edit.
from numba import njit

from nftsm.sensing.observers import get_observer

UPDATE = get_observer({name!r}).update


@njit(cache=True, error_model="numpy", _nrt=False)
def run(times, dts, measurements, inputs, block, state, estimates):
    for k in range(times.shape[0]):
        UPDATE(times[k], dts[k], measurements[k], inputs[k], block, state, estimates[k])
'''


@functools.cache
def _runner(name: str, salt: str, cache: bool):
    from nftsm.jit.codegen import generated_module

    return generated_module("observer", _RUNNER_SOURCE.format(name=name), salt, cache=cache).run


def batch_runner(observer: Observer):
    """The compiled ``run(times, dts, measurements, inputs, block, state, estimates)`` of ``observer``:
    its update at every row (a generated module, so numba caches it on disk)."""
    from nftsm.jit.codegen import cacheable, function_salt
    from nftsm.jit.compile import python_function

    update = python_function(observer.update)
    return _runner(observer.name, function_salt(update), cacheable(update))


class StandaloneObserver:
    """An observer kind on its own: ``reset()`` and ``update(t, measurement, input) -> estimate``
    on numpy arrays, over the kind's compiled functions.

    Parameters
    ----------
    observer : Observer
        The kind.
    settings : pydantic.BaseModel
        Its validated settings.
    channels : int
        Channels of a channel-wise kind (1 for a fixed layout).

    Attributes
    ----------
    sizes : ObserverSizes
        The lengths of its arrays.
    block : numpy.ndarray
        The lowered settings.
    state : numpy.ndarray
        The compiled state (read it; :meth:`reset` and :meth:`update` write it).
    """

    def __init__(self, observer: Observer, settings: BaseModel, channels: int = 1):
        self.observer = observer
        self.settings = settings
        self.channels = check_channels(observer.name, channels)
        self.sizes = observer.sizes(settings, self.channels)
        self.block = observer.block(settings)
        self.state = np.zeros(self.sizes.state)
        self._estimate = np.zeros(self.sizes.estimate)
        self._no_input = np.zeros(max(self.sizes.input, 1))
        self._last_t: float | None = None
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: the next update starts the observer."""
        self.observer.reset(self.block, self.state)
        self._last_t = None

    def _vector(self, value, size: int, what: str) -> np.ndarray:
        array = np.ascontiguousarray(np.asarray(value, dtype=np.float64).reshape(-1))
        if array.size != size:
            raise ValueError(f"observer.{self.observer.name}: {what} must have {size} value(s); got {array.size} ({value!r})")
        return array

    def _input(self, value, rows: int | None = None) -> np.ndarray:
        size = self.sizes.input
        if value is None:
            return self._no_input if rows is None else np.zeros((rows, max(size, 1)))
        if size == 0:
            if np.asarray(value).size:
                raise ValueError(f"observer.{self.observer.name}: this kind takes no input; got input={value!r}")
            return self._no_input if rows is None else np.zeros((rows, 1))
        if rows is None:
            return self._vector(value, size, "input")
        array = np.ascontiguousarray(np.asarray(value, dtype=np.float64).reshape(rows, -1))
        if array.shape[1] != size:
            raise ValueError(f"observer.{self.observer.name}: inputs must have {size} column(s); got shape {array.shape}")
        return array

    def _dt(self, t: float) -> float:
        if not np.isfinite(t):
            raise ValueError(f"observer.{self.observer.name}: t must be finite; got t={t!r}")
        if self._last_t is None:
            return 0.0
        if not t > self._last_t:
            raise ValueError(f"observer.{self.observer.name}: times must increase; got t={t!r} after t={self._last_t!r}")
        return t - self._last_t

    def update(self, t: float, measurement, input=None) -> np.ndarray:
        """The estimate at ``t`` from the measurement there (and the input held over the sample that ends there).

        Parameters
        ----------
        t : float
            Time (s), later than the previous update's.
        measurement : float or array_like
            ``sizes.measurement`` values; NaN marks an absent entry.
        input : float or array_like, optional
            ``sizes.input`` values (zeros if omitted).

        Returns
        -------
        numpy.ndarray
            The estimate, ``sizes.estimate`` values (a copy).
        """
        t = float(t)
        dt = self._dt(t)
        y = self._vector(measurement, self.sizes.measurement, "measurement")
        self.observer.update(t, dt, y, self._input(input), self.block, self.state, self._estimate)
        self._last_t = t
        return self._estimate.copy()

    def run(self, times, measurements, inputs=None) -> np.ndarray:
        """Updates at every time of ``times`` (continuing from the current state), compiled in one loop.

        Parameters
        ----------
        times : array_like
            Increasing times (s), shape ``(K,)``.
        measurements : array_like
            Shape ``(K, sizes.measurement)`` (or ``(K,)`` for one value a sample).
        inputs : array_like, optional
            Shape ``(K, sizes.input)``; zeros if omitted.

        Returns
        -------
        numpy.ndarray
            The estimates, shape ``(K, sizes.estimate)``.
        """
        times = np.ascontiguousarray(np.asarray(times, dtype=np.float64).reshape(-1))
        rows = times.size
        if rows == 0:
            return np.zeros((0, self.sizes.estimate))
        ys = np.ascontiguousarray(np.asarray(measurements, dtype=np.float64).reshape(rows, -1))
        if ys.shape[1] != self.sizes.measurement:
            raise ValueError(f"observer.{self.observer.name}: measurements must have {self.sizes.measurement} column(s); "
                             f"got shape {ys.shape}")
        if not np.all(np.isfinite(times)):
            raise ValueError(f"observer.{self.observer.name}: times must be finite")
        dts = np.diff(times, prepend=times[0] if self._last_t is None else self._last_t)
        if self._last_t is None:
            dts[0] = 0.0
        if np.any(dts[0 if self._last_t is not None else 1:] <= 0.0):
            raise ValueError(f"observer.{self.observer.name}: times must increase")
        us = self._input(inputs, rows)
        out = np.zeros((rows, self.sizes.estimate))
        batch_runner(self.observer)(times, dts, ys, us, self.block, self.state, out)
        self._last_t = float(times[-1])
        return out


def per_channel_sizes(channels: int, state: int, estimate: int, inputs: bool) -> ObserverSizes:
    """The sizes of a channel-wise kind with ``state`` and ``estimate`` values per channel."""
    return ObserverSizes(state=channels * state, measurement=channels, input=channels if inputs else 0,
                         estimate=channels * estimate, per_channel=estimate)
