"""Robust gain tuning: parameters, ranges, constraints, conditions, and a tiny tuning run."""

import json
import math

import pytest
from click.testing import CliRunner

from nftsm.scenario.schema import load_scenario
from nftsm.studies.tune import Constraint, TuneError, default_conditions, parse_constraint, search_params

optuna = pytest.importorskip("optuna")

from nftsm.cli.main import main  # noqa: E402
from nftsm.studies.tune import tune_gains  # noqa: E402

SHORT = ["simulation.duration=2"]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("max_abs_tau<=2", Constraint("max_abs_tau", "<=", 2.0)),
        (" settle_e1 >= 0.5 ", Constraint("settle_e1", ">=", 0.5)),
        ("itae<=1e-1", Constraint("itae_pose", "<=", 0.1)),
    ],
)
def test_constraints_parse(text, expected):
    assert parse_constraint(text) == expected


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("max_abs_tau<2", r"METRIC<=VALUE or METRIC>=VALUE .*strict < and > are not supported.*got 'max_abs_tau<2'"),
        ("max_abs_tau==2", r"must look like METRIC<=VALUE"),
        ("max_abs_tau<=two", r"the bound must be a number; got 'two'"),
        ("max_abs_tau<=inf", r"the bound must be finite"),
        ("<=2", r"must look like METRIC<=VALUE"),
    ],
)
def test_bad_constraints_are_explained(text, message):
    with pytest.raises(TuneError, match=message):
        parse_constraint(text)


def test_constraint_compares_the_worst_condition():
    c = parse_constraint("max_abs_tau<=2")
    assert c.worst([1.0, 2.5, 0.3]) == 2.5 and c.violation([1.0, 2.5]) == pytest.approx(0.5)
    assert parse_constraint("effort>=1").violation([3.0, 1.5]) == pytest.approx(-0.5)
    assert c.violation([1.0, math.nan]) > 0


def test_parameter_names_map_to_fields_with_default_log_ranges():
    base = load_scenario("paper-sine")
    space = search_params(base, ["k1", "k2", "alpha", "estimator.gain"], ["k2=0.5:4:linear"])
    assert [(p.key, p.value) for p in space] == [("kinematic.k1", 1.0), ("kinematic.k2", 2.0), ("controller.nftsm.alpha", 1.0), ("estimator.gain", 1.0)]
    assert (space[0].low, space[0].high, space[0].log) == (pytest.approx(0.1), pytest.approx(10.0), True)
    assert (space[1].low, space[1].high, space[1].log) == (0.5, 4.0, False)


@pytest.mark.parametrize(
    ("names", "ranges", "message"),
    [
        (["k4"], [], r"unknown parameter 'k4'; allowed: k1, k2, k3, alpha, beta"),
        (["p"], [], r"the exponents p, q, g, h are odd integers and are not tuned"),
        (["estimator.nodes"], [], r"estimator.nodes = 5 is not a real-valued gain"),
        (["robot.mass"], [], r"robot.mass is not a scenario field"),
        (["k1", "kinematic.k1"], [], r"named twice"),
        (["k1"], ["k1=2:1"], r"bad range: need finite LOW < HIGH; got low=2, high=1"),
        (["k1"], ["k1=0:1:log"], r"a log scale needs LOW > 0"),
        (["k1"], ["k1=-1:1:linear"], r"kinematic.k1 = -1 \(an end of its range\) is not allowed"),
        (["k1"], ["k2=1:2"], r"--range names 'k2', which is not in --params"),
        (["k1"], ["k1:1:2"], r"--range must look like NAME=LOW:HIGH"),
        ([], [], r"--params names no parameter"),
    ],
)
def test_bad_parameters_and_ranges_are_explained(names, ranges, message):
    with pytest.raises(TuneError, match=message):
        search_params(load_scenario("paper-sine"), names, ranges)


def test_conditions_are_nominal_first_then_seeded_variations():
    base = load_scenario("paper-sine")
    a = default_conditions(base, 8, seed=1)
    assert a == default_conditions(base, 8, seed=1) and a != default_conditions(base, 8, seed=2)
    assert len(a) == 8 and a[0] == {}
    for condition in a[1:]:
        assert 0.8 <= condition["mismatch.m"] < 1.2 and 0.8 <= condition["mismatch.I"] < 1.2
        assert all(abs(v - b) <= 0.1 for v, b in zip(condition["initial_error.pose"], base.initial_error.pose))
    assert default_conditions(base, 1) == [{}]


@pytest.fixture(scope="module")
def tiny():
    return tune_gains("paper-sine", ["k1", "k2", "k3"], objective="itae", constraints=["max_abs_tau<=2"],
                      trials=10, conditions=3, seed=0, overrides=SHORT)


def test_tuning_is_at_least_as_good_as_the_paper_and_respects_the_constraint(tiny):
    assert tiny.trials[0]["number"] == 0
    assert [tiny.trials[0][k] for k in ("kinematic.k1", "kinematic.k2", "kinematic.k3")] == [1.0, 2.0, 2.0]
    assert tiny.baseline.feasible
    assert tiny.best is not None and tiny.best.feasible
    assert tiny.best.objective <= tiny.baseline.objective
    assert tiny.best.constraint_values["max_abs_tau<=2"] <= 2.0
    assert max(row["max_abs_tau"] for row in tiny.best.rows) <= 2.0
    assert len({tuple(t[k] for k in ("kinematic.k1", "kinematic.k2", "kinematic.k3")) for t in tiny.trials}) == 10
    feasible = [t for t in tiny.trials if t["feasible"]]
    assert tiny.best.objective == min(t["objective"] for t in feasible)
    assert any(not t["feasible"] for t in tiny.trials), "the constraint never bound: make the test harder"
    report = tiny.report()
    assert "| `kinematic.k1` | 1 |" in report and "worst max_abs_tau<=2" in report


def test_tuning_is_deterministic(tiny):
    again = tune_gains("paper-sine", ["k1", "k2", "k3"], objective="itae", constraints=["max_abs_tau<=2"],
                       trials=10, conditions=3, seed=0, overrides=SHORT)
    assert again.best.gains == tiny.best.gains and again.best.objective == tiny.best.objective


def test_impossible_constraint_reports_no_feasible_trial():
    result = tune_gains("paper-sine", ["k1"], constraints=["max_abs_tau<=0.01"], trials=3, conditions=2, overrides=SHORT)
    assert result.best is None and not result.baseline.feasible
    assert "No trial satisfied the constraints" in result.report()


def test_tune_command_writes_its_results(tmp_path):
    out = tmp_path / "tune"
    result = CliRunner().invoke(main, ["tune", "paper-sine", "--params", "k1,alpha", "--trials", "4", "--conditions", "2",
                                       "--constraint", "max_abs_tau<=2", "--set", "simulation.duration=2", "--range", "alpha=0.5:2",
                                       "--out", str(out), "--quiet"])
    assert result.exit_code == 0, result.output
    assert "| `controller.nftsm.alpha` | 1 |" in result.output
    data = json.loads((out / "tune.json").read_text())
    assert data["objective"] == "itae_pose" and len(data["trials"]) == 4
    best = load_scenario(out / "best.toml")
    assert best.kinematic.k1 == data["best"]["gains"]["kinematic.k1"]
    assert 0.5 <= best.controller.settings.alpha <= 2.0


def test_tune_command_rejects_bad_input_with_status_2():
    for args, text in [(["--constraint", "tau<<2"], "METRIC<=VALUE"), (["--objective", "itea"], "unknown metric 'itea'"), (["--params", "k9"], "unknown parameter 'k9'")]:
        result = CliRunner().invoke(main, ["tune", "paper-sine", "--trials", "1", "--conditions", "1", "--set", "simulation.duration=0.1", *args])
        assert result.exit_code == 2, result.output
        assert text in result.output
