"""The sweep-file schema: pydantic models of a sweep file and :func:`parse_sweep`.

A *sweep file* (TOML) names a base scenario and the scenario fields to vary. Every run is the
base scenario plus dotted-key overrides (see :mod:`nftsm.studies.sweep.plan` for how the runs
are expanded).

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
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator

from nftsm.errors import SweepError
from nftsm.validation import SpecModel, format_validation_error

MAX_RUNS = 50_000_000
"""Most runs a sweep may have (plans are drawn lazily, so only the runs read cost anything)."""

MAX_GRID_NUM = 100_000
"""Most values of one ``{ low, high, num }`` grid axis (checked before the values are made)."""

MAX_LATIN_HYPERCUBE = 1_000_000
"""Most points of a ``[latin_hypercube]`` (drawn jointly, so held in memory)."""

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

_KEY_PATTERN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")




def _finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number; got {name}={value!r}")
    return value


def _ordered(low: float, high: float) -> None:
    """ValueError unless ``low`` and ``high`` are finite numbers with ``low < high``."""
    _finite("low", low)
    _finite("high", high)
    if not low < high:
        raise ValueError(f"bad range: low must be < high; got low={low!r}, high={high!r}")


class RangeSpec(SpecModel):
    """A continuous range ``[low, high)`` of the ``random`` and ``latin_hypercube`` samplers."""

    low: float = Field(description="Lower end, finite.")
    high: float = Field(description="Upper end, finite, > low.")
    scale: Literal["linear", "log"] = Field("linear", description="'log': uniform in log space (needs low > 0).")

    @model_validator(mode="after")
    def _check(self):
        _ordered(self.low, self.high)
        if self.scale == "log" and self.low <= 0:
            raise ValueError(f"bad range: scale='log' needs low > 0; got low={self.low!r}")
        return self

    def transform(self, u: np.ndarray) -> np.ndarray:
        """Map unit-interval samples ``u`` onto the range."""
        if self.scale == "log":
            return np.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        return self.low + u * (self.high - self.low)


class GridRangeSpec(SpecModel):
    """``num`` grid values from ``low`` to ``high`` inclusive (numpy linspace or geomspace)."""

    low: float = Field(description="First value.")
    high: float = Field(description="Last value, > low.")
    num: int = Field(description="Number of values, >= 2.")
    scale: Literal["linear", "log"] = Field("linear", description="'log': geometric spacing (needs low > 0).")

    @model_validator(mode="after")
    def _check(self):
        _ordered(self.low, self.high)
        if not 2 <= self.num <= MAX_GRID_NUM:
            raise ValueError(f"num must be an integer from 2 to {MAX_GRID_NUM} (for one value write a list); got num={self.num}")
        if self.scale == "log" and self.low <= 0:
            raise ValueError(f"bad range: scale='log' needs low > 0; got low={self.low!r}")
        return self

    def values(self) -> list[float]:
        """The grid values, as Python floats."""
        space = np.geomspace if self.scale == "log" else np.linspace
        return [float(v) for v in space(self.low, self.high, self.num)]


class Uniform(SpecModel):
    """``uniform(low, high)``; with ``relative = true`` a factor on the base value."""

    dist: Literal["uniform"] = "uniform"
    low: float
    high: float
    relative: bool = False

    @model_validator(mode="after")
    def _check(self):
        _ordered(self.low, self.high)
        return self

    def draw(self, rng: np.random.Generator) -> float:
        """One draw."""
        return float(rng.uniform(self.low, self.high))


class LogUniform(SpecModel):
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


class Normal(SpecModel):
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


class Integers(SpecModel):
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


class Choice(SpecModel):
    """``choice(values)``: one of the values, equally likely (values may be whole vectors)."""

    dist: Literal["choice"] = "choice"
    values: list[Any]

    @field_validator("values")
    @classmethod
    def _check_values(cls, values):
        if not values:
            raise ValueError("empty axis: choice needs at least one value; got values=[]")
        common_kind(values, "values")
        return values

    def draw(self, rng: np.random.Generator):
        """One draw."""
        return self.values[int(rng.integers(len(self.values)))]


_DISTRIBUTIONS: dict[str, type[SpecModel]] = {
    "uniform": Uniform,
    "loguniform": LogUniform,
    "normal": Normal,
    "choice": Choice,
    "integers": Integers,
}
_DISTRIBUTION_HELP = "uniform(low, high), loguniform(low, high), normal(mean, std), choice(values), integers(low, high)"
Distribution = Uniform | LogUniform | Normal | Choice | Integers


def common_kind(values: Sequence[Any], name: str) -> str:
    """The kind of value shared by all ``values``: 'number', 'string', 'bool', 'vector of N', ...

    Raises
    ------
    ValueError
        If the values are of different kinds (the message names ``name``).
    """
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
    common_kind(raw, where)
    seen = set()
    for value in raw:
        marker = json.dumps(value)
        if marker in seen:
            raise ValueError(f"{where}: repeated value {value!r}; each grid value must appear once")
        seen.add(marker)
    return list(raw)


class _SamplerSpec(SpecModel):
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

    @field_validator("n")
    @classmethod
    def _check_points(cls, value: int) -> int:
        if value > MAX_LATIN_HYPERCUBE:
            raise ValueError(f"n must be at most {MAX_LATIN_HYPERCUBE} for a Latin hypercube (drawn whole); got n={value}")
        return value


class MonteCarloSpec(_SamplerSpec):
    """``[monte_carlo]``: ``n`` runs, each field drawn from its distribution."""

    params: dict[str, Distribution | tuple[Distribution | float, ...]] = Field(description="Dotted key -> distribution (or one per component).")

    @field_validator("params", mode="before")
    @classmethod
    def _parse(cls, raw):
        return _parse_params(raw, _dist_leaf, _parse_distribution)


class SummarySpec(SpecModel):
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


class SweepSpec(SpecModel):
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
