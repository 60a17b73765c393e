"""Recomputing named judging parts of a finished league (``nftsm league ... --recompute ENTRANT/FAMILY``).

After a change to one entrant's code (say, its speed loop's behaviour under a torque limit), a
league need not run again whole: :func:`seed_parts` writes every other part (every tuning, every
other judging part) into ``OUT.partial/`` from the finished output in ``OUT``, exactly as they
are there (rows read back from ``league.parquet``, tunings from ``tuning.json``), and the league
then runs as a resumed one: it computes the named parts only and replaces ``OUT`` whole at the end.
The new ``provenance.json`` names the recomputed parts and keeps the replaced output's own
provenance under ``kept_from``.

The output must be of the same spec (its ``spec.toml`` is the spec's text): a kept part is only
what that spec computed. Its ``spec_hash`` may differ, because the hash also covers the resolved
scenarios, and so a new setting of a law with its default. Whether the code change leaves the kept
parts as they were is for the caller to know (and to check); this module does not rerun them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from nftsm.errors import LeagueError
from nftsm.files import write_atomic
from nftsm.studies.league.parts import judge_part_path, judge_part_text, league_json, tune_part_path
from nftsm.studies.league.spec import League

SEEDED = "recompute.json"
"""Marker in ``OUT.partial/``: the parts being recomputed, written once the other parts are seeded."""


def parse_parts(league: League, names: list[str] | tuple[str, ...]) -> list[tuple[int, str]]:
    """``ENTRANT/FAMILY`` names as ``(entrant index, family)``, in the spec's order.

    Raises
    ------
    LeagueError
        A name not of that form, an entrant or family the spec does not have.
    """
    entrants = {entrant.name: entrant.index for entrant in league.entrants}
    families = list(league.spec.families)
    parts = set()
    for name in names:
        entrant, slash, family = name.rpartition("/")
        if not slash or entrant not in entrants or family not in families:
            raise LeagueError(
                f"--recompute {name!r}: expected ENTRANT/FAMILY with ENTRANT one of {sorted(entrants)} and FAMILY one "
                f"of {families}")
        parts.add((entrants[entrant], family))
    return sorted(parts, key=lambda part: (part[0], families.index(part[1])))


def part_name(league: League, part: tuple[int, str]) -> str:
    """``ENTRANT/FAMILY`` of ``(entrant index, family)``."""
    return f"{league.entrants[part[0]].name}/{part[1]}"


def finished_provenance(league: League, out: Path) -> dict[str, Any]:
    """The ``provenance.json`` of the finished league in ``out``, checked to be of this spec (its
    ``spec.toml`` is the spec's text).

    Raises
    ------
    LeagueError
        ``out`` holds no finished league, or one of another spec.
    """
    try:
        provenance = json.loads((out / "provenance.json").read_text())
        text = (out / "spec.toml").read_text()
    except (OSError, ValueError):
        raise LeagueError(f"--recompute needs the finished league in {out}; it has no readable provenance.json "
                          "and spec.toml") from None
    if text != league.text:
        raise LeagueError(
            f"--recompute: {out} holds the league of another spec (league {provenance.get('league')!r}; its spec.toml "
            f"is not the text of {league.source}); run the whole league instead")
    return provenance


def seed_parts(league: League, out: Path, partial: Path, parts: list[tuple[int, str]]) -> dict[str, Any]:
    """Write every part but ``parts`` into ``partial`` from the finished league in ``out``, once.

    A resumed recompute (the marker :data:`SEEDED` present, naming the same parts) writes
    nothing: its seeded parts and the recomputed parts it finished are already there. The
    files are named and written as the runner's (:mod:`nftsm.studies.league.parts`). Returns the replaced output's provenance.

    Raises
    ------
    LeagueError
        See :func:`finished_provenance`; an interrupted recompute of other parts in ``partial``.
    """
    provenance = finished_provenance(league, out)
    names = [part_name(league, part) for part in parts]
    marker = partial / SEEDED
    if marker.is_file():
        seeded = json.loads(marker.read_text())
        if seeded.get("recompute") != names:
            raise LeagueError(
                f"{partial} holds an interrupted recompute of {seeded.get('recompute')}, not of {names}: run that "
                "command again, or this one with --no-resume")
        return provenance
    import pyarrow.parquet as pq

    tuning = json.loads((out / "tuning.json").read_text())
    for entrant, part in zip(league.entrants, tuning["entrants"], strict=True):
        write_atomic(tune_part_path(partial, entrant), league_json(part))
    table = pq.read_table(out / "league.parquet").to_pylist()
    by_part: dict[tuple[str, str], list[dict]] = {}
    for row in table:
        by_part.setdefault((row["entrant"], row["family"]), []).append(row)
    skipped = set(parts)
    for entrant in league.entrants:
        for family in league.spec.families:
            path = judge_part_path(partial, entrant, family)
            if (entrant.index, family) in skipped:
                path.unlink(missing_ok=True)
                continue
            rows = by_part.get((entrant.name, family))
            if not rows:
                raise LeagueError(f"--recompute: {out / 'league.parquet'} has no rows of {entrant.name} on {family}")
            write_atomic(path, judge_part_text(entrant, family, rows))
    write_atomic(marker, league_json({"recompute": names}))
    return provenance
