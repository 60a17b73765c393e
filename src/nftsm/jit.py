"""How the closed loop's functions are compiled.

Every function of the simulated closed loop is compiled by numba on first use and cached on
disk, with numpy's floating-point error model (a division by zero gives Inf/NaN, which the
integrator detects, rather than raising).

Functions on the hot path are compiled *without numba's reference counting* (NRT). They only
read and write arrays their caller owns and never allocate, so the counts would be pure cost:
numba increments and decrements an array's count atomically at every call that passes it, and
on the paper's closed loop those atomic operations took about 40 % of the run time
(``docs/performance.md``). A function that must allocate an array is compiled with
:func:`compiled_allocating` instead; compiling an allocating function with :func:`compiled`
fails at compile time.
"""

from __future__ import annotations

from numba import njit

_OPTIONS = {"cache": True, "error_model": "numpy"}


def compiled(function):
    """Compile a hot-path function: cached, numpy error model, no reference counting."""
    return njit(**_OPTIONS, _nrt=False)(function)


def compiled_allocating(function):
    """Compile a function that allocates arrays (cached, numpy error model, with reference counting)."""
    return njit(**_OPTIONS)(function)
