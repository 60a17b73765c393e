"""The numbers the docs quote from runs are what the code computes now.

Each test recomputes numbers printed in README.md or docs/*.md, by the command or call shown
beside them there, and checks them at their printed precision (half a unit of the last printed
digit), so a code change that moves a number fails here. The two comparison tables of
docs/claims.md are read cell by cell from the page itself. Timings (docs/performance.md,
"22 s on the first run") depend on the machine and are not checked.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import nftsm
from nftsm.kernel.lowering import rbf_centres
from nftsm.metrics import summary_metrics
from nftsm.studies.compare import compare

DOCS = Path(__file__).resolve().parents[1] / "docs"
DISTURBED = {"disturbance.kind": "paper"}
BIG_NET = {"estimator.nodes": 50, "estimator.width": 1.0, "estimator.centre_range": [-1.0, 1.0], "estimator.gain": 50.0}
INFORMED = {"estimator.inputs": ["sin_t", "cos_t", "sin_theta", "cos_theta"]}


def printed(text: str, value: float) -> bool:
    """Whether ``value`` rounds to the decimal ``text`` (e.g. '4.66e-05', '1910', '0.2105')."""
    text = text.replace(",", "")
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    unit = 10.0 ** (-decimals + (int(exponent) if exponent else 0))
    return abs(value - float(text)) <= 0.5 * unit * (1 + 1e-9) + 1e-15


def page(name: str) -> str:
    return (DOCS / name).read_text()


def test_printed_helper():
    assert printed("4.66e-05", 4.658e-5) and not printed("4.66e-05", 4.67e-5)
    assert printed("1910", 1910.2) and printed("0.2105", 0.210497) and not printed("0.2105", 0.2107)


# --- settle times (docs/paper-decisions.md#d13, docs/theory.md, docs/claims.md, docs/gallery.md)

@pytest.mark.parametrize("e0, quadrature, eq18", [(0.1, "0.210497721811", "4.20961421242"),
                                                  (0.2, "0.343058608062", "4.34217509867"),
                                                  (1.5, "1.26337954677", "5.26249603738")])
def test_settle_times_and_the_eq18_offset(e0, quadrature, eq18):
    times = nftsm.settle_times(e0, p=7, q=5, g=1, h=3)
    text = page("paper-decisions.md")
    assert f"| {e0} | {quadrature} s | {eq18} s | 3.99912 s |" in text
    assert printed(quadrature, times.quadrature) and printed(quadrature, times.closed_form)
    assert printed(eq18, times.paper_eq18) and not times.paper_eq18_valid
    assert printed("3.99912", times.paper_eq18 - times.quadrature)
    # |z| of eq (18)'s hypergeometric argument: > 1 at e0 = 0.1, < 1 at e0 = 1.5 (independent formula)
    lam1, lam2, v0 = 2 ** (12 / 10), 2 ** (7 / 10 + 1 / 6), e0 ** 2 / 2
    z = lam2 / lam1 * v0 ** ((1 - 3) / 6)
    assert (z > 1) == (e0 < 1)


def test_quoted_settle_times_of_the_speed_errors():
    assert "0.2105 s" in page("theory.md") and "0.3431 s" in page("theory.md") and "0.3431 s" in page("claims.md")
    assert printed("0.2105", nftsm.settle_times(0.1).quadrature) and printed("0.3431", nftsm.settle_times(0.2).quadrature)
    assert "0.21 s and 0.34 s" in page("gallery.md")
    result = nftsm.simulate("paper-sine")  # Fig. 3: both speed errors are at 0 from there on
    for name, time in (("e1", 0.21), ("e2", 0.34)):
        after = np.abs(result[name][result.t >= time + 0.005])
        before = np.abs(result[name][result.t <= time - 0.02])
        assert after.max() < 1e-3 < before.min()


# --- the comparison tables of docs/claims.md, cell by cell

def claims_table(heading: str) -> dict[str, list[str]]:
    text = page("claims.md").split(heading, 1)[1]
    rows = {}
    for line in text.splitlines():
        if line.startswith("| ") and not line.startswith("| law") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0].split(" ")[0]] = cells[1:]
        elif rows and not line.startswith("|"):
            break
    return rows


@pytest.fixture(scope="module")
def tables():
    none = compare(nftsm.load_scenario("paper-sine", {"simulation.control": "sampled"}))
    paper = compare(nftsm.load_scenario("paper-sine", {**DISTURBED, "simulation.control": "sampled"}))
    return {"none": {r["controller"]: r for r in none.rows}, "paper": {r["controller"]: r for r in paper.rows}}


@pytest.mark.parametrize("case, heading", [("none", "## Without disturbance"), ("paper", "## With the `paper` disturbance")])
def test_claims_tables_match_a_fresh_comparison(tables, case, heading):
    documented = claims_table(heading)
    assert set(documented) == set(tables[case]) == {"nftsm", "nftsm_robust", "pi_smc", "smc", "super_twisting", "pid"}
    for law, cells in documented.items():
        row = tables[case][law]
        assert cells[0] == row["estimator"], law
        keys = ("iae_x_e", "iae_y_e", "residual_e1", "residual_e2", "max_abs_tau")
        for text, key in zip(cells[1:6], keys):
            assert printed(text, row[key]), (case, law, key, text, row[key])
        tau1, tau2 = (c.strip() for c in cells[6].split("/"))
        assert printed(tau1, row["chattering_tau1"]) and printed(tau2, row["chattering_tau2"]), (case, law)


def test_claims_ratios(tables):
    none, paper = tables["none"], tables["paper"]
    text = page("claims.md")
    ratios = sorted(none["pi_smc"][f"chattering_tau{i}"] / none["nftsm"][f"chattering_tau{i}"] for i in (1, 2))
    assert "15.6–38×" in text and printed("15.6", ratios[0]) and printed("38", ratios[1])
    assert 0.24 < none["nftsm"]["max_abs_tau"] / none["pi_smc"]["max_abs_tau"] < 0.27  # "a quarter"
    assert printed("20", paper["nftsm"]["residual_e1"] / paper["pi_smc"]["residual_e1"])
    assert abs(paper["nftsm"]["residual_e1"] / paper["super_twisting"]["residual_e1"] / 15_500 - 1) < 0.02
    assert abs(paper["nftsm"]["residual_e1"] / paper["nftsm_robust"]["residual_e1"] / 480 - 1) < 0.01
    robust_vs_disturbed = [paper["nftsm_robust"][f"chattering_tau{i}"] / paper["nftsm"][f"chattering_tau{i}"] for i in (1, 2)]
    assert "about 9–11× more" in text and 8.5 < min(robust_vs_disturbed) and max(robust_vs_disturbed) < 11
    robust_vs_calm = [paper["nftsm_robust"][f"chattering_tau{i}"] / none["nftsm"][f"chattering_tau{i}"] for i in (1, 2)]
    assert printed("1.6", robust_vs_calm[0]) and printed("0.75", robust_vs_calm[1])
    # the disturbed NFTSM's error stays away from 0; the robust law's comes back near it
    assert paper["nftsm"]["residual_e1"] > 100 * paper["nftsm_robust"]["residual_e1"]
    # "same rows above": without disturbance nftsm_robust gives the paper's law's numbers
    assert none["nftsm_robust"]["chattering_tau1"] == pytest.approx(none["nftsm"]["chattering_tau1"], rel=1e-9)


# --- the RBF (docs/paper-decisions.md#d12, docs/claims.md)

def residual_e1(overrides):
    return summary_metrics(nftsm.simulate("paper-sine", {**DISTURBED, **overrides}))["residual_e1"]


def test_rbf_table_isolates_the_input():
    text = page("paper-decisions.md")
    cases = [("none", {"estimator.kind": "none"}, "2.337e-2"), ("paper:", {}, "2.333e-2"),
             ("input changed only", INFORMED, "2.337e-2"), ("input e kept", BIG_NET, "2.24e-4"),
             ("both:", {**BIG_NET, **INFORMED}, "9.21e-4")]
    for label, overrides, number in cases:
        line = next(x for x in text.splitlines() if x.startswith(f"| {label}"))
        assert line.endswith(f"| {number} |"), line
        assert printed(number, residual_e1(overrides)), (label, residual_e1(overrides))
    claims = page("claims.md")
    assert "2.333e-2 m/s with" in claims and "2.24e-4" in claims
    sampled = {"simulation.control": "sampled"}
    assert "2.335e-2 and 2.339e-2 under sampled control" in claims
    assert printed("2.335e-2", residual_e1(sampled))
    assert printed("2.339e-2", residual_e1({**sampled, "estimator.kind": "none"}))


def test_rbf_activations_of_the_default_network():
    scenario = nftsm.load_scenario("paper-sine", DISTURBED)
    centres = rbf_centres(scenario)[0, :, 0]
    nearest = centres[np.argmin(np.abs(centres))]
    assert printed("0.548", nearest)
    result = nftsm.simulate(scenario)
    e1 = result["e1"][result.t >= 10]
    assert np.abs(e1).max() < 0.04
    width = scenario.estimator.width
    largest = np.exp(-(e1[:, None] - centres[None, :]) ** 2 / (2 * width**2)).max(axis=1)
    assert printed("0.015", largest.min()) and printed("0.039", largest.max())


# --- simulation honesty and the full model (docs/paper-decisions.md#d2, #d15)

def test_rk4_parking_and_the_period_two_cycle(tables):
    calm = nftsm.simulate("paper-sine")
    assert printed("1.36e-5", calm["e1"][-1])
    assert printed("4.66e-5", tables["none"]["nftsm"]["residual_e1"])
    half = nftsm.simulate("paper-sine", {"simulation.dt": 5e-4})
    tail = half["e2"][half.t >= 19.99]
    assert printed("-6.39e-6", tail.max()) and printed("-1.277e-5", tail.min())
    assert np.all(np.abs(np.diff(np.sign(np.diff(tail)))) == 2)  # alternates: period 2
    assert printed("2.8e-3", np.abs(np.diff(half["tau1"][half.t >= 19])).max())
    shift = max(np.abs(np.interp(calm.t, half.t, half[k]) - calm[k]).max() for k in ("x_e", "y_e", "theta_e"))
    assert shift < 6e-6


def test_full_model_with_the_printed_and_the_corrected_constraint():
    with pytest.raises(nftsm.SimulationDiverged) as stopped:
        nftsm.simulate("paper-sine", {"robot.plant": "full", "robot.constraint_force": "paper"})
    assert printed("13.538", stopped.value.time)
    y_dot = float(re.search(r"y_dot=(-?[\d.e+]+)", str(stopped.value)).group(1))
    assert printed("1.9e6", abs(y_dot))
    full, reduced = nftsm.simulate("paper-sine", {"robot.plant": "full"}), nftsm.simulate("paper-sine")
    assert printed("5e-8", max(np.abs(full[k] - reduced[k]).max() for k in ("x", "y")))
    assert math.isfinite(full["x"][-1])


# --- MuJoCo against the ideal model (docs/mujoco.md)

@pytest.mark.parametrize("disturbance", ["none", "paper"])
def test_mujoco_table(disturbance):
    pytest.importorskip("mujoco")
    line = next(x for x in page("mujoco.md").splitlines() if x.startswith(f"| {disturbance} |"))
    cells = [c.strip() for c in line.strip("|").split("|")][1:]
    documented = [*cells[:3], *cells[3].split(", "), *cells[4].split(", ")]
    sampled = {"disturbance.kind": disturbance, "simulation.control": "sampled"}
    mujoco = nftsm.simulate("paper-sine", {**sampled, "robot.plant": "mujoco"})
    ideal = nftsm.simulate("paper-sine", sampled)
    measured = [np.abs(mujoco[k] - ideal[k]).max() for k in ("x", "y", "theta")]
    for run in (mujoco, ideal):
        measured += [np.abs(run[k][run.t > 5]).max() for k in ("x_e", "y_e", "theta_e")]
    for text, value in zip(documented, measured, strict=True):
        assert printed(text, value), (disturbance, text, value)
