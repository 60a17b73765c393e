"""The files of a league's finished parts in ``OUT.partial/``: their names, their text, reading one back.

The runner (:mod:`nftsm.studies.league.runner`) writes a part as it finishes and reads the
finished ones back on resuming; :mod:`nftsm.studies.league.recompute` writes them from a
finished league's output. Both name and write them here.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from nftsm.studies.league.spec import Entrant


def league_json(value: Any) -> str:
    """The JSON text of a part or an output file (sorted keys, NaN allowed)."""
    return json.dumps(value, indent=1, allow_nan=True, sort_keys=True) + "\n"


def tune_part_path(partial: Path, entrant: Entrant) -> Path:
    """The file of an entrant's tuning part in ``OUT.partial/``."""
    return partial / f"tune-{entrant.index:03d}.json"


def judge_part_path(partial: Path, entrant: Entrant, family: str) -> Path:
    """The file of an entrant's judging part on ``family`` in ``OUT.partial/``."""
    return partial / f"judge-{entrant.index:03d}-{family}.json"


def judge_part_text(entrant: Entrant, family: str, rows: list[dict]) -> str:
    """The text of a judging part's file: its entrant, family and rows."""
    return league_json({"entrant": entrant.name, "family": family, "rows": rows})


def read_part(path: Path) -> dict | None:
    """A part file's content; None when it is absent or unreadable (a part to compute again)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None
