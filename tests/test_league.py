"""The league: spec validation, held-out families, disjoint seeds, a tiny league run (same trials
for every entrant, whole-or-absent output, resume after an interruption), ranks from intervals,
and claims that must follow from the numbers."""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from nftsm.errors import LeagueError
from nftsm.scenario.schema import load_scenario
from nftsm.studies.league import claims, families, runner, seeds, spec, summary
from nftsm.studies.league.compute import StepCost
from nftsm.studies.league.statistics import shared_ranks

optuna = pytest.importorskip("optuna")
pytest.importorskip("pyarrow")

TINY = {
    "name": "tiny",
    "scenario": "paper-sine",
    "families": ["nominal", "mismatch"],
    "overrides": {"simulation.duration": 1.0},
    "tuning": {"trials": 3, "conditions": 2, "seed": 4, "constraints": ["max_abs_tau<=50"]},
    "judging": {"runs": 3, "seed": 4, "resamples": 200},
    "entrant": [
        {"name": "nftsm", "overrides": {"controller.kind": "nftsm"}, "params": ["k1", "alpha=0.2:5"]},
        {"name": "pi_smc", "overrides": {"controller.kind": "pi_smc"}, "params": ["c", "k"]},
    ],
}


COMMAND = "nftsm league tiny.toml --out tiny"


def _spec(**changes):
    data = json.loads(json.dumps(TINY))
    for dotted, value in changes.items():
        node = data
        *path, last = dotted.split("__")
        for part in path:
            node = node[part]
        node[last] = value
    return data


# ---------------------------------------------------------------------------- spec and families


@pytest.mark.parametrize(("changes", "pieces"), [
    ({"families": ["nominal", "weather"]}, ["families", "'weather'", "known families: nominal, disturbance"]),
    ({"families": ["nominal", "training"]}, ["families", "'training'", "tuning's own conditions"]),
    ({"families": ["nominal", "nominal"]}, ["families", "'nominal' is named twice"]),
    ({"tuning__trials": 0}, ["tuning.trials", "trials=0", ">= 1"]),
    ({"tuning__trials": True}, ["tuning.trials", "not a boolean", "trials=true"]),
    ({"tuning__objective": "speed"}, ["tuning.objective", "'speed'", "league_cost", "itae_pose"]),
    ({"tuning__constraints": ["max_abs_tau<2"]}, ["tuning.constraints", "'max_abs_tau<2'", "METRIC<=VALUE"]),
    ({"tuning__torque_rate_weight": -1.0}, ["tuning.torque_rate_weight", "torque_rate_weight=-1.0", ">= 0"]),
    ({"judging__runs": 1}, ["judging.runs", "runs=1", ">= 2"]),
    ({"judging__untuned_runs": 1}, ["judging.untuned_runs", "untuned_runs=1", ">= 2"]),
    ({"judging__confidence": 1.5}, ["judging.confidence", "confidence=1.5", "(0, 1)"]),
    ({"judging__per_family": {"fog": {"runs": 3}}}, ["judging.per_family", "'fog'", "known families"]),
    ({"judging__per_family": {"nominal": {"duration": 0.0}}}, ["judging.per_family.nominal.duration", "duration=0.0", "> 0"]),
    ({"judging__surprise": 1}, ["judging", "'surprise'", "allowed fields here: runs, seed"]),
    ({"entrant": []}, ["entrant", "at least one [[entrant]]"]),
    ({"entrant": [{"name": "a"}, {"name": "a"}]}, ["entrant", "'a' is used twice"]),
    ({"entrant": [{"name": "bad name"}]}, ["entrant.0.name", "name='bad name'", "letters, digits"]),
    ({"entrant": [{"name": "a", "gains": ["k1"]}]}, ["entrant.0", "'gains'", "allowed fields here: name, overrides, params"]),
])
def test_bad_spec_fields_are_refused_naming_field_value_and_allowed(changes, pieces):
    with pytest.raises(LeagueError) as caught:
        spec.parse_league(_spec(**changes))
    for piece in pieces:
        assert piece in str(caught.value), (piece, str(caught.value))


def test_entrants_are_checked_against_the_scenario():
    with pytest.raises(LeagueError, match=r"entrant\[0\] \('x'\)\.overrides .*controller\.kind.*'lqr_typo'"):
        spec.load_league(_spec(entrant=[{"name": "x", "overrides": {"controller.kind": "lqr_typo"}}]))
    with pytest.raises(LeagueError, match=r"entrant\[0\] \('x'\)\.params .*unknown parameter 'gainz'; allowed: k1"):
        spec.load_league(_spec(entrant=[{"name": "x", "params": ["gainz"]}]))
    with pytest.raises(LeagueError, match=r"kinematic\.k1 = 0 \(an end of its range\)"):
        spec.load_league(_spec(entrant=[{"name": "x", "params": ["k1=0:2:linear"]}]))
    with pytest.raises(LeagueError, match=r"neither a shipped league \(paper-league, quick-league\) nor a readable file"):
        spec.load_league("no-such-league")


def test_unknown_family_is_refused_listing_the_known_ones():
    with pytest.raises(LeagueError, match="unknown family 'rain'; known families: nominal, disturbance, mismatch, delay, "
                                          "actuator_limits, encoders, external_pose"):
        families.get_family("rain")


def test_families_draw_valid_scenarios_prefix_stably_and_mismatch_keeps_the_model():
    base = load_scenario("paper-sine")
    for family in families.FAMILIES.values():
        five = family.draw(base, np.random.default_rng(3), 5)
        two = family.draw(base, np.random.default_rng(3), 2)
        assert five[:2] == two, family.name
        assert five[0] != five[1], family.name
        for overrides in five:
            scenario = base.with_overrides(overrides)
            assert (scenario.simulation.control == "sampled") == (family.name in ("delay", "encoders", "external_pose"))
            assert scenario.sensor.sensed == family.sensed
    for overrides in families.FAMILIES["mismatch"].draw(base, np.random.default_rng(5), 20):
        scenario = base.with_overrides(overrides)
        ratio = scenario.robot.m / base.robot.m
        assert 0.7 <= ratio <= 1.3 and 0.7 <= scenario.robot.I / base.robot.I <= 1.3
        assert math.isclose(scenario.robot.m * scenario.mismatch.m, base.robot.m)  # the controller's model is unchanged
        assert math.isclose(scenario.robot.I * scenario.mismatch.I, base.robot.I)


def test_shipped_leagues_load_with_every_family_and_the_registry_laws():
    from nftsm.control.registry import get_law, law_names

    compared = {name for name in law_names() if get_law(name).compared_by_default}
    for name in ("quick-league", "paper-league"):
        league = spec.load_league(name)
        assert set(league.spec.families) == set(families.FAMILIES)
        assert {e.scenario.controller.kind for e in league.entrants} == compared
        assert all(e.tuned for e in league.entrants)
    assert spec.load_league("quick-league").spec.judging.runs == 20
    assert spec.load_league("paper-league").spec.judging.runs == 1000


# ---------------------------------------------------------------------------- seeds


@pytest.mark.parametrize(("tuning_seed", "judging_seed"), [(0, 0), (4, 4), (0, 1), (123, 7)])
def test_training_and_judging_seeds_are_disjoint(tuning_seed, judging_seed):
    league = spec.load_league(_spec(tuning__seed=tuning_seed, judging__seed=judging_seed,
                                    families=list(families.FAMILIES)))
    training, conditions = runner.training_conditions(league)
    judging = runner.judging_seeds(league)
    assert training == seeds.training_seed(tuning_seed)
    assert training not in judging.values()
    assert len(set(judging.values())) == len(judging)  # one stream per family
    # the same draws from the branches' own SeedSequences, independently of the module
    assert training == int(np.random.SeedSequence(tuning_seed, spawn_key=(0,)).generate_state(1, np.uint32)[0])
    for name, value in judging.items():
        code = families.FAMILIES[name].code
        assert value == int(np.random.SeedSequence(judging_seed, spawn_key=(1, code)).generate_state(1, np.uint32)[0])
    # and the held-out runs are not training conditions
    for name in league.spec.families:
        runs = runner.family_runs(league, name)
        assert not any(run == condition for run in runs for condition in conditions)


def test_a_judging_seed_equal_to_the_training_seed_is_refused():
    seeds.check_disjoint(5, [6, 7])
    with pytest.raises(LeagueError, match=r"a judging seed equals the training seed \(5\)"):
        seeds.check_disjoint(5, [6, 5])


# ---------------------------------------------------------------------------- ranks from intervals


def _synthetic_rows(rng):
    rows = []
    centres = {"a": 1.0, "b": 1.01, "c": 3.0, "d": 6.0}
    noise = {family: 0.1 * rng.standard_normal(30) for family in ("nominal", "delay")}
    for entrant, centre in centres.items():
        for family in ("nominal", "delay"):
            for run in range(30):
                cost = centre * (1.0 + noise[family][run]) + (0.01 * rng.standard_normal() if entrant == "b" else 0.0)
                diverged = entrant == "d" and run < 3
                row = {"entrant": entrant, "variant": "untuned", "family": family, "run": run, "diverged": float(diverged)}
                for metric in summary.SUMMARY_METRICS:
                    row[metric] = math.nan if diverged else cost
                rows.append(row)
    return rows, list(centres)


def test_summary_ranks_follow_from_the_intervals():
    rows, names = _synthetic_rows(np.random.default_rng(0))
    table = summary.summarize(rows, [(n, False) for n in names], ["nominal", "delay"], seed=1, resamples=200)
    groups = {}
    for row in table:
        groups.setdefault((row["variant"], row["family"], row["metric"], row["statistic"]), []).append(row)
    assert len(groups) == 2 * 2 * len(summary.SUMMARY_METRICS) * 3
    for cells in groups.values():
        points, lows, highs = (np.array([c[k] for c in cells]) for k in ("point", "low", "high"))
        assert [c["rank"] for c in cells] == shared_ranks(points, lows, highs).tolist()
        for c in cells:  # by hand: one plus the number of intervals wholly below
            assert c["rank"] == 1 + sum(o["high"] < c["low"] for o in cells)
        by_name = {c["entrant"]: c for c in cells}
        assert by_name["a"]["rank"] == by_name["b"]["rank"] == 1  # overlapping intervals share
        assert by_name["c"]["rank"] == 3 and by_name["d"]["rank"] == 4
        assert by_name["d"]["n_diverged"] == 3 and by_name["a"]["n_diverged"] == 0


def test_a_diverged_run_counts_as_the_familys_worst_finished_run():
    rows, names = _synthetic_rows(np.random.default_rng(1))
    worst = max(r["league_cost"] for r in rows if r["family"] == "nominal" and not r["diverged"])
    values, diverged = summary.cell_samples(rows, "d", "untuned", "nominal", "league_cost", False)
    assert diverged == 3 and np.isnan(values[:3]).all()
    table = summary.summarize(rows, [(n, False) for n in names], ["nominal"], seed=1, resamples=200, metrics=["league_cost"])
    p95 = next(r for r in table if r["entrant"] == "d" and r["statistic"] == "p95")
    finished = np.array([r["league_cost"] for r in rows if r["entrant"] == "d" and r["family"] == "nominal" and not r["diverged"]])
    assert p95["point"] == pytest.approx(np.percentile(np.concatenate([finished, [worst] * 3]), 95))


# ---------------------------------------------------------------------------- claims (synthetic folder)


def _summary_folder(tmp_path: Path, rows, names, name: str = "league") -> Path:
    folder = tmp_path / name
    folder.mkdir()
    table = summary.summarize(rows, [(n, False) for n in names], ["nominal", "delay"], seed=2, resamples=200)
    (folder / "summary.csv").write_text(runner.summary_csv(table))
    (folder / "provenance.json").write_text(json.dumps({"command": "nftsm league tiny.toml --out league"}))
    return folder


def test_claims_follow_from_the_ranks_and_fail_when_they_do_not(tmp_path):
    rows, names = _synthetic_rows(np.random.default_rng(0))
    folder = _summary_folder(tmp_path, rows, names)
    text = claims.claims_section(folder, entrant="b")
    assert "Produced by `nftsm league tiny.toml --out league`." in text
    assert "- `b` shares first place on `nominal` for `league_cost` (median) with `a`." in text
    assert claims.claims_follow(text, folder) == []
    about_c = claims.claims_section(folder, entrant="c")
    assert "- `c` is beaten on `delay` for `itae_pose` (median, rank 3): `a` [" in about_c and "lie wholly below its [" in about_c
    assert claims.claims_follow(about_c, folder) == []
    false_win = text.replace("- `b` shares first place on `nominal` for `league_cost` (median) with `a`.",
                             "- `b` ranks first alone on `nominal` for `league_cost` (median).")
    assert any("does not follow" in p for p in claims.claims_follow(false_win, folder))
    false_loss = about_c.replace("(median, rank 3)", "(median, rank 2)", 1)
    assert any("its rank is 3, not 2" in p for p in claims.claims_follow(false_loss, folder))
    unknown = text + "\n- `b` is the best controller ever.\n"
    assert any("none of the statement forms" in p for p in claims.claims_follow(unknown, folder))
    other_command = text.replace("--out league", "--out elsewhere")
    assert any("is not the one that produced" in p for p in claims.claims_follow(other_command, folder))
    # a change in the numbers: the section written before no longer follows
    rows_after = [dict(r, league_cost=r["league_cost"] * (0.5 if r["entrant"] == "b" else 1.0)) for r in rows]
    changed = _summary_folder(tmp_path, rows_after, names, name="after")
    assert claims.claims_follow(text, changed)


# ---------------------------------------------------------------------------- a tiny league


@pytest.fixture(scope="module")
def tiny_league(tmp_path_factory):
    """The tiny league run once, uninterrupted, with a constant compute cost (the only input that is not reproducible)."""
    out = tmp_path_factory.mktemp("league") / "tiny"
    calls = []
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(runner, "step_cost", lambda scenario: StepCost(12.5, 12.5))
        original = __import__("nftsm.studies.tune", fromlist=["tune_gains"]).tune_gains

        def counting(*args, **kwargs):
            result = original(*args, **kwargs)
            calls.append((kwargs["trials"], len(result.trials), kwargs["conditions"], kwargs["seed"]))
            return result

        patch.setattr("nftsm.studies.tune.tune_gains", counting)
        outcome = runner.run_league(TINY, out, progress=False, command=COMMAND)
    return out, outcome, calls


@pytest.mark.slow
def test_tiny_league_writes_every_output_and_every_entrant_gets_the_same_trials(tiny_league):
    import pyarrow.parquet as pq

    out, outcome, calls = tiny_league
    names = {p.name for p in out.iterdir()}
    assert names == {"league.parquet", "summary.csv", "table.md", "report.html", "spec.toml", "tuning.json",
                     "provenance.json", "manifest.json"}
    assert not runner.partial_folder(out).exists()
    assert len(calls) == 2 and {c[0] for c in calls} == {3} and {c[1] for c in calls} == {3}
    assert calls[0][2] == calls[1][2] and calls[0][3] == calls[1][3]  # the same training conditions and seed
    tuning = json.loads((out / "tuning.json").read_text())
    assert [e["trials"] for e in tuning["entrants"]] == [3, 3]
    assert tuning["training_seed"] not in tuning["judging_seeds"].values()
    table = pq.read_table(out / "league.parquet").to_pylist()
    assert len(table) == 2 * 2 * 2 * 3  # entrants x variants x families x runs
    assert {r["seed"] for r in table} == set(tuning["judging_seeds"].values())
    assert all(not r["diverged"] for r in table)
    for row in table:  # the metrics are those of the run's scenario
        assert row["league_cost"] == pytest.approx(row["itae_pose"] + 0.05 * (row["chattering_tau1"] + row["chattering_tau2"]))
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 2 and "http" not in html.replace("http-equiv", "")
    with open(out / "summary.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 * 2 * len(summary.SUMMARY_METRICS) * 3 * 2
    groups = {}
    for row in rows:
        groups.setdefault((row["variant"], row["family"], row["metric"], row["statistic"]), []).append(row)
    for cells in groups.values():  # the written ranks follow from the written intervals
        points, lows, highs = (np.array([float(c[k]) for c in cells]) for k in ("point", "low", "high"))
        assert [int(c["rank"]) for c in cells] == shared_ranks(points, lows, highs).tolist()
    table_md = (out / "table.md").read_text()
    for family in ("nominal", "mismatch"):  # each table lists its entrants in the order of their ranks
        block = table_md.split(f"## `{family}`, tuned")[1].split("##")[0]
        ranks = [int(line.split("|")[1]) for line in block.splitlines() if line.startswith("| ") and line[2].isdigit()]
        assert len(ranks) == 2 and ranks == sorted(ranks)
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["wall_time_s"] > 0 and provenance["machine"]["cpus"] >= 1 and provenance["versions"]["numpy"]
    text = claims.claims_section(out)
    assert claims.claims_follow(text, out) == []


@pytest.mark.slow
def test_an_interrupted_league_resumes_to_the_identical_outputs_without_redoing_parts(tiny_league, tmp_path, monkeypatch):
    reference, _, _ = tiny_league
    out = tmp_path / "tiny"
    monkeypatch.setattr(runner, "step_cost", lambda scenario: StepCost(12.5, 12.5))
    judged = []
    original_judge, original_tune = runner.judge_part, runner.tune_part

    def interrupted(*args, **kwargs):
        if judged:
            raise KeyboardInterrupt
        judged.append(args[2])
        return original_judge(*args, **kwargs)

    monkeypatch.setattr(runner, "judge_part", interrupted)
    with pytest.raises(KeyboardInterrupt):
        runner.run_league(TINY, out, progress=False, command=COMMAND)
    assert not out.exists()  # whole or absent
    parts = sorted(p.name for p in runner.partial_folder(out).iterdir())
    assert parts == [".nftsm.lock", "judge-000-nominal.json", "league.json", "tune-000.json", "tune-001.json"] or \
        parts == ["judge-000-nominal.json", "league.json", "tune-000.json", "tune-001.json"]
    counts = {"tune": 0, "judge": 0}

    def count(kind, function):
        def wrapped(*args, **kwargs):
            counts[kind] += 1
            return function(*args, **kwargs)
        return wrapped

    monkeypatch.setattr(runner, "judge_part", count("judge", original_judge))
    monkeypatch.setattr(runner, "tune_part", count("tune", original_tune))
    outcome = runner.run_league(TINY, out, progress=False, command=COMMAND)
    assert counts == {"tune": 0, "judge": 3} and (outcome.parts_done, outcome.parts_reused) == (3, 3)
    for name in ("summary.csv", "table.md", "tuning.json", "spec.toml"):
        assert (out / name).read_text() == (reference / name).read_text(), name
    assert (out / "league.parquet").read_bytes() == (reference / "league.parquet").read_bytes()


@pytest.mark.slow
def test_recompute_computes_only_the_named_part_and_keeps_every_other_from_the_finished_output(tiny_league, tmp_path,
                                                                                               monkeypatch):
    reference, _, _ = tiny_league
    out = tmp_path / "tiny"
    shutil.copytree(reference, out)
    monkeypatch.setattr(runner, "step_cost", lambda scenario: StepCost(12.5, 12.5))
    judged, tuned = [], []
    original_judge = runner.judge_part

    def judging(*args, **kwargs):
        judged.append((args[1].name, args[2]))
        if len(judged) > 1:
            raise KeyboardInterrupt
        return original_judge(*args, **kwargs)

    monkeypatch.setattr(runner, "judge_part", judging)
    monkeypatch.setattr(runner, "tune_part", lambda *args, **kwargs: tuned.append(args) or {})
    parts = ["pi_smc/mismatch", "nftsm/nominal"]
    with pytest.raises(KeyboardInterrupt):  # interrupted after the first of the two parts
        runner.run_league(TINY, out, progress=False, command=COMMAND, recompute=parts)
    assert (out / "table.md").read_text() == (reference / "table.md").read_text()  # the finished output stays until the end
    judged.clear()
    monkeypatch.setattr(runner, "judge_part", lambda *args, **kwargs: judged.append((args[1].name, args[2])) or
                        original_judge(*args, **kwargs))
    outcome = runner.run_league(TINY, out, progress=False, command=COMMAND, recompute=parts)
    assert judged == [("pi_smc", "mismatch")] and tuned == []  # the interrupted recompute resumed, nothing redone
    assert (outcome.parts_done, outcome.parts_reused) == (1, 5)
    for name in ("summary.csv", "table.md", "tuning.json", "spec.toml"):  # the same code: the same league
        assert (out / name).read_text() == (reference / name).read_text(), name
    assert (out / "league.parquet").read_bytes() == (reference / "league.parquet").read_bytes()
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["recomputed"] == ["nftsm/nominal", "pi_smc/mismatch"]
    assert provenance["kept_from"] == json.loads((reference / "provenance.json").read_text())
    assert not runner.partial_folder(out).exists()
    sentence = claims.provenance_sentence(out)
    assert sentence.startswith("It recomputed 2 judging parts (`nftsm/nominal`, `pi_smc/mismatch`) on `")
    assert "(1 of them in an earlier invocation, interrupted), and kept the other 4 parts from the league output it replaced." in sentence
    assert sentence.endswith(" " + claims.provenance_sentence(reference).replace("It ran", "That league ran"))


def test_recompute_refuses_a_part_the_spec_lacks_and_an_output_without_its_league(tmp_path):
    with pytest.raises(LeagueError, match=r"'pid/nominal'.*ENTRANT one of \['nftsm', 'pi_smc'\] and FAMILY one of \['nominal', 'mismatch'\]"):
        runner.run_league(TINY, tmp_path / "tiny", progress=False, recompute=["pid/nominal"])
    with pytest.raises(LeagueError, match="needs the finished league in .*no readable provenance.json and spec.toml"):
        runner.run_league(TINY, tmp_path / "tiny", progress=False, recompute=["nftsm/nominal"])
    other = tmp_path / "other"
    other.mkdir()
    (other / "provenance.json").write_text(json.dumps({"league": "big"}))
    (other / "spec.toml").write_text('name = "big"\n')
    with pytest.raises(LeagueError, match="league of another spec \\(league 'big'; its spec.toml is not the text of <dict>"):
        runner.run_league(TINY, other, progress=False, recompute=["nftsm/nominal"])


@pytest.mark.slow
def test_a_failure_while_writing_leaves_no_output_folder_and_keeps_the_parts(tmp_path, monkeypatch):
    from nftsm.studies.league import report

    out = tmp_path / "tiny"
    monkeypatch.setattr(runner, "step_cost", lambda scenario: StepCost(1.0, 1.0))
    monkeypatch.setattr(report, "report_html", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("disk on fire")))
    small = _spec(families=["nominal"], tuning__trials=1, entrant=TINY["entrant"][:1])
    with pytest.raises(RuntimeError, match="disk on fire"):
        runner.run_league(small, out, progress=False)
    assert not out.exists() and not any(p.name.startswith(".tiny.") and p.name.endswith(".tmp") for p in tmp_path.iterdir())
    assert (runner.partial_folder(out) / "judge-000-nominal.json").is_file()


def test_parts_of_another_league_are_not_resumed(tmp_path):
    out = tmp_path / "tiny"
    partial = runner.partial_folder(out)
    partial.mkdir()
    (partial / "league.json").write_text(json.dumps({"format": 1, "spec_hash": "0" * 64, "league": "other"}))
    with pytest.raises(LeagueError, match=r"holds the parts of another league spec \(league 'other'\); run with --no-resume"):
        runner.run_league(TINY, out, progress=False)
    assert (partial / "league.json").is_file()


def test_cli_refuses_an_unknown_league_with_the_shipped_ones():
    from nftsm.cli.main import main

    result = CliRunner().invoke(main, ["league", "no-such-league", "--out", "x"])
    assert result.exit_code == 2 and "shipped league (paper-league, quick-league)" in result.output


def test_an_entrant_may_use_a_law_registered_from_outside_the_package(monkeypatch):
    import sys

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "examples"))
    sys.modules.pop("custom_law", None)
    __import__("custom_law")  # registers power_rate, as `nftsm --law custom_law:power_rate` does
    league = spec.load_league(_spec(entrant=[
        {"name": "power_rate", "overrides": {"controller.kind": "power_rate"}, "params": ["k", "controller.power_rate.c=0.1:5"]},
        TINY["entrant"][0],
    ]))
    assert league.entrants[0].scenario.controller.kind == "power_rate"
    from nftsm.studies.tune import search_params

    keys = [p.key for p in search_params(league.entrants[0].scenario, league.entrants[0].spec.param_names, league.entrants[0].spec.ranges)]
    assert keys == ["controller.power_rate.k", "controller.power_rate.c"]


def test_own_gains_run_the_first_untuned_runs_of_a_family_unless_the_entrant_tunes_nothing():
    league = spec.load_league(_spec(judging__runs=5, judging__untuned_runs=2, entrant=[
        TINY["entrant"][0], {"name": "fixed", "overrides": {"controller.kind": "pid"}}]))
    calls = []

    def fake(scenarios):
        calls.append(len(scenarios))
        return [{"itae_pose": 1.0, "chattering_tau1": 0.0, "chattering_tau2": 0.0, "diverged": False} for _ in scenarios]

    tuned_rows = runner.judge_part(league, league.entrants[0], "mismatch", {}, simulate=fake)
    fixed_rows = runner.judge_part(league, league.entrants[1], "mismatch", {}, simulate=fake)
    assert calls == [7, 5]
    by_variant = {v: [r for r in tuned_rows if r["variant"] == v] for v in ("tuned", "untuned")}
    assert [r["run"] for r in by_variant["tuned"]] == [0, 1, 2, 3, 4]
    assert [r["run"] for r in by_variant["untuned"]] == [0, 1]
    # the same conditions as the tuned gains' first runs: paired, not new draws
    assert [r["overrides"] for r in by_variant["untuned"]] == [r["overrides"] for r in by_variant["tuned"][:2]]
    assert [(r["variant"], r["run"]) for r in fixed_rows] == [("untuned", run) for run in range(5)]
    assert league.spec.judging.untuned_runs_of("mismatch") == 2
    assert spec.load_league(_spec(judging__runs=3, judging__untuned_runs=10)).spec.judging.untuned_runs_of("nominal") == 3


def test_dask_is_given_the_parts_of_entrants_that_plan_in_python_first_the_rest_in_order():
    league = spec.load_league("paper-league")
    jobs = [(entrant, family, f"{entrant.index}-{family}") for entrant in league.entrants for family in league.spec.families]
    ordered = runner.submission_order(jobs)
    families = list(league.spec.families)
    assert [(e.name, f) for e, f, _ in ordered[:len(families)]] == [("nmpc+pid", f) for f in families]
    rest = [job for job in jobs if job[0].name != "nmpc+pid"]
    assert ordered[len(families):] == rest and sorted(p for *_, p in ordered) == sorted(p for *_, p in jobs)


@pytest.mark.slow
def test_judging_on_dask_workers_gives_the_same_summary(tiny_league, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    reference, _, _ = tiny_league
    monkeypatch.setattr(runner, "step_cost", lambda scenario: StepCost(12.5, 12.5))
    runner.run_league(TINY, tmp_path / "tiny", progress=False, workers=2, command=COMMAND)
    for name in ("summary.csv", "table.md"):
        assert (tmp_path / "tiny" / name).read_text() == (reference / name).read_text(), name


@pytest.mark.slow
def test_judging_on_an_existing_dask_scheduler_gives_the_same_summary(tiny_league, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    reference, _, _ = tiny_league
    monkeypatch.setattr(runner, "step_cost", lambda scenario: StepCost(12.5, 12.5))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"}) as cluster:
        runner.run_league(TINY, tmp_path / "tiny", progress=False, scheduler=cluster.scheduler_address, command=COMMAND)
    for name in ("summary.csv", "table.md"):
        assert (tmp_path / "tiny" / name).read_text() == (reference / name).read_text(), name


def test_workers_and_a_scheduler_together_or_bad_are_refused_before_any_run(tmp_path):
    pytest.importorskip("distributed")
    with pytest.raises(LeagueError, match=r"choose one of --workers \(a local Dask cluster\) and --scheduler"):
        runner.run_league(TINY, tmp_path / "x", workers=2, scheduler="tcp://127.0.0.1:1", progress=False)
    with pytest.raises(LeagueError, match=r"workers must be an integer >= 1 .* got workers=0"):
        runner.run_league(TINY, tmp_path / "x", workers=0, progress=False)
    with pytest.raises(LeagueError, match=r"scheduler must be a Dask scheduler address .* got scheduler=''"):
        runner.run_league(TINY, tmp_path / "x", scheduler="", progress=False)
    assert not (tmp_path / "x").exists() and not runner.partial_folder(tmp_path / "x").exists()


@pytest.mark.slow
def test_cli_runs_a_league_file_and_refuses_to_overwrite_without_the_flag(tmp_path, monkeypatch):
    import tomli_w

    from nftsm.cli.main import main

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(runner, "step_cost", lambda scenario: StepCost(1.0, 1.0))
    small = _spec(families=["nominal"], tuning__trials=2, entrant=[TINY["entrant"][0], {"name": "pid", "overrides": {"controller.kind": "pid"}}])
    Path("tiny.toml").write_text(tomli_w.dumps(small))
    cli = CliRunner()
    first = cli.invoke(main, ["league", "tiny.toml", "--out", "out", "--quiet"])
    assert first.exit_code == 0, first.output
    assert "wrote out (4 parts computed, 0 kept" in first.output
    assert "| `pid` (own gains) |" in Path("out/table.md").read_text()  # no params: its own gains only
    again = cli.invoke(main, ["league", "tiny.toml", "--out", "out", "--quiet"])
    assert again.exit_code == 2 and "already holds an nftsm league output; pass --overwrite" in again.output
    replaced = cli.invoke(main, ["league", "tiny.toml", "--out", "out", "--quiet", "--overwrite"])
    assert replaced.exit_code == 0, replaced.output


@pytest.mark.slow
def test_the_claims_page_data_of_a_tiny_league_regenerates_its_section(tiny_league, tmp_path):
    """The docs' path (``docgen --league``): the small copy of a league gives the same claims as the
    whole folder, they follow from it, and a changed interval makes a statement fail."""
    out, _, _ = tiny_league
    data = claims.write_claims_data(out, tmp_path / "data")
    assert sorted(p.name for p in data.iterdir()) == ["provenance.json", "summary.csv"]
    section = claims.claims_section(data, entrant="nftsm")
    assert section == claims.claims_section(out, entrant="nftsm")
    assert claims.claims_follow(section, data) == []
    assert "ran on" in claims.provenance_sentence(data)
    lines = (data / "summary.csv").read_text().splitlines()
    header = lines[0].split(",")
    first = lines[1].split(",")
    first[header.index("low")] = first[header.index("high")] = "1e9"  # an interval no statement can survive
    (data / "summary.csv").write_text("\n".join([lines[0], ",".join(first), *lines[2:]]) + "\n")
    assert claims.claims_follow(section, data)
