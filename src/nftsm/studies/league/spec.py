"""The league spec: pydantic models of a league TOML file, :func:`parse_league` and :func:`load_league`.

A *league* tunes every entrant with one budget (the same trials, objective, constraints and
training conditions) and judges the tuned and the untuned gains on held-out condition families.

League file
-----------
.. code-block:: toml

    name = "quick-league"                 # required
    description = "free text"
    scenario = "paper-sine"               # a shipped scenario name or a TOML path (relative to this file)
    families = ["nominal", "disturbance"] # held-out families (nftsm.studies.league.families)

    [overrides]                           # dotted keys applied to the scenario first
    "simulation.duration" = 5.0

    [tuning]
    trials = 30                           # optimiser trials per entrant, the same for every entrant
    conditions = 8                        # training conditions (tune.default_conditions)
    seed = 0                              # the training seed's root
    objective = "league_cost"             # default; or any metric (itae_pose, max_abs_tau, ...)
    torque_rate_weight = 0.05             # w of league_cost = itae_pose + w * torque_rate
    aggregate = "mean"                    # or "max" over the training conditions
    constraints = ["max_abs_tau<=5"]      # every training condition; a diverged run is always infeasible

    [judging]
    runs = 20                             # runs per family
    seed = 1                              # the judging seeds' root
    resamples = 2000                      # bootstrap resamples of each interval
    confidence = 0.95
    untuned_runs = 10                     # optional: a tuned entrant's own gains on the first 10 runs only
    [judging.per_family.encoders]         # optional: fewer runs or a shorter run for one family
    runs = 10
    duration = 2.0

    [[entrant]]
    name = "nftsm"
    overrides = { "controller.kind" = "nftsm" }
    params = ["k1", "k2", "k3", "alpha", "beta=0.1:10"]   # tune.py short names or dotted keys, optional ranges

An entrant without ``params`` is judged with its own gains only (untuned).

Derived metrics
---------------
``torque_rate = chattering_tau1 + chattering_tau2``: the chattering index of each wheel torque is
its total variation per second on the 1 ms grid (:func:`nftsm.metrics.chattering_index`), i.e.
the mean absolute torque rate (N m/s) on that grid; their sum measures how fast the torques move.
``league_cost = itae_pose + torque_rate_weight * torque_rate``: the tracking error (ITAE of the
pose error, :data:`nftsm.studies.sweep.chunks.DERIVED_METRICS`) plus a torque-rate penalty.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, ValidationError, field_validator

from nftsm.errors import LeagueError, ScenarioError, TuneError
from nftsm.scenario.schema import Scenario, list_scenarios, load_scenario
from nftsm.studies.league.families import FAMILIES, TRAINING, get_family
from nftsm.studies.sweep.chunks import METRIC_ALIASES, add_derived_metrics, resolve_metric
from nftsm.studies.sweep.spec import _flatten
from nftsm.studies.tune import parse_constraint, search_params
from nftsm.validation import SpecModel, format_validation_error

LEAGUE_METRICS = ("torque_rate", "league_cost")
"""The metrics the league adds to every run's row (see the module docstring)."""

DEFAULT_TORQUE_RATE_WEIGHT = 0.05
"""Default ``w`` of ``league_cost``: on ``paper-sine`` a torque rate of a few N m/s then weighs
about as much as a tenth of the ITAE of a 5 s run."""

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


def add_league_metrics(row: dict[str, float], weight: float) -> dict[str, float]:
    """``row`` with :data:`LEAGUE_METRICS` added (NaN when a component is NaN or missing).

    Parameters
    ----------
    row : dict
        A metric row of :func:`~nftsm.simulation.batch.simulate_metrics`.
    weight : float
        ``torque_rate_weight``.

    Returns
    -------
    dict
    """
    out = add_derived_metrics(row)
    rate = float(out.get("chattering_tau1", math.nan)) + float(out.get("chattering_tau2", math.nan))
    out["torque_rate"] = rate
    out["league_cost"] = float(out.get("itae_pose", math.nan)) + weight * rate
    return out


def known_metrics() -> list[str]:
    """Every metric a league run's row has: :data:`~nftsm.simulation.batch.METRIC_KEYS`, the derived ones and :data:`LEAGUE_METRICS`."""
    from nftsm.simulation.batch import METRIC_KEYS

    return list(add_league_metrics(dict.fromkeys(METRIC_KEYS, 0.0), 1.0))




def _at_least(name: str, value: int, low: int) -> int:
    if value < low:
        raise ValueError(f"{name} must be an integer >= {low}; got {name}={value}")
    return value


class TuningSpec(SpecModel):
    """``[tuning]``: one budget for every entrant."""

    trials: int = Field(30, description="Optimiser trials per entrant (the first is the entrant's own gains), >= 1.")
    conditions: int = Field(8, description="Training conditions (tune.default_conditions), >= 1.")
    seed: int = Field(0, description="Root of the training seed, >= 0.")
    objective: str = Field("league_cost", description="Metric minimised (league_cost, or any metric or alias).")
    torque_rate_weight: float = Field(DEFAULT_TORQUE_RATE_WEIGHT, description="w of league_cost = itae_pose + w * torque_rate, >= 0.")
    aggregate: Literal["mean", "max"] = Field("mean", description="The objective over the training conditions.")
    constraints: tuple[str, ...] = Field((), description="METRIC<=VALUE or METRIC>=VALUE, in every training condition.")

    @field_validator("trials", "conditions")
    @classmethod
    def _check_count(cls, value: int, info) -> int:
        return _at_least(info.field_name, value, 1)

    @field_validator("seed")
    @classmethod
    def _check_seed(cls, value: int, info) -> int:
        return _at_least(info.field_name, value, 0)

    @field_validator("torque_rate_weight")
    @classmethod
    def _check_weight(cls, value: float) -> float:
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"torque_rate_weight must be a finite number >= 0; got torque_rate_weight={value!r}")
        return value

    @field_validator("objective")
    @classmethod
    def _check_objective(cls, value: str) -> str:
        known = known_metrics()
        if resolve_metric(value) not in known:
            raise ValueError(f"unknown metric {value!r}; allowed: {', '.join(sorted(known))} "
                             f"(aliases: {', '.join(f'{a}={m}' for a, m in METRIC_ALIASES.items())})")
        return value

    @field_validator("constraints")
    @classmethod
    def _check_constraints(cls, value):
        known = known_metrics()
        for text in value:
            try:
                constraint = parse_constraint(text)
            except TuneError as error:
                raise ValueError(str(error)) from None
            if constraint.metric not in known:
                raise ValueError(f"constraint {text!r}: unknown metric {constraint.metric!r}; allowed: {', '.join(sorted(known))}")
        return value


class FamilyJudging(SpecModel):
    """``[judging.per_family.<family>]``: this family's runs and duration, when not the league's."""

    runs: int | None = Field(None, description="Runs of this family, >= 2 (default: [judging] runs).")
    duration: float | None = Field(None, description="simulation.duration of this family's runs (s), > 0 (default: the scenario's).")

    @field_validator("runs")
    @classmethod
    def _check_runs(cls, value):
        return None if value is None else _at_least("runs", value, 2)

    @field_validator("duration")
    @classmethod
    def _check_duration(cls, value):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"duration must be a finite number > 0 (s); got duration={value!r}")
        return value


class JudgingSpec(SpecModel):
    """``[judging]``: how many held-out runs, and the statistics' settings."""

    runs: int = Field(20, description="Runs per family, >= 2 (a bootstrap needs two).")
    seed: int = Field(1, description="Root of the judging seeds, >= 0.")
    resamples: int = Field(2000, description="Bootstrap resamples per interval, >= 100.")
    confidence: float = Field(0.95, description="Two-sided confidence of the intervals, in (0, 1).")
    per_family: dict[str, FamilyJudging] = Field(default_factory=dict, description="Family name -> its own runs or duration.")
    untuned_runs: int | None = Field(
        None, description="Runs per family of a tuned entrant's own gains: the first this many of the family's runs, >= 2 "
        "(default: all of them).")

    @field_validator("runs")
    @classmethod
    def _check_runs(cls, value: int) -> int:
        return _at_least("runs", value, 2)

    @field_validator("untuned_runs")
    @classmethod
    def _check_untuned_runs(cls, value):
        return None if value is None else _at_least("untuned_runs", value, 2)

    @field_validator("seed")
    @classmethod
    def _check_seed(cls, value: int) -> int:
        return _at_least("seed", value, 0)

    @field_validator("resamples")
    @classmethod
    def _check_resamples(cls, value: int) -> int:
        return _at_least("resamples", value, 100)

    @field_validator("confidence")
    @classmethod
    def _check_confidence(cls, value: float) -> float:
        if not 0.0 < value < 1.0:
            raise ValueError(f"confidence must be a number in (0, 1); got confidence={value!r}")
        return value

    @field_validator("per_family")
    @classmethod
    def _check_families(cls, value):
        unknown = [name for name in value if name not in FAMILIES]
        if unknown:
            raise ValueError(f"unknown family {', '.join(map(repr, unknown))}; known families: {', '.join(FAMILIES)}")
        return value

    def runs_of(self, family: str) -> int:
        """The number of runs of ``family``."""
        own = self.per_family.get(family)
        return own.runs if own is not None and own.runs is not None else self.runs

    def untuned_runs_of(self, family: str) -> int:
        """The number of runs of ``family`` that judge a tuned entrant's own gains (the first of its runs)."""
        runs = self.runs_of(family)
        return runs if self.untuned_runs is None else min(self.untuned_runs, runs)

    def duration_of(self, family: str) -> float | None:
        """The ``simulation.duration`` of ``family``'s runs, or None for the scenario's."""
        own = self.per_family.get(family)
        return None if own is None else own.duration


class EntrantSpec(SpecModel):
    """``[[entrant]]``: a law (and its settings) entered in the league."""

    name: str = Field(description="Unique name (letters, digits, _ . + -).")
    overrides: dict[str, Any] = Field(default_factory=dict, description="Dotted keys selecting the entrant (controller.kind, ...).")
    params: tuple[str, ...] = Field((), description="Tuned parameters: short names or dotted keys, optionally NAME=LOW:HIGH[:log|linear].")

    @field_validator("name")
    @classmethod
    def _check_name(cls, value: str) -> str:
        if not _NAME.match(value):
            raise ValueError(f"name must be letters, digits and _ . + - (starting with a letter or digit); got name={value!r}")
        return value

    @field_validator("overrides", mode="before")
    @classmethod
    def _flatten_overrides(cls, raw):
        return _flatten(raw, lambda v: not isinstance(v, dict), "overrides")

    @property
    def param_names(self) -> list[str]:
        """The tuned parameters' names (without ranges)."""
        return [text.partition("=")[0].strip() for text in self.params]

    @property
    def ranges(self) -> list[str]:
        """The ``NAME=LOW:HIGH`` items of :attr:`params`."""
        return [text.strip() for text in self.params if "=" in text]


class LeagueSpec(SpecModel):
    """A validated league file. Build with :func:`parse_league` or :func:`load_league`."""

    name: str = Field(description="Short name of the league.")
    description: str = Field("", description="Free text.")
    scenario: str = Field(description="Base scenario: a shipped name or a TOML path (relative to the league file).")
    overrides: dict[str, Any] = Field(default_factory=dict, description="Dotted-key overrides applied to the scenario.")
    families: tuple[str, ...] = Field(description="Held-out families to judge on (nftsm.studies.league.families).")
    tuning: TuningSpec = TuningSpec()
    judging: JudgingSpec = JudgingSpec()
    entrant: tuple[EntrantSpec, ...] = Field(description="The entrants ([[entrant]] tables), at least one.")

    @field_validator("overrides", mode="before")
    @classmethod
    def _flatten_overrides(cls, raw):
        return _flatten(raw, lambda v: not isinstance(v, dict), "overrides")

    @field_validator("families")
    @classmethod
    def _check_families(cls, value):
        if not value:
            raise ValueError(f"families must name at least one family; known families: {', '.join(FAMILIES)}")
        unknown = [name for name in value if name not in FAMILIES]
        if unknown:
            note = f" ({TRAINING!r} is the tuning's own conditions, never judged)" if TRAINING in unknown else ""
            raise ValueError(f"unknown family {', '.join(map(repr, unknown))}{note}; known families: {', '.join(FAMILIES)}")
        repeated = sorted({name for name in value if value.count(name) > 1})
        if repeated:
            raise ValueError(f"family {', '.join(map(repr, repeated))} is named twice; name each family once")
        return value

    @field_validator("entrant")
    @classmethod
    def _check_entrants(cls, value):
        if not value:
            raise ValueError("a league needs at least one [[entrant]]; got none")
        names = [e.name for e in value]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"entrant name {', '.join(map(repr, repeated))} is used twice; entrant names must be unique")
        return value


def parse_league(data: dict[str, Any]) -> LeagueSpec:
    """Validate a league given as a (TOML-shaped) dict.

    Raises
    ------
    LeagueError
        Naming each bad field, its value and what is allowed.
    """
    if not isinstance(data, dict):
        raise LeagueError(f"a league is a table of fields (name, scenario, families, [[entrant]], ...); got {type(data).__name__}")
    try:
        return LeagueSpec.model_validate(data)
    except ValidationError as error:
        raise LeagueError(format_validation_error(error, "invalid league", LeagueSpec)) from None


@dataclass(frozen=True)
class Entrant:
    """An entrant resolved against the league's scenario.

    Attributes
    ----------
    index : int
        Its place in the spec.
    spec : EntrantSpec
    scenario : Scenario
        The league's scenario with the entrant's overrides.
    """

    index: int
    spec: EntrantSpec
    scenario: Scenario

    @property
    def name(self) -> str:
        """The entrant's name."""
        return self.spec.name

    @property
    def tuned(self) -> bool:
        """Whether it names parameters to tune."""
        return bool(self.spec.params)


@dataclass(frozen=True)
class League:
    """A league ready to run: its spec, the resolved scenario and entrants, where it came from.

    Attributes
    ----------
    spec : LeagueSpec
    base : Scenario
        The scenario with the league's overrides.
    entrants : tuple of Entrant
    source : str
        Shipped name or path of the league file (``"<dict>"`` for a dict).
    text : str
        The league file's text (a TOML rendering of the spec for a dict).
    """

    spec: LeagueSpec
    base: Scenario
    entrants: tuple[Entrant, ...]
    source: str = "<dict>"
    text: str = ""

    @property
    def spec_hash(self) -> str:
        """SHA-256 of everything that decides the league's runs: the spec and the resolved scenarios."""
        document = {
            "spec": self.spec.model_dump(mode="json"),
            "base": self.base.to_dict(),
            "entrants": [e.scenario.to_dict() for e in self.entrants],
        }
        return hashlib.sha256(json.dumps(document, sort_keys=True, default=str).encode()).hexdigest()

    def family_scenario(self, scenario: Scenario, family: str) -> Scenario:
        """``scenario`` with the family's duration, if ``[judging.per_family]`` sets one."""
        duration = self.spec.judging.duration_of(family)
        return scenario if duration is None else scenario.with_overrides({"simulation.duration": duration})


def list_leagues() -> list[str]:
    """Names of the shipped league specs (``scenario/shipped/leagues/*.toml``)."""
    from importlib import resources

    folder = resources.files("nftsm.scenario.shipped").joinpath("leagues")
    if not folder.is_dir():
        return []
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml"))


def load_league(source: str | Path | dict[str, Any] | LeagueSpec) -> League:
    """Load a league by shipped name, TOML path, dict or spec; resolve its scenario, entrants and parameters.

    Parameters
    ----------
    source : str, Path, dict or LeagueSpec
        A shipped league name (``"quick-league"``), a TOML path, a dict or a parsed spec.

    Returns
    -------
    League

    Raises
    ------
    LeagueError
        A bad field (named, with its value and what is allowed), an unknown scenario, an
        entrant whose overrides make no valid scenario, or a parameter that cannot be tuned.
    """
    from importlib import resources

    from nftsm.files import parse_toml, read_text

    folder = Path.cwd()
    if isinstance(source, LeagueSpec):
        spec, name, text = source, "<spec>", ""
    elif isinstance(source, dict):
        spec, name, text = parse_league(source), "<dict>", ""
    elif isinstance(source, (str, Path)):
        name = str(source)
        if name in list_leagues():
            text = resources.files("nftsm.scenario.shipped").joinpath("leagues").joinpath(f"{name}.toml").read_text()
        elif Path(source).is_file():
            text = read_text(source, LeagueError, "league")
            folder = Path(source).resolve().parent
        else:
            raise LeagueError(f"league {name!r} is neither a shipped league ({', '.join(list_leagues()) or 'none'}) nor a readable file; check the path")
        spec = parse_league(parse_toml(text, LeagueError, "league", name))
    else:
        raise LeagueError(f"a league is a shipped name, a TOML path, a dict or a LeagueSpec; got {type(source).__name__} {source!r:.80}")
    if not text:
        import tomli_w

        text = tomli_w.dumps(spec.model_dump(mode="json", exclude_none=True))
    scenario_source: str | Path = spec.scenario
    if spec.scenario not in list_scenarios():
        scenario_source = Path(spec.scenario) if Path(spec.scenario).is_absolute() else folder / spec.scenario
    try:
        base = load_scenario(scenario_source, spec.overrides)
    except ScenarioError as error:
        raise LeagueError(f"scenario {spec.scenario!r} with overrides: {error}") from None
    entrants = []
    for index, entrant in enumerate(spec.entrant):
        where = f"entrant[{index}] ({entrant.name!r})"
        try:
            scenario = base.with_overrides(entrant.overrides)
        except ScenarioError as error:
            raise LeagueError(f"{where}.overrides {entrant.overrides}: {error}") from None
        if entrant.params:
            try:
                search_params(scenario, entrant.param_names, entrant.ranges)
            except TuneError as error:
                raise LeagueError(f"{where}.params {list(entrant.params)}: {error}") from None
        for family in spec.families:
            duration = spec.judging.duration_of(family)
            try:  # one draw of the family: the entrant can run it (sensed families need a speed-loop law)
                judged = scenario.with_overrides({} if duration is None else {"simulation.duration": duration})
                judged.with_overrides(get_family(family).draw(judged, np.random.default_rng(0), 1)[0])
            except ScenarioError as error:
                raise LeagueError(f"{where} cannot run the family {family!r}: {error}") from None
        entrants.append(Entrant(index=index, spec=entrant, scenario=scenario))
    return League(spec=spec, base=base, entrants=tuple(entrants), source=name, text=text)
