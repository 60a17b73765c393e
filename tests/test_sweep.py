"""Sweeps: the sweep-file schema, run expansion and seeds, execution, resume and the summary."""

import functools
import importlib.util
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from nftsm.cli.main import main  # noqa: E402
from nftsm.studies.sweep import (  # noqa: E402
    SweepError,
    SweepInterrupted,
    build_plan,
    list_sweeps,
    load_sweep,
    plan_chunks,
    read_runs,
    run_chunk,
    run_sweep,
)

needs_dask = pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="dask[distributed] is not installed")

SHORT = {"simulation.duration": 1.0}

MC = {
    "name": "test-mc",
    "base": "paper-sine",
    "seed": 3,
    "base_overrides": {**SHORT, "disturbance.kind": "paper"},
    "monte_carlo": {
        "n": 24,
        "params": {
            "robot.m": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True},
            "initial_error.pose": [{"dist": "normal", "mean": 0.1, "std": 0.05}, 0.0, {"dist": "uniform", "low": -0.2, "high": 0.2}],
            "controller.kind": {"dist": "choice", "values": ["nftsm", "pi_smc"]},
            "estimator.seed": {"dist": "integers", "low": 0, "high": 1000},
        },
    },
}

MC_TOML = """
name = "test-mc"
base = "paper-sine"
seed = 3

[base_overrides]
"simulation.duration" = 1.0
"disturbance.kind" = "paper"

[monte_carlo]
n = 24

[monte_carlo.params]
"robot.m" = { dist = "uniform", low = 0.8, high = 1.2, relative = true }
"initial_error.pose" = [{ dist = "normal", mean = 0.1, std = 0.05 }, 0.0, { dist = "uniform", low = -0.2, high = 0.2 }]
"controller.kind" = { dist = "choice", values = ["nftsm", "pi_smc"] }
"estimator.seed" = { dist = "integers", low = 0, high = 1000 }
"""


def _sweep(**sections):
    return {"name": "t", "base": "paper-sine", "base_overrides": dict(SHORT), **sections}


def _columns(table):
    return {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}


def assert_same_table(a, b):
    assert a.column_names == b.column_names
    assert a.num_rows == b.num_rows
    for name in a.column_names:
        x = a.column(name).to_numpy(zero_copy_only=False)
        y = b.column(name).to_numpy(zero_copy_only=False)
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), name
        else:
            assert (x == y).all(), name


@pytest.fixture(scope="module")
def mc_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweepfile") / "mc.toml"
    path.write_text(MC_TOML)
    return path


@pytest.fixture(scope="module")
def clean_mc(tmp_path_factory, mc_file):
    """The reference: the MC sweep run in-process in one go."""
    out = tmp_path_factory.mktemp("clean") / "mc"
    outcome = run_sweep(mc_file, out, chunk_size=7, progress=False)
    return outcome, read_runs(out)


# ---------------------------------------------------------------------------- schema


BAD_SWEEPS = [
    ({**_sweep(grid={"kinematic.k1": [1.0]}), "colour": "red"}, r"unknown field 'colour'; allowed fields here: name, description, base"),
    (_sweep(monte_carlo={"n": 3, "params": {"robot.m": {"dist": "uniform", "low": 1, "high": 2}}, "runs": 3}), r"monte_carlo: unknown field 'runs'; allowed fields here: n, params"),
    (_sweep(grid={"kinematic.k1": []}), r'"kinematic.k1": empty axis \(no values\); got \[\]'),
    (_sweep(grid={}), r"empty axes: \[grid\] names no field"),
    (_sweep(random={"n": 4, "params": {}}), r"empty axes: params names no field"),
    (_sweep(monte_carlo={"n": 4, "params": {"controller.kind": {"dist": "choice", "values": []}}}), r"empty axis: choice needs at least one value"),
    (_sweep(random={"n": 4, "params": {"kinematic.k1": {"low": 2.0, "high": 1.0}}}), r'"kinematic.k1": bad range: low must be < high; got low=2.0, high=1.0'),
    (_sweep(latin_hypercube={"n": 4, "params": {"kinematic.k1": {"low": 0.0, "high": 1.0, "scale": "log"}}}), r"scale='log' needs low > 0; got low=0.0"),
    (_sweep(monte_carlo={"n": 4, "params": {"robot.m": {"dist": "uniform", "low": 1.2, "high": 0.8}}}), r'"robot.m": uniform: bad range: low must be < high; got low=1.2, high=0.8'),
    (_sweep(monte_carlo={"n": 4, "params": {"robot.m": {"dist": "gamma", "shape": 2}}}), r"unknown distribution dist='gamma'; allowed: uniform\(low, high\), loguniform\(low, high\), normal\(mean, std\), choice\(values\), integers\(low, high\)"),
    (_sweep(monte_carlo={"n": 4, "params": {"robot.m": {"low": 0.8, "high": 1.2}}}), r"missing 'dist'; allowed distributions: uniform"),
    (_sweep(monte_carlo={"n": 4, "params": {"robot.m": {"dist": "normal", "mean": 1.0, "std": 0.0}}}), r"std must be > 0; got std=0.0"),
    (_sweep(monte_carlo={"n": 4, "params": {"robot.m": {"dist": "normal", "mean": 1.0, "sigma": 0.1}}}), r"unknown field 'sigma'; allowed fields here: dist, mean, std, relative"),
    (_sweep(monte_carlo={"n": 4, "params": {"robot.m": 1.1}}), r"needs a distribution table .* got 1.1"),
    (_sweep(monte_carlo={"n": 0, "params": {"robot.m": {"dist": "uniform", "low": 0.8, "high": 1.2}}}), r"n must be an integer from 1 to .*; got n=0"),
    (_sweep(grid={"kinematic.k1": [1.0, 1.0]}), r"repeated value 1.0"),
    (_sweep(grid={"kinematic.k1": [1.0, "x"]}), r"mixes kinds of value"),
    (_sweep(), r"a sweep needs \[grid\], \[random\], \[latin_hypercube\] or \[monte_carlo\]; got none"),
    (_sweep(random={"n": 2, "params": {"kinematic.k1": {"low": 1, "high": 2}}}, monte_carlo={"n": 2, "params": {"robot.m": {"dist": "uniform", "low": 1, "high": 2}}}), r"at most one of .*got random, monte_carlo"),
    (_sweep(grid={"robot.m": [1.0, 2.0]}, monte_carlo={"n": 2, "params": {"robot.m": {"dist": "uniform", "low": 1, "high": 2}}}), r"'robot.m' is varied twice, in \[grid\] and \[monte_carlo\]"),
    ({"name": "t", "grid": {"kinematic.k1": [1.0]}}, r"base: required field is missing"),
]


@pytest.mark.parametrize(("data", "message"), BAD_SWEEPS)
def test_bad_sweep_file_is_rejected_naming_the_field(data, message):
    with pytest.raises(SweepError, match="(?s)" + message):
        load_sweep(data)


BAD_AXES = [
    (_sweep(grid={"kinematic.k9": [1.0]}), r'\[grid\] "kinematic.k9": not a scenario field; fields of kinematic: backstepping, k1, k2, k3, kind'),
    (_sweep(grid={"robot": [1.0]}), r"robot is a table; name one of its fields"),
    (_sweep(grid={"kinematic.k1": [1.0, -1.0]}), r'\[grid\] "kinematic.k1" = -1.0 is not allowed: .*kinematic.k1: must be a finite number > 0'),
    (_sweep(grid={"controller.kind": ["nftsm", "lqr"]}), r"controller.kind.*'lqr'"),
    (_sweep(grid={"initial_error.pose": [[0.1, 0.2]]}), r"the field is a vector of 3; each value must be a list of 3 numbers; got \[0.1, 0.2\]"),
    (_sweep(monte_carlo={"n": 2, "params": {"initial_error.pose": [{"dist": "uniform", "low": 0, "high": 1}]}}), r"the field has 3 components; got 1 component specs"),
    (_sweep(monte_carlo={"n": 2, "params": {"robot.m": [{"dist": "uniform", "low": 0.5, "high": 1}, 1.0]}}), r"per-component specs need a vector field"),
    (_sweep(monte_carlo={"n": 2, "params": {"robot.weight": {"dist": "uniform", "low": 0.5, "high": 1}}}), r'\[monte_carlo\] "robot.weight": not a scenario field; fields of robot: I, R, constraint_force, m, plant, preset, r'),
    (_sweep(monte_carlo={"n": 50, "params": {"robot.m": {"dist": "normal", "mean": 0.05, "std": 1.0}}}), r"some runs are not valid scenarios .*robot.m: must be a finite number > 0"),
]


@pytest.mark.parametrize(("data", "message"), BAD_AXES)
def test_axis_that_is_not_a_valid_scenario_field_is_named(data, message, tmp_path):
    with pytest.raises(SweepError, match="(?s)" + message):
        run_sweep(data, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_bad_sweep_file_on_the_command_line_exits_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('name = "x"\nbase = "paper-sine"\n[monte_carlo]\nn = 3\n[monte_carlo.params]\n"robot.m" = { dist = "gamma" }\n')
    result = CliRunner().invoke(main, ["sweep", str(path), "--out", str(tmp_path / "o"), "--quiet"])
    assert result.exit_code == 2, result.output
    assert "unknown distribution dist='gamma'" in result.output and "robot.m" in result.output


def test_nested_tables_are_dotted_keys():
    a = load_sweep(_sweep(grid={"kinematic": {"k1": [1.0, 2.0]}}))
    b = load_sweep(_sweep(grid={"kinematic.k1": [1.0, 2.0]}))
    assert a.spec.grid == b.spec.grid and a.plan_hash == b.plan_hash


# ---------------------------------------------------------------------------- expansion


def test_grid_is_a_cartesian_product_last_axis_fastest():
    sweep = load_sweep(_sweep(grid={
        "kinematic.k1": [0.5, 1.0, 2.0],
        "controller.kind": ["nftsm", "pi_smc"],
        "initial_error.pose": [[0.1, 0.0, 0.0], [0.0, 0.2, 0.3]],
    }))
    plan = build_plan(sweep)
    assert plan.n_runs == 12 and plan.grid_shape == (3, 2, 2)
    assert [c.name for c in plan.columns] == ["kinematic.k1", "controller.kind", "initial_error.pose[0]", "initial_error.pose[1]", "initial_error.pose[2]"]
    expected = [(k1, kind, pose) for k1 in [0.5, 1.0, 2.0] for kind in ["nftsm", "pi_smc"] for pose in [[0.1, 0.0, 0.0], [0.0, 0.2, 0.3]]]
    got = [tuple(plan.overrides(i).values()) for i in range(plan.n_runs)]
    assert got == expected
    assert plan.scenario(11).initial_error.pose == (0.0, 0.2, 0.3)
    assert plan.scenario(11).controller.kind == "pi_smc"


def test_grid_range_gives_inclusive_linspace_or_geomspace():
    plan = build_plan(load_sweep(_sweep(grid={"kinematic.k1": {"low": 0.5, "high": 8.0, "num": 5, "scale": "log"}, "kinematic.k2": {"low": 1, "high": 2, "num": 3}})))
    assert plan.n_runs == 15
    assert np.allclose(sorted(set(plan.values["kinematic.k1"])), [0.5, 1, 2, 4, 8])
    assert sorted(set(plan.values["kinematic.k2"])) == [1.0, 1.5, 2.0]


@pytest.mark.parametrize("section", ["random", "latin_hypercube"])
def test_random_and_latin_hypercube_are_seeded_and_inside_their_ranges(section):
    def plan(seed, n=40):
        params = {"kinematic.k1": {"low": 0.1, "high": 10.0, "scale": "log"}, "controller.nftsm.alpha": {"low": 0.5, "high": 2.0},
                  "initial_error.speed": [{"low": -0.1, "high": 0.1}, 0.25]}
        return build_plan(load_sweep({**_sweep(**{section: {"n": n, "params": params}}), "seed": seed}))

    a, b, c = plan(1), plan(1), plan(2)
    assert a.values == b.values
    assert a.values["kinematic.k1"] != c.values["kinematic.k1"]
    k1 = np.array(a.values["kinematic.k1"])
    alpha = np.array(a.values["controller.nftsm.alpha"])
    assert k1.min() >= 0.1 and k1.max() < 10.0 and 0.5 <= alpha.min() and alpha.max() < 2.0
    assert set(a.values["initial_error.speed[1]"]) == {0.25}
    if section == "latin_hypercube":  # one point in each of the n strata of every dimension
        for u in (np.log(k1 / 0.1) / np.log(100.0), (alpha - 0.5) / 1.5):
            assert sorted(np.floor(u * 40).astype(int)) == list(range(40))
    else:  # independent per-sample draws: a prefix does not depend on n
        assert plan(1, n=10).values["kinematic.k1"] == a.values["kinematic.k1"][:10]


def test_monte_carlo_rows_are_deterministic_and_per_sample():
    plan = build_plan(load_sweep(MC))
    again = build_plan(load_sweep(MC))
    assert plan.n_runs == 24 and plan.values == again.values
    # a sample's draws depend on the seed, its index and its key only
    smaller = build_plan(load_sweep({**MC, "monte_carlo": {**MC["monte_carlo"], "n": 10}}))
    assert all(smaller.values[k] == plan.values[k][:10] for k in smaller.values)
    fewer_params = dict(MC["monte_carlo"]["params"])
    del fewer_params["controller.kind"]
    other = build_plan(load_sweep({**MC, "monte_carlo": {"n": 24, "params": fewer_params}}))
    assert other.values["robot.m"] == plan.values["robot.m"]
    m = np.array(plan.values["robot.m"])
    assert m.min() >= 0.8 and m.max() < 1.2 and len(set(m)) == 24  # relative to the base m = 1
    assert set(plan.values["initial_error.pose[1]"]) == {0.0}
    assert set(plan.values["controller.kind"]) == {"nftsm", "pi_smc"}
    assert all(isinstance(v, int) and 0 <= v < 1000 for v in plan.values["estimator.seed"])
    assert plan.scenario(5).robot.m == plan.values["robot.m"][5]


def test_grid_times_monte_carlo_uses_the_same_samples_at_every_grid_point():
    data = {**MC, "grid": {"kinematic.k1": [0.5, 1.0, 2.0]}}
    plan = build_plan(load_sweep(data))
    assert plan.n_runs == 72
    m = np.array(plan.values["robot.m"]).reshape(3, 24)
    assert (m == m[0]).all()
    assert plan.values["kinematic.k1"][:24] == [0.5] * 24 and plan.values["kinematic.k1"][24] == 1.0


def test_plan_chunks_are_contiguous_and_aligned():
    assert plan_chunks(range(0, 23), 10) == [(0, 10), (10, 20), (20, 23)]
    assert plan_chunks([3, 4, 5, 9, 10, 11, 12], 10) == [(3, 6), (9, 10), (10, 13)]


def test_shipped_sweeps_expand():
    assert {"paper-monte-carlo", "paper-gains"} <= set(list_sweeps())
    mc = build_plan(load_sweep("paper-monte-carlo"))
    assert mc.n_runs == 10_000
    assert {"mismatch.m", "mismatch.I", "disturbance.paper.amplitude[0]", "disturbance.paper.phase[2]", "initial_error.pose[2]", "initial_error.speed[1]"} <= {c.name for c in mc.columns}
    assert mc.sweep.base.disturbance.kind == "paper"
    m = np.array(mc.values["mismatch.m"])
    assert 0.8 <= m.min() and m.max() < 1.2
    gains = build_plan(load_sweep("paper-gains"))
    assert gains.n_runs == 125 and [c.key for c in gains.columns] == ["kinematic.k1", "kinematic.k2", "kinematic.k3"]
    assert {"kinematic.k1": 1.0, "kinematic.k2": 2.0, "kinematic.k3": 2.0} in [gains.overrides(i) for i in range(125)]


# ---------------------------------------------------------------------------- running


@pytest.mark.slow
def test_sweep_table_round_trips_and_matches_the_plan(clean_mc):
    outcome, table = clean_mc
    rows = pq.read_table(outcome.runs_path).to_pydict()
    assert rows["run"] == list(range(24)) and rows["sample"] == list(range(24)) and set(rows["grid_point"]) == {0}
    plan = build_plan(load_sweep(MC))
    for column in plan.columns:
        assert rows[column.name] == plan.values[column.name]
    assert pq.read_schema(outcome.runs_path).field("controller.kind").type == pa.string()
    assert {"iae_x_e", "itae_theta_e", "settle_e1", "max_abs_tau", "diverged", "itae_pose"} <= set(rows)
    assert np.allclose(rows["itae_pose"], np.add(np.add(rows["itae_x_e"], rows["itae_y_e"]), rows["itae_theta_e"]))
    assert set(rows["diverged"]) == {0.0}
    # the row of run 5 is what simulate_metrics gives for that scenario alone
    alone = run_chunk(plan.sweep.base.to_dict(), [plan.overrides(5)])[0]
    assert rows["itae_x_e"][5] == alone["itae_x_e"] and rows["max_abs_tau"][5] == alone["max_abs_tau"]
    assert pq.read_schema(outcome.runs_path).metadata[b"nftsm.plan_hash"].decode() == plan.plan_hash
    summary = (outcome.out / "summary.md").read_text()
    assert "| itae_pose |" in summary and "## Best 10 runs by `itae_pose` (minimize)" in summary
    assert (outcome.out / "figures" / "histograms.png").stat().st_size > 1000
    plan_doc = json.loads((outcome.out / "plan.json").read_text())
    assert plan_doc["plan_hash"] == plan.plan_hash and plan_doc["n_runs"] == 24


def test_table_reads_back_with_pandas(clean_mc):
    pd = pytest.importorskip("pandas")
    frame = pd.read_parquet(clean_mc[0].runs_path)
    assert len(frame) == 24 and list(frame["run"]) == list(range(24))
    assert frame["initial_error.pose[1]"].eq(0.0).all()
    assert frame["itae_pose"].to_numpy().tolist() == clean_mc[1].column("itae_pose").to_pylist()


def test_diverged_runs_are_rows_with_nan_metrics(tmp_path):
    data = {"name": "d", "base": "paper-sine", "base_overrides": {"robot.plant": "full", "simulation.duration": 14.0},
            "grid": {"robot.constraint_force": ["corrected", "paper"]}}
    outcome = run_sweep(data, tmp_path / "d", chunk_size=1, progress=False, figures=False)
    rows = read_runs(outcome.out).to_pydict()  # the second chunk only has diverged runs: no metric columns of its own
    assert rows["diverged"] == [0.0, 1.0] and rows["diverged_time"][1] == pytest.approx(13.5, abs=0.1)
    assert np.isfinite(rows["iae_x_e"][0]) and np.isnan(rows["iae_x_e"][1]) and np.isnan(rows["itae_pose"][1])
    assert "- diverged: 1 of 2 runs (first: run 1)" in outcome.summary


def test_relative_needs_a_numeric_field():
    data = _sweep(monte_carlo={"n": 2, "params": {"controller.kind": {"dist": "uniform", "low": 0.5, "high": 1.0, "relative": True}}})
    with pytest.raises(SweepError, match=r"relative = true multiplies the base value, which must be a number; got 'nftsm'"):
        load_sweep(data)


def test_missing_dask_is_explained(tmp_path, mc_file, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(SweepError, match=r"need Dask: pip install 'nftsm\[dask\]'"):
        run_sweep(mc_file, tmp_path / "x", workers=2, progress=False)
    assert not (tmp_path / "x").exists()


def test_results_do_not_depend_on_chunk_size(clean_mc, tmp_path, mc_file):
    for size in (1, 24):
        run_sweep(mc_file, tmp_path / f"c{size}", chunk_size=size, progress=False, figures=False)
        assert_same_table(read_runs(tmp_path / f"c{size}"), clean_mc[1])
    assert len(list((tmp_path / "c1" / "parts").iterdir())) == 24


@pytest.mark.slow
def test_limit_runs_the_first_runs_and_resume_finishes_the_rest(clean_mc, tmp_path, mc_file):
    out = tmp_path / "limited"
    cli = CliRunner()
    result = cli.invoke(main, ["sweep", str(mc_file), "--out", str(out), "--limit", "10", "--chunk-size", "4", "--quiet"])
    assert result.exit_code == 0, result.output
    assert "10 of 24 runs" in result.output
    limited = read_runs(out)
    assert limited.num_rows == 10
    assert_same_table(limited, clean_mc[1].slice(0, 10))
    before = {p.name: p.stat().st_mtime_ns for p in (out / "parts").iterdir()}
    result = cli.invoke(main, ["sweep", str(mc_file), "--out", str(out), "--resume", "--chunk-size", "4", "--quiet"])
    assert result.exit_code == 0, result.output
    assert "24 of 24 runs" in result.output and "(14 simulated now" in result.output
    assert all((out / "parts" / name).stat().st_mtime_ns == mtime for name, mtime in before.items())
    assert_same_table(read_runs(out), clean_mc[1])


def test_output_folder_guards(tmp_path, mc_file, clean_mc):
    out = tmp_path / "copy"
    shutil.copytree(clean_mc[0].out, out)
    with pytest.raises(SweepError, match=r"already holds this sweep \(24 of 24 runs finished\): pass --resume"):
        run_sweep(mc_file, out, progress=False)
    other = {**MC, "seed": 4}
    with pytest.raises(SweepError, match=r"holds a different sweep .*cannot --resume; choose another --out, or --overwrite"):
        run_sweep(other, out, resume=True, progress=False)
    with pytest.raises(SweepError, match=r"holds a different sweep"):
        run_sweep(other, out, progress=False)
    (tmp_path / "stuff").mkdir()
    (tmp_path / "stuff" / "notes.txt").write_text("mine")
    with pytest.raises(SweepError, match=r"is not empty and holds no sweep"):
        run_sweep(mc_file, tmp_path / "stuff", progress=False, overwrite=True)
    # the summary-only fields do not change the plan: resuming with another objective works
    renamed = {**MC, "name": "renamed", "summary": {"objective": "max_abs_tau", "best": 3}}
    outcome = run_sweep(renamed, out, resume=True, progress=False, figures=False)
    assert outcome.n_ran == 0 and "## Best 3 runs by `max_abs_tau`" in outcome.summary


def test_unknown_objective_is_rejected_before_running(tmp_path, mc_file):
    with pytest.raises(SweepError, match=r"unknown metric 'itea'; allowed: .*itae_pose"):
        run_sweep(mc_file, tmp_path / "o", objective="itea", progress=False)


def _interrupt_on_third_chunk(base, overrides, counter):
    counter.append(1)
    if len(counter) == 3:
        raise KeyboardInterrupt
    return run_chunk(base, overrides)


def test_ctrl_c_keeps_finished_chunks_and_resume_completes(tmp_path, mc_file, clean_mc):
    out = tmp_path / "interrupted"
    task = functools.partial(_interrupt_on_third_chunk, counter=[])
    with pytest.raises(SweepInterrupted, match=r"interrupted: 10 of 24 runs are finished .*--resume"):
        run_sweep(mc_file, out, chunk_size=5, progress=False, _task=task)
    assert sorted(p.name for p in (out / "parts").iterdir()) == ["runs-0000000-0000005.npz", "runs-0000005-0000010.npz"]
    assert not (out / "runs.parquet").exists()
    (out / "parts" / ".runs-0000010-0000015.npz.abc.tmp").write_bytes(b"partial")  # a write cut short
    outcome = run_sweep(mc_file, out, chunk_size=5, resume=True, progress=False, figures=False)
    assert outcome.n_ran == 14
    assert not any(p.name.endswith(".tmp") for p in (out / "parts").iterdir())
    assert_same_table(read_runs(out), clean_mc[1])


@pytest.mark.slow
def test_resume_after_the_process_is_killed_loses_and_repeats_nothing(tmp_path):
    sweep_file = tmp_path / "long.toml"
    sweep_file.write_text(MC_TOML.replace("n = 24", "n = 240"))
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "nftsm.cli.main", "sweep", str(sweep_file), "--out", str(out), "--chunk-size", "10", "--quiet", "--no-figures"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    parts = out / "parts"
    while time.monotonic() < deadline and process.poll() is None:
        if parts.is_dir() and len([p for p in parts.iterdir() if p.suffix == ".npz"]) >= 3:
            break
        time.sleep(0.005)
    assert process.poll() is None, "the sweep finished before it could be killed: make it longer"
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    assert not (out / "runs.parquet").exists()
    survivors = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in parts.iterdir() if p.suffix == ".npz"}
    done = sum(int(stop) - int(start) for start, stop in (re.match(r"runs-(\d+)-(\d+)", n).groups() for n in survivors))
    assert 30 <= done < 240
    result = CliRunner().invoke(main, ["sweep", str(sweep_file), "--out", str(out), "--resume", "--chunk-size", "10", "--quiet", "--no-figures"])
    assert result.exit_code == 0, result.output
    assert f"({240 - done} simulated now" in result.output
    for name, stamp in survivors.items():  # finished chunks were neither redone nor rewritten
        assert ((parts / name).stat().st_ino, (parts / name).stat().st_mtime_ns) == stamp
    clean = run_sweep(sweep_file, tmp_path / "clean", chunk_size=32, progress=False, figures=False)
    assert clean.n_runs == 240
    resumed = read_runs(out)
    assert list(resumed.column("run").to_numpy()) == list(range(240))
    assert_same_table(resumed, read_runs(tmp_path / "clean"))


@pytest.mark.slow
def test_grid_sweep_on_the_command_line_prints_the_summary_and_draws_a_heat_map(tmp_path):
    sweep_file = tmp_path / "grid.toml"
    sweep_file.write_text(
        'name = "g"\nbase = "paper-sine"\n[base_overrides]\n"simulation.duration" = 1.0\n'
        '[grid]\n"kinematic.k1" = [0.5, 1.0]\n"kinematic.k2" = [1.0, 2.0, 4.0]\n'
    )
    result = CliRunner().invoke(main, ["sweep", str(sweep_file), "--out", str(tmp_path / "g"), "--objective", "iae", "--quiet"])
    assert result.exit_code == 0, result.output
    result = CliRunner().invoke(main, ["sweep", str(sweep_file), "--out", str(tmp_path / "g2")])
    assert result.exit_code == 0, result.output
    assert "| itae_pose |" in result.output and "6 of 6 runs" in result.output
    assert (tmp_path / "g" / "figures" / "heatmap.png").is_file()
    assert "by `iae_pose`" in (tmp_path / "g" / "summary.md").read_text()


# ---------------------------------------------------------------------------- Dask


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"}) as local:
        yield local


def _kill_worker_once(base, overrides, folder):
    """Run the chunk, except that the worker running the third call kills itself (once)."""
    folder = Path(folder)
    calls = len(list(folder.glob("call-*")))
    (folder / f"call-{os.getpid()}-{time.monotonic_ns()}").touch()
    if calls >= 2:
        try:
            os.close(os.open(folder / "killed", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            pass
        else:
            os.kill(os.getpid(), signal.SIGKILL)
    return run_chunk(base, overrides)


@pytest.mark.slow
@needs_dask
def test_two_dask_workers_give_the_same_table_even_when_a_worker_is_killed(cluster, tmp_path, mc_file, clean_mc):
    run_sweep(mc_file, tmp_path / "dask", chunk_size=5, scheduler=cluster.scheduler_address, progress=False, figures=False)
    assert_same_table(read_runs(tmp_path / "dask"), clean_mc[1])
    marker = tmp_path / "marker"
    marker.mkdir()
    task = functools.partial(_kill_worker_once, folder=str(marker))
    outcome = run_sweep(mc_file, tmp_path / "killed", chunk_size=3, scheduler=cluster.scheduler_address, progress=False, figures=False, _task=task)
    assert (marker / "killed").exists(), "no worker was killed"
    assert outcome.n_ran == 24
    assert_same_table(read_runs(tmp_path / "killed"), clean_mc[1])


@needs_dask
def test_tasks_in_a_dask_worker_use_the_workers_threads_not_every_core(cluster):
    from distributed import Client

    from nftsm.studies.sweep.chunks import dask_worker_threads

    assert dask_worker_threads() is None  # not in a worker: numba's default
    with Client(cluster.scheduler_address) as client:
        assert client.submit(dask_worker_threads, pure=False).result() == 1


@pytest.mark.slow
@needs_dask
def test_workers_option_starts_a_local_cluster(tmp_path, mc_file, clean_mc):
    result = CliRunner().invoke(main, ["sweep", str(mc_file), "--out", str(tmp_path / "w"), "--workers", "2", "--chunk-size", "6", "--quiet", "--no-figures"])
    assert result.exit_code == 0, result.output
    assert_same_table(read_runs(tmp_path / "w"), clean_mc[1])


def test_workers_and_scheduler_together_are_refused(tmp_path, mc_file):
    with pytest.raises(SweepError, match="choose one of --workers"):
        run_sweep(mc_file, tmp_path / "x", workers=2, scheduler="tcp://127.0.0.1:1", progress=False)


@pytest.mark.slow
def test_writing_a_part_imports_no_pyarrow_and_the_merge_keeps_nan_and_types(tmp_path):
    """The main process of a sweep on Dask workers writes each part as it arrives: a numpy
    archive, so pyarrow (about 30 MB there) is imported by the merge only."""
    import math
    import subprocess
    import sys

    from nftsm.studies.sweep import plan as P
    from nftsm.studies.sweep import store

    data = {"name": "p", "base": "paper-sine", "grid": {"kinematic.k1": [1.0, 2.0, 3.0], "estimator.seed": [1, 2],
                                                        "controller.kind": ["nftsm", "smc"]}}
    program = (
        "import math, sys\n"
        "from pathlib import Path\n"
        "from nftsm.studies.sweep import plan as P, store\n"
        f"plan = P.build_plan(P.load_sweep({data!r}))\n"
        "rows = [{'iae_x_e': 0.5 * run, 'settle_e1': math.nan} for run in range(plan.n_runs)]\n"
        f"store.write_part(Path({str(tmp_path)!r}) / 'parts', plan, (0, plan.n_runs), rows)\n"
        "print(sorted(name for name in ('pyarrow', 'pandas') if name in sys.modules))\n"
    )
    (tmp_path / "parts").mkdir()
    out = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
    (part,) = (tmp_path / "parts").glob("runs-*.npz")
    plan = P.build_plan(P.load_sweep(data))
    with np.load(part, allow_pickle=False) as archive:
        assert archive["kinematic.k1"].dtype == np.float64 and archive["run"].dtype == np.int64
    table = store.merge_parts(tmp_path, plan, plan.n_runs)
    assert table.schema.metadata[b"nftsm.plan_hash"].decode() == plan.plan_hash
    assert table.column("run").type == "int64" and table.column("run").to_pylist() == list(range(12))
    assert table.column("estimator.seed").type == "int64" and sorted(set(table.column("estimator.seed").to_pylist())) == [1, 2]
    assert table.column("kinematic.k1").type == "double" and sorted(set(table.column("kinematic.k1").to_pylist())) == [1.0, 2.0, 3.0]
    assert table.column("controller.kind").type == "string"
    assert table.column("controller.kind").to_pylist() == plan.values["controller.kind"]
    assert table.column("iae_x_e").to_pylist() == [0.5 * run for run in range(12)]
    settle = table.column("settle_e1")
    assert settle.null_count == 0 and all(math.isnan(value) for value in settle.to_pylist())  # NaN is a value, not a null


def test_a_sweep_with_parquet_parts_of_an_earlier_version_resumes(tmp_path, mc_file, clean_mc):
    """Earlier versions wrote each part as Parquet, the plan hash in the schema's metadata."""
    import pyarrow as pa

    out = tmp_path / "old"
    task = functools.partial(_interrupt_on_third_chunk, counter=[])
    with pytest.raises(SweepInterrupted):
        run_sweep(mc_file, out, chunk_size=5, progress=False, _task=task)
    plan_hash = json.loads((out / "plan.json").read_text())["plan_hash"]
    for part in sorted((out / "parts").glob("*.npz")):
        with np.load(part, allow_pickle=False) as archive:
            columns = {name: archive[name].tolist() for name in archive.files if not name.startswith("__")}
        table = pa.table(columns).replace_schema_metadata({"nftsm.plan_hash": plan_hash})
        pq.write_table(table, part.with_suffix(".parquet"))
        part.unlink()
    outcome = run_sweep(mc_file, out, chunk_size=5, resume=True, progress=False, figures=False)
    assert outcome.n_ran == 14
    assert_same_table(read_runs(out), clean_mc[1])
    # a part of the other plan, in either format, is refused
    (out / "parts" / "runs-0000000-0000005.parquet").rename(out / "parts" / "keep")
    pq.write_table(pa.table({"run": list(range(5))}).replace_schema_metadata({"nftsm.plan_hash": "f" * 64}),
                   out / "parts" / "runs-0000000-0000005.parquet")
    with pytest.raises(SweepError, match="belongs to another plan"):
        run_sweep(mc_file, out, chunk_size=5, resume=True, progress=False, figures=False)
    # the same chunk in both formats is refused, not merged twice
    (out / "parts" / "keep").rename(out / "parts" / "runs-0000000-0000005.parquet")
    from nftsm.studies.sweep.store import write_part

    write_part(out / "parts", build_plan(load_sweep(mc_file)), (0, 5), [{"iae_x_e": 0.0}] * 5)
    with pytest.raises(SweepError, match="hold the same runs"):
        run_sweep(mc_file, out, chunk_size=5, resume=True, progress=False, figures=False)
