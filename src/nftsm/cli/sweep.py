"""Command-line commands ``nftsm sweep`` and ``nftsm tune``.

Add them to the ``main`` group of :mod:`nftsm.cli.main` with ``main.add_command(sweep)`` and
``main.add_command(tune)``. Heavy imports happen inside the commands, so ``nftsm --help`` stays
fast. User mistakes exit with status 2, an interrupted sweep with 130.
"""

from __future__ import annotations

from pathlib import Path

import click

from nftsm.cli.boundary import UserError


@click.command()
@click.argument("sweep_file", metavar="SWEEP")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output folder.")
@click.option("--limit", type=click.IntRange(min=1), default=None, help="Run only the first N runs.")
@click.option("--chunk-size", type=click.IntRange(min=1), default=128, show_default=True, help="Runs per task and per part file.")
@click.option("--resume", is_flag=True, help="Continue an interrupted sweep in --out; finished runs are not redone.")
@click.option("--overwrite", is_flag=True, help="Discard the sweep results already in --out.")
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Run on a local Dask cluster of N worker processes.")
@click.option("--scheduler", metavar="ADDRESS", default=None, help="Run on an existing Dask cluster (e.g. tcp://127.0.0.1:8786).")
@click.option("--retries", type=click.IntRange(min=0), default=2, show_default=True, help="Dask retries of a failed chunk.")
@click.option("--objective", default=None, help="Metric ranking the runs (overrides [summary] objective).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a base-scenario field; repeatable.")
@click.option("--no-figures", is_flag=True, help="Do not write figures.")
@click.option("--quiet", is_flag=True, help="No progress bar and no printed summary.")
def sweep(sweep_file, out, limit, chunk_size, resume, overwrite, workers, scheduler, retries, objective, overrides, no_figures, quiet):
    """Run the sweep SWEEP (a shipped name or a sweep TOML file) into --out.

    Writes runs.parquet (one row per run: its index, the values varied and every metric),
    summary.md, figures/ and, while running, parts/ (one numpy archive per finished chunk) and
    plan.json, so an interrupted sweep continues with --resume.
    """
    from nftsm.errors import NftsmError, SweepInterrupted
    from nftsm.studies.sweep.execute import run_sweep

    try:
        outcome = run_sweep(
            sweep_file, out, limit=limit, chunk_size=chunk_size, resume=resume, overwrite=overwrite,
            workers=workers, scheduler=scheduler, retries=retries, progress=not quiet,
            figures=not no_figures, objective=objective, base_overrides=list(overrides),
        )
    except SweepInterrupted as error:
        click.echo(str(error), err=True)
        raise SystemExit(130) from None
    except NftsmError as error:
        raise UserError(str(error)) from None
    if not quiet:
        click.echo(outcome.summary)
    rate = outcome.n_ran / outcome.seconds if outcome.seconds > 0 else float("nan")
    click.echo(
        f"{outcome.n_runs} of {outcome.n_total} runs in {outcome.runs_path} ({outcome.n_ran} simulated now, "
        f"{outcome.seconds:.1f} s, {rate:.1f} runs/s)"
    )


@click.command()
@click.argument("scenario")
@click.option("--params", default="k1,k2,k3,alpha,beta", show_default=True, help="Gains to tune: short names (k1, alpha, ...) or dotted keys.")
@click.option("--objective", default="itae", show_default=True, help="Metric to minimise (itae = itae_x_e + itae_y_e + itae_theta_e).")
@click.option("--constraint", "constraints", multiple=True, metavar="METRIC<=VALUE", help="e.g. max_abs_tau<=2; repeatable; must hold in every condition.")
@click.option("--trials", type=click.IntRange(min=1), default=50, show_default=True, help="Optimiser trials (the first is the scenario's own gains).")
@click.option("--conditions", type=click.IntRange(min=1), default=8, show_default=True, help="Conditions per trial: the nominal one plus seeded mass/inertia/initial-error variations.")
@click.option("--aggregate", type=click.Choice(["mean", "max"]), default="mean", show_default=True, help="Objective over the conditions.")
@click.option("--range", "ranges", multiple=True, metavar="NAME=LOW:HIGH[:log|linear]", help="Search range of a gain (default 0.1x-10x of its value, log scale).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the conditions and of the optimiser.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a scenario field; repeatable.")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), default=None, help="Write tune.json, trials.csv and best.toml here.")
@click.option("--overwrite", is_flag=True, help="Replace the output of an earlier nftsm tune in --out.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def tune(scenario, params, objective, constraints, trials, conditions, aggregate, ranges, seed, overrides, out, quiet, overwrite):
    """Tune the gains of SCENARIO for a robust objective over Monte Carlo conditions (Optuna TPE)."""
    from nftsm.errors import NftsmError
    from nftsm.studies.tune import tune_gains, write_tune

    if out is not None:  # before the work, and again under the lock when writing
        from nftsm.folders import check_output_target

        check_output_target(out, overwrite, "tune")
    names = [p.strip() for p in params.split(",") if p.strip()]
    try:
        result = tune_gains(
            scenario, names, objective=objective, constraints=list(constraints), trials=trials,
            conditions=conditions, aggregate=aggregate, ranges=list(ranges), seed=seed,
            overrides=list(overrides), progress=not quiet,
        )
    except NftsmError as error:
        raise UserError(str(error)) from None
    click.echo(result.report())
    if out is not None:
        files = write_tune(result, out, overwrite=overwrite)
        click.echo(f"wrote {len(files)} files to {out}")
    if result.best is None:
        raise click.ClickException("no trial satisfied the constraints")
