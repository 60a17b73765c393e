"""Command-line command ``nftsm league``.

Added to the ``main`` group of :mod:`nftsm.cli.main` with ``main.add_command(league)``. Heavy
imports happen inside the command, so ``nftsm --help`` stays fast. User mistakes exit with
status 2, an interrupted league with 130 (its finished parts are kept in ``OUT.partial/``).
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import click

from nftsm.cli.boundary import UserError


@click.command()
@click.argument("spec", metavar="SPEC")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output folder.")
@click.option("--overwrite", is_flag=True, help="Replace the output of an earlier nftsm league in --out.")
@click.option("--no-resume", is_flag=True, help="Discard the finished parts of an interrupted league in OUT.partial/ and start again.")
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Judge on a local Dask cluster of N worker processes.")
@click.option("--scheduler", metavar="ADDRESS", default=None, help="Judge on an existing Dask cluster (e.g. tcp://127.0.0.1:8786).")
@click.option("--recompute", "recompute", multiple=True, metavar="ENTRANT/FAMILY",
              help="Compute this judging part again, keeping every other part from the finished league in --out "
                   "(which it replaces); repeatable.")
@click.option("--quiet", is_flag=True, help="No progress bars and no printed table.")
def league(spec, out, overwrite, no_resume, workers, scheduler, recompute, quiet):
    """Run the league SPEC (a shipped name such as quick-league, or a league TOML file) into --out.

    Every entrant is tuned with the same trials, objective, constraints and training
    conditions, then judged, tuned and untuned, on held-out condition families. Writes
    league.parquet (one row per run), summary.csv (intervals and shared ranks), table.md,
    report.html, spec.toml, tuning.json and provenance.json, whole or not at all; finished
    parts wait in OUT.partial/ meanwhile, so running the command again resumes an interrupted league.
    With --recompute, only the named judging parts are computed; the others come from the
    finished league already in --out.
    """
    from nftsm.errors import NftsmError
    from nftsm.studies.league.runner import partial_folder, run_league

    arguments = sys.argv[1:]
    command = "nftsm " + shlex.join(arguments) if "league" in arguments else f"nftsm league {spec} --out {out}"
    try:
        outcome = run_league(spec, out, resume=not no_resume, overwrite=overwrite, workers=workers, scheduler=scheduler,
                             progress=not quiet, command=command, recompute=recompute)
    except KeyboardInterrupt:
        click.echo(f"interrupted: the finished parts are kept in {partial_folder(out)}; run the same command to resume", err=True)
        raise SystemExit(130) from None
    except NftsmError as error:
        raise UserError(str(error)) from None
    if not quiet:
        click.echo(outcome.table)
    click.echo(f"wrote {out} ({outcome.parts_done} parts computed, {outcome.parts_reused} kept, {outcome.seconds:.1f} s)")
