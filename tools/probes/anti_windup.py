"""The PID speed loop's anti-windup under a torque limit, on and off.

Runs the ``pid`` entrant of ``paper-league`` (its tuned gains from a league's ``tuning.json``,
``--tuning``; else the gains the probe was written with) on the paper's circle, sampled at 1 kHz
from initial pose error (0.2, -0.2, 0.1) and speed error (0.1, -0.1), under torque limits of 0.3,
0.6 and 1.0 N m, with ``controller.pid.anti_windup`` true and false, and prints the ITAE of the
pose error over the 20 s run and the largest applied torque.

    python tools/probes/anti_windup.py [--tuning results/paper-league/tuning.json]
"""

from __future__ import annotations

import argparse
import json

#: The paper league's tuned ``pid`` gains (``results/paper-league/tuning.json``), rounded.
GAINS = {"controller.pid.kp": 5.24, "controller.pid.ki": 40.0, "controller.pid.kd": 0.107,
         "kinematic.k1": 3.78, "kinematic.k2": 5.52, "kinematic.k3": 3.69}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tuning", default=None, help="a league's tuning.json: the pid entrant's tuned gains")
    options = parser.parse_args()

    from nftsm import load_scenario, simulate
    from nftsm.metrics import summary_metrics

    gains = GAINS
    if options.tuning:
        gains = next(e["gains"] for e in json.load(open(options.tuning))["entrants"] if e["entrant"] == "pid")
    base = load_scenario("paper-sine").with_overrides({
        "controller.kind": "pid", "simulation.control": "sampled", **gains,
        "initial_error.pose": [0.2, -0.2, 0.1], "initial_error.speed": [0.1, -0.1]})
    for limit in (0.3, 0.6, 1.0):
        for anti_windup in (False, True):
            metrics = summary_metrics(simulate(base.with_overrides({
                "actuator.torque_limit": limit, "controller.pid.anti_windup": anti_windup})))
            itae = metrics["itae_x_e"] + metrics["itae_y_e"] + metrics["itae_theta_e"]
            print(f"torque limit {limit:.1f} N m, anti_windup {str(anti_windup):5s}: ITAE of the pose error {itae:9.4g}, "
                  f"max |tau| {metrics['max_abs_tau']:.3g} N m", flush=True)


if __name__ == "__main__":
    main()
