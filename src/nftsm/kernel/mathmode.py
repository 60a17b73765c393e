"""The transcendentals that ``simulation.math`` selects: the C library's or :mod:`nftsm.kernel.fastmath`'s.

The closed loop calls :func:`mode_exp` and :func:`mode_sincos` with the scenario's flag
(``params[P_MATH] == MATH_FAST``, :func:`nftsm.kernel.closed_loop.heading_trig` and
:func:`nftsm.control.rbf.rbf_activation`). In double precision the flag picks
:mod:`nftsm.kernel.fastmath` (inlined, so a loop over them vectorises) or ``math``. In single
precision (float32 arguments: the embedded export of :mod:`nftsm.kernel.precision`) both modes
use the C library's float32 functions, because :mod:`nftsm.kernel.fastmath` is written for
float64 (its constants, bit patterns and double-double steps).

From Python (not compiled) both run the same selection on Python floats.
"""

from __future__ import annotations

import math

from numba import types
from numba.extending import overload

from nftsm.kernel import fastmath


def mode_exp(x, fast):
    """``e**x``: :func:`nftsm.kernel.fastmath.exp` when ``fast`` (double precision), else ``math.exp``."""
    return fastmath.exp(x) if fast else math.exp(x)


def mode_sincos(x, fast):
    """``(sin x, cos x)``: :func:`nftsm.kernel.fastmath.sincos` when ``fast`` (double precision), else ``math``'s."""
    return fastmath.sincos(x) if fast else (math.sin(x), math.cos(x))


@overload(mode_exp, inline="always")
def _mode_exp(x, fast):
    if x == types.float32:
        return lambda x, fast: math.exp(x)

    def implementation(x, fast):
        if fast:
            return fastmath.exp(x)
        return math.exp(x)

    return implementation


@overload(mode_sincos, inline="always")
def _mode_sincos(x, fast):
    if x == types.float32:
        return lambda x, fast: (math.sin(x), math.cos(x))

    def implementation(x, fast):
        if fast:
            return fastmath.sincos(x)
        return math.sin(x), math.cos(x)

    return implementation
