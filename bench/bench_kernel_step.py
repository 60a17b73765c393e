"""Time one 20 s paper-sine run of the compiled kernel (``rk4_trajectory`` on prepared arrays).

CPU time (``time.process_time``), minimum over ``--repeat`` runs after one warm-up call, as
``docs/performance.md`` ("Fewer transcendentals per step") reports it::

    python bench/bench_kernel_step.py --repeat 20 [--set simulation.math=fast]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from nftsm.studies.bench import prepared_run


def kernel_time(overrides: dict, repeat: int) -> dict:
    """Warm-up call time and the minimum CPU time of ``repeat`` calls of ``rk4_trajectory``."""
    prepared = prepared_run("paper-sine", overrides)
    started = time.perf_counter()
    prepared.run()
    first = time.perf_counter() - started
    times = []
    for _ in range(repeat):
        started = time.process_time()
        prepared.run()
        times.append(time.process_time() - started)
    return {"overrides": overrides, "first_call_s": first, "min_ms": 1e3 * min(times),
            "median_ms": 1e3 * float(np.median(times)), "repeat": repeat}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = value
    print(json.dumps(kernel_time(overrides, args.repeat)))


if __name__ == "__main__":
    main()
