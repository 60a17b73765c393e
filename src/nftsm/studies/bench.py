"""Benchmarks of the compiled closed loop against peers run in the same process.

Reports, with the machine it ran on: the wall time of one 20 s paper-sine run (dt = 1 ms, RK4,
continuous control) for nftsm, for the same closed loop under ``scipy.integrate.solve_ivp``
(RK45) and under python-control (``control.nlsys`` + ``input_output_response``), both at
rtol 1e-6 and atol 1e-9, their ratios, their final-state differences from nftsm, the first-call
(compile or cache-load) cost, and batch throughput in robot-steps per second.

The peers integrate the *same* right-hand side (:func:`nftsm.kernel.rk4.continuous_rate`), so
the comparison is of integration machinery, not of model code.
"""

from __future__ import annotations

import functools
import os
import platform
import time

import numpy as np

from nftsm.kernel import layout as L


def machine() -> dict:
    """Description of this machine: CPU, cores, Python and library versions, numba threads."""
    import numba
    import scipy

    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as handle:
            cpu = next(line.split(":", 1)[1].strip() for line in handle if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu, "cores": os.cpu_count(), "numba_threads": numba.get_num_threads(), "python": platform.python_version(),
        "numpy": np.__version__, "scipy": scipy.__version__, "numba": numba.__version__, "platform": platform.platform(),
    }


def _best(function, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        started = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - started)
    return best


def single_run(repeat: int = 5, peers: bool = True) -> dict:
    """Time one 20 s paper-sine run by nftsm and, if ``peers``, by solve_ivp and python-control."""
    from scipy.integrate import solve_ivp

    from nftsm.kernel.lowering import build_parameters, initial_state
    from nftsm.kernel.rk4 import continuous_rate, rk4_trajectory
    from nftsm.scenario.schema import load_scenario

    scenario = load_scenario("paper-sine")
    law = scenario.controller.law.function_pointer()
    params = build_parameters(scenario)
    state0 = initial_state(scenario, params)
    n_steps = scenario.simulation.n_steps
    trace = np.empty((n_steps + 1, L.N_SIGNALS))
    weights = np.empty((n_steps + 1, 2 * scenario.estimator.nodes))

    started = time.perf_counter()
    _, _, final = rk4_trajectory(law, params, state0, n_steps, trace, weights)
    first_call = time.perf_counter() - started
    nftsm_s = _best(lambda: rk4_trajectory(law, params, state0, n_steps, trace, weights), repeat)
    out = {"scenario": "paper-sine (20 s, dt 1 ms, RK4, continuous)", "steps": n_steps, "first_call_s": first_call,
           "nftsm_ms": nftsm_s * 1e3, "nftsm_steps_per_s": n_steps / nftsm_s}
    if not peers:
        return out
    signals = np.zeros(L.SIGNAL_BUFFER)
    duration = scenario.simulation.duration

    def ivp():
        return solve_ivp(lambda t, y: continuous_rate(law.address, t, y, params, signals), (0.0, duration), state0,
                         method="RK45", rtol=1e-6, atol=1e-9)

    solution = ivp()
    ivp_s = _best(ivp, max(1, repeat // 2))
    out.update({"solve_ivp_ms": ivp_s * 1e3, "solve_ivp_ratio": ivp_s / nftsm_s,
                "solve_ivp_final_pose_difference": float(np.max(np.abs(solution.y[:3, -1] - final[:3]))),
                "solve_ivp_final_speed_difference": float(np.max(np.abs(solution.y[3:5, -1] - final[3:5])))})
    try:
        import control
    except ImportError:
        out["python_control"] = "not installed (pip install control)"
        return out

    def update(t, x, u, p):
        return continuous_rate(law.address, t, x, params, signals)

    system = control.nlsys(update, None, states=state0.size, inputs=0, outputs=state0.size, name="nftsm_closed_loop")
    times = np.linspace(0.0, duration, 201)

    def run_control():
        return control.input_output_response(system, times, 0, state0, solve_ivp_kwargs={"rtol": 1e-6, "atol": 1e-9})

    response = run_control()
    control_s = _best(run_control, max(1, repeat // 2))
    out.update({"python_control_ms": control_s * 1e3, "python_control_ratio": control_s / nftsm_s,
                "python_control_final_pose_difference": float(np.max(np.abs(response.states[:3, -1] - final[:3]))),
                "python_control_final_speed_difference": float(np.max(np.abs(response.states[3:5, -1] - final[3:5])))})
    return out


def batch_throughput(sizes=(1, 100, 1000, 10000), duration: float = 1.0) -> dict:
    """Robot-steps per second of the batch kernel and of the whole batch path.

    Robots are ``paper-sine`` under the paper's disturbance with their own RBF seed, initial
    speed error and mass/inertia mismatch, ``duration`` seconds each. ``kernel`` times one call
    of :func:`nftsm.kernel.rk4.rk4_robots` on prepared arrays (the compiled batch alone);
    ``end_to_end`` times :func:`nftsm.simulation.batch.simulate_batch` from scenarios to Results (parameter
    building, chunks of :data:`nftsm.simulation.batch.CHUNK`, copying the traces out). Both use every
    numba thread; ``per_core`` divides the kernel rate by the threads that had a robot to run,
    ``min(threads, N)``. The kernel call writes the full traces of all ``N`` robots (about
    3.2 GB for N = 10000); they are written once before the timing, so page faults of first
    touch are not timed.
    """
    import numba

    from nftsm.kernel.lowering import build_parameters, initial_state
    from nftsm.kernel.rk4 import rk4_robots
    from nftsm.scenario.schema import load_scenario
    from nftsm.simulation.batch import simulate_batch

    base = load_scenario("paper-sine", {"simulation.duration": duration, "disturbance.kind": "paper"})
    n_steps = base.simulation.n_steps
    nodes = base.estimator.nodes
    law = base.controller.law.function_pointer()
    threads = numba.get_num_threads()
    simulate_batch([base])  # compile or load the cache
    kernel = {}
    end_to_end = {}
    for n in sizes:
        scenarios = [base.with_overrides({"estimator.seed": i, "initial_error.speed": [0.1 + 1e-4 * (i % 100), 0.2],
                                          "mismatch.m": 0.9 + 0.2 * (i % 7) / 6})
                     for i in range(n)]
        params = np.stack([build_parameters(s) for s in scenarios])
        states0 = np.stack([initial_state(s, p) for s, p in zip(scenarios, params)])
        traces = np.empty((n, n_steps + 1, L.N_SIGNALS))
        weights = np.empty((n, n_steps + 1, 2 * nodes))
        traces.fill(0.0)  # fault the pages in now, not in the timing
        weights.fill(0.0)
        statuses = np.zeros(n, dtype=np.int64)
        final_steps = np.zeros(n, dtype=np.int64)
        final_states = np.empty_like(states0)
        elapsed = _best(functools.partial(rk4_robots, law, params, states0, n_steps, traces, weights, statuses, final_steps, final_states),
                        3 if n <= 1000 else 1)
        kernel[str(n)] = n * n_steps / elapsed
        traces = weights = None  # free them before the end-to-end run
        started = time.perf_counter()
        simulate_batch(scenarios)
        end_to_end[str(n)] = n * n_steps / (time.perf_counter() - started)
    return {"duration_s": duration, "threads": threads,
            "kernel_robot_steps_per_s": kernel,
            "kernel_robot_steps_per_s_per_core": {n: rate / min(threads, int(n)) for n, rate in kernel.items()},
            "end_to_end_robot_steps_per_s": end_to_end}


def run_all(quick: bool = False) -> dict:
    """Every benchmark, with the machine description."""
    sizes = (1, 100, 1000) if quick else (1, 100, 1000, 10000)
    return {"machine": machine(), "single_run": single_run(repeat=3 if quick else 5), "batch": batch_throughput(sizes)}
