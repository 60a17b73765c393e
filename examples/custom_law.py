"""Bring your own speed-loop law: a power-rate reaching law, registered from outside the package.

The law (Gao & Hung, IEEE TIE 40, 1993) imposes on each speed error

    e' = -k sig(e)^a - c e,        0 < a < 1,

which, like the paper's NFTSM, reaches e = 0 in finite time without switching. Written once as a
numba function with the speed-loop signature of ``nftsm.control.registry``, it runs compiled in
``simulate``, ``compare``, sweeps and ``nftsm.Controller``: this file is the only one it touches.

Run it: ``python examples/custom_law.py``; or from the command line,
``PYTHONPATH=examples nftsm --law custom_law:power_rate compare paper-sine --controllers power_rate,nftsm,pi_smc --out cmp``.
"""

from __future__ import annotations

import math

from numba import njit
from pydantic import Field, field_validator

import nftsm


class PowerRateSettings(nftsm.LawSettings):
    """Gains of the power-rate reaching law (every field has a default)."""

    k: float = Field(2.0, description="Gain of the power term, > 0.")
    c: float = Field(1.0, description="Gain of the linear term, >= 0.")
    a: float = Field(0.5, description="Exponent, 0 < a < 1.")

    @field_validator("a")
    @classmethod
    def _check_exponent(cls, value: float) -> float:
        if not 0.0 < value < 1.0:
            raise ValueError(f"must be between 0 and 1 (exclusive); got a={value!r}")
        return value


@njit(cache=True)
def power_rate(t, e1, e2, state, settings, state_rate, out):
    """``e' = -k sig(e)^a - c e`` on both channels; no state, no sliding variable."""
    k, c, a = settings[0], settings[1], settings[2]
    out[0] = -k * math.copysign(abs(e1) ** a, e1) - c * e1
    out[1] = -k * math.copysign(abs(e2) ** a, e2) - c * e2
    out[2] = 0.0
    out[3] = 0.0
    return 0.0


power_rate.settings = PowerRateSettings  # so `--law custom_law:power_rate` finds the settings model

nftsm.register_law(
    "power_rate", power_rate, PowerRateSettings, replace=True,
    description="Power-rate reaching law e' = -k sig(e)^a - c e (Gao & Hung 1993), from examples/custom_law.py.",
)


def main() -> None:
    """Compare the law with the paper's NFTSM and the P-I SMC on the disturbed sine path."""
    scenario = nftsm.load_scenario("paper-sine", {"disturbance.kind": "paper", "simulation.duration": 10.0})
    comparison = nftsm.compare(scenario, ["power_rate", "nftsm", "pi_smc"])
    print(f"{'law':12s} {'IAE x_e':>10s} {'IAE y_e':>10s} {'residual e1':>12s} {'max |tau|':>10s} {'chattering tau1':>16s}")
    for row in comparison.rows:
        print(f"{row['controller']:12s} {row['iae_x_e']:10.4g} {row['iae_y_e']:10.4g} {row['residual_e1']:12.4g} "
              f"{row['max_abs_tau']:10.4g} {row['chattering_tau1']:16.4g}")


if __name__ == "__main__":
    main()
