r"""Nonlinear model predictive control of the unicycle with acceleration inputs (CasADi).

The model
    states :math:`s = (x, y, \theta, v, \omega)`, inputs :math:`u = (a, \alpha)`:

    .. math:: \dot x = v\cos\theta,\quad \dot y = v\sin\theta,\quad \dot\theta = \omega,\quad \dot v = a,\quad \dot\omega = \alpha

    the kinematics (4) with the speeds as states, so a solution also gives the commanded speed
    rates :math:`(\dot v_c, \dot\omega_c) = (a, \alpha)` that a speed loop's model inversion
    (eq (19)) needs.

The problem (multiple shooting; Bock & Plitt 1984, "A multiple shooting algorithm for direct
solution of optimal control problems", IFAC World Congress; Diehl et al. 2006, "Fast direct
multiple shooting algorithms for optimal robot control", LNCIS 340)
    over :math:`N` intervals of length :math:`h`, nodes :math:`s_0..s_N` and inputs
    :math:`u_0..u_{N-1}` as variables, each interval integrated by one classical RK4 step
    (:math:`s_{k+1} = \Phi_h(s_k, u_k)` as equality constraints), :math:`s_0` fixed to the
    measured state, and the reference samples :math:`r_k = (x_r, y_r, \theta_r, v_r,
    \omega_r)(t + kh)`:

    .. math::

        \min \sum_{k=1}^{N} c_k\Big[q_p\big((x_k - x_{r,k})^2 + (y_k - y_{r,k})^2\big)
              + 2q_\theta\big(1 - \cos(\theta_k - \theta_{r,k})\big)
              + q_v(v_k - v_{r,k})^2 + q_\omega(\omega_k - \omega_{r,k})^2\Big]
        + \sum_{k=0}^{N-1}\Big[r_a a_k^2 + r_\alpha\alpha_k^2
              + \rho_a(a_k - a_{k-1})^2 + \rho_\alpha(\alpha_k - \alpha_{k-1})^2\Big]

    with :math:`c_k = 1` and :math:`c_N` the terminal factor, :math:`u_{-1}` the input applied
    over the previous interval (so the rate penalty also holds across calls). The heading term
    :math:`2(1 - \cos\Delta)` is :math:`\Delta^2` near 0 and has no jump at :math:`\pm\pi` (a raw
    angle difference would). Bounds: :math:`v_{min} \le v_k \le v_{max}`, :math:`|\omega_k| \le
    \omega_{max}` at the nodes :math:`k \ge 1` (node 0 is the measured state, which the problem
    cannot change), :math:`|a_k| \le a_{max}`, :math:`|\alpha_k| \le \alpha_{max}`.

Warm start
    each call starts from the previous solution shifted by the number of intervals the time has
    advanced (the last node and input repeated), with its multipliers likewise; the first call,
    or one after :meth:`UnicycleNmpc.reset`, starts from the measured state held over the
    horizon with zero inputs.

Solvers
    ``"ipopt"`` (interior point; Wächter & Biegler 2006, Math. Program. 106) and ``"sqp"``
    (CasADi's ``sqpmethod``, exact Hessian, with its active-set QP solver ``qrqp``). The default
    is chosen by measurement (:data:`DEFAULT_SOLVER`): warm-started in closed loop with the model,
    ``"sqp"`` solved a 20-step horizon in a few iterations and several times faster than
    ``"ipopt"``, also with a looser IPOPT tolerance; ``fatrop`` (in the CasADi wheel) took many
    iterations, its warm start not effective here, and ``sqpmethod`` with qpOASES was far slower
    (docs/design-notes.md, "Trackers").

Iteration budget
    a plan must be ready within its period. ``"sqp"`` stops after :data:`SQP_MAX_ITERATIONS`
    iterations, each QP after :data:`QP_MAX_ITERATIONS` active-set iterations, and returns its last
    iterate, reported as not converged (``success`` false; such an iterate, like that of any solve
    that did not converge, may lie outside the bounds). Warm-started solves along a reference
    take 2-4 iterations, within both caps; when a torque limit left the robot metres behind its
    plan (the PID speed loop with its anti-windup off), solves without the budget took up to 2.5 s
    each, with it about 50 ms
    (docs/design-notes.md, "Trackers").

CasADi is an optional dependency: ``pip install "nftsm[mpc]"``. It is imported when a
controller is built, not with this module.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

SOLVERS = ("ipopt", "sqp")
"""The solvers :class:`UnicycleNmpc` knows."""

DEFAULT_SOLVER = "sqp"
"""The default solver: about seven times faster than IPOPT per call here (module docstring, Solvers)."""

SQP_MAX_ITERATIONS = 10
"""The iterations ``"sqp"`` may take per call (module docstring, Iteration budget)."""

QP_MAX_ITERATIONS = 50
"""The active-set iterations of each of ``"sqp"``'s QPs (``qrqp``; module docstring, Iteration budget)."""

STATES = 5
INPUTS = 2
REFERENCE_FIELDS = 5  # x_r, y_r, theta_r, v_r, w_r of a reference sample


def _import_casadi():
    try:
        import casadi
    except ImportError as error:  # pragma: no cover - exercised only without casadi
        raise ImportError('the NMPC tracker needs CasADi: pip install "nftsm[mpc]"') from error
    return casadi


@dataclass(frozen=True)
class NmpcWeights:
    """Weights of the NMPC cost (module docstring); every one >= 0."""

    position: float = 10.0
    r""":math:`q_p` on the squared position error (1/m^2)."""
    heading: float = 2.0
    r""":math:`q_\theta` on :math:`2(1 - \cos\Delta\theta)`."""
    speed: float = 0.1
    r""":math:`q_v` on :math:`(v - v_r)^2` (s^2/m^2)."""
    angular_speed: float = 0.05
    r""":math:`q_\omega` on :math:`(\omega - \omega_r)^2` (s^2/rad^2)."""
    acceleration: float = 0.01
    r""":math:`r_a` on :math:`a^2` (s^4/m^2)."""
    angular_acceleration: float = 0.001
    r""":math:`r_\alpha` on :math:`\alpha^2` (s^4/rad^2)."""
    acceleration_rate: float = 0.01
    r""":math:`\rho_a` on :math:`(a_k - a_{k-1})^2`."""
    angular_acceleration_rate: float = 0.001
    r""":math:`\rho_\alpha` on :math:`(\alpha_k - \alpha_{k-1})^2`."""
    terminal: float = 5.0
    r""":math:`c_N`, the factor of the last node's tracking terms."""


@dataclass(frozen=True)
class NmpcBounds:
    """Bounds of the NMPC problem (module docstring), SI units.

    The defaults hold the package's shipped references (up to the paper's circle at 2 m/s and
    5 rad/s) with room to correct an error.
    """

    v_min: float = -1.0
    """Least forward speed (m/s); 0 forbids reversing."""
    v_max: float = 3.0
    """Greatest forward speed (m/s)."""
    w_max: float = 8.0
    """Greatest turn rate magnitude (rad/s)."""
    a_max: float = 5.0
    """Greatest forward acceleration magnitude (m/s^2)."""
    alpha_max: float = 20.0
    """Greatest angular acceleration magnitude (rad/s^2)."""


@dataclass(frozen=True)
class NmpcCommand:
    r"""One solution of the NMPC problem.

    Over the first interval :math:`[t, t + h]` the plan is :math:`v_c(\tau) = v + a\tau`,
    :math:`\omega_c(\tau) = \omega + \alpha\tau` from the state's speeds.
    """

    a: float
    """Commanded forward acceleration over the first interval, :math:`\\dot v_c` (m/s^2)."""
    alpha: float
    """Commanded angular acceleration over the first interval, :math:`\\dot\\omega_c` (rad/s^2)."""
    v_next: float
    """The plan's forward speed at the end of the first interval (m/s)."""
    w_next: float
    """The plan's turn rate at the end of the first interval (rad/s)."""
    states: np.ndarray
    """The predicted states, shape (N + 1, 5): ``x, y, theta, v, w`` at ``t + k h``."""
    inputs: np.ndarray
    """The planned inputs, shape (N, 2): ``a, alpha`` over each interval."""
    success: bool
    """Whether the solver reports convergence."""
    status: str
    """The solver's return status."""
    iterations: int
    """The solver's iteration count."""
    solve_time: float
    """Wall time of the solver call (s)."""


def _check_number(name: str, value, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number; got {value!r}")
    if value < 0.0 or (positive and value == 0.0):
        raise ValueError(f"{name} must be {'positive' if positive else '>= 0'}; got {value!r}")
    return float(value)


def _solver_options(solver: str, options: dict | None) -> tuple[str, dict]:
    if solver == "ipopt":
        base = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-8,
            "ipopt.max_iter": 200,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-9,
            "ipopt.warm_start_mult_bound_push": 1e-9,
            "ipopt.mu_init": 1e-3,
        }
        plugin = "ipopt"
    else:
        base = {
            "print_time": False,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "qpsol": "qrqp",
            "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False,
                              "max_iter": QP_MAX_ITERATIONS},
            "hessian_approximation": "exact",
            "max_iter": SQP_MAX_ITERATIONS,
            "tol_pr": 1e-8,
            "tol_du": 1e-8,
            "error_on_fail": False,
        }
        plugin = "sqpmethod"
    return plugin, {**base, **(options or {})}


PROBLEMS_KEPT = 16
"""Built problems kept for reuse (the newest): a league's runs of one entrant's settings build theirs once."""
_PROBLEMS: dict[tuple, tuple] = {}


@dataclass
class _WarmStart:
    t: float
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    last_input: np.ndarray = field(default_factory=lambda: np.zeros(INPUTS))


class UnicycleNmpc:
    r"""Nonlinear MPC of the unicycle with acceleration inputs (module docstring).

    Parameters
    ----------
    horizon : int
        Number of intervals :math:`N`, at least 1.
    step : float
        Interval length :math:`h` (s), positive.
    weights : NmpcWeights, optional
        Cost weights; the defaults of :class:`NmpcWeights` if omitted.
    bounds : NmpcBounds, optional
        Bounds; the defaults of :class:`NmpcBounds` if omitted.
    solver : {"ipopt", "sqp"}
        The NLP solver (module docstring); :data:`DEFAULT_SOLVER` if omitted.
    options : dict, optional
        Options passed to CasADi's ``nlpsol`` over the defaults (e.g. ``{"ipopt.max_iter": 50}``).

    Raises
    ------
    ValueError
        For a bad horizon, step, weight, bound or solver name, naming it.
    ImportError
        Without CasADi, naming ``pip install "nftsm[mpc]"``.
    """

    def __init__(self, horizon: int = 20, step: float = 0.05, weights: NmpcWeights | None = None,
                 bounds: NmpcBounds | None = None, solver: str = DEFAULT_SOLVER, options: dict | None = None):
        if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1; got {horizon!r}")
        self.horizon = int(horizon)
        self.step = _check_number("step", step, positive=True)
        self.weights = weights if weights is not None else NmpcWeights()
        self.bounds = bounds if bounds is not None else NmpcBounds()
        if not isinstance(self.weights, NmpcWeights):
            raise ValueError(f"weights must be an NmpcWeights; got {type(self.weights).__name__}")
        if not isinstance(self.bounds, NmpcBounds):
            raise ValueError(f"bounds must be an NmpcBounds; got {type(self.bounds).__name__}")
        for name in NmpcWeights.__dataclass_fields__:
            _check_number(f"weights.{name}", getattr(self.weights, name))
        b = self.bounds
        if isinstance(b.v_min, bool) or not isinstance(b.v_min, int | float) or not math.isfinite(b.v_min):
            raise ValueError(f"bounds.v_min must be a finite number; got {b.v_min!r}")
        for name in ("v_max", "w_max", "a_max", "alpha_max"):
            _check_number(f"bounds.{name}", getattr(b, name), positive=True)
        if b.v_min >= b.v_max:
            raise ValueError(f"bounds.v_min ({b.v_min!r}) must be less than bounds.v_max ({b.v_max!r})")
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {', '.join(map(repr, SOLVERS))}; got {solver!r}")
        self.solver = solver
        self._casadi = _import_casadi()
        key = (self.horizon, self.step, self.weights, self.bounds, self.solver, repr(sorted((options or {}).items())))
        problem = _PROBLEMS.pop(key, None) or self._build(options)
        _PROBLEMS[key] = problem  # the newest last
        while len(_PROBLEMS) > PROBLEMS_KEPT:
            _PROBLEMS.pop(next(iter(_PROBLEMS)))
        self._rk4, self._nlp, self._lbx, self._ubx = problem
        self._n_x = self._lbx.size
        self._warm: _WarmStart | None = None
        self._times: list[float] = []
        self._iterations: list[int] = []

    # -- problem --------------------------------------------------------------------------------

    def _build(self, options) -> tuple:
        """The problem's CasADi functions and bounds: ``(rk4, nlp, lbx, ubx)``."""
        ca = self._casadi
        n, h = self.horizon, self.step
        w = self.weights
        s = ca.SX.sym("s", STATES)
        u = ca.SX.sym("u", INPUTS)

        def rate(s_, u_):
            return ca.vertcat(s_[3] * ca.cos(s_[2]), s_[3] * ca.sin(s_[2]), s_[4], u_[0], u_[1])

        k1 = rate(s, u)
        k2 = rate(s + 0.5 * h * k1, u)
        k3 = rate(s + 0.5 * h * k2, u)
        k4 = rate(s + h * k3, u)
        rk4 = ca.Function("rk4", [s, u], [s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)])

        # variables interleaved s_0, u_0, s_1, u_1, ..., s_N (the stage structure of the OCP)
        nodes = [ca.SX.sym(f"s{k}", STATES) for k in range(n + 1)]
        controls = [ca.SX.sym(f"u{k}", INPUTS) for k in range(n)]
        variables = []
        for k in range(n):
            variables += [nodes[k], controls[k]]
        variables.append(nodes[n])
        state0 = ca.SX.sym("state0", STATES)
        previous = ca.SX.sym("previous", INPUTS)
        references = ca.SX.sym("references", REFERENCE_FIELDS, n + 1)
        cost = 0
        for k in range(1, n + 1):
            r = references[:, k]
            sk = nodes[k]
            factor = w.terminal if k == n else 1.0
            cost += factor * (w.position * ((sk[0] - r[0]) ** 2 + (sk[1] - r[1]) ** 2)
                              + 2.0 * w.heading * (1.0 - ca.cos(sk[2] - r[2]))
                              + w.speed * (sk[3] - r[3]) ** 2 + w.angular_speed * (sk[4] - r[4]) ** 2)
        last = previous
        for k in range(n):
            uk = controls[k]
            cost += w.acceleration * uk[0] ** 2 + w.angular_acceleration * uk[1] ** 2
            cost += w.acceleration_rate * (uk[0] - last[0]) ** 2 + w.angular_acceleration_rate * (uk[1] - last[1]) ** 2
            last = uk
        constraints = [nodes[0] - state0]
        for k in range(n):
            constraints.append(nodes[k + 1] - rk4(nodes[k], controls[k]))  # gap closing, x_{k+1} - F(x_k, u_k) as fatrop detects it
        problem = {"x": ca.vertcat(*variables), "p": ca.vertcat(state0, previous, ca.vec(references)),
                   "f": cost, "g": ca.vertcat(*constraints)}
        plugin, opts = _solver_options(self.solver, options)
        nlp = ca.nlpsol("unicycle_nmpc", plugin, problem, opts)
        n_x = (n + 1) * STATES + n * INPUTS

        b = self.bounds
        lbx = np.full(n_x, -np.inf)
        ubx = np.full(n_x, np.inf)
        stride = STATES + INPUTS
        for k in range(n + 1):
            base = k * stride
            if k >= 1:
                lbx[base + 3], ubx[base + 3] = b.v_min, b.v_max
                lbx[base + 4], ubx[base + 4] = -b.w_max, b.w_max
            if k < n:
                lbx[base + 5], ubx[base + 5] = -b.a_max, b.a_max
                lbx[base + 6], ubx[base + 6] = -b.alpha_max, b.alpha_max
        return rk4, nlp, lbx, ubx

    def _split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nodes ``(N + 1, 5)`` and inputs ``(N, 2)`` of a vector of the interleaved variables."""
        n = self.horizon
        stages = x[:n * (STATES + INPUTS)].reshape(n, STATES + INPUTS)
        return np.vstack((stages[:, :STATES], x[None, n * (STATES + INPUTS):])), stages[:, STATES:].copy()

    def _join(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """The interleaved variables of nodes and inputs (:meth:`_split`'s inverse)."""
        return np.concatenate((np.hstack((states[:-1], inputs)).ravel(), states[-1]))

    def _initial_guess(self, t: float, state: np.ndarray):
        n = self.horizon
        warm = self._warm
        if warm is None:
            states = np.tile(state, (n + 1, 1))
            return self._join(states, np.zeros((n, INPUTS))), None, None
        shift = int(round((t - warm.t) / self.step))
        shift = min(max(shift, 0), n)
        states, inputs = self._split(warm.x)
        states = np.vstack([states[shift:], np.repeat(states[-1:], shift, axis=0)])
        inputs = np.vstack([inputs[shift:], np.repeat(inputs[-1:], shift, axis=0)]) if shift < n else np.repeat(inputs[-1:], n, axis=0)
        states[0] = state
        lam_states, lam_inputs = self._split(warm.lam_x)
        lam_states = np.vstack([lam_states[shift:], np.repeat(lam_states[-1:], shift, axis=0)])
        lam_inputs = np.vstack([lam_inputs[shift:], np.repeat(lam_inputs[-1:], shift, axis=0)]) if shift < n else np.repeat(lam_inputs[-1:], n, axis=0)
        lam_g = warm.lam_g.reshape(n + 1, STATES)
        lam_g = np.vstack([lam_g[shift:], np.repeat(lam_g[-1:], shift, axis=0)]).ravel()
        return self._join(states, inputs), self._join(lam_states, lam_inputs), lam_g

    # -- calls ----------------------------------------------------------------------------------

    def solve(self, t: float, state, reference_samples, previous_input=None) -> NmpcCommand:
        """Solve the problem at time ``t`` from ``state`` along ``reference_samples``.

        Parameters
        ----------
        t : float
            Current time (s): the warm start shifts the previous solution by ``round((t -
            t_previous) / step)`` intervals.
        state : array_like
            ``(x, y, theta, v, w)``: the measured pose and speeds (or the speed commands a
            speed loop is tracking, if the caller prefers to plan from those).
        reference_samples : array_like
            Shape ``(horizon + 1, k)`` with ``k >= 5``: reference samples at ``t + j step``,
            ``j = 0..horizon``, each beginning ``x_r, y_r, theta_r, v_r, w_r`` (the tuples of
            :mod:`nftsm.dynamics.references`, whose last two fields are not used). The headings
            need no unwrapping.
        previous_input : array_like, optional
            ``(a, alpha)`` applied over the previous interval, :math:`u_{-1}` of the rate
            penalty; by default the previous solution's first input (zero on a cold start).

        Returns
        -------
        NmpcCommand

        Raises
        ------
        ValueError
            For a state or samples of the wrong shape or with non-finite values.
        """
        x0 = np.asarray(state, dtype=float)
        if x0.shape != (STATES,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"state must be 5 finite values (x, y, theta, v, w); got {np.asarray(state).tolist()}")
        refs = np.asarray(reference_samples, dtype=float)
        if refs.ndim != 2 or refs.shape[0] != self.horizon + 1 or refs.shape[1] < REFERENCE_FIELDS:
            raise ValueError(f"reference_samples must have shape (horizon + 1, >= 5) = ({self.horizon + 1}, >= 5); got {refs.shape}")
        refs = refs[:, :REFERENCE_FIELDS]
        if not np.all(np.isfinite(refs)):
            raise ValueError("reference_samples must be finite")
        if isinstance(t, bool) or not isinstance(t, int | float | np.floating | np.integer) or not math.isfinite(t):
            raise ValueError(f"t must be a finite time (s); got {t!r}")
        t = float(t)
        guess, lam_x, lam_g = self._initial_guess(t, x0)
        if previous_input is not None:
            previous = np.asarray(previous_input, dtype=float)
            if previous.shape != (INPUTS,) or not np.all(np.isfinite(previous)):
                raise ValueError(f"previous_input must be 2 finite values (a, alpha); got {np.asarray(previous_input).tolist()}")
        else:
            previous = self._warm.last_input if self._warm is not None else np.zeros(INPUTS)
        p = np.concatenate([x0, previous, refs.ravel()])  # casadi's vec() of the 5 x (N + 1) samples: one sample after another
        arguments = {"x0": guess, "p": p, "lbx": self._lbx, "ubx": self._ubx, "lbg": 0.0, "ubg": 0.0}
        if lam_x is not None:
            arguments["lam_x0"] = lam_x
            arguments["lam_g0"] = lam_g
        start = time.perf_counter()
        solution = self._nlp(**arguments)
        elapsed = time.perf_counter() - start
        stats = self._nlp.stats()
        x = np.asarray(solution["x"]).ravel()
        states, inputs = self._split(x)
        self._warm = _WarmStart(t, x, np.asarray(solution["lam_x"]).ravel(), np.asarray(solution["lam_g"]).ravel(), inputs[0].copy())
        iterations = int(stats.get("iter_count", -1))
        self._times.append(elapsed)
        self._iterations.append(iterations)
        return NmpcCommand(
            a=float(inputs[0, 0]), alpha=float(inputs[0, 1]), v_next=float(states[1, 3]), w_next=float(states[1, 4]),
            states=states, inputs=inputs, success=bool(stats.get("success", False)),
            status=str(stats.get("return_status", "")), iterations=iterations, solve_time=elapsed,
        )

    def reset(self) -> None:
        """Forget the previous solution: the next call starts cold (the recorded times stay)."""
        self._warm = None

    @property
    def solve_times(self) -> np.ndarray:
        """Wall time of each call's solver (s), in call order."""
        return np.array(self._times)

    @property
    def iterations(self) -> np.ndarray:
        """The solver's iteration count of each call, in call order."""
        return np.array(self._iterations, dtype=int)

    def timing(self) -> dict[str, float]:
        """``{"calls", "median", "p99", "max"}`` of the recorded solve times (s); NaN before any call."""
        times = self.solve_times
        if times.size == 0:
            return {"calls": 0, "median": math.nan, "p99": math.nan, "max": math.nan}
        return {"calls": int(times.size), "median": float(np.median(times)), "p99": float(np.percentile(times, 99)),
                "max": float(times.max())}

    def predict(self, state, inputs) -> np.ndarray:
        """The model's states under ``inputs`` (shape (m, 2)) from ``state``, by the problem's RK4 step.

        Returns
        -------
        numpy.ndarray
            Shape (m + 1, 5).
        """
        s = np.asarray(state, dtype=float)
        out = [s]
        for u in np.asarray(inputs, dtype=float):
            s = np.asarray(self._rk4(s, u)).ravel()
            out.append(s)
        return np.array(out)


# -- the registry tracker ----------------------------------------------------------------------

from typing import Literal  # noqa: E402

from pydantic import Field, field_validator, model_validator  # noqa: E402

from nftsm.control.settings import LawSettings, finite_non_negative, finite_positive  # noqa: E402
from nftsm.control.tracking import Planning, compiled_taking_functions, register_tracker  # noqa: E402
from nftsm.validation import finite_values, integer_in  # noqa: E402

PLAN_FIELDS = ("t0", "v0", "w0", "a", "alpha")
"""The tracker's block: the plan's start time and speeds and its accelerations over its first interval."""

WEIGHT_FIELDS = tuple(NmpcWeights.__dataclass_fields__)
BOUND_FIELDS = tuple(NmpcBounds.__dataclass_fields__)


class NmpcSettings(LawSettings):
    """The table ``[kinematic.nmpc]``: the horizon, the rate of the plans, the cost weights
    (:class:`NmpcWeights`), the bounds (:class:`NmpcBounds`) and the solver."""

    horizon: int = Field(20, description="Intervals N of the horizon, >= 1.")
    period: float = Field(0.05, description="Interval length h (s), > 0, and the time between plans (20 Hz by default); "
                                            "a whole number of simulation.sample_time.")
    solver: Literal["sqp", "ipopt"] = Field(DEFAULT_SOLVER, description="CasADi's sqpmethod with qrqp, or IPOPT.")
    initial_speeds: Literal["commanded", "measured"] = Field(
        "commanded", description="The speeds a plan starts from: 'commanded', the speeds the previous plan commands at "
        "its time (the speed loop's reference, continuous from plan to plan), or 'measured'.")
    position: float = Field(NmpcWeights.position, description="q_p on the squared position error, >= 0.")
    heading: float = Field(NmpcWeights.heading, description="q_theta on 2(1 - cos(theta - theta_r)), >= 0.")
    speed: float = Field(NmpcWeights.speed, description="q_v on (v - v_r)^2, >= 0.")
    angular_speed: float = Field(NmpcWeights.angular_speed, description="q_w on (w - w_r)^2, >= 0.")
    acceleration: float = Field(NmpcWeights.acceleration, description="r_a on a^2, >= 0.")
    angular_acceleration: float = Field(NmpcWeights.angular_acceleration, description="r_alpha on alpha^2, >= 0.")
    acceleration_rate: float = Field(NmpcWeights.acceleration_rate, description="rho_a on (a_k - a_{k-1})^2, >= 0.")
    angular_acceleration_rate: float = Field(NmpcWeights.angular_acceleration_rate,
                                             description="rho_alpha on (alpha_k - alpha_{k-1})^2, >= 0.")
    terminal: float = Field(NmpcWeights.terminal, description="Factor c_N of the last node's tracking terms, >= 0.")
    v_min: float = Field(NmpcBounds.v_min, description="Least forward speed (m/s), finite, < v_max.")
    v_max: float = Field(NmpcBounds.v_max, description="Greatest forward speed (m/s), > 0.")
    w_max: float = Field(NmpcBounds.w_max, description="Greatest turn rate magnitude (rad/s), > 0.")
    a_max: float = Field(NmpcBounds.a_max, description="Greatest forward acceleration magnitude (m/s^2), > 0.")
    alpha_max: float = Field(NmpcBounds.alpha_max, description="Greatest angular acceleration magnitude (rad/s^2), > 0.")

    @field_validator(*WEIGHT_FIELDS)
    @classmethod
    def _non_negative(cls, value: float, info) -> float:
        return finite_non_negative(info.field_name, value)

    @field_validator("period", "v_max", "w_max", "a_max", "alpha_max")
    @classmethod
    def _positive(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)

    @field_validator("v_min")
    @classmethod
    def _finite(cls, value: float, info) -> float:
        return finite_values(info.field_name, value)

    @field_validator("horizon")
    @classmethod
    def _intervals(cls, value: int, info) -> int:
        return integer_in(info.field_name, value, 1)

    @model_validator(mode="after")
    def _speed_range(self):
        if self.v_min >= self.v_max:
            raise ValueError(f"v_min ({self.v_min!r}) must be less than v_max ({self.v_max!r})")
        return self

    def weights(self) -> NmpcWeights:
        """The cost weights."""
        return NmpcWeights(**{name: getattr(self, name) for name in WEIGHT_FIELDS})

    def bounds(self) -> NmpcBounds:
        """The bounds."""
        return NmpcBounds(**{name: getattr(self, name) for name in BOUND_FIELDS})


@compiled_taking_functions
def nmpc_tracker(sampler, params, t, x, y, theta, v, w, settings):
    r"""The plan in the block (:data:`PLAN_FIELDS`): :math:`v_c = v_0 + a(t - t_0)`,
    :math:`\omega_c = \omega_0 + \alpha(t - t_0)` (:class:`NmpcCommand`), whose central
    difference is the plan's ``(a, alpha)``."""
    tau = t - settings[0]
    return settings[1] + settings[3] * tau, settings[2] + settings[4] * tau


def _reference_sampler(scenario):
    record = scenario.reference.record
    block = record.block(scenario.reference.settings)
    return lambda tau: record.sample(float(tau), block)


def lower_nmpc(settings: NmpcSettings, scenario) -> list[float]:
    """The block before the first plan: the reference's speeds at t = 0, held."""
    sample = _reference_sampler(scenario)(0.0)
    return [0.0, float(sample[3]), float(sample[4]), 0.0, 0.0]


class NmpcPlanner:
    """The NMPC as a planned tracker (:class:`nftsm.control.tracking.Planner`): every ``period``, a
    :class:`UnicycleNmpc` solve from the measured pose along the scenario's reference.

    The speeds a plan starts from are, by ``initial_speeds``, those the previous plan commands at
    its time (``"commanded"``, the default) or the measured ones (``"measured"``). The
    commanded speeds are the speed loop's reference, as for the other trackers, which read only
    the pose: the plan's command is then continuous from plan to plan, and a speed measurement's
    noise stays with the speed loop. From the measured speeds, each plan starts wherever the
    measurement is: on the ``encoders`` family of the paper league (1024-4096 ticks differenced
    at 1 kHz; one tick of 1024 in 1 ms is 3.07 m/s of forward speed for the paper's robot, r =
    1 m) many solves then fail (16 and 44 of the 101 plans of its second and third 5 s runs, both
    with 1024 ticks; none planned from the commanded speeds).

    A plan whose solve did not converge is applied (its first input is the solver's last iterate),
    and the next plan starts cold (:meth:`UnicycleNmpc.reset`): a failed iterate warm-started the
    next solve into failing too (on the second ``actuator_limits`` run of the paper league with the
    PID's anti-windup off, which lost the reference, 114 failed solves of 401 with the warm start
    kept, 32 with a cold start: ``python tools/probes/nmpc_budget.py --runs 2 --no-anti-windup
    --tuning results/paper-league/tuning.json``; with the anti-windup the run keeps to its plan
    and every solve converges).

    Parameters
    ----------
    settings : NmpcSettings
    scenario : Scenario
    """

    def __init__(self, settings: NmpcSettings, scenario):
        self.settings = settings
        self.period = settings.period
        self.solver = UnicycleNmpc(settings.horizon, settings.period, settings.weights(), settings.bounds(), settings.solver)
        self._sample = _reference_sampler(scenario)
        self._offsets = settings.period * np.arange(settings.horizon + 1)
        self._first = lower_nmpc(settings, scenario)
        self.reset()

    def reset(self) -> None:
        self.solver.reset()
        self.failures = 0
        self._block = list(self._first)

    def commanded(self, t: float) -> tuple[float, float]:
        """The speeds the last plan (before the first, the block of :func:`lower_nmpc`) commands at
        ``t``, as :func:`nmpc_tracker` computes them."""
        t0, v0, w0, a, alpha = self._block
        tau = t - t0
        return v0 + a * tau, w0 + alpha * tau

    def plan(self, t: float, pose, speeds) -> list[float]:
        """The block of a plan at ``t`` from ``pose`` and, by ``initial_speeds``, the commanded or the measured ``speeds``."""
        start = self.commanded(float(t)) if self.settings.initial_speeds == "commanded" else speeds
        state = np.concatenate((np.asarray(pose, dtype=float), np.asarray(start, dtype=float)))
        references = np.array([self._sample(t + offset)[:REFERENCE_FIELDS] for offset in self._offsets])
        command = self.solver.solve(t, state, references)
        if not command.success:  # a failed solve's iterate is no warm start: the next plan starts cold
            self.failures += 1
            self.solver.reset()
        self._block = [float(t), float(state[3]), float(state[4]), command.a, command.alpha]
        return list(self._block)

    def timing(self) -> dict[str, float]:
        """:meth:`UnicycleNmpc.timing`, with ``failures``: the solves its solver did not report converged."""
        return {**self.solver.timing(), "failures": self.failures}


register_tracker(
    "nmpc", nmpc_tracker, NmpcSettings, lower=lower_nmpc,
    planning=Planning(period=lambda settings: settings.period, build=NmpcPlanner),
    description="Nonlinear MPC of the unicycle with acceleration inputs (CasADi), planned every period, warm-started.",
)
