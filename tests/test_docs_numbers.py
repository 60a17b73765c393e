"""The numbers the docs quote from runs are what the code computes now.

Each test recomputes numbers printed in README.md or docs/*.md, by the command or call shown
beside them there, and checks them at their printed precision (half a unit of the last printed
digit), so a code change that moves a number fails here. The two comparison tables of
docs/claims.md are read cell by cell from the page itself, and every decision of
docs/paper-decisions.md has its own check (``test_decision_entry``). Timings depend on the machine:
they are only on docs/performance.md, generated from a bench report that names the machine
(tests/test_docs.py), and tests/test_docs_prose.py keeps them off every other page.
"""

from __future__ import annotations

import ast
import math
import re
import shutil
import subprocess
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


# --- finite time, with and without the estimator (README, docs/index.md, docs/theory.md, docs/claims.md, docs/gallery.md)

TOLERANCE = 1e-3


@pytest.fixture(scope="module")
def calm():
    """The shipped paper-sine: RBF on, no disturbance, continuous control."""
    return nftsm.simulate("paper-sine")


@pytest.fixture(scope="module")
def pure():
    """The same with the estimator off: nothing but the law acts on the speed errors."""
    return nftsm.simulate("paper-sine", {"estimator.kind": "none"})


def entered(result, channel):
    """The first time |channel| < 1e-3 (s)."""
    return float(result.t[np.argmax(np.abs(result[channel]) < TOLERANCE)])


def band_time(e0):
    """T(e0) - T(1e-3): when e' = f(e) from e0 enters |e| < 1e-3."""
    return nftsm.settle_times(e0).quadrature - nftsm.settle_times(TOLERANCE).quadrature


def test_finite_time_without_the_estimator(pure):
    for channel, e0 in (("e1", 0.1), ("e2", 0.2)):
        assert abs(entered(pure, channel) - band_time(e0)) <= 1e-3  # "within 1 ms"
        assert printed("1.4e-5", abs(pure[channel][-1]))              # "parks them near 1.4e-5"
    assert printed("0.2037", band_time(0.1)) and printed("0.3363", band_time(0.2))
    claims = page("claims.md")
    assert "within 1 ms of `T(e0) − T(1e-3)` (0.2037 s and 0.3363 s)" in claims and "near 1.4e-5" in claims
    for text in (page("index.md"), page("theory.md"), (DOCS.parent / "README.md").read_text()):
        assert "within 1 ms" in text


def test_finite_time_with_the_adapting_rbf(calm):
    assert printed("0.204", entered(calm, "e1")) and printed("0.326", entered(calm, "e2"))
    assert printed("0.336", band_time(0.2))
    early = band_time(0.2) - entered(calm, "e2")
    assert printed("10", early * 1e3) and early > 5e-3  # "10 ms early": the RBF, not the grid
    assert np.abs(calm["delta_hat2"]).max() > 1e-3 and np.all(calm["delta2"] == 0)  # W^T h != 0 with no disturbance
    assert printed("1.36e-5", abs(calm["e1"][-1])) and printed("3.25e-5", abs(calm["e2"][-1]))
    assert np.all(calm["s1"] == 0) and np.all(calm["s2"] == 0)  # "recorded as 0 by construction"
    claims, theory, gallery = page("claims.md"), page("theory.md"), page("gallery.md")
    assert "e2 enters at 0.326 s, 10 ms before the 0.336 s" in claims and "|e1| ≈ 1.36e-5 and |e2| ≈ 3.25e-5" in claims
    assert "e2 enters the band at 0.326 s, 10 ms before the 0.336 s" in theory
    assert "inside \\|e\\| < 1e-3 from 0.204 s and 0.326 s" in gallery
    for text in (page("index.md"), (DOCS.parent / "README.md").read_text()):
        assert "10 ms early" in text


def test_residual_under_the_paper_disturbance_is_bounded_not_zero():
    residual = residual_e1({})
    assert printed("2.3e-2", residual) and residual > 1e-2
    for text in (page("index.md"), page("theory.md"), (DOCS.parent / "README.md").read_text()):
        assert "2.3e-2 m/s" in text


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


def test_robust_law_under_mismatch_corners():
    """docs/claims.md: nftsm_robust, sampled, RBF on, paper disturbance, m and I off by +-30 %."""
    base = {"controller.kind": "nftsm_robust", **DISTURBED, "simulation.control": "sampled"}
    largest = {}
    for m in (0.7, 1.3):
        for inertia in (0.7, 1.3):
            run = nftsm.simulate("paper-sine", {**base, "mismatch.m": m, "mismatch.I": inertia})
            tail = run.t > 10
            largest[m, inertia] = max(np.abs(run[k][tail]).max() for k in ("x_e", "y_e", "theta_e"))
    corner = max(largest, key=largest.get)
    assert corner == (1.3, 1.3) and printed("2.25e-5", largest[corner]) and largest[corner] < 2.3e-5
    text = page("claims.md")
    assert "keeps every\npose error under 2.3e-5 after 10 s (the largest: |x_e| 2.25e-5 at m and I both +30 %)" in text
    run = nftsm.simulate("paper-sine", {**base, "mismatch.m": 1.3, "mismatch.I": 1.3})
    tail = run.t > 10
    assert np.abs(run["x_e"][tail]).max() == largest[corner]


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

@pytest.mark.slow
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


# --- every decision of docs/paper-decisions.md ----------------------------------------------------

def decision(number: int) -> str:
    """The text of decision ``number`` (its heading to the next one)."""
    text = page("paper-decisions.md")
    start = text.index(f'<a id="d{number}"></a>')
    following = text.find(f'<a id="d{number + 1}"></a>', start)
    return text[start: following if following > 0 else len(text)]


def _d1():
    from nftsm.dynamics.robot import speed_acceleration

    R, r, m, I = 2.0, 1.0, 1.5, 0.7
    a_v, a_w = speed_acceleration(0.3, -0.2, R, r, m, I)
    assert (a_v, a_w) == pytest.approx(((0.3 - 0.2) / (m * r), R * (0.3 + 0.2) / (I * r)))
    assert nftsm.load_scenario("paper-sine").robot.plant == "reduced"
    assert "`E = [[1/(mr), 1/(mr)], [R/(Ir), -R/(Ir)]]`" in decision(1)


def _d2():
    from nftsm.dynamics.robot import disturbance_acceleration, full_model_acceleration

    # eq (14)'s +tau_d in both plants: at rest, heading 0, a forward force accelerates forwards
    x_dd, _, theta_dd = full_model_acceleration(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.4, 0.0, 0.3, 2.0, 1.0, 2.0, 1.5, 1.0)
    assert (x_dd, theta_dd) == pytest.approx((0.4 / 2.0, 0.3 / 1.5))
    assert disturbance_acceleration(0.0, 0.4, 0.0, 0.3, 2.0, 1.5) == pytest.approx((0.4 / 2.0, 0.3 / 1.5))
    assert "eq (8) has τ_a on the left" in decision(2) and "nftsm chooses eq (14)'s `+τ_d`" in decision(2)
    test_full_model_with_the_printed_and_the_corrected_constraint()


def _d3():
    from nftsm.dynamics.robot import speed_acceleration

    _, a_w = speed_acceleration(1.0, 0.5, 2.0, 1.0, 1.0, 1.0)
    assert a_w > 0  # tau1 > tau2 turns counter-clockwise: tau1 is the right wheel


def _d4():
    from nftsm.dynamics.disturbances.paper import paper_disturbance

    assert nftsm.load_scenario("paper-sine").disturbance.kind == "none"
    settings = nftsm.load_scenario("paper-sine", DISTURBED).disturbance.settings_of("paper")
    assert settings.amplitude == (0.5, 0.5, 0.2) and settings.phase == (0.0, 0.0, 0.0)
    t = 0.7
    assert paper_disturbance(t, 0.5, 0.5, 0.2, 0.0, 0.0, 0.0, False) == pytest.approx(
        (0.5 * math.sin(t), 0.5 * math.cos(t), 0.2 * math.sin(2 * t)))
    assert "`A = (0.5, 0.5, 0.2)`" in decision(4) and "`disturbance.paper.amplitude`" in decision(4)


def _d5():
    reference = nftsm.load_scenario("paper-circle").reference
    circle = reference.settings
    assert (reference.kind, circle.speed, circle.angular_speed) == ("circle", 2.0, 5.0)
    assert printed("0.4", circle.speed / circle.angular_speed) and "(radius 0.4 m)" in decision(5)
    sine = nftsm.simulate("paper-sine", {"simulation.duration": 1.0})
    assert np.allclose(sine["x_r"], sine.t) and np.allclose(sine["y_r"], np.sin(sine.t))


def _d6():
    assert nftsm.load_scenario("paper-sine").controller.vc_rate == "exact"
    assert nftsm.load_scenario("paper-sine", {"controller.vc_rate": "paper"}).controller.vc_rate == "paper"


def _d7():
    result = nftsm.simulate("paper-sine", {"simulation.duration": 0.01})
    assert [result[k][0] for k in ("x_e", "y_e", "theta_e", "e1", "e2")] == pytest.approx([0.1, -0.2, -0.1, 0.1, 0.2], abs=1e-14)
    assert "`(0.1, -0.2, -0.1, 0.1, 0.2)`" in decision(7)


def _d8():
    from nftsm.dynamics.powers import sig_power

    assert sig_power(-8.0, 1 / 3) == pytest.approx(-2.0) and sig_power(8.0, 1 / 3) == pytest.approx(2.0)


def _d9():
    from nftsm.control.nftsm import nftsm_reaching_law

    law = nftsm.load_scenario("paper-sine").controller.settings
    assert (law.p, law.q, law.g, law.h, law.alpha, law.beta) == (7, 5, 1, 3, 1.0, 1.0)
    kinematic = nftsm.load_scenario("paper-sine").kinematic
    assert (kinematic.kind, kinematic.k1, kinematic.k2, kinematic.k3) == ("backstepping", 1.0, 2.0, 2.0)
    for e in (-0.3, -1e-4, 0.05, 0.2):
        inner = e + np.sign(e) * abs(e) ** (1 / 3)
        assert nftsm_reaching_law(e, 1.0, 1.0, 7.0, 5.0, 1.0, 3.0) == pytest.approx(-np.sign(inner) * abs(inner) ** (5 / 7))
    assert "(p, q, g, h) = (7, 5, 1, 3)" in decision(9) and "The recorded `s1`, `s2` are 0 by construction" in decision(9)


def _d10():
    for g, h in ((1, 3), (9, 5)):  # g/h below and above p/q = 7/5
        assert nftsm.load_scenario("paper-sine", {"controller.nftsm.g": g, "controller.nftsm.h": h}).controller.settings.g == g
    with pytest.raises(nftsm.ScenarioError):
        nftsm.load_scenario("paper-sine", {"controller.nftsm.p": 11})  # p/q = 11/5 >= 2


def _d11():
    scenario = nftsm.load_scenario("paper-sine")
    assert np.array_equal(rbf_centres(scenario)[:, :, 0], np.random.default_rng(0).uniform(-2, 2, (2, 5)))
    estimator = scenario.estimator
    assert (estimator.width, estimator.nodes, estimator.gain, estimator.kernel) == (0.2, 5, 1.0, "gaussian")


def _d12():
    test_rbf_table_isolates_the_input()
    test_rbf_activations_of_the_default_network()


def _d13():
    for e0, quadrature, eq18 in ((0.1, "0.210497721811", "4.20961421242"), (0.2, "0.343058608062", "4.34217509867"),
                                 (1.5, "1.26337954677", "5.26249603738")):
        test_settle_times_and_the_eq18_offset(e0, quadrature, eq18)


def _d14():
    pure = nftsm.simulate("paper-sine", {"estimator.kind": "none"})
    after = pure.t > 0.35
    assert np.abs(pure["e1"][after]).max() < 1e-3 and np.abs(pure["e2"][after]).max() < 1e-3
    assert np.abs(pure["y_e"][pure.t > 1.0]).max() > 1e-3  # the pose errors are still converging


def _d15(tables):
    test_rk4_parking_and_the_period_two_cycle(tables)


def _d16(tables):
    none = tables["none"]
    text = decision(16)
    for law, cells in (("nftsm", ("50.3", "134")), ("pi_smc", ("1910", "2091"))):
        assert f"{cells[0]} / {cells[1]} N m/s" in text
        assert printed(cells[0], none[law]["chattering_tau1"]) and printed(cells[1], none[law]["chattering_tau2"])


def _d17():
    law = nftsm.load_scenario("paper-sine", {"controller.kind": "pi_smc"}).controller.settings
    assert (law.c, law.k, law.switch) == (5.0, 2.0, "sign")
    assert "with c = 5, k = 2 and `switch = \"sign\"`" in decision(17)


def _d18():
    source = (DOCS.parent / "tests" / "test_simulate.py").read_text()
    assert "def test_kinematic_lyapunov_is_non_increasing_once_speed_errors_vanish" in source
    assert residual_e1({}) > 1e-2  # bounded, not zero, under the paper disturbance


def _d19():
    from nftsm.dynamics.presets import ROBOT_PRESETS

    burger = ROBOT_PRESETS["turtlebot3_burger"]
    assert (burger.R, burger.r, burger.m, burger.max_speed, burger.max_angular_speed) == pytest.approx((0.080, 0.033, 1.0, 0.22, 2.84))
    assert printed("4.227e-3", 1.0 * (0.138**2 + 0.178**2) / 12) and printed("4.227e-3", burger.I)
    assert printed("2.4e-3", 2.0e-3 + 2 * 0.0285 * 0.080**2)
    robot = nftsm.load_scenario("turtlebot3-sine").robot
    assert (robot.R, robot.r, robot.m, robot.I) == (burger.R, burger.r, burger.m, burger.I)
    assert nftsm.load_scenario("paper-sine", {"robot.preset": "turtlebot3_burger", "robot.m": 2.0}).robot.m == 2.0
    text = decision(19)
    for quoted in ("(R = 2 m, r = 1 m, m = 1 kg, I = 1 kg m²)", "wheel radius 0.033 m", "track 0.160 m (R = 0.080 m), mass 1.0 kg",
                   "maximum speeds 0.22 m/s and 2.84 rad/s", "`I = m (a² + b²)/12 = 1.0 (0.138² + 0.178²)/12 = 4.227e-3 kg m²`",
                   "`2.0e-3 + 2 · 0.0285 · 0.080² ≈ 2.4e-3 kg m²`"):
        assert quoted in text, quoted
    paper = ROBOT_PRESETS["paper"]
    assert (paper.R, paper.r, paper.m, paper.I) == (2.0, 1.0, 1.0, 1.0)


def _d20():
    scenario = nftsm.load_scenario("turtlebot3-sine")
    paper = nftsm.load_scenario("paper-sine")
    assert scenario.simulation.duration == 60.0 and scenario.simulation.control == "sampled"
    assert scenario.simulation.sample_time == 1e-3
    assert scenario.initial_error.pose == pytest.approx((0.03, -0.06, -0.1))
    assert scenario.initial_error.speed == pytest.approx((0.01, 0.2 / 3)) and printed("0.067", scenario.initial_error.speed[1])
    k, k_paper = scenario.kinematic, paper.kinematic
    assert (k.k1, k.k2, k.k3) == pytest.approx((k_paper.k1 / 3, k_paper.k2 / 0.3**2, k_paper.k3 / 0.3))
    assert scenario.controller.settings == paper.controller.settings and scenario.estimator == paper.estimator
    result = nftsm.simulate(scenario.with_overrides({"simulation.duration": 10.0}))
    assert np.allclose(result["x_r"], 0.1 * result.t) and np.allclose(result["y_r"], 0.3 * np.sin(result.t / 3))
    assert printed("0.141", np.abs(result["v_r"]).max()) and printed("0.333", np.abs(result["w_r"]).max())
    assert np.abs(result["v_r"]).max() < 0.22 and np.abs(result["w_r"]).max() < 2.84
    text = decision(20)
    for quoted in ("lengths × 0.3 and time × 3", "(`x_r = 0.1 t`, `y_r = 0.3 sin(t/3)`, 60 s)", "peak `v_r = 0.141 m/s`",
                   "peak `|ω_r| = 0.333 rad/s`", "pose (0.03 m, -0.06 m,\n-0.1 rad), speeds (0.01 m/s, 0.067 rad/s)",
                   "(k1/3, k2/0.3², k3/0.3)", "sampled at 1 kHz"):
        assert quoted in text, quoted


def _d21():
    source = (DOCS.parent / "tests" / "test_controller.py").read_text()
    for name in ("def test_own_loop_reproduces_sampled_simulate", "def test_run_sampled_is_the_sampled_simulation_at_its_samples",
                 "<= 1e-12", "np.array_equal(inputs"):
        assert name in source, name
    cases = next(node.value for node in ast.parse(source).body
                 if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "CASES")
    assert len(cases.keys) == 4 and "on four cases" in decision(21)  # the four cases the page counts


DECISION_CHECKS = {1: _d1, 2: _d2, 3: _d3, 4: _d4, 5: _d5, 6: _d6, 7: _d7, 8: _d8, 9: _d9, 10: _d10, 11: _d11, 12: _d12,
                   13: _d13, 14: _d14, 15: _d15, 16: _d16, 17: _d17, 18: _d18, 19: _d19, 20: _d20, 21: _d21}


def decision_numbers() -> list[int]:
    return [int(n) for n in re.findall(r'^### <a id="d(\d+)"></a>D\d+\. ', page("paper-decisions.md"), re.M)]


def test_every_decision_has_a_check():
    assert sorted(DECISION_CHECKS) == decision_numbers()


@pytest.mark.slow
@pytest.mark.parametrize("number", decision_numbers(), ids=lambda n: f"D{n}")
def test_decision_entry(number, request):
    check = DECISION_CHECKS[number]
    if "tables" in check.__code__.co_varnames[:check.__code__.co_argcount]:
        check(request.getfixturevalue("tables"))
    else:
        check()


# --- the embedded objects' sizes (docs/embedded.md) -------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("precision", ["double", "single"])
def test_embedded_object_sizes(precision):
    """The generated tables of docs/embedded.md are what the export writes now (python -m nftsm.cli.docgen docs --embedded)."""
    from nftsm.cli.docgen import SLOW_SECTIONS, section

    name = f"object sizes: {precision}"
    documented, fresh = section(page("embedded.md"), name), SLOW_SECTIONS["docs/embedded.md"][name]()
    stale = "run: python -m nftsm.cli.docgen docs --embedded (docs/embedded.md's object sizes are stale)"

    def cells(table):
        rows = [[cell.strip() for cell in line.strip("|").split("|")] for line in table.strip().splitlines()[2:]]
        return [(row[0], [int(cell.removesuffix(" B").replace(",", "")) for cell in row[1:]]) for row in rows]

    documented_rows, fresh_rows = cells(documented), cells(fresh)
    assert [target for target, _ in documented_rows] == [target for target, _ in fresh_rows], stale
    # numba optimises the IR for the exporting machine's CPU before retargeting it, so sizes move by
    # some percent between machines (docs/embedded.md); a change of the exported code moves them more
    for (target, sizes), (_, now) in zip(documented_rows, fresh_rows):
        assert sizes == pytest.approx(now, rel=0.2), f"{target}: {sizes} documented, {now} now; {stale}"


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["double", "single"])
def test_embedded_symbols(precision):
    """The generated tables of the symbols each exported object needs are what the export needs now
    (the symbol names do not depend on the exporting machine's CPU)."""
    from nftsm.cli.docgen import SLOW_SECTIONS, section

    name = f"symbols: {precision}"
    assert section(page("embedded.md"), name) == SLOW_SECTIONS["docs/embedded.md"][name](), \
        "run: python -m nftsm.cli.docgen docs --embedded (docs/embedded.md's symbol tables are stale)"


def test_elf_section_sizes_reads_an_object(tmp_path):
    from nftsm.cli.docgen import elf_section_sizes

    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    (tmp_path / "a.c").write_text("const double k[4] = {1, 2, 3, 4}; double f(double x) { return x * k[1]; }\n")
    subprocess.run(["cc", "-c", "-O2", str(tmp_path / "a.c"), "-o", str(tmp_path / "a.o")], check=True)
    sizes = elf_section_sizes(tmp_path / "a.o")
    assert sizes[".rodata"] >= 32 and 0 < sizes[".text"] < 256


@pytest.mark.slow
def test_embedded_controller_memory():
    from nftsm.embedded.compile import compile_controller

    scenario = nftsm.load_scenario("paper-sine", {"simulation.control": "sampled"})
    double, single = (compile_controller(scenario, precision=p).struct_bytes for p in ("double", "single"))
    assert (double, single) == (592, 296)
    assert "`NFTSM_CONTROLLER_SIZE` = 592 B for paper-sine" in page("embedded.md") and "296 B for paper-sine" in page("embedded.md")
    assert "#define NFTSM_CONTROLLER_SIZE 592u" in page("embedded.md")


@pytest.mark.slow
def test_quantised_speeds_table():
    """The three rows of claims.md "Quantised speeds", from the sensing study's cells."""
    from nftsm.studies.sensing import CONDITIONS, study_rows

    claims = page("claims.md")
    section = claims[claims.index("## Quantised speeds"):claims.index("## On one run: where NFTSM wins")]
    conditions = {name: CONDITIONS[name] for name in ("ideal", "encoders", "encoders+eso")}
    rows = {row["sensing"]: row for row in study_rows(("paper-sine",), ("nftsm",), conditions)}
    for label, name in (("ideal sensing", "ideal"), ("encoders, backward differences", "encoders"),
                        ("encoders, `eso` (bandwidth 20 rad/s)", "encoders+eso")):
        row = rows[name]
        quoted = f"| {label} | {row['rms_x_e']:.4g} | {row['chattering_tau1']:.4g} | {row['speed_estimate_rms_v']:.4g} |"
        assert quoted.replace("| 0.0 |", "| 0 |") in section, quoted
    ratio = rows["encoders"]["chattering_tau1"] / rows["ideal"]["chattering_tau1"]
    assert f"chattering by {ratio:.0f}" in section
    assert f"tracking error by {rows['encoders']['rms_x_e'] / rows['ideal']['rms_x_e']:.2g}" in section


# --- the league section of docs/claims.md (generated from docs/data/quick-league)


def test_the_claims_league_section_is_generated_from_the_committed_league_and_follows_from_it():
    from nftsm.cli.docgen import LEAGUE_DATA, league_claims, section
    from nftsm.studies.league.claims import claims_follow

    text = section(page("claims.md"), "league")
    assert text == league_claims(DOCS), "docs/claims.md's league section is stale: run python -m nftsm.cli.docgen docs"
    assert claims_follow(text, DOCS / LEAGUE_DATA) == []
    assert "ranks first" in text or "shares first place" in text or "is beaten" in text


def test_the_claims_paper_league_section_is_generated_from_its_committed_data_and_follows_from_it():
    from nftsm.cli.docgen import PAPER_LEAGUE_DATA, paper_league_claims, section
    from nftsm.studies.league.claims import claims_follow

    text = section(page("claims.md"), "paper-league")
    assert text == paper_league_claims(DOCS), "docs/claims.md's paper-league section is stale: run python -m nftsm.cli.docgen docs"
    if (DOCS / PAPER_LEAGUE_DATA).exists():
        assert "Produced by `nftsm league paper-league" in text
        assert claims_follow(text, DOCS / PAPER_LEAGUE_DATA) == []


def test_docgen_copies_a_league_to_the_data_folder_of_its_name_and_refuses_another(tmp_path):
    import json

    from nftsm.cli.docgen import claims_data_folder
    from nftsm.errors import LeagueError

    league = tmp_path / "out"
    league.mkdir()
    for name, data in (("quick-league", "data/quick-league"), ("paper-league", "data/paper-league")):
        (league / "provenance.json").write_text(json.dumps({"league": name}))
        assert claims_data_folder(league, tmp_path / "docs") == tmp_path / "docs" / data
    (league / "provenance.json").write_text(json.dumps({"league": "mine"}))
    with pytest.raises(LeagueError, match=r"made from the leagues quick-league, paper-league; this folder holds the league 'mine'"):
        claims_data_folder(league)
    with pytest.raises(LeagueError, match="this folder holds no league output"):
        claims_data_folder(tmp_path)
