r"""LQR on the pose-error dynamics (6), linearised about the reference, with a compiled CARE solver.

The error dynamics
    eq (6) in the robot frame (:func:`nftsm.dynamics.robot.pose_error_rate`):

    .. math::

        \dot x_e = \omega y_e - v + v_r\cos\theta_e,\qquad
        \dot y_e = -\omega x_e + v_r\sin\theta_e,\qquad
        \dot\theta_e = \omega_r - \omega

Linearisation (:func:`error_jacobians`)
    about the reference, :math:`x_e = y_e = \theta_e = 0`, :math:`v = v_r`, :math:`\omega =
    \omega_r`, with the input :math:`u = (v - v_r, \omega - \omega_r)`: the Jacobians of the
    right-hand side there are

    .. math::

        A = \begin{pmatrix}0 & \omega_r & 0\\ -\omega_r & 0 & v_r\\ 0 & 0 & 0\end{pmatrix},\qquad
        B = \begin{pmatrix}-1 & 0\\ 0 & 0\\ 0 & -1\end{pmatrix},\qquad
        \dot e \approx A e + B u

    (:math:`\partial\dot x_e/\partial y_e = \omega`, :math:`\partial\dot x_e/\partial\theta_e =
    -v_r\sin\theta_e = 0`, :math:`\partial\dot x_e/\partial v = -1`, :math:`\partial\dot
    x_e/\partial\omega = y_e = 0`, :math:`\partial\dot y_e/\partial x_e = -\omega`,
    :math:`\partial\dot y_e/\partial\theta_e = v_r\cos\theta_e`, :math:`\partial\dot
    y_e/\partial\omega = -x_e = 0`, :math:`\partial\dot\theta_e/\partial\omega = -1`; checked
    against finite differences of eq (6) in ``tests/test_trackers_lqr.py``). The pair
    :math:`(A, B)` is controllable unless :math:`v_r = \omega_r = 0`: the columns of
    :math:`[B, AB]` include :math:`(0, \omega_r, 0)` and :math:`(0, -v_r, 0)`, the only ways
    to move :math:`y_e`.

The gain
    :math:`K = R^{-1}B^\top P` with :math:`P` the stabilising solution of the continuous
    algebraic Riccati equation :math:`A^\top P + PA - PBR^{-1}B^\top P + Q = 0` of the
    linearisation *frozen* at the current :math:`(v_r, \omega_r)` (a gain-scheduled LQR), and the
    command

    .. math:: (v, \omega) = (v_r, \omega_r) - K\,(x_e, y_e, \theta_e)

    i.e. :math:`u = -Ke`, so the linear closed loop is :math:`\dot e = (A - BK)e`.

Regularisation near standstill
    At :math:`v_r = \omega_r = 0` there is no stabilising solution (:math:`y_e` cannot be moved),
    and near it the gain grows without bound. The gain is therefore computed for the
    linearisation at :math:`\tilde v_r = \mathrm{sign}(v_r)\max(|v_r|, v_{min})` (sign of 0 taken
    as +): with :math:`v_{min} > 0` the pair is always controllable. This is a design choice of
    the tracker, not a clamp of an input: it changes the gain only while :math:`|v_r| <
    v_{min}`, and the command still uses the true :math:`(v_r, \omega_r)`.

The CARE solver (:func:`solve_care`)
    The matrix sign function of the Hamiltonian :math:`H = \begin{pmatrix}A & -G\\ -Q &
    -A^\top\end{pmatrix}`, :math:`G = BR^{-1}B^\top`, by Newton's iteration
    :math:`Z \leftarrow \tfrac12(cZ + (cZ)^{-1})` with determinant scaling
    :math:`c = |\det Z|^{-1/2n}` (Roberts 1980, "Linear model reduction and solution of the
    algebraic Riccati equation by use of the sign function", Int. J. Control 32; Byers 1987,
    "Solving the algebraic Riccati equation with the matrix sign function", Linear Algebra
    Appl. 85); the stable invariant subspace :math:`\ker(W + I)` of :math:`W = \mathrm{sign}(H)`
    gives :math:`P` by least squares, :math:`\begin{pmatrix}W_{12}\\ W_{22}+I\end{pmatrix}P =
    -\begin{pmatrix}W_{11}+I\\ W_{21}\end{pmatrix}`; two Newton-Kleinman steps (Kleinman 1968,
    "On an iterative technique for Riccati equation computations", IEEE TAC 13) then refine
    it to rounding. It needs :math:`(A, B)` stabilisable and :math:`(Q^{1/2}, A)` detectable
    (e.g. :math:`Q > 0`); otherwise :math:`H` has eigenvalues on the imaginary axis and the
    result is NaN. These functions allocate their small matrices
    (:func:`~nftsm.jit.compile.compiled_allocating`); products and solves are plain loops
    (:func:`solve_linear`), not numpy's ``@`` and ``linalg``, which numba compiles several times
    more slowly.
"""

from __future__ import annotations

import math

import numpy as np

from nftsm.jit.compile import compiled_allocating

SIGN_TOLERANCE = 1e-13
"""Relative 1-norm change of the sign iteration at which it stops."""
SIGN_MAX_ITERATIONS = 100
"""Most iterations of the sign function; not converged by then, the CARE solution is NaN."""
NEWTON_REFINEMENTS = 2
"""Newton-Kleinman steps applied to the sign function's solution."""


@compiled_allocating
def error_jacobians(v_r: float, w_r: float):
    r"""The linearisation :math:`(A, B)` of eq (6) about the reference (module docstring).

    Returns
    -------
    tuple of numpy.ndarray
        ``A`` of shape (3, 3) and ``B`` of shape (3, 2), for the state ``(x_e, y_e, theta_e)``
        and the input ``(v - v_r, w - w_r)``.
    """
    a = np.zeros((3, 3))
    a[0, 1] = w_r
    a[1, 0] = -w_r
    a[1, 2] = v_r
    b = np.zeros((3, 2))
    b[0, 0] = -1.0
    b[2, 1] = -1.0
    return a, b


@compiled_allocating
def _matmul(a, b):
    """``a @ b`` by loops (numba compiles numpy's BLAS-backed product, and its linear algebra, slowly)."""
    n, m = a.shape
    p = b.shape[1]
    out = np.zeros((n, p))
    for i in range(n):
        for k in range(m):
            aik = a[i, k]
            for j in range(p):
                out[i, j] += aik * b[k, j]
    return out


@compiled_allocating
def _transpose(a):
    n, m = a.shape
    out = np.empty((m, n))
    for i in range(n):
        for j in range(m):
            out[j, i] = a[i, j]
    return out


@compiled_allocating
def solve_linear(m, rhs):
    r"""``(X, det)``: the solution of :math:`MX = \mathrm{rhs}` and :math:`\det M`, by Gaussian elimination with partial pivoting.

    For the small systems here (at most 9 x 9). ``M`` (n, n) and ``rhs`` (n, p) are not
    changed. A zero pivot (a singular ``M``) gives an all-NaN ``X`` and ``det = 0``.
    """
    n = m.shape[0]
    p = rhs.shape[1]
    a = m.copy()
    x = rhs.copy()
    det = 1.0
    for col in range(n):
        pivot = col
        for row in range(col + 1, n):
            if abs(a[row, col]) > abs(a[pivot, col]):
                pivot = row
        if a[pivot, col] == 0.0 or not math.isfinite(a[pivot, col]):
            return np.full((n, p), np.nan), 0.0
        if pivot != col:
            det = -det
            for j in range(n):
                a[col, j], a[pivot, j] = a[pivot, j], a[col, j]
            for j in range(p):
                x[col, j], x[pivot, j] = x[pivot, j], x[col, j]
        d = a[col, col]
        det *= d
        for row in range(col + 1, n):
            f = a[row, col] / d
            if f != 0.0:
                for j in range(col, n):
                    a[row, j] -= f * a[col, j]
                for j in range(p):
                    x[row, j] -= f * x[col, j]
    for col in range(n - 1, -1, -1):
        for j in range(p):
            total = x[col, j]
            for k in range(col + 1, n):
                total -= a[col, k] * x[k, j]
            x[col, j] = total / a[col, col]
    return x, det


@compiled_allocating
def matrix_sign(z):
    r"""The matrix sign function of ``z`` by the scaled Newton iteration (module docstring).

    Determinant scaling while the relative change exceeds 1e-2, unscaled after (quadratic
    convergence). Stops when the relative 1-norm change is at most :data:`SIGN_TOLERANCE`.

    Returns
    -------
    tuple
        ``(W, iterations)``; ``W`` is NaN if ``z`` is singular at some iterate (an eigenvalue
        on the imaginary axis) or the iteration has not converged in :data:`SIGN_MAX_ITERATIONS`.
    """
    n = z.shape[0]
    identity = np.eye(n)
    w = z.copy()
    scaled = True
    for iteration in range(1, SIGN_MAX_ITERATIONS + 1):
        inverse, det = solve_linear(w, identity)
        if not (det != 0.0 and math.isfinite(det)):
            return np.full((n, n), np.nan), iteration
        c = abs(det) ** (-1.0 / n) if scaled else 1.0
        change = 0.0
        size = 0.0
        for i in range(n):
            for j in range(n):
                nxt = 0.5 * (c * w[i, j] + inverse[i, j] / c)
                change += abs(nxt - w[i, j])
                size += abs(nxt)
                w[i, j] = nxt
        if not math.isfinite(size):
            return np.full((n, n), np.nan), iteration
        if change <= SIGN_TOLERANCE * size:
            return w, iteration
        if change <= 1e-2 * size:
            scaled = False
    return np.full((n, n), np.nan), SIGN_MAX_ITERATIONS


@compiled_allocating
def solve_lyapunov(a, c):
    r"""The solution :math:`X` of :math:`A^\top X + X A + C = 0`, by its Kronecker form (small :math:`n`).

    Row ``i * n + j`` of the :math:`n^2 \times n^2` system is the :math:`(i, j)` entry:
    :math:`\sum_k A_{ki}X_{kj} + \sum_l X_{il}A_{lj} = -C_{ij}`.
    """
    n = a.shape[0]
    m = np.zeros((n * n, n * n))
    rhs = np.empty((n * n, 1))
    for i in range(n):
        for j in range(n):
            row = i * n + j
            rhs[row, 0] = -c[i, j]
            for k in range(n):
                m[row, k * n + j] += a[k, i]
                m[row, i * n + k] += a[k, j]
    v, _ = solve_linear(m, rhs)
    x = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            x[i, j] = 0.5 * (v[i * n + j, 0] + v[j * n + i, 0])
    return x


@compiled_allocating
def solve_care(a, b, q, r):
    r"""The stabilising solution :math:`P` of :math:`A^\top P + PA - PBR^{-1}B^\top P + Q = 0` (module docstring).

    Parameters
    ----------
    a, b : numpy.ndarray
        Shapes (n, n) and (n, m).
    q, r : numpy.ndarray
        Symmetric, (n, n) positive semi-definite and (m, m) positive definite.

    Returns
    -------
    numpy.ndarray
        ``P``, symmetric (n, n); all NaN when there is no stabilising solution.
    """
    n = a.shape[0]
    r_inv_bt, _ = solve_linear(r, _transpose(b))
    g = _matmul(b, r_inv_bt)
    h = np.empty((2 * n, 2 * n))
    for i in range(n):
        for j in range(n):
            h[i, j] = a[i, j]
            h[i, n + j] = -g[i, j]
            h[n + i, j] = -q[i, j]
            h[n + i, n + j] = -a[j, i]
    w, _ = matrix_sign(h)
    if not np.all(np.isfinite(w)):
        return np.full((n, n), np.nan)
    lhs = np.empty((2 * n, n))  # (W12; W22 + I)
    rhs = np.empty((2 * n, n))  # -(W11 + I; W21)
    for i in range(2 * n):
        for j in range(n):
            lhs[i, j] = w[i, n + j] + (1.0 if i == n + j else 0.0)
            rhs[i, j] = -(w[i, j] + (1.0 if i == j else 0.0))
    lhs_t = _transpose(lhs)
    p, _ = solve_linear(_matmul(lhs_t, lhs), _matmul(lhs_t, rhs))
    p = 0.5 * (p + _transpose(p))
    for _ in range(NEWTON_REFINEMENTS):
        k = _matmul(r_inv_bt, p)
        closed = a - _matmul(b, k)
        p = solve_lyapunov(closed, q + _matmul(_transpose(k), _matmul(r, k)))
    return p


@compiled_allocating
def linearisation_speed(v_r: float, v_min: float) -> float:
    r"""The speed the gain is computed at: :math:`\mathrm{sign}(v_r)\max(|v_r|, v_{min})`, sign of 0 as + (module docstring)."""
    if abs(v_r) >= v_min:
        return v_r
    return -v_min if v_r < 0.0 else v_min


@compiled_allocating
def lqr_gain(v_r: float, w_r: float, q, r, v_min: float):
    r"""The LQR gain :math:`K = R^{-1}B^\top P` of the linearisation frozen at :math:`(\tilde v_r, \omega_r)`.

    Parameters
    ----------
    v_r, w_r : float
        The reference's speeds (m/s, rad/s).
    q : numpy.ndarray
        (3, 3) state weight on ``(x_e, y_e, theta_e)``, symmetric positive semi-definite with
        :math:`(Q^{1/2}, A)` detectable (positive definite is always enough).
    r : numpy.ndarray
        (2, 2) input weight on ``(v - v_r, w - w_r)``, symmetric positive definite.
    v_min : float
        The regularisation speed :math:`v_{min} > 0` (m/s) of :func:`linearisation_speed`.

    Returns
    -------
    numpy.ndarray
        ``K`` of shape (2, 3); NaN if there is no stabilising solution.
    """
    a, b = error_jacobians(linearisation_speed(v_r, v_min), w_r)
    p = solve_care(a, b, q, r)
    r_inv_bt, _ = solve_linear(r, _transpose(b))
    return _matmul(r_inv_bt, p)


@compiled_allocating
def lqr_command(x_e: float, y_e: float, theta_e: float, v_r: float, w_r: float, q, r, v_min: float) -> tuple[float, float]:
    r"""Commanded speeds :math:`(v, \omega) = (v_r, \omega_r) - K(x_e, y_e, \theta_e)` (module docstring).

    The pose error ``(x_e, y_e, theta_e)`` is eq (5)'s (:func:`nftsm.dynamics.robot.pose_error`);
    the other arguments are :func:`lqr_gain`'s. The gain is recomputed at every call (about ten
    6 x 6 inversions and two 9 x 9 solves).

    Returns
    -------
    tuple of float
        ``(v_c, w_c)`` in m/s and rad/s.
    """
    k = lqr_gain(v_r, w_r, q, r, v_min)
    return gain_command(x_e, y_e, theta_e, v_r, w_r, k[0, 0], k[0, 1], k[0, 2], k[1, 0], k[1, 1], k[1, 2])


@compiled_allocating
def gain_command(x_e, y_e, theta_e, v_r, w_r, k00, k01, k02, k10, k11, k12) -> tuple[float, float]:
    r""":math:`(v, \omega) = (v_r, \omega_r) - K(x_e, y_e, \theta_e)` for the gain entries ``K[i, j] = kij``."""
    v = v_r - (k00 * x_e + k01 * y_e + k02 * theta_e)
    w = w_r - (k10 * x_e + k11 * y_e + k12 * theta_e)
    return v, w


@compiled_allocating
def lqr_command_diagonal(
    x_e: float, y_e: float, theta_e: float, v_r: float, w_r: float,
    q_x: float, q_y: float, q_theta: float, r_v: float, r_w: float, v_min: float,
) -> tuple[float, float]:
    r""":func:`lqr_command` with diagonal weights :math:`Q = \mathrm{diag}(q_x, q_y, q_\theta)`, :math:`R = \mathrm{diag}(r_v, r_\omega)`.

    Scalars only, for a compiled loop that keeps the weights in its parameter array; ``q_*``
    positive (1/m^2, 1/m^2, 1/rad^2 per unit cost), ``r_*`` positive (s^2/m^2, s^2/rad^2).
    """
    q, r = diagonal_weights(q_x, q_y, q_theta, r_v, r_w)
    return lqr_command(x_e, y_e, theta_e, v_r, w_r, q, r, v_min)


@compiled_allocating
def diagonal_weights(q_x: float, q_y: float, q_theta: float, r_v: float, r_w: float):
    """``(Q, R)`` = ``(diag(q_x, q_y, q_theta), diag(r_v, r_w))`` as arrays."""
    q = np.zeros((3, 3))
    q[0, 0] = q_x
    q[1, 1] = q_y
    q[2, 2] = q_theta
    r = np.zeros((2, 2))
    r[0, 0] = r_v
    r[1, 1] = r_w
    return q, r


def lqr_weights(q, r, v_min: float = 0.05) -> tuple[np.ndarray, np.ndarray, float]:
    """Checked weights for :func:`lqr_gain` and :func:`lqr_command`.

    Parameters
    ----------
    q : array_like
        Three diagonal entries or a (3, 3) matrix: symmetric positive definite (so that
        :math:`(Q^{1/2}, A)` is detectable for every reference).
    r : array_like
        Two diagonal entries or a (2, 2) matrix: symmetric positive definite.
    v_min : float
        Regularisation speed (m/s), positive (module docstring).

    Returns
    -------
    tuple
        ``(Q, R, v_min)`` as float arrays (C-contiguous) and a float.

    Raises
    ------
    ValueError
        Naming the argument: wrong shape, non-finite, not symmetric, not positive definite, or a
        non-positive ``v_min``.
    """
    matrices = []
    for name, value, n in (("q", q, 3), ("r", r, 2)):
        m = np.asarray(value, dtype=float)
        if m.shape == (n,):
            m = np.diag(m)
        if m.shape != (n, n):
            raise ValueError(f"{name} must be {n} diagonal entries or a ({n}, {n}) matrix; got shape {m.shape}")
        if not np.all(np.isfinite(m)):
            raise ValueError(f"{name} must be finite; got {m.tolist()}")
        if not np.allclose(m, m.T, rtol=1e-12, atol=0.0):
            raise ValueError(f"{name} must be symmetric; got {m.tolist()}")
        if np.linalg.eigvalsh(m).min() <= 0.0:
            raise ValueError(f"{name} must be positive definite; got eigenvalues {np.linalg.eigvalsh(m).tolist()}")
        matrices.append(np.ascontiguousarray(m))
    if isinstance(v_min, bool) or not isinstance(v_min, int | float) or not math.isfinite(v_min) or v_min <= 0.0:
        raise ValueError(f"v_min must be a positive speed (m/s); got {v_min!r}")
    return matrices[0], matrices[1], float(v_min)


# --- the tracker of the registry ----------------------------------------------------------------

from pydantic import Field, field_validator  # noqa: E402

from nftsm.control.settings import LawSettings, finite_positive  # noqa: E402
from nftsm.control.tracking import compiled_taking_functions, register_tracker  # noqa: E402
from nftsm.dynamics.robot import pose_error  # noqa: E402


class LqrSettings(LawSettings):
    """The table ``[kinematic.lqr]``: diagonal weights ``Q = diag(q_x, q_y, q_theta)``, ``R = diag(r_v, r_w)``."""

    q_x: float = Field(1.0, description="Weight on x_e^2, > 0.")
    q_y: float = Field(1.0, description="Weight on y_e^2, > 0.")
    q_theta: float = Field(1.0, description="Weight on theta_e^2, > 0.")
    r_v: float = Field(1.0, description="Weight on (v - v_r)^2, > 0.")
    r_w: float = Field(1.0, description="Weight on (w - w_r)^2, > 0.")
    v_min: float = Field(0.05, description="Regularisation speed (m/s), > 0: the gain of |v_r| < v_min is that of v_min.")

    @field_validator("q_x", "q_y", "q_theta", "r_v", "r_w", "v_min")
    @classmethod
    def _positive(cls, value: float, info) -> float:
        return finite_positive(info.field_name, value)


SETTINGS_LENGTH = 6
"""The settings at the start of the tracker's block: ``(q_x, q_y, q_theta, r_v, r_w, v_min)``."""
GAIN_MEMO = 4
"""Gains the tracker's block remembers (:func:`remembered_gain`)."""
MEMO_ENTRY = 8
"""Floats per remembered gain: the key ``(v_r, w_r)`` and the six entries of ``K``."""


@compiled_allocating
def remembered_gain(v_r: float, w_r: float, block) -> int:
    r"""Where in ``block`` the gain :func:`lqr_gain` of ``(v_r, w_r)`` starts: remembered, or computed and remembered.

    The gain is a function of ``(v_r, w_r)`` and the weights alone, so a remembered gain is the
    one :func:`lqr_gain` would compute, bit for bit. The tracker's central difference
    (:mod:`nftsm.control.tracking`) evaluates the command at ``t``, ``t + h`` and ``t - h``
    with ``h`` the sample time of a 1 kHz run, so most reference samples recur in the next two
    samples' evaluations: a run computes about one gain per sample instead of three.

    Parameters
    ----------
    v_r, w_r : float
        The reference's speeds (m/s, rad/s): the key.
    block : numpy.ndarray
        The tracker's block (:func:`lower_lqr`): the settings, the slot the next new gain is
        written to, then :data:`GAIN_MEMO` entries of :data:`MEMO_ENTRY` floats (keys NaN when
        empty, so that no key matches). Written in place: each run owns its block.

    Returns
    -------
    int
        The index of ``K[0, 0]``; ``K`` follows row by row.
    """
    entries = (block.shape[0] - SETTINGS_LENGTH - 1) // MEMO_ENTRY
    first = SETTINGS_LENGTH + 1
    for i in range(entries):
        start = first + i * MEMO_ENTRY
        if block[start] == v_r and block[start + 1] == w_r:
            return start + 2
    q, r = diagonal_weights(block[0], block[1], block[2], block[3], block[4])
    k = lqr_gain(v_r, w_r, q, r, block[5])
    slot = int(block[SETTINGS_LENGTH])
    block[SETTINGS_LENGTH] = float((slot + 1) % entries)
    start = first + slot * MEMO_ENTRY
    block[start] = v_r
    block[start + 1] = w_r
    for i in range(2):
        for j in range(3):
            block[start + 2 + 3 * i + j] = k[i, j]
    return start + 2


@compiled_taking_functions
def lqr_tracker(sampler, params, t, x, y, theta, v, w, settings):
    """:func:`lqr_command_diagonal` at the pose error (5) of the reference at ``t`` (a registry
    tracker), its gain remembered in its block (:func:`remembered_gain`)."""
    x_r, y_r, theta_r, v_r, w_r, _, _ = sampler(t, params)
    x_e, y_e, theta_e = pose_error(x, y, theta, x_r, y_r, theta_r)
    i = remembered_gain(v_r, w_r, settings)
    return gain_command(x_e, y_e, theta_e, v_r, w_r, settings[i], settings[i + 1], settings[i + 2], settings[i + 3],
                        settings[i + 4], settings[i + 5])


def lower_lqr(settings: LqrSettings, scenario) -> list[float]:
    """The block ``(q_x, q_y, q_theta, r_v, r_w, v_min)``, then the empty memory of :func:`remembered_gain`
    (the next slot 0, every key NaN)."""
    return [settings.q_x, settings.q_y, settings.q_theta, settings.r_v, settings.r_w, settings.v_min, 0.0,
            *[math.nan] * (GAIN_MEMO * MEMO_ENTRY)]


register_tracker("lqr", lqr_tracker, LqrSettings, lower=lower_lqr,
                 description="LQR on the error dynamics (6) linearised about the reference, gain scheduled on (v_r, w_r).")
