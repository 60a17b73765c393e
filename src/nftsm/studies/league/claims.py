"""Claims from a league folder: a Markdown section of where the paper's law wins and loses, and its checker.

:func:`claims_section` renders, for each family of a league output folder, the tuned entrants'
ranked table (median and interval of each metric of :data:`~nftsm.studies.league.summary.SUMMARY_METRICS`,
with its shared rank) and statements about one entrant (the paper's law, ``nftsm``, by default)
derived only from the ranks and the intervals, in three forms:

- ``ranks first alone on F for M``: its rank is 1 and no other entrant's is;
- ``shares first place on F for M with A, B``: its rank is 1 and those entrants' too;
- ``is beaten on F for M (rank r): A [l, h] lies wholly below its [l', h']``: the entrants
  whose whole interval lies below its whole interval (hence its rank ``r`` = one plus their number).

The command that produced the league (``provenance.json``) stands beside the numbers.
:func:`claims_follow` re-reads the folder and lists every statement or table row of a
section that no longer follows from its numbers, so a test fails when they change.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path
from typing import Any

from nftsm.errors import LeagueError
from nftsm.studies.league.report import fmt, interval_text
from nftsm.studies.league.summary import SUMMARY_METRICS

STATISTIC = "median"
"""The statistic the claims are about."""

VARIANT = "tuned"
"""The variant the claims are about: every entrant with its tuned gains (its own when it tunes none)."""

_ALONE = re.compile(r"^- `(?P<e>[^`]+)` ranks first alone on `(?P<f>[^`]+)` for `(?P<m>[^`]+)` \(median\)\.$")
_SHARED = re.compile(r"^- `(?P<e>[^`]+)` shares first place on `(?P<f>[^`]+)` for `(?P<m>[^`]+)` \(median\) with (?P<others>.+)\.$")
_BEATEN = re.compile(r"^- `(?P<e>[^`]+)` is beaten on `(?P<f>[^`]+)` for `(?P<m>[^`]+)` \(median, rank (?P<r>\d+)\): "
                     r"(?P<items>.+) lies? wholly below its \[(?P<lo>[^,\]]+), (?P<hi>[^\]]+)\]\.$")
_ITEM = re.compile(r"^`(?P<e>[^`]+)` \[(?P<lo>[^,\]]+), (?P<hi>[^\]]+)\]$")
_HEADING = re.compile(r"^### `(?P<f>[^`]+)`")
_COMMAND = re.compile(r"^Produced by `(?P<c>.+)`")


def read_summary(folder: str | Path) -> list[dict[str, Any]]:
    """The rows of a league folder's ``summary.csv`` (numbers as numbers).

    Raises
    ------
    LeagueError
        When the folder has no readable ``summary.csv``.
    """
    path = Path(folder) / "summary.csv"
    try:
        with open(path, newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as error:
        raise LeagueError(f"{path} is not readable ({error}); give the folder of an nftsm league") from None
    for row in rows:
        for key in ("point", "low", "high"):
            row[key] = float(row[key])
        for key in ("rank", "n", "n_diverged", "tuned_params"):
            row[key] = int(row[key])
    return rows


def league_command(folder: str | Path) -> str:
    """The command that produced the league folder (its ``provenance.json``)."""
    path = Path(folder) / "provenance.json"
    try:
        return str(json.loads(path.read_text())["command"])
    except (OSError, ValueError, KeyError) as error:
        raise LeagueError(f"{path} is not readable ({error}); give the folder of an nftsm league") from None


def _cells(summary, family: str, metric: str) -> dict[str, dict[str, Any]]:
    return {r["entrant"]: r for r in summary if r["variant"] == VARIANT and r["family"] == family
            and r["metric"] == metric and r["statistic"] == STATISTIC}


def _families(summary) -> list[str]:
    seen: list[str] = []
    for row in summary:
        if row["family"] not in seen:
            seen.append(row["family"])
    return seen


def _entrants(summary) -> list[str]:
    seen: list[str] = []
    for row in summary:
        if row["entrant"] not in seen:
            seen.append(row["entrant"])
    return seen


def statements(summary, entrant: str, family: str, metric: str) -> list[str]:
    """The statement lines about ``entrant`` on one family and metric (none if it has no finite interval)."""
    cells = _cells(summary, family, metric)
    own = cells.get(entrant)
    if own is None or not math.isfinite(own["low"]):
        return []
    if own["rank"] == 1:
        others = [name for name, c in cells.items() if name != entrant and c["rank"] == 1]
        if not others:
            return [f"- `{entrant}` ranks first alone on `{family}` for `{metric}` (median)."]
        return [f"- `{entrant}` shares first place on `{family}` for `{metric}` (median) with {', '.join(f'`{o}`' for o in others)}."]
    below = [(name, c) for name, c in cells.items() if name != entrant and math.isfinite(c["high"]) and c["high"] < own["low"]]
    items = "; ".join(f"`{name}` [{fmt(c['low'])}, {fmt(c['high'])}]" for name, c in below)
    verb = "lies" if len(below) == 1 else "lie"
    return [f"- `{entrant}` is beaten on `{family}` for `{metric}` (median, rank {own['rank']}): {items} {verb} wholly below "
            f"its [{fmt(own['low'])}, {fmt(own['high'])}]."]


def _table_lines(summary, family: str) -> list[str]:
    metrics = SUMMARY_METRICS
    first = _cells(summary, family, metrics[0])
    order = sorted(first, key=lambda n: (first[n]["rank"], math.inf if math.isnan(first[n]["point"]) else first[n]["point"], n))
    header = ["entrant", *(f"{m} median [interval], rank" for m in metrics)]
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * len(metrics)]
    for name in order:
        cells = [f"{interval_text(_cells(summary, family, m)[name])}, {_cells(summary, family, m)[name]['rank']}" for m in metrics]
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return lines


def claims_section(folder: str | Path, entrant: str = "nftsm", heading: str = "## The league: where the paper's law wins and loses") -> str:
    """The Markdown section of a league folder's claims about ``entrant``.

    Parameters
    ----------
    folder : str or Path
        An ``nftsm league`` output folder.
    entrant : str
        The entrant the statements are about.
    heading : str
        The section's heading line.

    Returns
    -------
    str

    Raises
    ------
    LeagueError
        For a folder that is not a league's, or an entrant it does not have.
    """
    summary = read_summary(folder)
    if entrant not in _entrants(summary):
        raise LeagueError(f"entrant {entrant!r} is not in the league of {folder}; its entrants: {', '.join(_entrants(summary))}")
    lines = [
        heading, "",
        f"Produced by `{league_command(folder)}`.", "",
        f"Tuned entrants (each with the same tuning budget), {STATISTIC} of each metric over the family's runs with its "
        "bootstrap interval and shared rank (one plus the number of entrants whose interval lies wholly below); "
        f"statements about `{entrant}` follow from the ranks and intervals only.", "",
    ]
    for family in _families(summary):
        lines += [f"### `{family}`", "", *_table_lines(summary, family), ""]
        for metric in SUMMARY_METRICS:
            lines += statements(summary, entrant, family, metric)
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def _number(text: str) -> float:
    return math.nan if text == "nan" else float(text)


def claims_follow(section: str, folder: str | Path) -> list[str]:
    """Every statement, table row or command of ``section`` that does not follow from the league folder's numbers.

    A statement line (``- `...```) must be one of the three forms of the module docstring and
    hold for ``summary.csv``; a table row under a family's heading must equal the row the
    folder gives; the ``Produced by`` command must be the folder's.

    Returns
    -------
    list of str
        One problem per line that does not follow; empty when all do.
    """
    summary = read_summary(folder)
    problems = []
    family = None
    expected_rows: set[str] = set()
    for number, line in enumerate(section.splitlines(), 1):
        where = f"line {number}"
        if match := _COMMAND.match(line):
            if match["c"] != league_command(folder):
                problems.append(f"{where}: the command {match['c']!r} is not the one that produced {folder} ({league_command(folder)!r})")
            continue
        if match := _HEADING.match(line):
            family = match["f"]
            if family not in _families(summary):
                problems.append(f"{where}: the league has no family {family!r}")
                expected_rows = set()
            else:
                expected_rows = set(_table_lines(summary, family)[2:])
            continue
        if line.startswith("| `"):
            if line not in expected_rows:
                problems.append(f"{where}: the row {line!r} is not what the league's numbers give for {family!r}")
            continue
        if line.startswith("- `"):
            problems += [f"{where}: {p}" for p in _check_statement(line, summary)]
    return problems


def _check_statement(line: str, summary) -> list[str]:
    for pattern in (_ALONE, _SHARED, _BEATEN):
        match = pattern.match(line)
        if match:
            break
    else:
        return [f"{line!r} is none of the statement forms (ranks first alone, shares first place, is beaten)"]
    family, metric, entrant = match["f"], match["m"], match["e"]
    cells = _cells(summary, family, metric)
    own = cells.get(entrant)
    if own is None:
        return [f"{line!r}: the league has no {entrant!r} on {family!r} for {metric!r}"]
    firsts = sorted(name for name, c in cells.items() if c["rank"] == 1 and name != entrant)
    if pattern is _ALONE:
        if own["rank"] != 1 or firsts:
            return [f"{line!r} does not follow: its rank is {own['rank']}, and rank 1 is held by {', '.join(firsts) or 'it alone'}"]
        return []
    if pattern is _SHARED:
        named = sorted(re.findall(r"`([^`]+)`", match["others"]))
        if own["rank"] != 1 or named != firsts:
            return [f"{line!r} does not follow: its rank is {own['rank']}; the others of rank 1 are {', '.join(firsts) or 'none'}"]
        return []
    out = []
    if own["rank"] != int(match["r"]):
        out.append(f"{line!r} does not follow: its rank is {own['rank']}, not {match['r']}")
    if (fmt(own["low"]), fmt(own["high"])) != (match["lo"], match["hi"]):
        out.append(f"{line!r}: its interval is [{fmt(own['low'])}, {fmt(own['high'])}]")
    named = []
    for item in match["items"].split("; "):
        parsed = _ITEM.match(item)
        if parsed is None:
            out.append(f"{line!r}: cannot read {item!r} as `ENTRANT` [LOW, HIGH]")
            continue
        other = cells.get(parsed["e"])
        named.append(parsed["e"])
        if other is None:
            out.append(f"{line!r}: the league has no {parsed['e']!r}")
        elif (fmt(other["low"]), fmt(other["high"])) != (parsed["lo"], parsed["hi"]) or not other["high"] < own["low"]:
            out.append(f"{line!r} does not follow: {parsed['e']}'s interval [{fmt(other['low'])}, {fmt(other['high'])}] "
                       f"does not lie wholly below [{fmt(own['low'])}, {fmt(own['high'])}] as stated")
    below = sorted(name for name, c in cells.items() if name != entrant and c["high"] < own["low"])
    if sorted(named) != below:
        out.append(f"{line!r} does not follow: the entrants wholly below it are {', '.join(below) or 'none'}")
    return out


CLAIMS_FILES = ("summary.csv", "provenance.json")
"""The files of a league folder that :func:`claims_section` reads."""


def write_claims_data(folder: str | Path, out: str | Path) -> Path:
    """Copy what :func:`claims_section` reads of a league folder into ``out``: the summary rows of
    the tuned entrants' medians (:data:`VARIANT`, :data:`STATISTIC`) and ``provenance.json``.

    The docs keep this small copy (``docs/data/quick-league``) so the claims page is regenerated
    from it without the league's other files.

    Returns
    -------
    Path
        ``out``.
    """
    from nftsm.files import write_atomic

    folder, out = Path(folder), Path(out)
    rows = read_summary(folder)  # refuses a folder that is not a league's
    league_command(folder)
    out.mkdir(parents=True, exist_ok=True)
    text = (folder / "summary.csv").read_text().splitlines(keepends=True)
    kept = [text[0]] + [line for line, row in zip(text[1:], rows, strict=True)
                        if row["variant"] == VARIANT and row["statistic"] == STATISTIC]
    write_atomic(out / "summary.csv", "".join(kept))
    write_atomic(out / "provenance.json", (folder / "provenance.json").read_text())
    return out


def provenance_sentence(folder: str | Path) -> str:
    """Where and how long the league of ``folder`` ran: machine, cores, wall time and load (its
    ``provenance.json``); for a league made with ``--recompute``, which parts it computed and where
    the others came from (the replaced league's provenance, ``kept_from``)."""
    return _provenance_text(json.loads((Path(folder) / "provenance.json").read_text()))


def _provenance_text(data: dict[str, Any], subject: str = "It") -> str:
    machine = data.get("machine", {})
    load = data.get("load_average_start")
    seconds = float(data.get("wall_time_s", math.nan))
    reused = int(data.get("parts_reused", 0))
    loaded = f", load average {load[0]:.1f} at its start" if load else ""
    where = (f"on `{machine.get('host', '?')}` ({machine.get('cpus', '?')} cores, {machine.get('platform', '?')}, "
             f"Python {machine.get('python', '?')}) in {seconds / 60:.1f} min{loaded}")
    recomputed = data.get("recomputed")
    if recomputed:
        names = ", ".join(f"`{name}`" for name in recomputed)
        earlier = len(recomputed) - int(data.get("parts_computed", len(recomputed)))
        resumed = f" ({earlier} of them in an earlier invocation, interrupted)" if earlier > 0 else ""
        kept = data.get("kept_from")
        before = f" {_provenance_text(kept, 'That league')}" if kept else ""
        return (f"{subject} recomputed {len(recomputed)} judging parts ({names}) {where}{resumed}, and kept the other "
                f"{reused - max(earlier, 0)} parts from the league output it replaced.{before}")
    parts = f"; {reused} of its parts were computed before an interruption and reused" if reused else ""
    return f"{subject} ran {where}{parts}."
