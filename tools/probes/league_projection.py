"""Project a league's wall time in one process from timed samples of its own runs.

For each entrant of the league (default ``paper-league``), the first ``--compiled`` runs of the
``nominal`` family and the first ``--sensed`` runs of the ``encoders`` family are simulated with
:func:`nftsm.simulation.batch.simulate_metrics` (after one untimed run that compiles or loads
the code) and timed. The projection multiplies those per-run costs by the spec's counts: ``trials
x conditions`` tuning runs at the nominal cost, and per family the tuned gains' runs plus the
untuned gains' (``[judging] untuned_runs_of``), the sensed families at the sensed cost. It leaves
out the bootstrap and the writing of the outputs.

The batch runs use every core of this process; the sensed runs, and every run of a planned
tracker (the NMPC), run one by one on one core. With ``--workers W`` the judging of those is
projected W times faster (``nftsm league --workers W`` judges W parts at once), the rest as in
one process.

    python tools/probes/league_projection.py [paper-league] [--compiled 16] [--sensed 2] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

SENSED = ("encoders", "external_pose")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("league", nargs="?", default="paper-league")
    parser.add_argument("--compiled", type=int, default=16, help="nominal runs timed per entrant")
    parser.add_argument("--sensed", type=int, default=2, help="encoders runs timed per entrant")
    parser.add_argument("--workers", type=int, default=1, help="judging processes (nftsm league --workers)")
    options = parser.parse_args()
    warnings.simplefilter("ignore")

    from nftsm.simulation.batch import simulate_metrics
    from nftsm.studies.league.runner import family_runs
    from nftsm.studies.league.spec import load_league

    league = load_league(options.league)
    spec = league.spec
    families = spec.families
    total = 0.0
    for entrant in league.entrants:
        cost = {}
        for family, count in (("nominal", options.compiled), ("encoders", options.sensed)):
            scenarios = [entrant.scenario.with_overrides(o) for o in family_runs(league, family)[:count]]
            simulate_metrics(scenarios[:1])
            start = time.perf_counter()
            simulate_metrics(scenarios)
            cost[family] = (time.perf_counter() - start) / len(scenarios)
        planned = entrant.scenario.kinematic.tracker.planning is not None
        judged = 0.0
        for f in families:
            runs = spec.judging.runs_of(f) + (spec.judging.untuned_runs_of(f) if entrant.tuned else 0)
            one_by_one = planned or f in SENSED
            judged += runs * cost["encoders" if f in SENSED else "nominal"] / (options.workers if one_by_one else 1)
        seconds = spec.tuning.trials * spec.tuning.conditions * cost["nominal"] + judged
        total += seconds
        print(json.dumps({"entrant": entrant.name, "s_per_run": cost["nominal"], "s_per_sensed_run": cost["encoders"],
                          "projected_hours": round(seconds / 3600, 2)}), flush=True)
    where = "in one process" if options.workers == 1 else f"with --workers {options.workers}"
    print(f"{options.league}: {total / 3600:.1f} h projected {where}")


if __name__ == "__main__":
    main()
