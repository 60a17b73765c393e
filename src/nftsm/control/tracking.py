r"""The registry of kinematic trackers: the outer loop that turns the pose error into commanded speeds.

The back-stepping law of eq (7) is one kinematic tracker among several. A tracker is a
:class:`Tracker`: its name (``kinematic.kind``), its settings model (the table
``[kinematic.<name>]``, its own fields only), how those settings and the scenario become its
parameter block, and its compiled command function. Every built-in tracker lives in its own
module of :mod:`nftsm.control.trackers`; one from outside the package is added with
:func:`register_tracker` (or a module named in the entry-point group ``nftsm.trackers``). Every
tracker composes with every speed-loop law of :mod:`nftsm.control.registry`.

The tracker contract
--------------------
The command function (numba-compiled; all floats float64)::

    command(sampler, params, t, x, y, theta, v, w, settings) -> (v_c, w_c)

``sampler(tau, params)`` returns the reference sample ``(x_r, y_r, theta_r, v_r, w_r, v_r',
w_r')`` at any time ``tau`` (a tracker that follows the reference as a path searches it);
``params`` is passed to it unchanged; ``t`` is the time (s), ``(x, y, theta)`` and ``(v, w)``
the measured pose and speeds; ``settings`` the tracker's block. It returns the commanded
speeds in m/s and rad/s. It may allocate (the LQR's Riccati solver does). It never changes the
settings at the start of its block, but it may keep a memory of its own results after them,
written in place: every run owns its block (the LQR remembers its last gains there,
:func:`nftsm.control.trackers.lqr.remembered_gain`), so what it remembers must be what it would
compute again, bit for bit.

The rate of the command
-----------------------
The speed loop of eq (19) needs :math:`\dot V_c`. For ``backstepping`` it is the paper's
closed form (:func:`nftsm.control.kinematic.backstepping_velocity_rate`), computed inline by the
kernel. For every other tracker it is the central difference of the command along the robot's
motion by eq (4), with the measured speeds held (:func:`motion_points`, :func:`central_rate`):

.. math::

    \dot V_c \approx \frac{V_c(t + h, p + h\dot p) - V_c(t - h, p - h\dot p)}{2h},\qquad
    \dot p = (v\cos\theta, v\sin\theta, \omega),\quad h = \text{RATE_STEP}

exact to :math:`O(h^2)` where the command is smooth. Where a tracker switches (Regulated Pure
Pursuit's rotation in place, say), the difference spans the switch, and the speed loop sees the
jump divided by :math:`2h` for the evaluations within :math:`h` of it.

Planned trackers
----------------
A tracker may plan at its own rate in Python (the NMPC of :mod:`nftsm.control.trackers.nmpc`,
which calls CasADi): its :class:`Planning` gives the period of its plans and builds a
:class:`Planner`. Every ``period`` the :class:`~nftsm.Controller` passes the measured pose and
speeds to :meth:`Planner.plan`, which returns the tracker's new block, and the compiled command
reads the plan from it until the next one. A scenario with a planned tracker runs through
:func:`nftsm.simulation.sensed.simulate_sensed` (``simulation.control = "sampled"``, the period a
whole number of samples), where the Controller is: in compiled code between two plans, in Python
at each (the compiled batch kernel cannot call Python).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numba import njit
from pydantic import BaseModel

from nftsm.control.settings import NoSettings
from nftsm.jit.compile import compiled
from nftsm.records import Registry, check_record

RATE_STEP = 1e-3
"""The half-width ``h`` (s) of the central difference that gives :math:`\\dot V_c` (module docstring)."""

ENTRY_POINT_GROUP = "nftsm.trackers"

compiled_taking_functions = njit(error_model="numpy")
"""Compiled without the disk cache, for functions that take the sampler or a command as an argument
(as :data:`nftsm.control.trackers.pure_pursuit.compiled_taking_a_sampler`, with reference counting
allowed: a command may allocate); cached with the generated module that names them as globals."""


def _lower_nothing(settings: BaseModel, scenario: Any) -> list[float]:
    return []


class Planner(Protocol):
    """What :attr:`Planning.build` returns: the Python half of a planned tracker (module docstring)."""

    def reset(self) -> None:
        """Forget every earlier plan (the Controller's reset)."""

    def plan(self, t: float, pose: np.ndarray, speeds: np.ndarray) -> Sequence[float]:
        """The tracker's block for the period from ``t``, planned from the measured ``(x, y, theta)`` and ``(v, w)``."""

    def timing(self) -> dict[str, float]:
        """``{"calls", "median", "p99", "max"}``: wall times (s) of :meth:`plan`'s solver calls so far."""


@dataclass(frozen=True)
class Planning:
    """How a planned tracker plans (module docstring).

    Attributes
    ----------
    period : callable
        ``period(settings) -> float``: seconds between plans, a whole number of the scenario's
        ``simulation.sample_time``.
    build : callable
        ``build(settings, scenario) -> Planner``.
    """

    period: Callable[[BaseModel], float]
    build: Callable[[BaseModel, Any], Planner]


@dataclass(frozen=True)
class Tracker:
    """One kinematic tracker of the registry.

    Attributes
    ----------
    name : str
        Its ``kinematic.kind``.
    command : callable
        The compiled ``command`` of the module contract.
    settings : type of pydantic.BaseModel
        Its settings model, the table ``[kinematic.<name>]``; every field has a default.
    lower : callable
        ``lower(settings, scenario) -> sequence of float``: the block ``command`` receives (the
        scenario gives what a tracker needs of the run: the reference's end, the step).
    description : str
        One line for the docs.
    closed_form_rate : bool
        The kernel computes the command and its rate in closed form (``backstepping`` only);
        otherwise the rate is the central difference of the module docstring.
    planning : Planning or None
        For a tracker that plans in Python at its own rate (module docstring); None otherwise.
    """

    name: str
    command: Callable
    settings: type[BaseModel] = NoSettings
    lower: Callable[[Any, Any], Sequence[float]] = _lower_nothing
    description: str = ""
    closed_form_rate: bool = False
    planning: Planning | None = None

    def block(self, settings: BaseModel, scenario: Any) -> np.ndarray:
        """The lowered settings as a float64 array."""
        return np.asarray(self.lower(settings, scenario), dtype=np.float64).reshape(-1)


TRACKERS: Registry[Tracker] = Registry(
    "kinematic tracker", "kinematic.kind", "nftsm.control.trackers", ENTRY_POINT_GROUP,
    first=("nftsm.control.trackers.backstepping",),
)


def register_tracker(name: str, command: Callable, settings: type[BaseModel] = NoSettings, *,
                     lower: Callable[[Any, Any], Sequence[float]] | None = None, description: str = "",
                     replace: bool = False, closed_form_rate: bool = False, planning: Planning | None = None) -> Tracker:
    """Add a kinematic tracker, selectable as ``kinematic.kind = name``.

    Parameters
    ----------
    name : str
        Lower-case identifier: the ``kinematic.kind`` and the table ``[kinematic.<name>]``.
    command : callable
        A numba-compiled ``command(sampler, params, t, x, y, theta, v, w, settings) -> (v_c,
        w_c)`` (the module contract).
    settings : type of pydantic.BaseModel
        Its settings model (a :class:`nftsm.validation.SettingsModel`); every field needs a default.
    lower : callable, optional
        ``lower(settings, scenario) -> list of float``; default: an empty block.
    description : str, optional
        One line for the docs.
    replace : bool
        Allow replacing a registered tracker of the same name.
    closed_form_rate : bool
        Reserved for ``backstepping``, whose command the kernel computes inline.
    planning : Planning, optional
        For a tracker that plans in Python at its own rate (module docstring): ``command``
        then reads the plan from its block.

    Returns
    -------
    Tracker

    Raises
    ------
    RegistrationError
        A bad or taken name, a command that is not compiled, or settings whose defaults fail.
    """
    record = Tracker(name, command, settings, lower or _lower_nothing, description, closed_form_rate, planning)
    check_record(record, "kinematic tracker", compiled=("command",), lowering=False)
    return TRACKERS.add(record, replace=replace)


def get_tracker(name: str) -> Tracker:
    """The registered kinematic tracker ``name`` (:class:`~nftsm.errors.ScenarioError` naming the
    registered ones if there is none)."""
    return TRACKERS.get(name)


@compiled
def motion_points(x, y, theta, v, w):
    """The poses ``h = RATE_STEP`` ahead of and behind ``(x, y, theta)`` along the motion of eq (4) at
    the speeds ``(v, w)``, where :math:`\\dot V_c`'s central difference evaluates the command
    (module docstring): ``(x+, y+, theta+, x-, y-, theta-)``."""
    h = RATE_STEP
    dx = h * v * math.cos(theta)
    dy = h * v * math.sin(theta)
    dtheta = h * w
    return x + dx, y + dy, theta + dtheta, x - dx, y - dy, theta - dtheta


@compiled
def central_rate(v_ahead, w_ahead, v_behind, w_behind):
    """:math:`\\dot V_c` from the commands at ``t + h`` and ``t - h`` (:func:`motion_points`)."""
    return (v_ahead - v_behind) / (2.0 * RATE_STEP), (w_ahead - w_behind) / (2.0 * RATE_STEP)

PATH_BEYOND_RUN = 10.0
"""How far (s) past the run's end a reference defined at every time is searched as a path."""


def reference_end(scenario: Any) -> float:
    """The time (s) a tracker that searches the reference as a path takes as its end: the last
    time of a reference given by points (its ``span``), else the run's end plus
    :data:`PATH_BEYOND_RUN` (the path goes on; no approach to an end is wanted)."""
    record = scenario.reference.record
    if record.span is not None:
        return float(record.span(scenario.reference.settings)[1])
    return float(scenario.simulation.duration) + PATH_BEYOND_RUN
