"""The registry of speed-loop laws: one table says which laws exist, and the scenario schema,
the lowering, the kernel, ``compare``, sweeps, the CLI and the docs read it.

A law is a :class:`Law`: its name, its settings model (its own fields only, the table
``[controller.<name>]`` of a scenario), how those settings become numbers for the kernel, its
own state, and its compiled speed-loop function. Every built-in law lives in its own module of
:mod:`nftsm.control.laws`, found here by name; a law from outside the package is added with
:func:`register_law` (or through the entry-point group ``nftsm.laws``).

The speed-loop contract
-----------------------
A speed-loop law acts on the speed errors ``e = V - V_c`` of eq (13) and returns the rates it
commands for them; the closed loop does the rest, the same for every law (eq (19)):

.. math:: \\tau = E^{-1}\\big(\\dot V_c + \\dot e^{*} - \\hat\\delta\\big)

with :math:`\\hat\\delta` the estimator's output. Its signature (all floats are float64)::

    law(t, e1, e2, state, settings, state_rate, out) -> event

``t`` time (s); ``e1, e2`` the speed errors (m/s, rad/s); ``state`` the law's own state
(read-only, ``len(state_names)`` values); ``settings`` the law's lowered settings (read-only);
``state_rate`` written with the rate of ``state``; ``out`` (4 values) written with the commanded
error rates ``(e1*', e2*')`` and two sliding variables ``(s1, s2)`` for the record (write 0 if
the law has none). It returns 0.0, or a nonzero event when it met a singularity (the run then
stops with :class:`~nftsm.errors.SingularControl`). It must not allocate. Under sampled control
the closed loop advances ``state`` by forward Euler once per sample; under continuous control
it is integrated with the plant.
"""

from __future__ import annotations

import ctypes
import importlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import cfunc, float64, types
from numba.core.types import FunctionType
from pydantic import BaseModel

from nftsm.control.settings import NoSettings
from nftsm.errors import LawRegistrationError, ScenarioError
from nftsm.jit.compile import is_numba_function, python_function
from nftsm.jit.intrinsics import function_at, remember_callback
from nftsm.records import Registry, check_name, numeric_fields

SPEED_LOOP_SIGNATURE = float64(
    float64, float64, float64, types.float64[::1], types.float64[::1], types.float64[::1], types.float64[::1]
)
"""numba signature of a compiled speed-loop law: ``(t, e1, e2, state, settings, state_rate, out) -> event``."""

ENTRY_POINT_GROUP = "nftsm.laws"

SPEED_LOOP_TYPE = FunctionType(SPEED_LOOP_SIGNATURE)
"""numba type of a speed-loop law passed to the kernel (it depends on the signature only)."""


law_at = function_at(SPEED_LOOP_SIGNATURE)
"""The speed-loop law whose C callback is at an address (an int64), as a first-class function
(:func:`nftsm.jit.intrinsics.function_at`): compiled code called from Python takes the law as this
address, which costs nothing to pass. The caller keeps the ``cfunc``
(:meth:`Law.function_pointer`) alive while the address is in use."""


lower_numeric_fields = numeric_fields
"""The default lowering of a law's settings (:func:`nftsm.records.numeric_fields`)."""


def _no_initial_state(settings: BaseModel, e1: float, e2: float) -> list[float]:
    return []


@dataclass(frozen=True)
class Law:
    """One speed-loop law of the registry.

    Attributes
    ----------
    name : str
        Its ``controller.kind``.
    speed_loop : callable
        The speed-loop function of the contract above: a numba ``njit`` function (compiled
        into the kernel) or plain Python (``compiled = False``: called back from the kernel
        through ``ctypes``, much slower than compiled code, and not usable by Dask workers).
    settings : type of pydantic.BaseModel
        Its settings model, the table ``[controller.<name>]``; every field has a default.
    lower : callable
        ``lower(settings) -> sequence of float``: the ``settings`` array the law receives.
    state_names : tuple of str
        Names of its own state's components (may be empty).
    initial_state : callable
        ``initial_state(settings, e1, e2) -> sequence of float``: its state at t = 0 given the
        initial speed errors.
    description : str
        One line for the docs and ``--help``.
    ideal_velocity : bool
        The law commands speeds, not torques: the plant is eq (4) driven by eq (7) (the
        ``kinematic_only`` reference law).
    observer_gain : callable or None
        ``observer_gain(settings) -> float``: the bandwidth of the closed loop's disturbance
        observer the law runs with (``nftsm_robust``); None for none.
    anti_windup : callable or None
        ``anti_windup(settings) -> bool``: whether the kernel holds the law's first two states,
        the integrals of ``e1`` and ``e2``, while a torque saturates (conditional integration,
        :func:`nftsm.kernel.closed_loop.held_integral_rate`: a held integral may only shrink);
        None: the law has no integrals to hold (``pid`` declares it).
    singularity : str
        What the law's nonzero event means, for the error message; ``{settings}`` in it stands
        for the law's settings (e.g. ``{settings.limit:g}``).
    compiled : bool
        Whether ``speed_loop`` is numba-compiled.
    compared_by_default : bool
        Whether :func:`nftsm.compare` runs it when no laws are named.
    """

    name: str
    speed_loop: Callable
    settings: type[BaseModel] = NoSettings
    lower: Callable[[Any], Sequence[float]] = lower_numeric_fields
    state_names: tuple[str, ...] = ()
    initial_state: Callable[[Any, float, float], Sequence[float]] = _no_initial_state
    description: str = ""
    ideal_velocity: bool = False
    observer_gain: Callable[[Any], float] | None = None
    anti_windup: Callable[[Any], bool] | None = None
    singularity: str = "the law met a singularity"
    compiled: bool = True
    compared_by_default: bool = False
    _pointer: dict = field(default_factory=dict, repr=False, compare=False)

    def function_pointer(self, math: str = "libm"):
        """The law as a C callback of :data:`SPEED_LOOP_SIGNATURE`, for the kernel.

        The kernel receives it as a first-class function argument, whose numba type depends
        on the signature only, so the kernel's own disk cache serves every law. A compiled law
        is compiled as a ``cfunc`` (cached on disk); under ``math = "fast"``
        (``simulation.math``) it is the law's :func:`~nftsm.jit.mathmode.fast_twin`, whose
        ``cfunc`` is cached on disk too, through a generated module (:func:`fast_pointer_source`)
        when the law is registered under its name, else compiled once per process. A plain-Python
        law is reached through a ``ctypes`` callback (:func:`python_law_pointer`), the same in
        both modes: it runs everywhere, slower.
        """
        if math not in self._pointer:
            if self.compiled and math == "fast":
                self._pointer[math] = self._fast_pointer()
            elif self.compiled:
                python_function = getattr(self.speed_loop, "py_func", self.speed_loop)
                try:
                    pointer = cfunc(SPEED_LOOP_SIGNATURE, cache=True, error_model="numpy")(python_function)
                except RuntimeError:  # no file to cache beside (a law typed into a REPL or a notebook)
                    pointer = cfunc(SPEED_LOOP_SIGNATURE, error_model="numpy")(python_function)
                self._pointer[math] = pointer
            else:
                self._pointer[math] = python_law_pointer(self.speed_loop)
            remember_callback(self._pointer[math].address, self.kernel_function(math) if self.compiled else self.speed_loop)
        return self._pointer[math]

    def _fast_pointer(self):
        """The ``cfunc`` of the law's fast twin: from its generated module (numba's disk cache)
        when :func:`get_law` finds this law by its name, else compiled here."""
        if LAWS.find(self.name) is self:
            from nftsm.jit.codegen import cacheable, function_salt, generated_module

            law = python_function(self.speed_loop)
            return generated_module("fastlaw", fast_pointer_source(self.name), function_salt(law), cache=cacheable(law)).law_pointer
        return cfunc(SPEED_LOOP_SIGNATURE, error_model="numpy")(self.kernel_function("fast").py_func)

    def pointer_compiled(self, math: str = "libm") -> bool:
        """Whether :meth:`function_pointer` of ``math`` has been made in this process."""
        return math in self._pointer

    def kernel_function(self, math: str = "libm"):
        """The compiled speed-loop function the kernel runs under ``simulation.math = math``:
        ``speed_loop`` itself, or its :func:`~nftsm.jit.mathmode.fast_twin` under ``"fast"``."""
        if math == "fast":
            from nftsm.jit.mathmode import fast_twin

            return fast_twin(self.speed_loop)
        return self.speed_loop

    def singularity_message(self, settings: BaseModel) -> str:
        """What the law's nonzero event means, with its settings filled in (``"<name> singularity: ..."``)."""
        return f"{self.name} singularity: {self.singularity.format(settings=settings)}"

    def default_settings(self) -> BaseModel:
        """The settings with every field at its default."""
        return self.settings()


_PYTHON_CALLBACK = ctypes.CFUNCTYPE(
    ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double,
    ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p,
)


def fast_pointer_source(name: str) -> str:
    """Source of the module whose ``law_pointer`` is the fast twin of the registered law
    ``name`` as a ``cfunc`` of :data:`SPEED_LOOP_SIGNATURE`, cached on disk (numba caches a
    function by its file; the twin itself, made at run time, has none). The twin is inlined into
    it, so the cached code is the whole law."""
    return f"""\
# Generated by nftsm.control.registry: the fast twin of the law {name!r} as a C callback; do not edit.
from numba import cfunc
from nftsm.control.registry import SPEED_LOOP_SIGNATURE, get_law
from nftsm.jit.mathmode import fast_twin

LAW = fast_twin(get_law({name!r}).speed_loop)


@cfunc(SPEED_LOOP_SIGNATURE, cache=True, error_model="numpy")
def law_pointer(t, e1, e2, state, settings, state_rate, out):
    return LAW(t, e1, e2, state, settings, state_rate, out)
"""


def python_law_pointer(function: Callable):
    """A C callback of :data:`SPEED_LOOP_SIGNATURE` that calls the plain-Python ``function``.

    The compiled shim passes the arrays' addresses and lengths to a ``ctypes`` callback, which
    wraps them as numpy views (no copies: what ``function`` writes into ``state_rate`` and
    ``out`` reaches the kernel) and calls ``function``. An exception inside ``function`` cannot
    cross the C boundary: it is printed by ``ctypes`` and the law's output is NaN, which the
    kernel's divergence check then stops with the time and the state.
    """

    def view(address, length):
        if length == 0:
            return np.zeros(0)
        return np.ctypeslib.as_array(ctypes.cast(address, ctypes.POINTER(ctypes.c_double)), (length,))

    def callback(t, e1, e2, state, n_state, settings, n_settings, state_rate, out):
        outputs = view(out, 4)
        outputs[:] = math.nan  # stays NaN if function raises
        return float(function(t, e1, e2, view(state, n_state), view(settings, n_settings), view(state_rate, n_state), outputs))

    c_callback = _PYTHON_CALLBACK(callback)

    def shim(t, e1, e2, state, settings, state_rate, out):
        return c_callback(t, e1, e2, state.ctypes.data, state.shape[0], settings.ctypes.data, settings.shape[0],
                          state_rate.ctypes.data, out.ctypes.data)

    pointer = cfunc(SPEED_LOOP_SIGNATURE)(shim)
    pointer.python_callback = c_callback  # keep the callback alive as long as the pointer
    return pointer


class _LawRegistry(Registry):
    """The law registry: an entry point may also name a function, registered under the entry's name."""

    def load_entry_points(self) -> list[str]:
        from importlib.metadata import entry_points

        before = set(self._records)
        for entry in entry_points(group=self.entry_points):
            loaded = entry.load()
            if callable(loaded) and entry.name not in self._records:
                register_law(entry.name, loaded, getattr(loaded, "settings", None))
        return [name for name in self._records if name not in before]


LAWS: Registry[Law] = _LawRegistry("law", "controller.kind", "nftsm.control.laws", ENTRY_POINT_GROUP,
                                   first=("nftsm.control.laws.nftsm",))
"""The speed-loop laws: the built-in ones of :mod:`nftsm.control.laws` (the paper's first), those of
installed packages (entry-point group ``nftsm.laws``), then those given to :func:`register_law`."""


def load_entry_point_laws() -> list[str]:
    """Import the laws that installed packages declare in the entry-point group ``nftsm.laws``.

    An entry point names a module (``mypackage.laws``), which registers its laws on import, or
    a function (``mypackage.laws:my_law``), registered under the entry point's name with the
    function's ``settings`` attribute as its settings model. Returns the names it registered.
    """
    return LAWS.load_entry_points()


def register_law(
    name: str,
    law: Callable,
    settings: type[BaseModel] | None = None,
    *,
    lower: Callable[[Any], Sequence[float]] | None = None,
    state_names: Sequence[str] = (),
    initial_state: Callable[[Any, float, float], Sequence[float]] | None = None,
    description: str = "",
    ideal_velocity: bool = False,
    observer_gain: Callable[[Any], float] | None = None,
    anti_windup: Callable[[Any], bool] | None = None,
    singularity: str = "the law met a singularity",
    compared_by_default: bool = False,
    replace: bool = False,
) -> Law:
    """Add a speed-loop law to the registry, selectable as ``controller.kind = name``.

    Parameters
    ----------
    name : str
        Lower-case identifier; the scenario's ``controller.kind`` and table ``[controller.<name>]``.
    law : callable
        The speed-loop function of the module's contract. A numba ``njit`` function runs
        compiled in :func:`~nftsm.simulate`, batches, ``compare``, sweeps and
        :class:`~nftsm.Controller`; a plain Python function runs there too but is not compiled
        (a ``ctypes`` callback: fine for a :class:`~nftsm.Controller` at 1 kHz, slow for long
        studies).
    settings : type of pydantic.BaseModel, optional
        The law's settings model (subclass :class:`LawSettings`); every field needs a default.
    lower : callable, optional
        ``lower(settings) -> list of float``; default: every field as a float, in order.
    state_names : sequence of str, optional
        The law's own state components.
    initial_state : callable, optional
        ``initial_state(settings, e1, e2) -> list of float``; default zeros.
    description : str, optional
        One line for the docs.
    ideal_velocity, observer_gain, anti_windup, singularity, compared_by_default
        See :class:`Law`.
    replace : bool, optional
        Allow replacing a registered law of the same name.

    Returns
    -------
    Law
        The registered entry.

    Raises
    ------
    LawRegistrationError
        A bad name, a name already taken (without ``replace``), a settings model whose fields
        lack defaults, a state of the wrong length, or ``anti_windup`` on a law with fewer
        than two states.
    """
    check_name(name, "law")
    if name in LAWS and not replace:
        raise LawRegistrationError(f"a law named {name!r} is registered already; pass replace=True to replace it")
    if not callable(law):
        raise LawRegistrationError(f"law must be a function; got {law!r}")
    settings = settings or NoSettings
    if not (isinstance(settings, type) and issubclass(settings, BaseModel)):
        raise LawRegistrationError(f"settings must be a pydantic model class; got {settings!r}")
    try:
        defaults = settings()
    except Exception as error:
        raise LawRegistrationError(f"every field of {settings.__name__} needs a default (an absent table means defaults): {error}") from None
    names = tuple(state_names)
    initial = initial_state or (lambda s, e1, e2: [0.0] * len(names))
    start = list(initial(defaults, 0.0, 0.0))
    if len(start) != len(names):
        raise LawRegistrationError(f"initial_state gives {len(start)} values for {len(names)} state names {list(names)}")
    if anti_windup is not None and len(names) < 2:
        raise LawRegistrationError(f"anti_windup holds the law's first two states, the integrals of e1 and e2; "
                                   f"got state_names={list(names)!r}")
    entry = Law(
        name=name, speed_loop=law, settings=settings, lower=lower or lower_numeric_fields, state_names=names,
        initial_state=initial, description=description, ideal_velocity=ideal_velocity, observer_gain=observer_gain,
        anti_windup=anti_windup,
        singularity=singularity, compiled=is_numba_function(law), compared_by_default=compared_by_default,
    )
    entry.lower(defaults)  # fails now, not in the middle of a study
    return LAWS.add(entry, replace=True)


def get_law(name: str) -> Law:
    """The registered law called ``name``.

    Raises
    ------
    ScenarioError
        No such law; the message lists the registered ones.
    """
    return LAWS.get(name)


def law_names() -> tuple[str, ...]:
    """Names of every registered law, built-in first, in registration order."""
    return LAWS.names()


def default_comparison() -> tuple[str, ...]:
    """The laws :func:`nftsm.compare` runs when none are named (``compared_by_default``)."""
    return tuple(name for name in law_names() if get_law(name).compared_by_default)


def resolve_law(law: str | Law) -> Law:
    """A :class:`Law` from a registered name, a ``module:function`` reference or a Law."""
    if isinstance(law, Law):
        if LAWS.find(law.name) is not law:
            raise ScenarioError(f"law {law.name!r} is not the registered law of that name: register it with register_law")
        return law
    if isinstance(law, str) and ":" in law:
        return load_law_reference(law)
    return get_law(law)


def load_law_reference(reference: str) -> Law:
    """Import ``module:function`` and register that function as a law named after it.

    The module may instead register the law itself on import (``register_law``); then the
    name after the colon is the registered name.
    """
    module_name, sep, attribute = reference.partition(":")
    if not sep or not module_name or not attribute:
        raise ScenarioError(f"a law reference looks like module:function; got {reference!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise ScenarioError(f"cannot import the module of law {reference!r}: {error}") from None
    if attribute in law_names():
        return get_law(attribute)
    function = getattr(module, attribute, None)
    if function is None:
        raise ScenarioError(f"module {module_name!r} has no attribute {attribute!r} (law {reference!r})")
    settings = getattr(function, "settings", None)
    return register_law(attribute, function, settings)
