"""Probe (not package code): LLVM's loop-vectorizer remarks for each lockstep_variants variant.

Run: ``python bench/lockstep_remarks.py [--only SUBSTRINGS]``. llvmlite passes ``-pass-remarks*``
to LLVM (``llvmlite.binding.set_option``), which prints the remarks on stderr while numba
compiles; a marker line before each variant attributes them. numba has no environment variable
for this (``NUMBA_DEBUG_OPT_REMARKS`` does not exist; ``NUMBA_LLVM_PASS_TIMINGS`` only times the
passes). Remarks carry no source location (numba emits no debug info by default), so they are
counted per variant: ``vectorized loop (vectorization width: N ...)`` or ``loop not vectorized:
<reason>``.
"""
from __future__ import annotations

import os
import sys

import llvmlite.binding as llvm

llvm.set_option("", "-pass-remarks=loop-vectorize")
llvm.set_option("", "-pass-remarks-missed=loop-vectorize")
llvm.set_option("", "-pass-remarks-analysis=loop-vectorize")

sys.path.insert(0, os.path.dirname(__file__))
import lockstep_variants as L  # noqa: E402
import numpy as np  # noqa: E402

only = sys.argv[sys.argv.index("--only") + 1] if "--only" in sys.argv else None
for name, variant in L.VARIANTS:
    if only and not any(o in name for o in only.split(",")):
        continue
    for math_mode in ("libm", "fast"):
        v = dict(variant)
        if "rbf" in v:
            v["rbf_mode"] = v.pop("rbf")
        chunk = v.get("chunk", 2048)
        sys.stderr.write(f"=== {name} | {math_mode}\n")
        sys.stderr.flush()
        lanes, driver, _ = L.build(math_mode, **v)
        args, _ = L.arguments(v.get("layout", "2d"), v.get("params", "const"), chunk,
                              np.zeros((L.NSTATE, L.TOTAL)))
        driver(0.3, *args)
        sys.stderr.flush()
