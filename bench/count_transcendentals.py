"""Count the libm calls of one paper-sine run of the compiled kernel, per RK4 step.

The calls are counted where they happen: ``bench/transcendental_counter.c`` is built into a
shared library that wraps ``sin, cos, sincos, exp, log, pow, atan2, fmod, sqrt, tan, atan,
cbrt, exp2, log2`` (each forwards to the next definition, glibc's, and counts), and this script
re-runs itself with it in ``LD_PRELOAD``, so the JIT-compiled kernel's calls resolve to the
wrappers. Transcendentals computed inline (``kernel.fastmath``, or ``sqrtsd``) are not calls and
are not counted. One run of ``--seconds`` simulated seconds at dt = 1 ms (RK4: 4 right-hand-side
evaluations per step)::

    python bench/count_transcendentals.py [--seconds 2] [--set simulation.math=fast]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SOURCE = Path(__file__).with_name("transcendental_counter.c")


def build_counter(folder: Path) -> Path:
    """Compile the counting wrappers into ``folder/libtcount.so``."""
    library = folder / "libtcount.so"
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-fno-builtin", "-o", str(library), str(SOURCE), "-ldl"], check=True)
    return library


def count(overrides: dict, seconds: float) -> dict:
    """Run paper-sine once (warm-up of the same length first) and return the calls per step."""
    from nftsm.studies.bench import prepared_run

    counter = ctypes.CDLL(os.environ["NFTSM_TCOUNT"])
    counter.tc_name.restype = ctypes.c_char_p
    counter.tc_count.restype = ctypes.c_long
    prepared = prepared_run("paper-sine", {**overrides, "simulation.duration": seconds})
    n_steps = prepared.n_steps
    prepared.run()  # compile or load first
    counter.tc_reset()
    prepared.run()
    calls = {}
    for i in range(14):
        value = counter.tc_count(i)
        if value:
            calls[counter.tc_name(i).decode()] = value / n_steps
    return {"overrides": overrides, "steps": n_steps, "calls_per_step": calls,
            "total_per_step": sum(calls.values()), "total_per_evaluation": sum(calls.values()) / 4}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    if "NFTSM_TCOUNT" not in os.environ:
        with tempfile.TemporaryDirectory() as folder:
            library = build_counter(Path(folder))
            env = {**os.environ, "NFTSM_TCOUNT": str(library), "LD_PRELOAD": str(library)}
            sys.exit(subprocess.run([sys.executable, *sys.argv], env=env).returncode)
    overrides = dict(item.partition("=")[::2] for item in args.set)
    print(json.dumps(count(overrides, args.seconds)))


if __name__ == "__main__":
    main()
