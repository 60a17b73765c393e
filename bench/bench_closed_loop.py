"""Benchmark: nftsm's compiled loop vs solve_ivp and python-control, and batch throughput.

Run: ``python bench/bench_closed_loop.py [--quick]`` (the same as ``nftsm bench --json``).
Ratios are measured in one process on the same right-hand side; the machine is printed.
"""

import json
import sys

from nftsm.studies.bench import run_all

if __name__ == "__main__":
    print(json.dumps(run_all(quick="--quick" in sys.argv), indent=2))
