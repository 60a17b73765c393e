"""The NMPC's iteration budget and cold restart on the runs where the robot loses its plan.

Runs the ``nmpc+pid`` entrant of ``paper-league`` on the first ``--runs`` runs of its
``actuator_limits`` family (torque limits of 0.3-1.0 N m; with ``--no-anti-windup`` the PID speed
loop's integrals wind up there and leave the robot metres behind its plan) three ways: as shipped; with the budget but a failed solve's iterate kept
as the next warm start (``warm``); and as the NMPC was before its budget (``before``: ``sqp`` up to
100 iterations, each QP up to qrqp's default 1000, the warm start kept). For each run and each way it prints the run's wall time, its RMS x_e, the solves, those
that did not converge, and the slowest solve. The gains are the entrant's own, or its tuned ones
from a league's ``tuning.json`` (``--tuning``).

    python tools/probes/nmpc_budget.py [--runs 4] [--tuning results/paper-league/tuning.json] [--no-anti-windup]
"""

from __future__ import annotations

import argparse
import json
import time
import warnings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=4, help="actuator_limits runs, from the first")
    parser.add_argument("--tuning", default=None, help="a league's tuning.json: judge the tuned gains")
    parser.add_argument("--no-anti-windup", action="store_true", help="controller.pid.anti_windup = false")
    options = parser.parse_args()
    warnings.simplefilter("ignore")

    from nftsm.control.trackers import nmpc
    from nftsm.simulation.batch import simulate_metrics
    from nftsm.studies.league.runner import family_runs
    from nftsm.studies.league.spec import load_league

    league = load_league("paper-league")
    entrant = next(e for e in league.entrants if e.name == "nmpc+pid")
    gains = {}
    if options.tuning:
        gains = next(e["gains"] for e in json.load(open(options.tuning))["entrants"] if e["entrant"] == entrant.name)
    if options.no_anti_windup:
        gains["controller.pid.anti_windup"] = False
    runs = family_runs(league, "actuator_limits")[:options.runs]

    solves = []
    solve, reset = nmpc.UnicycleNmpc.solve, nmpc.UnicycleNmpc.reset

    def recording(self, *args, **kwargs):
        command = solve(self, *args, **kwargs)
        solves.append((command.success, command.solve_time))
        return command

    nmpc.UnicycleNmpc.solve = recording
    original_plan = nmpc.NmpcPlanner.plan

    def plan_keeping_warm(self, t, pose, speeds):  # the planner's reset after a failure undone
        self.solver.reset = lambda: None
        try:
            return original_plan(self, t, pose, speeds)
        finally:
            self.solver.reset = reset.__get__(self.solver)

    shipped = (nmpc.SQP_MAX_ITERATIONS, nmpc.QP_MAX_ITERATIONS)
    ways = {"shipped": (shipped, original_plan), "warm": (shipped, plan_keeping_warm), "before": ((100, 1000), plan_keeping_warm)}
    for way, (budget, plan) in ways.items():
        nmpc._PROBLEMS.clear()  # built problems are kept by their options, not by the budget
        (nmpc.SQP_MAX_ITERATIONS, nmpc.QP_MAX_ITERATIONS), nmpc.NmpcPlanner.plan = budget, plan
        simulate_metrics([entrant.scenario.with_overrides({**runs[0], **gains})])  # compile, build
        for index, overrides in enumerate(runs):
            solves.clear()
            start = time.perf_counter()
            metrics = simulate_metrics([entrant.scenario.with_overrides({**overrides, **gains})])[0]
            seconds = time.perf_counter() - start
            failed = sum(1 for ok, _ in solves if not ok)
            slowest = max(t for _, t in solves)
            print(f"{way:8s} run {index}: torque limit {overrides['actuator.torque_limit']:.3f} N m, {seconds:6.2f} s, "
                  f"RMS x_e {metrics['rms_x_e']:.4f} m, {len(solves)} solves, {failed} not converged, "
                  f"slowest {1e3 * slowest:.1f} ms", flush=True)
    (nmpc.SQP_MAX_ITERATIONS, nmpc.QP_MAX_ITERATIONS), nmpc.NmpcPlanner.plan = shipped, original_plan


if __name__ == "__main__":
    main()
