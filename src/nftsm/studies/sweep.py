"""Parameter sweeps and Monte Carlo studies: sweep files, run expansion, execution, resume, summary.

A *sweep file* (TOML) names a base scenario and the scenario fields to vary. Every run is the
base scenario plus dotted-key overrides; its row (run index, the values varied, and every metric
of :func:`nftsm.simulation.batch.simulate_metrics`) goes into a Parquet table.

Sweep file
----------
.. code-block:: toml

    name = "gains-vs-mass"            # required
    description = "free text"
    base = "paper-sine"               # a shipped scenario name or a TOML path (relative to this file)
    seed = 7                          # seeds every random draw (default 0)

    [base_overrides]                  # dotted keys applied to the base first
    "disturbance.kind" = "paper"
    "simulation.duration" = 10.0

    [grid]                            # cartesian product of lists (the outer loop)
    "kinematic.k1" = [0.5, 1.0, 2.0]
    "kinematic.k2" = { low = 0.5, high = 8.0, num = 5, scale = "log" }   # geomspace / linspace
    "controller.kind" = ["nftsm", "pi_smc"]
    "initial_error.pose" = [[0.1, -0.2, -0.1], [0.3, 0.3, 0.3]]          # whole vectors

    # at most one sampler: [random], [latin_hypercube] or [monte_carlo] (the inner loop)
    [random]                          # independent uniform (or log-uniform) draws
    n = 64
    [random.params]
    "controller.nftsm.alpha" = { low = 0.1, high = 10.0, scale = "log" }

    [latin_hypercube]                 # scipy.stats.qmc.LatinHypercube over the same kind of ranges
    n = 64
    [latin_hypercube.params]
    "controller.nftsm.beta" = { low = 0.5, high = 2.0 }

    [monte_carlo]                     # distributions
    n = 1000
    [monte_carlo.params]
    "robot.m" = { dist = "uniform", low = 0.8, high = 1.2, relative = true }   # x base value
    "robot.I" = { dist = "normal", mean = 1.0, std = 0.05 }
    "estimator.seed" = { dist = "integers", low = 0, high = 1000000 }         # high exclusive
    "controller.kind" = { dist = "choice", values = ["nftsm", "pi_smc"] }
    "initial_error.pose" = [ { dist = "normal", mean = 0.1, std = 0.05 }, 0.0,  # per component;
                             { dist = "loguniform", low = 0.01, high = 0.5 } ]  # a number is fixed

    [summary]                         # what the summary ranks and tabulates
    objective = "itae_pose"           # any metric column, or itae/iae/ise (= *_pose)
    direction = "minimize"            # or "maximize"
    best = 10
    metrics = ["itae_pose", "settle_pose", "max_abs_tau"]

Keys may also be written as TOML tables (``[grid.kinematic] k1 = [...]``). A scalar range or
distribution given for a vector field (``initial_error.pose``) is drawn independently for each
component; a ``choice`` whose values are lists picks whole vectors.

Runs and seeds
--------------
With ``G`` grid points and ``S`` samples there are ``G * S`` runs; run ``i`` is grid point
``i // S`` (last grid axis fastest) and sample ``i % S``. A sample's draws depend only on the
sweep seed, the sample index and the field's key (``numpy.random.SeedSequence(seed,
spawn_key=(section, sample, key))``), so every grid point sees the same conditions (common random
numbers), and adding a field leaves the draws of the others unchanged. Latin hypercube samples are
drawn jointly from the seed. Nothing depends on chunking, workers or execution order.

Output folder
-------------
``plan.json`` (the resolved plan and its hash), ``sweep.toml`` (the sweep as given),
``parts/runs-START-STOP.parquet`` (one per finished chunk, written atomically), ``runs.parquet``
(all requested runs, merged atomically), ``summary.md`` and ``figures/*.png``. An interrupted
sweep resumes with ``resume=True``: finished chunks are kept and not redone.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import math
import re
import shutil
import time
import tomllib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from nftsm.errors import SweepError, SweepInterrupted
from nftsm.scenario.schema import Scenario, ScenarioError, format_validation_error, list_scenarios, load_scenario, parse_override

FORMAT_VERSION = 1
DEFAULT_CHUNK_SIZE = 100
MAX_RUNS = 50_000_000

#: Derived metrics added to every row: name -> (how, component metrics).
DERIVED_METRICS: dict[str, tuple[str, tuple[str, ...]]] = {
    "itae_pose": ("sum", ("itae_x_e", "itae_y_e", "itae_theta_e")),
    "iae_pose": ("sum", ("iae_x_e", "iae_y_e", "iae_theta_e")),
    "ise_pose": ("sum", ("ise_x_e", "ise_y_e", "ise_theta_e")),
    "itae_speed": ("sum", ("itae_e1", "itae_e2")),
    "settle_pose": ("max", ("settle_x_e", "settle_y_e", "settle_theta_e")),
    "settle_speed": ("max", ("settle_e1", "settle_e2")),
}

#: Short objective names accepted wherever a metric is named.
METRIC_ALIASES = {"itae": "itae_pose", "iae": "iae_pose", "ise": "ise_pose", "settle": "settle_pose"}

#: Metrics tabulated (quantiles) and plotted (histograms) by default.
KEY_METRICS = (
    "itae_pose",
    "iae_pose",
    "settle_pose",
    "settle_speed",
    "max_abs_tau",
    "effort",
    "chattering_tau1",
    "chattering_tau2",
)

INDEX_COLUMNS = ("run", "grid_point", "sample")

_KEY_PATTERN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_PART_PATTERN = re.compile(r"^runs-(\d+)-(\d+)\.parquet$")
_SALT = {"random": 1, "monte_carlo": 2, "latin_hypercube": 3}


# --------------------------------------------------------------------------------------------
# Schema
# --------------------------------------------------------------------------------------------


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    @model_validator(mode="before")
    @classmethod
    def _known_fields(cls, data):
        if isinstance(data, dict):
            unknown = [key for key in data if key not in cls.model_fields]
            if unknown:
                allowed = ", ".join(cls.model_fields)
                raise ValueError(f"unknown field {', '.join(map(repr, unknown))}; allowed fields here: {allowed}")
        return data


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number; got {name}={value!r}")
    return value


class RangeSpec(_Spec):
    """A continuous range ``[low, high)`` of the ``random`` and ``latin_hypercube`` samplers."""

    low: float = Field(description="Lower end, finite.")
    high: float = Field(description="Upper end, finite, > low.")
    scale: Literal["linear", "log"] = Field("linear", description="'log': uniform in log space (needs low > 0).")

    @model_validator(mode="after")
    def _check(self):
        _finite("low", self.low)
        _finite("high", self.high)
        if not self.low < self.high:
            raise ValueError(f"bad range: low must be < high; got low={self.low!r}, high={self.high!r}")
        if self.scale == "log" and self.low <= 0:
            raise ValueError(f"bad range: scale='log' needs low > 0; got low={self.low!r}")
        return self

    def transform(self, u: np.ndarray) -> np.ndarray:
        """Map unit-interval samples ``u`` onto the range."""
        if self.scale == "log":
            return np.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        return self.low + u * (self.high - self.low)


class GridRangeSpec(_Spec):
    """``num`` grid values from ``low`` to ``high`` inclusive (numpy linspace or geomspace)."""

    low: float = Field(description="First value.")
    high: float = Field(description="Last value, > low.")
    num: int = Field(description="Number of values, >= 2.")
    scale: Literal["linear", "log"] = Field("linear", description="'log': geometric spacing (needs low > 0).")

    @model_validator(mode="after")
    def _check(self):
        _finite("low", self.low)
        _finite("high", self.high)
        if not self.low < self.high:
            raise ValueError(f"bad range: low must be < high; got low={self.low!r}, high={self.high!r}")
        if self.num < 2:
            raise ValueError(f"num must be >= 2 (for one value write a list); got num={self.num}")
        if self.scale == "log" and self.low <= 0:
            raise ValueError(f"bad range: scale='log' needs low > 0; got low={self.low!r}")
        return self

    def values(self) -> list[float]:
        """The grid values, as Python floats."""
        space = np.geomspace if self.scale == "log" else np.linspace
        return [float(v) for v in space(self.low, self.high, self.num)]


class Uniform(_Spec):
    """``uniform(low, high)``; with ``relative = true`` a factor on the base value."""

    dist: Literal["uniform"] = "uniform"
    low: float
    high: float
    relative: bool = False

    @model_validator(mode="after")
    def _check(self):
        _finite("low", self.low)
        _finite("high", self.high)
        if not self.low < self.high:
            raise ValueError(f"bad range: low must be < high; got low={self.low!r}, high={self.high!r}")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        """One draw."""
        return float(rng.uniform(self.low, self.high))


class LogUniform(_Spec):
    """``loguniform(low, high)``: uniform in log space, ``0 < low < high``."""

    dist: Literal["loguniform"] = "loguniform"
    low: float
    high: float
    relative: bool = False

    @model_validator(mode="after")
    def _check(self):
        _finite("low", self.low)
        _finite("high", self.high)
        if not 0 < self.low < self.high:
            raise ValueError(f"bad range: loguniform needs 0 < low < high; got low={self.low!r}, high={self.high!r}")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        """One draw."""
        return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))


class Normal(_Spec):
    """``normal(mean, std)``, ``std > 0``; with ``relative = true`` a factor on the base value."""

    dist: Literal["normal"] = "normal"
    mean: float
    std: float
    relative: bool = False

    @model_validator(mode="after")
    def _check(self):
        _finite("mean", self.mean)
        _finite("std", self.std)
        if not self.std > 0:
            raise ValueError(f"std must be > 0; got std={self.std!r}")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        """One draw."""
        return float(rng.normal(self.mean, self.std))


class Integers(_Spec):
    """``integers(low, high)``: a uniform integer with ``low <= value < high`` (e.g. seeds)."""

    dist: Literal["integers"] = "integers"
    low: int
    high: int

    @model_validator(mode="after")
    def _check(self):
        if not self.low < self.high:
            raise ValueError(f"bad range: low must be < high (high is excluded); got low={self.low!r}, high={self.high!r}")
        return self

    def draw(self, rng: np.random.Generator) -> int:
        """One draw."""
        return int(rng.integers(self.low, self.high))


class Choice(_Spec):
    """``choice(values)``: one of the values, equally likely (values may be whole vectors)."""

    dist: Literal["choice"] = "choice"
    values: list[Any]

    @field_validator("values")
    @classmethod
    def _check_values(cls, values):
        if not values:
            raise ValueError("empty axis: choice needs at least one value; got values=[]")
        _common_kind(values, "values")
        return values

    def draw(self, rng: np.random.Generator):
        """One draw."""
        return self.values[int(rng.integers(len(self.values)))]


_DISTRIBUTIONS: dict[str, type[_Spec]] = {
    "uniform": Uniform,
    "loguniform": LogUniform,
    "normal": Normal,
    "choice": Choice,
    "integers": Integers,
}
_DISTRIBUTION_HELP = "uniform(low, high), loguniform(low, high), normal(mean, std), choice(values), integers(low, high)"
Distribution = Uniform | LogUniform | Normal | Choice | Integers


def _common_kind(values: Sequence[Any], name: str) -> str:
    """'number', 'string', 'bool' or 'vector<n>' shared by all values; ValueError otherwise."""
    kinds = {_kind(v) for v in values}
    if len(kinds) != 1:
        raise ValueError(f"{name} mixes kinds of value ({', '.join(sorted(kinds))}); got {list(values)!r}")
    return kinds.pop()


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)):
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return "list"
        return f"vector of {len(value)}"
    return type(value).__name__


def _flatten(raw: Any, is_leaf: Callable[[Any], bool], where: str) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise ValueError(f"{where} must be a table of dotted scenario keys; got {raw!r}")
    out: dict[str, Any] = {}

    def walk(node: dict, prefix: str) -> None:
        for key, value in node.items():
            dotted = f"{prefix}.{key}" if prefix else str(key)
            if isinstance(value, dict) and value and not is_leaf(value):
                walk(value, dotted)
            else:
                out[dotted] = value

    walk(raw, "")
    for key in out:
        if not _KEY_PATTERN.match(key):
            raise ValueError(f"{where}: {key!r} is not a dotted scenario key like \"kinematic.k1\"")
    return out


def _range_leaf(value: Any) -> bool:
    return not isinstance(value, dict) or bool({"low", "high", "scale"} & set(value))


def _grid_leaf(value: Any) -> bool:
    return not isinstance(value, dict) or bool({"low", "high", "num", "scale"} & set(value))


def _dist_leaf(value: Any) -> bool:
    # no scenario table has fields with these names, so such a table is a (maybe bad) distribution
    return not isinstance(value, dict) or bool({"dist", "low", "high", "mean", "std", "values", "relative"} & set(value))


def _short(error: ValidationError) -> str:
    parts = []
    for item in error.errors():
        message = item["msg"].removeprefix("Value error, ")
        location = ".".join(str(p) for p in item["loc"])
        if "got" not in message and item["type"] != "extra_forbidden":
            message = f"{message}; got {item.get('input')!r}"
        parts.append(f"{location}: {message}" if location else message)
    return "; ".join(parts)


def _parse_range(where: str, raw: Any) -> RangeSpec:
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: a range is a table {{ low = ..., high = ..., scale = \"linear\" | \"log\" }}; got {raw!r}")
    try:
        return RangeSpec.model_validate(raw)
    except ValidationError as error:
        raise ValueError(f"{where}: {_short(error)}") from None


def _parse_distribution(where: str, raw: Any) -> Distribution:
    if not isinstance(raw, dict):
        raise ValueError(
            f"{where}: needs a distribution table such as {{ dist = \"uniform\", low = 0.8, high = 1.2 }}; got {raw!r}"
            " (a fixed value belongs in [base_overrides])"
        )
    name = raw.get("dist")
    if name is None:
        raise ValueError(f"{where}: missing 'dist'; allowed distributions: {_DISTRIBUTION_HELP}")
    cls = _DISTRIBUTIONS.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ValueError(f"{where}: unknown distribution dist={name!r}; allowed: {_DISTRIBUTION_HELP}")
    try:
        return cls.model_validate(raw)
    except ValidationError as error:
        raise ValueError(f"{where}: {name}: {_short(error)}") from None


def _parse_components(where: str, raw: Any, parse_one: Callable[[str, Any], Any]):
    """A single spec, or a list of per-component specs / fixed numbers."""
    if isinstance(raw, list):
        if not raw:
            raise ValueError(f"{where}: empty axis: a per-component list needs one entry per component; got []")
        items = []
        for index, item in enumerate(raw):
            if isinstance(item, (int, float)) and not isinstance(item, bool):
                items.append(float(item))
            else:
                items.append(parse_one(f"{where}[{index}]", item))
        if all(isinstance(item, float) for item in items):
            raise ValueError(f"{where}: every component is a fixed number; put fixed values in [base_overrides]; got {raw!r}")
        return tuple(items)
    return parse_one(where, raw)


def _parse_grid_values(where: str, raw: Any) -> list[Any]:
    if isinstance(raw, dict):
        try:
            return GridRangeSpec.model_validate(raw).values()
        except ValidationError as error:
            raise ValueError(f"{where}: {_short(error)}") from None
    if not isinstance(raw, list):
        raise ValueError(f"{where}: a grid axis is a list of values or {{ low, high, num, scale }}; got {raw!r}")
    if not raw:
        raise ValueError(f"{where}: empty axis (no values); got []")
    _common_kind(raw, where)
    seen = set()
    for value in raw:
        marker = json.dumps(value)
        if marker in seen:
            raise ValueError(f"{where}: repeated value {value!r}; each grid value must appear once")
        seen.add(marker)
    return list(raw)


class _SamplerSpec(_Spec):
    n: int = Field(description="Number of samples, >= 1.")

    @field_validator("n")
    @classmethod
    def _check_n(cls, value: int) -> int:
        if not 1 <= value <= MAX_RUNS:
            raise ValueError(f"n must be an integer from 1 to {MAX_RUNS}; got n={value}")
        return value


def _parse_params(raw, leaf, parse):
    """Flatten a ``params`` table and parse each entry (one spec, or one per component)."""
    flat = _flatten(raw, leaf, "params")
    if not flat:
        raise ValueError("empty axes: params names no field to vary")
    return {key: _parse_components(f'"{key}"', value, parse) for key, value in flat.items()}


class RandomSpec(_SamplerSpec):
    """``[random]``: ``n`` independent draws, uniform (or log-uniform) in each range."""

    params: dict[str, RangeSpec | tuple[RangeSpec | float, ...]] = Field(description="Dotted key -> range (or one per component).")

    @field_validator("params", mode="before")
    @classmethod
    def _parse(cls, raw):
        return _parse_params(raw, _range_leaf, _parse_range)


class LatinHypercubeSpec(RandomSpec):
    """``[latin_hypercube]``: ``n`` points of a scrambled Latin hypercube over the ranges."""


class MonteCarloSpec(_SamplerSpec):
    """``[monte_carlo]``: ``n`` runs, each field drawn from its distribution."""

    params: dict[str, Distribution | tuple[Distribution | float, ...]] = Field(description="Dotted key -> distribution (or one per component).")

    @field_validator("params", mode="before")
    @classmethod
    def _parse(cls, raw):
        return _parse_params(raw, _dist_leaf, _parse_distribution)


class SummarySpec(_Spec):
    """``[summary]``: the objective that ranks runs, and the metrics tabulated and plotted."""

    objective: str = Field("itae_pose", description="Metric column (or alias itae, iae, ise, settle) ranking the runs.")
    direction: Literal["minimize", "maximize"] = Field("minimize", description="Whether smaller or larger objective is better.")
    best: int = Field(10, description="How many best runs the summary lists, >= 1.")
    metrics: tuple[str, ...] = Field(KEY_METRICS, description="Metrics whose 5/50/95 % quantiles and histograms are reported.")

    @field_validator("best")
    @classmethod
    def _check_best(cls, value: int) -> int:
        if value < 1:
            raise ValueError(f"best must be >= 1; got best={value}")
        return value

    @field_validator("metrics")
    @classmethod
    def _check_metrics(cls, value):
        if not value:
            raise ValueError("metrics must name at least one metric; got []")
        return value


class SweepSpec(_Spec):
    """A validated sweep file. Build with :func:`parse_sweep` or :func:`load_sweep`."""

    name: str = Field(description="Short name of the sweep.")
    description: str = Field("", description="Free text.")
    base: str = Field(description="Base scenario: a shipped name or a TOML path (relative to the sweep file).")
    base_overrides: dict[str, Any] = Field(default_factory=dict, description="Dotted-key overrides applied to the base.")
    seed: int = Field(0, description="Seed of every random draw, >= 0.")
    grid: dict[str, list[Any]] | None = Field(None, description="Dotted key -> list of values; cartesian product.")
    random: RandomSpec | None = None
    latin_hypercube: LatinHypercubeSpec | None = None
    monte_carlo: MonteCarloSpec | None = None
    summary: SummarySpec = SummarySpec()

    @field_validator("seed")
    @classmethod
    def _check_seed(cls, value: int) -> int:
        if value < 0:
            raise ValueError(f"seed must be a non-negative integer; got seed={value}")
        return value

    @field_validator("base_overrides", mode="before")
    @classmethod
    def _flatten_base(cls, raw):
        return _flatten(raw, lambda v: not isinstance(v, dict), "base_overrides")

    @field_validator("grid", mode="before")
    @classmethod
    def _parse_grid(cls, raw):
        if raw is None:
            return None
        flat = _flatten(raw, _grid_leaf, "grid")
        if not flat:
            raise ValueError("empty axes: [grid] names no field to vary")
        return {key: _parse_grid_values(f'"{key}"', value) for key, value in flat.items()}

    @model_validator(mode="after")
    def _check_sections(self):
        samplers = [name for name in ("random", "latin_hypercube", "monte_carlo") if getattr(self, name) is not None]
        if not samplers and self.grid is None:
            raise ValueError("a sweep needs [grid], [random], [latin_hypercube] or [monte_carlo]; got none")
        if len(samplers) > 1:
            raise ValueError(f"at most one of [random], [latin_hypercube], [monte_carlo] (combine one with [grid]); got {', '.join(samplers)}")
        seen: dict[str, str] = {}
        for section, keys in self.axis_sections():
            for key in keys:
                if key in seen:
                    raise ValueError(f"{key!r} is varied twice, in [{seen[key]}] and [{section}]")
                seen[key] = section
        total = self.n_grid_points * self.n_samples
        if total > MAX_RUNS:
            raise ValueError(f"the sweep has {total} runs; at most {MAX_RUNS} are allowed")
        return self

    def axis_sections(self) -> list[tuple[str, list[str]]]:
        """``(section, keys)`` of each section that varies fields."""
        out = []
        if self.grid is not None:
            out.append(("grid", list(self.grid)))
        if self.sampler is not None:
            out.append((self.sampler_name, list(self.sampler.params)))
        return out

    @property
    def sampler_name(self) -> str | None:
        """'random', 'latin_hypercube', 'monte_carlo' or None."""
        for name in ("random", "latin_hypercube", "monte_carlo"):
            if getattr(self, name) is not None:
                return name
        return None

    @property
    def sampler(self) -> RandomSpec | MonteCarloSpec | None:
        """The sampler section, if any."""
        return getattr(self, self.sampler_name) if self.sampler_name else None

    @property
    def n_grid_points(self) -> int:
        """Number of grid points (1 without a grid)."""
        return math.prod(len(v) for v in self.grid.values()) if self.grid else 1

    @property
    def n_samples(self) -> int:
        """Samples per grid point (1 without a sampler)."""
        return self.sampler.n if self.sampler is not None else 1

    @property
    def n_runs(self) -> int:
        """Total number of runs."""
        return self.n_grid_points * self.n_samples


def parse_sweep(data: dict[str, Any]) -> SweepSpec:
    """Validate a sweep given as a (TOML-shaped) dict.

    Parameters
    ----------
    data : dict

    Returns
    -------
    SweepSpec

    Raises
    ------
    SweepError
        Naming each bad field, its value and what is allowed.
    """
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as error:
        raise SweepError(format_validation_error(error, "invalid sweep")) from None


# --------------------------------------------------------------------------------------------
# Loading and the plan
# --------------------------------------------------------------------------------------------


def list_sweeps() -> list[str]:
    """Names of the shipped sweeps (``scenarios/sweeps/*.toml``)."""
    folder = resources.files("nftsm.scenario.shipped").joinpath("sweeps")
    if not folder.is_dir():
        return []
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml"))


@dataclass(frozen=True)
class Sweep:
    """A sweep ready to expand: its spec, the resolved base scenario and where it came from.

    Attributes
    ----------
    spec : SweepSpec
    base : Scenario
        The base scenario with ``base_overrides`` (and any extra overrides) applied.
    source : str
        Shipped name or path of the sweep file (``"<dict>"`` for a dict).
    text : str
        The sweep file's text ('' for a dict).
    """

    spec: SweepSpec
    base: Scenario
    source: str = "<dict>"
    text: str = ""

    @property
    def plan_hash(self) -> str:
        """SHA-256 of everything that decides the runs and their results (not name or summary)."""
        return _plan_hash(self.spec, self.base)

    def plan(self) -> Plan:
        """Expand into runs (see :func:`build_plan`)."""
        return build_plan(self)


def load_sweep(source: str | Path | dict[str, Any], base_overrides: dict[str, Any] | Sequence[str] | None = None) -> Sweep:
    """Load a sweep by shipped name, TOML path or dict, resolve its base and check every axis.

    Parameters
    ----------
    source : str, Path or dict
        A shipped sweep name (``"paper-gains"``), a TOML path or a dict.
    base_overrides : dict or list of str, optional
        Extra dotted-key overrides of the base scenario (after the file's ``[base_overrides]``).

    Returns
    -------
    Sweep

    Raises
    ------
    SweepError
        Bad sweep file, unknown base scenario, or an axis that is not a valid scenario field.
    """
    folder = Path.cwd()
    if isinstance(source, dict):
        data, name, text = source, "<dict>", ""
    else:
        name = str(source)
        if name in list_sweeps():
            text = resources.files("nftsm.scenario.shipped").joinpath("sweeps").joinpath(f"{name}.toml").read_text()
        elif Path(source).is_file():
            text = Path(source).read_text()
            folder = Path(source).resolve().parent
        else:
            raise SweepError(f"sweep {name!r} is neither a shipped sweep ({', '.join(list_sweeps()) or 'none'}) nor a readable file")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise SweepError(f"sweep {name}: not valid TOML: {error}") from None
    spec = parse_sweep(data)
    extra = base_overrides or {}
    if not isinstance(extra, dict):
        extra = dict(parse_override(item) for item in extra)
    if extra:
        spec = spec.model_copy(update={"base_overrides": {**spec.base_overrides, **extra}})
    base_source: str | Path = spec.base
    if spec.base not in list_scenarios():
        candidate = Path(spec.base) if Path(spec.base).is_absolute() else folder / spec.base
        base_source = candidate
    try:
        base = load_scenario(base_source, spec.base_overrides)
    except ScenarioError as error:
        raise SweepError(f"base scenario {spec.base!r} with base_overrides: {error}") from None
    sweep = Sweep(spec=spec, base=base, source=name, text=text)
    _check_axes(sweep)
    return sweep


def _field_value(data: dict[str, Any], key: str) -> Any:
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _check_axes(sweep: Sweep) -> None:
    """Build one scenario per axis with a representative value; name the axis on failure."""
    base_dict = sweep.base.to_dict()
    for section, keys in sweep.spec.axis_sections():
        for key in keys:
            where = f'[{section}] "{key}"'
            current = _field_value(base_dict, key)
            if current is None or isinstance(current, dict):
                raise SweepError(f"{where}: not a scenario field; {_nearest_fields(base_dict, key)}")
            width = len(current) if isinstance(current, list) else None
            if section == "grid":
                values = sweep.spec.grid[key]
            else:
                spec = sweep.spec.sampler.params[key]
                _check_shape(where, spec, width)
                _check_relative(where, spec, current)
                values = [_representative(spec, current, width)]
            for value in values:
                if width is not None and not (isinstance(value, list) and len(value) == width):
                    raise SweepError(f"{where}: the field is a vector of {width}; each value must be a list of {width} numbers; got {value!r}")
                try:
                    sweep.base.with_overrides({key: value})
                except ScenarioError as error:
                    raise SweepError(f"{where} = {value!r} is not allowed: {error}") from None


def _nearest_fields(base_dict: dict[str, Any], key: str) -> str:
    parts = key.split(".")
    node: Any = base_dict
    for depth, part in enumerate(parts):
        if not isinstance(node, dict) or part not in node:
            table = ".".join(parts[:depth]) or "the scenario"
            fields = sorted(node) if isinstance(node, dict) else []
            return f"fields of {table}: {', '.join(fields)}" if fields else f"{'.'.join(parts[:depth])} is a value, not a table"
        node = node[part]
    return f"{key} is a table; name one of its fields: {', '.join(sorted(node))}" if isinstance(node, dict) else ""


def _check_shape(where: str, spec, width: int | None) -> None:
    if isinstance(spec, tuple):
        if width is None:
            raise SweepError(f"{where}: per-component specs need a vector field; this field is a scalar; got {len(spec)} components")
        if len(spec) != width:
            raise SweepError(f"{where}: the field has {width} components; got {len(spec)} component specs")
    elif isinstance(spec, Choice) and width is not None:
        kind = _common_kind(spec.values, "values")
        if kind.startswith("vector") and kind != f"vector of {width}":
            raise SweepError(f"{where}: choice values must be lists of {width} numbers (or numbers); got {spec.values!r}")


def _check_relative(where: str, spec, current) -> None:
    parts = spec if isinstance(spec, tuple) else (spec,)
    if not any(getattr(part, "relative", False) for part in parts):
        return
    values = current if isinstance(current, list) else [current]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise SweepError(f"{where}: relative = true multiplies the base value, which must be a number; got {current!r}")


def _representative(spec, current, width):
    def one(item, base_value):
        if isinstance(item, float):
            return item
        if isinstance(item, (RangeSpec, Uniform, LogUniform)):
            value = item.low
        elif isinstance(item, Normal):
            value = item.mean
        elif isinstance(item, Integers):
            value = item.low
        elif isinstance(item, Choice):
            value = item.values[0]
        else:  # pragma: no cover - exhaustive
            raise TypeError(item)
        return base_value * value if getattr(item, "relative", False) else value

    if isinstance(spec, tuple):
        return [one(item, current[i]) for i, item in enumerate(spec)]
    if width is not None:
        if isinstance(spec, Choice) and isinstance(spec.values[0], list):
            return list(spec.values[0])
        return [one(spec, current[i]) for i in range(width)]
    return one(spec, current)


@dataclass(frozen=True)
class ParamColumn:
    """One column of varied values: a scalar field, or one component of a vector field.

    Attributes
    ----------
    name : str
        Column name: the dotted key, with ``[i]`` for component ``i`` of a vector.
    key : str
        The dotted scenario key.
    component : int or None
    section : str
        'grid', 'random', 'latin_hypercube' or 'monte_carlo'.
    dtype : str
        'float64', 'int64', 'bool' or 'string'.
    """

    name: str
    key: str
    component: int | None
    section: str
    dtype: str


@dataclass(frozen=True)
class Plan:
    """Every run of a sweep, expanded: the values each run sets.

    Attributes
    ----------
    sweep : Sweep
    columns : list of ParamColumn
    values : dict
        Column name -> list of length ``n_runs``.
    n_runs, n_grid_points, n_samples : int
    grid_shape : tuple of int
    keys : list of str
        The dotted keys varied, in column order.
    widths : dict
        Dotted key -> number of components (None for a scalar field).
    """

    sweep: Sweep
    columns: list[ParamColumn]
    values: dict[str, list[Any]]
    n_runs: int
    n_grid_points: int
    n_samples: int
    grid_shape: tuple[int, ...]
    keys: list[str] = field(default_factory=list)
    widths: dict[str, int | None] = field(default_factory=dict)

    @property
    def plan_hash(self) -> str:
        """The sweep's plan hash."""
        return self.sweep.plan_hash

    def overrides(self, run: int) -> dict[str, Any]:
        """Dotted-key overrides of run ``run`` (Python values; vectors as lists)."""
        out: dict[str, Any] = {}
        for key in self.keys:
            width = self.widths[key]
            if width is None:
                out[key] = self.values[key][run]
            else:
                out[key] = [self.values[f"{key}[{i}]"][run] for i in range(width)]
        return out

    def scenario(self, run: int) -> Scenario:
        """The scenario of run ``run``."""
        return self.sweep.base.with_overrides(self.overrides(run))

    def index_columns(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """``run``, ``grid_point`` and ``sample`` of runs ``start .. stop-1``."""
        run = np.arange(start, stop, dtype=np.int64)
        return {"run": run, "grid_point": run // self.n_samples, "sample": run % self.n_samples}

    def describe(self) -> dict[str, Any]:
        """JSON-ready description of the columns (for ``plan.json``)."""
        return {
            "n_runs": self.n_runs,
            "n_grid_points": self.n_grid_points,
            "n_samples": self.n_samples,
            "grid_shape": list(self.grid_shape),
            "columns": [c.__dict__ for c in self.columns],
        }


def _key_id(key: str) -> int:
    return int.from_bytes(hashlib.sha256(key.encode()).digest()[:4], "little")


def _rng(seed: int, *spawn_key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=spawn_key)))


def _sample_keys(spec: SweepSpec, base_dict: dict[str, Any]) -> dict[str, list[Any]]:
    """Sampler section -> key -> list of ``n`` values (scalars or lists)."""
    section = spec.sampler_name
    sampler = spec.sampler
    n = sampler.n
    out: dict[str, list[Any]] = {}
    if section == "latin_hypercube":
        dims: list[tuple[str, int | None, RangeSpec | float]] = []
        for key in sorted(sampler.params):
            item = sampler.params[key]
            current = _field_value(base_dict, key)
            width = len(current) if isinstance(current, list) else None
            if width is None:
                dims.append((key, None, item))
            else:
                items = item if isinstance(item, tuple) else (item,) * width
                dims.extend((key, i, part) for i, part in enumerate(items))
        ranged = [d for d in dims if not isinstance(d[2], float)]
        unit = _latin_hypercube(len(ranged), n, spec.seed)
        columns: dict[tuple[str, int | None], list[float]] = {}
        column = 0
        for key, comp, item in dims:
            if isinstance(item, float):
                columns[(key, comp)] = [item] * n
            else:
                columns[(key, comp)] = [float(v) for v in item.transform(unit[:, column])]
                column += 1
        for key in sampler.params:
            current = _field_value(base_dict, key)
            if isinstance(current, list):
                out[key] = [[columns[(key, i)][s] for i in range(len(current))] for s in range(n)]
            else:
                out[key] = columns[(key, None)]
        return out
    salt = _SALT[section]
    for key, item in sampler.params.items():
        current = _field_value(base_dict, key)
        width = len(current) if isinstance(current, list) else None
        key_id = _key_id(key)
        values = []
        for s in range(n):
            rng = _rng(spec.seed, salt, s, key_id)
            values.append(_draw(item, rng, current, width))
        out[key] = values
    return out


def _draw(item, rng: np.random.Generator, current, width):
    def one(part, base_value):
        if isinstance(part, float):
            return part
        if isinstance(part, RangeSpec):
            return float(part.transform(np.array(rng.random())))
        value = part.draw(rng)
        return base_value * value if getattr(part, "relative", False) else value

    if isinstance(item, tuple):
        return [one(part, current[i]) for i, part in enumerate(item)]
    if width is not None:
        if isinstance(item, Choice) and isinstance(item.values[0], list):
            return list(item.draw(rng))
        return [one(item, current[i]) for i in range(width)]
    return one(item, current)


def _latin_hypercube(d: int, n: int, seed: int) -> np.ndarray:
    if d == 0:
        return np.zeros((n, 0))
    from scipy.stats import qmc

    rng = _rng(seed, _SALT["latin_hypercube"])
    try:
        engine = qmc.LatinHypercube(d, rng=rng)
    except TypeError:  # scipy < 1.15 names it seed
        engine = qmc.LatinHypercube(d, seed=rng)
    return engine.random(n)


def _dtype(values: list[Any], name: str) -> str:
    kinds = {type(v) for v in values}
    if kinds <= {bool}:
        return "bool"
    if kinds <= {int}:
        return "int64"
    if kinds <= {int, float}:
        return "float64"
    if kinds <= {str}:
        return "string"
    raise SweepError(f"column {name}: values must all be numbers, all strings or all booleans; got {sorted(k.__name__ for k in kinds)}")


def build_plan(sweep: Sweep) -> Plan:
    """Expand a sweep into runs.

    Run ``i`` is grid point ``i // n_samples`` and sample ``i % n_samples``; its values depend
    only on the sweep (seed, spec, base), never on how the runs are executed.

    Parameters
    ----------
    sweep : Sweep

    Returns
    -------
    Plan
    """
    spec = sweep.spec
    base_dict = sweep.base.to_dict()
    n_samples = spec.n_samples
    grid = spec.grid or {}
    grid_shape = tuple(len(v) for v in grid.values())
    n_grid = math.prod(grid_shape) if grid else 1
    per_key: dict[str, list[Any]] = {}
    sections: dict[str, str] = {}
    if grid:
        index = np.unravel_index(np.arange(n_grid), grid_shape)
        for axis, (key, values) in enumerate(grid.items()):
            per_point = [values[i] for i in index[axis]]
            per_key[key] = [v for v in per_point for _ in range(n_samples)]
            sections[key] = "grid"
    if spec.sampler is not None:
        for key, values in _sample_keys(spec, base_dict).items():
            per_key[key] = values * n_grid
            sections[key] = spec.sampler_name
    columns: list[ParamColumn] = []
    flat: dict[str, list[Any]] = {}
    widths: dict[str, int | None] = {}
    for key, values in per_key.items():
        current = _field_value(base_dict, key)
        width = len(current) if isinstance(current, list) else None
        widths[key] = width
        if width is None:
            parts = [(key, None, values)]
        else:
            parts = [(f"{key}[{i}]", i, [v[i] for v in values]) for i in range(width)]
        for name, comp, column in parts:
            dtype = _dtype(column, name)
            if dtype == "float64":
                column = [float(v) for v in column]
            flat[name] = column
            columns.append(ParamColumn(name=name, key=key, component=comp, section=sections[key], dtype=dtype))
    return Plan(
        sweep=sweep,
        columns=columns,
        values=flat,
        n_runs=n_grid * n_samples,
        n_grid_points=n_grid,
        n_samples=n_samples,
        grid_shape=grid_shape,
        keys=list(per_key),
        widths=widths,
    )


def _canonical(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _plan_hash(spec: SweepSpec, base: Scenario) -> str:
    from nftsm import __version__

    decisive = spec.model_dump(mode="json", exclude={"name", "description", "summary", "base", "base_overrides"})
    payload = {"format": FORMAT_VERSION, "nftsm": __version__, "base": base.to_dict(), "axes": decisive}
    return hashlib.sha256(_canonical(payload).encode()).hexdigest()


# --------------------------------------------------------------------------------------------
# Running chunks
# --------------------------------------------------------------------------------------------


def run_chunk(base: dict[str, Any], overrides: Sequence[dict[str, Any]]) -> list[dict[str, float]]:
    """Metrics of one chunk of runs: one :func:`~nftsm.simulation.batch.simulate_metrics` call.

    This is the task a Dask worker executes; it depends only on its arguments. Inside a Dask
    worker the compiled batch uses as many threads as the worker has (one per worker in the
    ``--workers`` LocalCluster), so workers sharing a machine do not oversubscribe its cores.

    Parameters
    ----------
    base : dict
        The base scenario as a dict (``Scenario.to_dict()``).
    overrides : sequence of dict
        Dotted-key overrides, one per run.

    Returns
    -------
    list of dict
        Metrics of each run, in order.
    """
    from nftsm.scenario.schema import scenario_from_dict
    from nftsm.simulation.batch import simulate_metrics

    scenario = scenario_from_dict(base)
    return simulate_metrics([scenario.with_overrides(item) for item in overrides], threads=_dask_worker_threads())


def _dask_worker_threads() -> int | None:
    """Threads of the Dask worker running this task, or ``None`` outside a worker."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return None
    state = getattr(worker, "state", worker)
    return int(getattr(state, "nthreads", 0)) or None


def add_derived_metrics(row: dict[str, float]) -> dict[str, float]:
    """Return ``row`` with :data:`DERIVED_METRICS` added (NaN when a component is missing).

    ``itae_pose = itae_x_e + itae_y_e + itae_theta_e`` (mixed units, m s^2 and rad s^2, as is
    usual for a scalar tracking index); ``settle_pose`` is the largest pose settle time (NaN
    if any pose error never settles).
    """
    out = dict(row)
    for name, (how, parts) in DERIVED_METRICS.items():
        if name in out:
            continue
        values = [float(row.get(part, math.nan)) for part in parts]
        if any(math.isnan(v) for v in values):
            out[name] = math.nan
        else:
            out[name] = sum(values) if how == "sum" else max(values)
    return out


def resolve_metric(name: str) -> str:
    """Map an objective alias (``itae``) to its metric column (``itae_pose``)."""
    return METRIC_ALIASES.get(name, name)


def _require_pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - depends on the environment
        raise SweepError("sweeps write Parquet and need pyarrow: pip install 'nftsm[sweep]'") from None
    return pa, pq


def _chunk_table(plan: Plan, start: int, stop: int, rows: list[dict[str, float]]):
    pa, _ = _require_pyarrow()
    if len(rows) != stop - start:
        raise SweepError(f"chunk {start}-{stop}: the task returned {len(rows)} rows for {stop - start} runs")
    arrays: dict[str, Any] = {}
    for name, values in plan.index_columns(start, stop).items():
        arrays[name] = pa.array(values, type=pa.int64())
    types = {"float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_(), "string": pa.string()}
    for column in plan.columns:
        arrays[column.name] = pa.array(plan.values[column.name][start:stop], type=types[column.dtype])
    rows = [add_derived_metrics(row) for row in rows]
    metric_names: list[str] = []
    for row in rows:
        for key in row:
            if key not in metric_names:
                metric_names.append(key)
    for key in metric_names:
        if key in arrays:
            raise SweepError(f"metric {key!r} has the name of a sweep column")
        arrays[key] = pa.array([float(row.get(key, math.nan)) for row in rows], type=pa.float64())
    table = pa.table(arrays)
    return table.replace_schema_metadata({"nftsm.plan_hash": plan.plan_hash, "nftsm.studies.sweep": plan.sweep.spec.name})


def _parquet_bytes(table) -> bytes:
    _, pq = _require_pyarrow()
    buffer = io.BytesIO()
    pq.write_table(table, buffer, compression="zstd")
    return buffer.getvalue()


def _write_atomic(path: Path, data: str | bytes) -> None:
    from nftsm.result import write_atomic

    write_atomic(path, data)


def _part_name(start: int, stop: int) -> str:
    return f"runs-{start:07d}-{stop:07d}.parquet"


def _scan_parts(parts: Path, plan_hash: str) -> dict[tuple[int, int], Path]:
    """Finished part files ``(start, stop) -> path``; removes temporary leftovers."""
    _, pq = _require_pyarrow()
    found: dict[tuple[int, int], Path] = {}
    if not parts.is_dir():
        return found
    for path in sorted(parts.iterdir()):
        if path.name.startswith(".") and path.name.endswith(".tmp"):
            path.unlink(missing_ok=True)  # a write that never finished
            continue
        match = _PART_PATTERN.match(path.name)
        if not match:
            continue
        start, stop = int(match.group(1)), int(match.group(2))
        try:
            schema = pq.read_schema(path)
            runs = pq.read_table(path, columns=["run"]).column("run").to_numpy()
        except Exception as error:  # a damaged file is not a finished chunk
            path.rename(path.with_suffix(".damaged"))
            import warnings

            warnings.warn(f"{path.name} is unreadable ({error}); renamed to .damaged, its runs will be redone", stacklevel=2)
            continue
        stored = (schema.metadata or {}).get(b"nftsm.plan_hash", b"").decode()
        if stored != plan_hash:
            raise SweepError(f"{path} belongs to another plan ({stored[:12] or 'none'}, this plan {plan_hash[:12]})")
        if not np.array_equal(runs, np.arange(start, stop)):
            raise SweepError(f"{path}: its runs are not {start}..{stop - 1}; remove it and resume")
        found[(start, stop)] = path
    ranges = sorted(found)
    for (a0, a1), (b0, b1) in zip(ranges, ranges[1:]):
        if b0 < a1:
            raise SweepError(f"part files overlap: {_part_name(a0, a1)} and {_part_name(b0, b1)}")
    return found


def plan_chunks(todo: Iterable[int], chunk_size: int) -> list[tuple[int, int]]:
    """Cut run indices into contiguous ``(start, stop)`` chunks, aligned to ``chunk_size``.

    Parameters
    ----------
    todo : iterable of int
        Sorted run indices still to run.
    chunk_size : int

    Returns
    -------
    list of (int, int)
    """
    chunks: list[tuple[int, int]] = []
    start = previous = None
    for run in todo:
        if start is not None and (run != previous + 1 or run % chunk_size == 0):
            chunks.append((start, previous + 1))
            start = None
        if start is None:
            start = run
        previous = run
    if start is not None:
        chunks.append((start, previous + 1))
    return chunks


# --------------------------------------------------------------------------------------------
# The output folder
# --------------------------------------------------------------------------------------------

_ARTEFACTS = ("plan.json", "sweep.toml", "runs.parquet", "summary.md")
_ARTEFACT_DIRS = ("parts", "figures")


def _prepare_folder(out: Path, plan: Plan, resume: bool, overwrite: bool, n_target: int) -> None:
    plan_path = out / "plan.json"
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} is a file, not a folder")
    occupied = out.is_dir() and any(out.iterdir())
    if occupied:
        if not plan_path.is_file():
            raise SweepError(f"{out} is not empty and holds no sweep (no plan.json); choose a new or empty folder")
        try:
            old = json.loads(plan_path.read_text())
            old_hash = old["plan_hash"]
        except (OSError, ValueError, KeyError) as error:
            raise SweepError(f"{plan_path} is unreadable ({error}); choose a new folder, or --overwrite to discard it") from None
        if overwrite:
            _clear(out)
        elif old_hash != plan.plan_hash:
            action = "cannot --resume" if resume else "will not write into it"
            raise SweepError(
                f"{out} holds a different sweep ({old.get('name', '?')!r}, plan {old_hash[:12]}; this sweep "
                f"{plan.sweep.spec.name!r} has plan {plan.plan_hash[:12]}): {action}; "
                "choose another --out, or --overwrite to discard the old results"
            )
        elif not resume:
            done = sum(b - a for a, b in _scan_parts(out / "parts", plan.plan_hash))
            raise SweepError(
                f"{out} already holds this sweep ({done} of {plan.n_runs} runs finished): pass --resume to "
                "continue without redoing finished runs, or --overwrite to start again"
            )
    out.mkdir(parents=True, exist_ok=True)
    (out / "parts").mkdir(exist_ok=True)
    if not plan_path.is_file():
        document = {
            "format": FORMAT_VERSION,
            "name": plan.sweep.spec.name,
            "plan_hash": plan.plan_hash,
            "source": plan.sweep.source,
            "source_sha256": hashlib.sha256(plan.sweep.text.encode()).hexdigest(),
            "sweep": plan.sweep.spec.model_dump(mode="json"),
            "base_scenario": plan.sweep.base.to_dict(),
            **plan.describe(),
        }
        from nftsm import __version__

        document["nftsm_version"] = __version__
        _write_atomic(plan_path, json.dumps(document, indent=2, allow_nan=True) + "\n")
        if plan.sweep.text:
            _write_atomic(out / "sweep.toml", plan.sweep.text)


def _clear(out: Path) -> None:
    for name in _ARTEFACTS:
        (out / name).unlink(missing_ok=True)
    for name in _ARTEFACT_DIRS:
        if (out / name).is_dir():
            shutil.rmtree(out / name)


# --------------------------------------------------------------------------------------------
# Execution
# --------------------------------------------------------------------------------------------


class _Progress:
    def __init__(self, total: int, done: int, enabled: bool, label: str):
        self.bar = None
        if not enabled:
            return
        try:
            from tqdm.auto import tqdm
        except ImportError:  # pragma: no cover - tqdm is part of the sweep extra
            tqdm = None
        if tqdm is not None:
            self.bar = tqdm(total=total, initial=done, unit="run", desc=label, dynamic_ncols=True, smoothing=0.1)

    def update(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _execute_in_process(jobs, task, on_done) -> None:
    for chunk, base, overrides in jobs:
        on_done(chunk, task(base, overrides))


def _require_distributed():
    try:
        import distributed
    except ImportError:
        raise SweepError("--workers and --scheduler need Dask: pip install 'nftsm[dask]' (dask[distributed])") from None
    return distributed


def _execute_dask(jobs, task, on_done, *, workers: int | None, scheduler: str | None, retries: int, plan_hash: str) -> None:
    distributed = _require_distributed()
    cluster = None
    if scheduler is None:
        cluster = distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", silence_logs=logging.ERROR,
            # no dashboard, and the scheduler's HTTP endpoints on a free loopback port (not 8787)
            scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
        )
        client = distributed.Client(cluster)
    else:
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as error:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler!r}: {error}") from None
    try:
        futures = {}
        for chunk, base, overrides in jobs:
            future = client.submit(
                task, base, overrides, key=f"nftsm-chunk-{plan_hash[:12]}-{chunk[0]}-{chunk[1]}", retries=retries, pure=False
            )
            futures[future] = chunk
        for future in distributed.as_completed(futures):
            on_done(futures[future], future.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out : Path
    runs_path : Path
        The merged table ``runs.parquet``.
    n_runs : int
        Runs in the merged table (the requested ones).
    n_total : int
        Runs of the whole sweep.
    n_ran : int
        Runs simulated in this call (the rest were finished before).
    seconds : float
        Wall time of this call.
    summary : str
        The Markdown summary.
    files : list of Path
    """

    out: Path
    runs_path: Path
    n_runs: int
    n_total: int
    n_ran: int
    seconds: float
    summary: str
    files: list[Path]


def run_sweep(
    sweep: Sweep | str | Path | dict[str, Any],
    out: str | Path,
    *,
    limit: int | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    resume: bool = False,
    overwrite: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    retries: int = 2,
    progress: bool = True,
    figures: bool = True,
    objective: str | None = None,
    base_overrides: dict[str, Any] | Sequence[str] | None = None,
    _task: Callable[[dict, list], list] | None = None,
) -> SweepOutcome:
    """Run a sweep into ``out``: part files, merged ``runs.parquet``, summary and figures.

    Parameters
    ----------
    sweep : Sweep, str, Path or dict
        A loaded sweep, a shipped sweep name, a TOML path or a dict.
    out : str or Path
        Output folder (new, empty, or holding this sweep with ``resume``).
    limit : int, optional
        Run only the first ``limit`` runs.
    chunk_size : int
        Runs per task (one :func:`~nftsm.simulation.batch.simulate_metrics` call and one part file).
    resume : bool
        Continue a sweep in ``out``: finished chunks are kept and not redone.
    overwrite : bool
        Discard the sweep results in ``out`` first.
    workers : int, optional
        Run on a Dask ``LocalCluster`` of this many single-threaded worker processes.
    scheduler : str, optional
        Address of an existing Dask scheduler to run on (nftsm must be installed on its workers).
    retries : int
        Dask retries of a chunk whose task raised (a killed worker is retried by Dask anyway).
    progress : bool
        Show a progress bar (tqdm, on stderr).
    figures : bool
        Write ``figures/*.png``.
    objective : str, optional
        Overrides ``[summary] objective``.
    base_overrides : dict or list of str, optional
        Extra overrides of the base scenario (only when ``sweep`` is not already loaded).

    Returns
    -------
    SweepOutcome

    Raises
    ------
    SweepError
        Bad sweep or options, or ``out`` holding something else.
    SweepInterrupted
        On Ctrl-C; finished chunks stay in ``out/parts`` for ``resume``.
    """
    started = time.perf_counter()
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep, base_overrides)
    elif base_overrides:
        raise SweepError("base_overrides apply when loading; pass them to load_sweep")
    if workers is not None and scheduler is not None:
        raise SweepError("choose one of --workers (a local Dask cluster) and --scheduler (an existing one)")
    if workers is not None and workers < 1:
        raise SweepError(f"workers must be >= 1; got {workers}")
    if chunk_size < 1:
        raise SweepError(f"chunk size must be >= 1; got {chunk_size}")
    if workers is not None or scheduler is not None:
        _require_distributed()
    if limit is not None and limit < 1:
        raise SweepError(f"limit must be >= 1; got {limit}")
    _require_pyarrow()
    summary_spec = sweep.spec.summary
    if objective is not None:
        summary_spec = summary_spec.model_copy(update={"objective": objective})
    _check_metric_names(sweep.base, [summary_spec.objective, *summary_spec.metrics])
    plan = build_plan(sweep)
    n_target = plan.n_runs if limit is None else min(limit, plan.n_runs)
    _validate_runs(plan, n_target)
    out = Path(out)
    _prepare_folder(out, plan, resume, overwrite, n_target)
    parts = out / "parts"
    finished = _scan_parts(parts, plan.plan_hash)
    done = np.zeros(n_target, dtype=bool)
    for start, stop in finished:
        done[start:min(stop, n_target)] = True
    chunks = plan_chunks(np.flatnonzero(~done).tolist(), chunk_size)
    base_dict = sweep.base.to_dict()
    jobs = ((chunk, base_dict, [plan.overrides(r) for r in range(*chunk)]) for chunk in chunks)
    bar = _Progress(n_target, int(done.sum()), progress, sweep.spec.name)
    ran = 0

    def on_done(chunk: tuple[int, int], rows: list[dict[str, float]]) -> None:
        nonlocal ran
        table = _chunk_table(plan, chunk[0], chunk[1], rows)
        _write_atomic(parts / _part_name(*chunk), _parquet_bytes(table))
        ran += chunk[1] - chunk[0]
        bar.update(chunk[1] - chunk[0])

    task = _task or run_chunk
    try:
        if chunks:
            if workers is None and scheduler is None:
                _execute_in_process(jobs, task, on_done)
            else:
                _execute_dask(jobs, task, on_done, workers=workers, scheduler=scheduler, retries=retries, plan_hash=plan.plan_hash)
    except KeyboardInterrupt:
        bar.close()
        kept = int(done.sum()) + ran
        raise SweepInterrupted(
            f"interrupted: {kept} of {n_target} runs are finished and kept in {parts}; "
            f"run the same command with --resume to do the other {n_target - kept}"
        ) from None
    finally:
        bar.close()
    table = merge_parts(out, plan, n_target)
    runs_path = out / "runs.parquet"
    _write_atomic(runs_path, _parquet_bytes(table))
    summary = summarize(table, plan, summary_spec, n_target=n_target)
    _write_atomic(out / "summary.md", summary)
    files = [out / "plan.json", runs_path, out / "summary.md"]
    if figures:
        files += write_figures(table, plan, summary_spec, out / "figures")
    return SweepOutcome(
        out=out, runs_path=runs_path, n_runs=table.num_rows, n_total=plan.n_runs, n_ran=ran,
        seconds=time.perf_counter() - started, summary=summary, files=files,
    )


def _validate_runs(plan: Plan, n_target: int) -> None:
    bad = []
    for run in range(n_target):
        try:
            plan.scenario(run)
        except ScenarioError as error:
            bad.append((run, error))
            if len(bad) >= 3:
                break
    if bad:
        lines = [f"run {run} {plan.overrides(run)}: {str(error).splitlines()[-1].strip()}" for run, error in bad]
        raise SweepError(
            "some runs are not valid scenarios (narrow the ranges or distributions):\n  " + "\n  ".join(lines)
        )


_METRIC_NAMES: dict[str, list[str]] = {}


def _check_metric_names(base: Scenario, names: Sequence[str]) -> None:
    """Fail early on an objective or summary metric that no run will have."""
    known = _metric_names(base)
    if not known:
        return
    unknown = [n for n in names if resolve_metric(n) not in known]
    if unknown:
        raise SweepError(
            f"unknown metric {', '.join(map(repr, unknown))}; allowed: {', '.join(sorted(known))} "
            f"(aliases: {', '.join(f'{a}={m}' for a, m in METRIC_ALIASES.items())})"
        )


def _metric_names(base: Scenario) -> list[str]:
    """Metric names of a run of ``base``, from a 20-sample run (cached)."""
    step = base.simulation.sample_time
    probe = base.with_overrides({"simulation.duration": 20 * step, "simulation.method": "rk4"})
    key = _canonical(probe.to_dict())
    if key not in _METRIC_NAMES:
        try:
            row = run_chunk(probe.to_dict(), [{}])[0]
        except Exception:  # the probe is only a courtesy; the real runs report their own errors
            return []
        if row.get("diverged", 0.0):
            return []
        _METRIC_NAMES[key] = list(add_derived_metrics(row)) + list(INDEX_COLUMNS)
    return _METRIC_NAMES[key]


def merge_parts(out: str | Path, plan: Plan, n_target: int):
    """Merge the part files of ``out`` into one table of runs ``0 .. n_target-1``, sorted by run.

    Parameters
    ----------
    out : str or Path
    plan : Plan
    n_target : int

    Returns
    -------
    pyarrow.Table

    Raises
    ------
    SweepError
        If a run is missing or repeated.
    """
    pa, pq = _require_pyarrow()
    parts = _scan_parts(Path(out) / "parts", plan.plan_hash)
    tables = []
    for (start, stop), path in sorted(parts.items()):
        if start >= n_target:
            continue
        table = pq.read_table(path)
        if stop > n_target:
            table = table.slice(0, n_target - start)
        tables.append(table)
    if not tables:
        raise SweepError(f"no finished runs in {out}/parts")
    names: list[str] = []
    for table in sorted(tables, key=lambda t: -t.num_columns):
        names += [n for n in table.column_names if n not in names]
    filled = []
    for table in tables:
        for name in names:
            if name not in table.column_names:
                table = table.append_column(name, pa.array(np.full(table.num_rows, np.nan), type=pa.float64()))
        filled.append(table.select(names))
    merged = pa.concat_tables(filled).sort_by("run")
    runs = merged.column("run").to_numpy()
    if not np.array_equal(runs, np.arange(n_target)):
        missing = np.setdiff1d(np.arange(n_target), runs)
        counts = np.bincount(runs, minlength=n_target)
        raise SweepError(f"merged runs are incomplete: {missing.size} missing, {(counts > 1).sum()} repeated")
    return merged.replace_schema_metadata({"nftsm.plan_hash": plan.plan_hash, "nftsm.studies.sweep": plan.sweep.spec.name})


def read_runs(path: str | Path):
    """Read a sweep's ``runs.parquet`` (or its folder) as a pyarrow Table.

    Parameters
    ----------
    path : str or Path
        ``runs.parquet`` or the sweep's output folder.

    Returns
    -------
    pyarrow.Table
    """
    _, pq = _require_pyarrow()
    path = Path(path)
    return pq.read_table(path / "runs.parquet" if path.is_dir() else path)


# --------------------------------------------------------------------------------------------
# Summary and figures
# --------------------------------------------------------------------------------------------


def _column(table, name: str) -> np.ndarray:
    return table.column(name).to_numpy(zero_copy_only=False)


def _fmt(value: Any) -> str:
    if isinstance(value, (float, np.floating)):
        return "nan" if math.isnan(value) else f"{value:.4g}"
    return str(value)


def _ranking(values: np.ndarray, direction: str) -> np.ndarray:
    finite = np.flatnonzero(np.isfinite(values))
    order = np.argsort(values[finite], kind="stable")
    if direction == "maximize":
        order = np.argsort(-values[finite], kind="stable")
    return finite[order]


def summarize(table, plan: Plan, summary: SummarySpec | None = None, *, n_target: int | None = None) -> str:
    """Markdown summary: divergences, 5/50/95 % quantiles of key metrics, the best runs.

    Parameters
    ----------
    table : pyarrow.Table
        The merged runs.
    plan : Plan
    summary : SummarySpec, optional
        Defaults to the sweep's ``[summary]``.
    n_target : int, optional
        Requested runs (to say when ``limit`` cut the sweep).

    Returns
    -------
    str
    """
    spec = plan.sweep.spec
    summary = summary or spec.summary
    objective = resolve_metric(summary.objective)
    n = table.num_rows
    names = table.column_names
    lines = [f"# Sweep `{spec.name}`", ""]
    if spec.description:
        lines += [spec.description, ""]
    overrides = ", ".join(f"{k}={v!r}" for k, v in spec.base_overrides.items())
    lines.append(f"- base: `{spec.base}`" + (f" with {overrides}" if overrides else ""))
    lines.append(f"- runs: {n}" + (f" of {plan.n_runs} (limited)" if n < plan.n_runs else "") + f"; plan `{plan.plan_hash[:12]}`, seed {spec.seed}")
    for section, keys in spec.axis_sections():
        size = len(spec.grid[keys[0]]) if section == "grid" else spec.n_samples
        detail = " x ".join(str(len(spec.grid[k])) for k in keys) if section == "grid" else f"n = {size}"
        lines.append(f"- {section} ({detail}): {', '.join(f'`{k}`' for k in keys)}")
    diverged = _column(table, "diverged") if "diverged" in names else np.zeros(n)
    n_div = int(np.nansum(diverged))
    lines.append(f"- diverged: {n_div} of {n} runs" + (f" (first: run {int(_column(table, 'run')[np.flatnonzero(diverged > 0)[0]])})" if n_div else ""))
    lines += ["", "## Metric quantiles", "", "Over the runs that did not diverge; NaN counts runs where the metric is undefined (a settle time: never stayed inside the band).", ""]
    lines += ["| metric | p5 | p50 | p95 | mean | NaN |", "|---|---:|---:|---:|---:|---:|"]
    ok = diverged == 0
    for metric in dict.fromkeys([objective, *map(resolve_metric, summary.metrics)]):
        if metric not in names:
            lines.append(f"| {metric} | (not in the table) | | | | |")
            continue
        values = _column(table, metric)[ok].astype(float)
        finite = values[np.isfinite(values)]
        if finite.size:
            p5, p50, p95 = np.quantile(finite, [0.05, 0.5, 0.95])
            mean = float(np.mean(finite))
        else:
            p5 = p50 = p95 = mean = math.nan
        lines.append(f"| {metric} | {_fmt(p5)} | {_fmt(p50)} | {_fmt(p95)} | {_fmt(mean)} | {int(values.size - finite.size)} |")
    param_names = [c.name for c in plan.columns]
    if objective in names:
        values = _column(table, objective).astype(float)
        order = _ranking(values, summary.direction)[: summary.best]
        lines += ["", f"## Best {len(order)} runs by `{objective}` ({summary.direction})", ""]
        extra = [m for m in ("max_abs_tau", "settle_pose") if m in names and m != objective]
        header = ["rank", "run", *param_names, objective, *extra]
        lines += ["| " + " | ".join(header) + " |", "|" + "---:|" * len(header)]
        columns = {name: _column(table, name) for name in ["run", *param_names, objective, *extra]}
        for rank, index in enumerate(order, 1):
            cells = [str(rank)] + [_fmt(columns[name][index]) for name in ["run", *param_names, objective, *extra]]
            lines.append("| " + " | ".join(cells) + " |")
        if spec.grid and spec.sampler is not None:
            lines += _grid_point_ranking(table, plan, objective, summary)
    else:
        lines += ["", f"Objective `{objective}` is not a column of the table."]
    return "\n".join(lines) + "\n"


def _grid_point_ranking(table, plan: Plan, objective: str, summary: SummarySpec) -> list[str]:
    grid_keys = list(plan.sweep.spec.grid)
    points = _column(table, "grid_point")
    values = _column(table, objective).astype(float)
    medians = {}
    for point in np.unique(points):
        chosen = values[points == point]
        chosen = chosen[np.isfinite(chosen)]
        medians[int(point)] = float(np.median(chosen)) if chosen.size else math.nan
    ranked = sorted((v, p) for p, v in medians.items() if not math.isnan(v))
    if summary.direction == "maximize":
        ranked.reverse()
    lines = ["", f"## Best grid points by median `{objective}` over the samples", ""]
    lines += ["| rank | grid point | " + " | ".join(grid_keys) + f" | median {objective} |", "|" + "---:|" * (len(grid_keys) + 3)]
    first_run = {int(p): int(np.flatnonzero(points == p)[0]) for p in medians}
    for rank, (value, point) in enumerate(ranked[: summary.best], 1):
        overrides = plan.overrides(first_run[point]) if first_run[point] < plan.n_runs else {}
        cells = [str(rank), str(point)] + [_fmt(overrides.get(k)) for k in grid_keys] + [_fmt(value)]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _save(fig, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    _write_atomic(path, buffer.getvalue())
    return path


def write_figures(table, plan: Plan, summary: SummarySpec | None, folder: str | Path) -> list[Path]:
    """Histograms of the key metrics and, with a grid, a heat map of the objective.

    The heat map shows the median objective over the samples of each grid point; with one grid
    axis it is a single row, with more than two it is drawn over the first two axes taking the
    best value over the others (the title says so).

    Parameters
    ----------
    table : pyarrow.Table
    plan : Plan
    summary : SummarySpec, optional
    folder : str or Path

    Returns
    -------
    list of Path
    """
    from matplotlib.figure import Figure

    summary = summary or plan.sweep.spec.summary
    folder = Path(folder)
    written = []
    names = table.column_names
    metrics = [m for m in dict.fromkeys(map(resolve_metric, (summary.objective, *summary.metrics))) if m in names]
    ok = _column(table, "diverged") == 0 if "diverged" in names else np.ones(table.num_rows, bool)
    cols = min(4, max(1, len(metrics)))
    rows = math.ceil(len(metrics) / cols)
    fig = Figure(figsize=(3.2 * cols, 2.6 * rows), layout="constrained")
    for index, metric in enumerate(metrics):
        ax = fig.add_subplot(rows, cols, index + 1)
        values = _column(table, metric)[ok].astype(float)
        values = values[np.isfinite(values)]
        if values.size:
            ax.hist(values, bins=min(50, max(5, int(np.sqrt(values.size)))), color="tab:blue", alpha=0.8)
            for q, style in zip(np.quantile(values, [0.05, 0.5, 0.95]), (":", "-", ":")):
                ax.axvline(q, color="k", linestyle=style, linewidth=1)
        else:
            ax.text(0.5, 0.5, "no finite values", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(f"{metric} (n={values.size})", fontsize=9)
        ax.tick_params(labelsize=8)
    fig.suptitle(f"{plan.sweep.spec.name}: {table.num_rows} runs (lines: 5/50/95 %)", fontsize=10)
    written.append(_save(fig, folder / "histograms.png"))
    grid = plan.sweep.spec.grid
    objective = resolve_metric(summary.objective)
    if grid and objective in names:
        written.append(_save(_heatmap(table, plan, objective, summary.direction), folder / "heatmap.png"))
    return written


def _heatmap(table, plan: Plan, objective: str, direction: str):
    from matplotlib.figure import Figure

    grid = plan.sweep.spec.grid
    keys = list(grid)
    shape = plan.grid_shape
    points = _column(table, "grid_point")
    values = _column(table, objective).astype(float)
    cube = np.full(shape, np.nan)
    for point in np.unique(points):
        chosen = values[points == point]
        chosen = chosen[np.isfinite(chosen)]
        if chosen.size:
            cube[np.unravel_index(int(point), shape)] = np.median(chosen)
    note = ""
    if len(shape) == 1:
        image = cube[np.newaxis, :]
        rows_key, cols_key = None, keys[0]
    else:
        image = cube
        if len(shape) > 2:
            reduce = np.nanmin if direction == "minimize" else np.nanmax
            with np.errstate(all="ignore"):
                import warnings

                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    image = reduce(cube, axis=tuple(range(2, len(shape))))
            note = f"; best over {', '.join(keys[2:])}"
        rows_key, cols_key = keys[0], keys[1]
    fig = Figure(figsize=(1.0 + 0.9 * image.shape[1], 1.4 + 0.7 * image.shape[0]), layout="constrained")
    ax = fig.add_subplot()
    mesh = ax.imshow(image, cmap="viridis_r" if direction == "minimize" else "viridis", aspect="auto", origin="lower")
    fig.colorbar(mesh, ax=ax, label=objective)
    ax.set_xticks(range(image.shape[1]), [_fmt(v) for v in grid[cols_key]], fontsize=8)
    ax.set_xlabel(cols_key)
    if rows_key is None:
        ax.set_yticks([])
    else:
        ax.set_yticks(range(image.shape[0]), [_fmt(v) for v in grid[rows_key]], fontsize=8)
        ax.set_ylabel(rows_key)
    finite = image[np.isfinite(image)]
    middle = float(np.median(finite)) if finite.size else 0.0
    for (i, j), value in np.ndenumerate(image):
        if np.isfinite(value):
            dark = (value > middle) == (direction == "minimize")  # viridis_r is dark at the top
            ax.text(j, i, f"{value:.3g}", ha="center", va="center", fontsize=7, color="w" if dark else "k")
    samples = f"median over {plan.n_samples} samples" if plan.n_samples > 1 else "one run per cell"
    ax.set_title(f"{objective} ({samples}{note})", fontsize=9)
    return fig
