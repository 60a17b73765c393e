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

Importing this module drops the package's numba caches once whenever a source file changed
since they were written (:func:`invalidate_stale_caches`).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba import njit

_OPTIONS = {"cache": True, "error_model": "numpy"}
_PACKAGE = Path(__file__).resolve().parent
_STAMP = "nftsm-sources.sha1"


def invalidate_stale_caches(package: Path = _PACKAGE) -> bool:
    """Drop the package's numba cache indexes if any source file changed since they were written.

    Numba checks a cached function against its own file only, so a caller in one module would
    keep running a cached copy of an edited callee in another module. This compares a digest of
    every ``.py`` file's size and modification time with the one stamped beside the caches;
    when they differ (or there is no stamp), the ``*.nbi`` index files under ``__pycache__``
    are removed, so everything compiles afresh once, and the new digest is stamped. Nothing
    happens when the package directory is not writable (an installed copy, whose files change
    together when it is reinstalled). Returns whether caches were dropped.
    """
    cache = package / "__pycache__"
    sources = sorted(path for path in package.rglob("*.py") if "__pycache__" not in path.parts)
    digest = hashlib.sha1()
    for path in sources:
        info = path.stat()
        digest.update(f"{path.relative_to(package)}:{info.st_size}:{info.st_mtime_ns}\n".encode())
    stamp = digest.hexdigest()
    marker = cache / _STAMP
    try:
        if marker.read_text() == stamp:
            return False
    except OSError:
        pass
    if not os.access(package, os.W_OK):
        return False
    for index in package.rglob("__pycache__/*.nbi"):
        index.unlink(missing_ok=True)
    cache.mkdir(exist_ok=True)
    partial = cache / f"{_STAMP}.{os.getpid()}.tmp"
    partial.write_text(stamp)
    partial.replace(marker)
    return True


invalidate_stale_caches()


def compiled(function):
    """Compile a hot-path function: cached, numpy error model, no reference counting."""
    return njit(**_OPTIONS, _nrt=False)(function)


def compiled_allocating(function):
    """Compile a function that allocates arrays (cached, numpy error model, with reference counting)."""
    return njit(**_OPTIONS)(function)
