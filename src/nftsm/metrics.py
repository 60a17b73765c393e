"""Performance metrics: pure functions of time series or of a :class:`~nftsm.result.Result`.

Integrals use the trapezoidal rule on the result's grid. The chattering index is the total
variation of a torque per second of simulated time, measured on a stated common grid so that
runs with different steps compare (docs/paper-decisions.md#d16: compare it under sampled control).
"""

from __future__ import annotations

import math

import numpy as np

from nftsm.kernel.jit import compiled

POSE_ERRORS = ("x_e", "y_e", "theta_e")
SPEED_ERRORS = ("e1", "e2")
TORQUES = ("tau1", "tau2")


def _series(**named) -> list[np.ndarray]:
    """The named series as 1-D float arrays of one length, or a ValueError naming them."""
    arrays = [np.asarray(values, dtype=float) for values in named.values()]
    shapes = [a.shape for a in arrays]
    if any(len(shape) != 1 for shape in shapes) or len(set(shapes)) != 1:
        listed = ", ".join(f"{name} {shape}" for name, shape in zip(named, shapes))
        raise ValueError(f"{', '.join(named)} must be 1-D arrays of one length; got shapes {listed}")
    return arrays


def error_integrals(t: np.ndarray, error: np.ndarray) -> tuple[float, float, float, float]:
    r"""IAE, ISE and ITAE (trapezoidal rule) and the RMS over the samples, in one pass.

    Returns
    -------
    tuple of float
        :math:`(\int |e|\,dt,\ \int e^2\,dt,\ \int t|e|\,dt,\ \sqrt{\overline{e^2}})`;
        for no samples the integrals are 0 and the RMS is NaN.
    """
    return _error_integrals(*_series(t=t, error=error))


@compiled
def _error_integrals(t, error):
    if t.shape[0] == 0:
        return 0.0, 0.0, 0.0, math.nan
    absolute = 0.0
    squared = 0.0
    timed = 0.0
    total_sq = error[0] * error[0]
    for k in range(1, t.shape[0]):
        h = 0.5 * (t[k] - t[k - 1])
        a0 = abs(error[k - 1])
        a1 = abs(error[k])
        sq = error[k] * error[k]
        absolute += h * (a0 + a1)
        squared += h * (a0 * a0 + sq)
        timed += h * (t[k - 1] * a0 + t[k] * a1)
        total_sq += sq
    return absolute, squared, timed, math.sqrt(total_sq / t.shape[0])


def iae(t: np.ndarray, error: np.ndarray) -> float:
    r"""Integral of absolute error :math:`\int |e|\,dt`."""
    return error_integrals(t, error)[0]


def ise(t: np.ndarray, error: np.ndarray) -> float:
    r"""Integral of squared error :math:`\int e^2\,dt`."""
    return error_integrals(t, error)[1]


def itae(t: np.ndarray, error: np.ndarray) -> float:
    r"""Integral of time-weighted absolute error :math:`\int t\,|e|\,dt`."""
    return error_integrals(t, error)[2]


def rms(error: np.ndarray) -> float:
    """Root mean square over the samples (of any shape); NaN for none."""
    error = np.asarray(error, dtype=float).ravel()
    return _error_integrals(np.zeros(error.shape[0]), error)[3]


@compiled
def _last_outside(error, tolerance):
    for k in range(error.shape[0] - 1, -1, -1):
        if not abs(error[k]) < tolerance:
            return k
    return -1


def settle_time(t: np.ndarray, error: np.ndarray, tolerance: float) -> float:
    """First time after which ``|error|`` stays below ``tolerance``; ``nan`` if it never does.

    Returns ``t[0]`` when the error is inside the band throughout. A NaN sample is not inside
    the band: the error has not settled before it.
    """
    if not tolerance > 0:
        raise ValueError(f"tolerance must be > 0; got {tolerance!r}")
    t, error = _series(t=t, error=error)
    last = _last_outside(error, float(tolerance))
    if last < 0:
        return float(t[0])
    return float(t[last + 1]) if last + 1 < t.size else math.nan


@compiled
def _effort(t, tau1, tau2):
    total = 0.0
    for k in range(1, t.shape[0]):
        total += 0.5 * (t[k] - t[k - 1]) * (tau1[k - 1] ** 2 + tau2[k - 1] ** 2 + tau1[k] ** 2 + tau2[k] ** 2)
    return total


def control_effort(t: np.ndarray, tau1: np.ndarray, tau2: np.ndarray) -> float:
    r"""Control effort :math:`\int (\tau_1^2 + \tau_2^2)\,dt` (N^2 m^2 s), trapezoidal rule."""
    return _effort(*_series(t=t, tau1=tau1, tau2=tau2))


def chattering_stride(dt: float, grid_step: float) -> int:
    """Samples of a result of step ``dt`` per step of the chattering grid: the smallest whole
    number ``k >= 1`` with ``k dt >= grid_step`` (within a relative 1e-6), so the grid is never
    finer than asked and no value is interpolated."""
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"the result's time step must be > 0; got dt={dt!r}")
    if not (math.isfinite(grid_step) and grid_step > 0):
        raise ValueError(f"chattering grid_step must be a finite number > 0; got grid_step={grid_step!r}")
    ratio = grid_step / dt
    return max(1, math.ceil(ratio - 1e-6 * ratio))


def resample_step(t: np.ndarray, grid_step: float) -> np.ndarray:
    """Indices of ``t`` on the chattering grid ``0, k dt, 2 k dt, ...`` with ``k`` from
    :func:`chattering_stride`: ``grid_step`` itself when it is a whole multiple of the (uniform)
    step ``dt`` of ``t``, else the next multiple of ``dt`` above it (``dt`` when ``dt > grid_step``).
    No value is interpolated (interpolation would smooth away the chattering being measured)."""
    if t.size < 2:
        return np.arange(t.size)
    return np.arange(0, t.size, chattering_stride(float(t[1] - t[0]), grid_step))


def chattering_grid_step(t: np.ndarray, grid_step: float = 1e-3) -> float:
    """The grid step (s) :func:`chattering_index` actually uses on the time grid ``t``."""
    if t.size < 2:
        return float(grid_step)
    dt = float(t[1] - t[0])
    return chattering_stride(dt, grid_step) * dt


def chattering_index(t: np.ndarray, signal: np.ndarray, grid_step: float = 1e-3) -> float:
    r"""Total variation per second on a common grid: :math:`\frac{1}{T}\sum_k |u_{k+1}-u_k|`.

    The grid is every ``k``-th sample, ``k`` the smallest whole number with ``k dt >= grid_step``
    (:func:`chattering_stride`): exactly ``grid_step`` (default 1 ms) for every ``dt`` dividing
    it, e.g. 1e-3, 5e-4, 1e-4; otherwise the next multiple of ``dt`` above it (``dt = 4e-4``: 1.2 ms;
    ``dt = 2e-3``: 2 ms; ``dt = 0.01``: 10 ms). :func:`chattering_grid_step` gives the grid used.

    Parameters
    ----------
    t, signal : numpy.ndarray
        Uniform time grid (s) and the signal (e.g. a torque, N m).
    grid_step : float
        Step of the common grid (s), > 0.

    Returns
    -------
    float
        Units of the signal per second; NaN for a run shorter than one grid step.
    """
    t, signal = _series(t=t, signal=signal)
    index = resample_step(t, grid_step)
    if index.size < 2:  # shorter than one grid step: no variation to measure
        return math.nan
    duration = float(t[index[-1]] - t[index[0]])
    return _total_variation(signal, int(index[1] - index[0])) / duration


@compiled
def _total_variation(signal, stride):
    total = 0.0
    for k in range(stride, signal.shape[0], stride):
        total += abs(signal[k] - signal[k - stride])
    return total


def residual(t: np.ndarray, error: np.ndarray, fraction: float = 0.5) -> float:
    """RMS of ``error`` over the last ``fraction`` of the run (steady-state size)."""
    t, error = _series(t=t, error=error)
    if t.size == 0:
        return math.nan
    start = t[0] + (1.0 - fraction) * (t[-1] - t[0])
    return _tail_rms(t, error, start)


@compiled
def _tail_rms(t, error, start):
    total = 0.0
    count = 0
    for k in range(t.shape[0]):
        if t[k] >= start:
            total += error[k] * error[k]
            count += 1
    return math.sqrt(total / count) if count else math.nan


def summary_metrics(result, pose_tolerance: float = 1e-2, speed_tolerance: float = 1e-3, chattering_grid: float = 1e-3) -> dict[str, float]:
    """All scalar metrics of a run, as a flat dict (keys like ``iae_x_e``, ``settle_e1``).

    Parameters
    ----------
    result : Result
    pose_tolerance : float
        Band for the pose-error settle times (m, rad).
    speed_tolerance : float
        Band for the speed-error settle times (m/s, rad/s).
    chattering_grid : float
        Common grid step (s) asked of the chattering index; the step used (the next multiple of
        the result's dt when dt does not divide it, see :func:`chattering_index`) is stored as
        ``chattering_grid_s``.
    """
    t = result.t
    out: dict[str, float] = {}
    for name in POSE_ERRORS + SPEED_ERRORS:
        error = result[name]
        out[f"iae_{name}"], out[f"ise_{name}"], out[f"itae_{name}"], out[f"rms_{name}"] = error_integrals(t, error)
        out[f"residual_{name}"] = residual(t, error)
        tolerance = pose_tolerance if name in POSE_ERRORS else speed_tolerance
        out[f"settle_{name}"] = settle_time(t, error, tolerance)
    for name in TORQUES:
        out[f"max_abs_{name}"] = float(np.max(np.abs(result[name])))
        out[f"chattering_{name}"] = chattering_index(t, result[name], chattering_grid)
    out["max_abs_tau"] = max(out["max_abs_tau1"], out["max_abs_tau2"])
    out["effort"] = control_effort(t, result["tau1"], result["tau2"])
    out["chattering_grid_s"] = chattering_grid_step(t, chattering_grid)
    out["pose_tolerance"] = pose_tolerance
    out["speed_tolerance"] = speed_tolerance
    return out
