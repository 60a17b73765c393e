"""Robust gain tuning: minimise a metric over a Monte Carlo set of conditions, under constraints.

Each trial sets the tuned gains on every *condition* (the nominal scenario, plus seeded
variations of plant mass and inertia, ±20 %, and of the initial pose and speed errors, ±0.1 of
their value per component) and runs them as one :func:`~nftsm.simulation.batch.simulate_metrics` batch.

- **Objective**: a metric (or alias, see :data:`nftsm.studies.sweep.chunks.METRIC_ALIASES`: ``itae`` is
  ``itae_pose = itae_x_e + itae_y_e + itae_theta_e``), aggregated over the conditions by its
  mean (default) or its maximum (worst case). It is minimised.
- **Constraints**: ``"metric<=value"`` or ``"metric>=value"``, required in *every* condition
  (the worst condition is compared). A diverged run, or a NaN objective, makes a trial infeasible.
- **Parameters**: short names map to dotted keys (:data:`PARAMETERS`: ``k1`` ->
  ``kinematic.k1``, ``alpha`` -> ``controller.<kind>.alpha`` of the scenario's law, ...); any float scenario field may be
  named by its dotted key. Default search range 0.1x to 10x of the scenario's value on a log
  scale; ``"k1=0.1:10"`` (or ``"k1=0.1:10:linear"``) overrides it.
- **Optimiser**: Optuna's TPE sampler (seeded, with its constraint handling). The first trial
  is always the scenario's own gains (the paper's), so the result is never worse than them when
  they are feasible.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nftsm.errors import TuneError
from nftsm.scenario.schema import Scenario, ScenarioError, load_scenario
from nftsm.studies.sweep.chunks import METRIC_ALIASES, add_derived_metrics, resolve_metric
from nftsm.studies.sweep.plan import Sweep, build_plan, check_axes
from nftsm.studies.sweep.spec import parse_sweep

#: Short parameter names and the scenario fields they tune.
PARAMETERS = {
    "k1": "kinematic.k1",
    "k2": "kinematic.k2",
    "k3": "kinematic.k3",
    "alpha": "controller.{kind}.alpha",
    "beta": "controller.{kind}.beta",
    "c": "controller.{kind}.c",
    "k": "controller.{kind}.k",
    "gain": "estimator.gain",
    "width": "estimator.width",
}

#: Metrics shown for the scenario's gains and the tuned gains (mean over the conditions).
REPORT_METRICS = ("itae_pose", "iae_pose", "settle_pose", "settle_speed", "max_abs_tau", "effort", "chattering_tau1", "chattering_tau2")

_PENALTY = 1e12
_CONSTRAINT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=)\s*(\S+)\s*$")


@dataclass(frozen=True)
class Constraint:
    """``metric <= bound`` or ``metric >= bound``, required in every condition.

    Attributes
    ----------
    metric : str
    op : str
        ``'<='`` or ``'>='``.
    bound : float
    """

    metric: str
    op: str
    bound: float

    def __str__(self) -> str:
        return f"{self.metric}{self.op}{self.bound:g}"

    def worst(self, values: Sequence[float]) -> float:
        """The condition value compared with the bound (max for ``<=``, min for ``>=``); NaN if any is."""
        if any(math.isnan(v) for v in values):
            return math.nan
        return max(values) if self.op == "<=" else min(values)

    def violation(self, values: Sequence[float]) -> float:
        """How far the worst condition is past the bound (<= 0: satisfied; NaN counts as violated)."""
        worst = self.worst(values)
        if math.isnan(worst):
            return _PENALTY
        return worst - self.bound if self.op == "<=" else self.bound - worst


def parse_constraint(text: str) -> Constraint:
    """Parse ``"max_abs_tau<=2"`` or ``"settle_e1>=0"`` (metric aliases allowed).

    Raises
    ------
    TuneError
        When the text is not ``METRIC<=VALUE`` or ``METRIC>=VALUE`` with a finite number.
    """
    match = _CONSTRAINT.match(text)
    if not match:
        hint = " (use <= or >=; strict < and > are not supported)" if re.search(r"[<>](?!=)", text) else ""
        raise TuneError(f"constraint must look like METRIC<=VALUE or METRIC>=VALUE (e.g. max_abs_tau<=2){hint}; got {text!r}")
    metric, op, raw = match.groups()
    try:
        bound = float(raw)
    except ValueError:
        raise TuneError(f"constraint {text!r}: the bound must be a number; got {raw!r}") from None
    if not math.isfinite(bound):
        raise TuneError(f"constraint {text!r}: the bound must be finite; got {raw!r}")
    return Constraint(resolve_metric(metric), op, bound)


@dataclass(frozen=True)
class SearchParam:
    """One tuned gain.

    Attributes
    ----------
    name : str
        As given (``k1`` or a dotted key).
    key : str
        Dotted scenario key.
    low, high : float
        Search range.
    log : bool
        Log-scale search.
    value : float
        The scenario's own value (the paper's gain).
    """

    name: str
    key: str
    low: float
    high: float
    log: bool
    value: float


def _parse_range(text: str) -> tuple[str, float, float, bool | None]:
    name, sep, rest = text.partition("=")
    parts = rest.split(":")
    if not sep or len(parts) not in (2, 3) or not name.strip():
        raise TuneError(f"--range must look like NAME=LOW:HIGH or NAME=LOW:HIGH:log|linear (e.g. k1=0.1:10); got {text!r}")
    try:
        low, high = float(parts[0]), float(parts[1])
    except ValueError:
        raise TuneError(f"--range {text!r}: LOW and HIGH must be numbers") from None
    log = None
    if len(parts) == 3:
        if parts[2] not in ("log", "linear"):
            raise TuneError(f"--range {text!r}: the scale must be 'log' or 'linear'; got {parts[2]!r}")
        log = parts[2] == "log"
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise TuneError(f"--range {text!r}: bad range: need finite LOW < HIGH; got low={low:g}, high={high:g}")
    if log and low <= 0:
        raise TuneError(f"--range {text!r}: a log scale needs LOW > 0; got low={low:g}")
    return name.strip(), low, high, log


def search_params(base: Scenario, names: Sequence[str], ranges: Sequence[str] | dict[str, tuple] = ()) -> list[SearchParam]:
    """Resolve parameter names and their search ranges against ``base``.

    Parameters
    ----------
    base : Scenario
    names : sequence of str
        Short names (:data:`PARAMETERS`) or dotted keys of float fields.
    ranges : sequence of str or dict
        ``"k1=0.1:10[:log|linear]"`` items, or ``{"k1": (low, high)}``.

    Returns
    -------
    list of SearchParam

    Raises
    ------
    TuneError
    """
    if not names:
        raise TuneError(f"--params names no parameter; allowed: {', '.join(PARAMETERS)} or dotted keys")
    data = base.to_dict()
    if isinstance(ranges, dict):
        given = {k: (float(v[0]), float(v[1]), v[2] if len(v) > 2 else None) for k, v in ranges.items()}
    else:
        given = {}
        for text in ranges:
            name, low, high, log = _parse_range(text)
            given[name] = (low, high, log)
    unknown = [n for n in given if n not in names]
    if unknown:
        raise TuneError(f"--range names {', '.join(map(repr, unknown))}, which is not in --params ({', '.join(names)})")
    out, seen = [], set()
    for name in names:
        key = PARAMETERS.get(name, name).replace("{kind}", str(data.get("controller", {}).get("kind")))
        if "." not in key:
            note = " (the exponents p, q, g, h are odd integers and are not tuned)" if name in ("p", "q", "g", "h") else ""
            raise TuneError(f"unknown parameter {name!r}{note}; allowed: {', '.join(PARAMETERS)}, or a dotted scenario key")
        if key in seen:
            raise TuneError(f"parameter {name!r} ({key}) is named twice")
        seen.add(key)
        node: Any = data
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if node is None or isinstance(node, dict):
            raise TuneError(f"parameter {name!r}: {key} is not a scenario field")
        if isinstance(node, bool) or not isinstance(node, float):
            raise TuneError(f"parameter {name!r}: {key} = {node!r} is not a real-valued gain (integers and choices are not tuned)")
        if name in given:
            low, high, log = given[name]
            log = (low > 0) if log is None else log
        else:
            if not node > 0:
                raise TuneError(f"parameter {name!r}: {key} = {node!r} is not positive, so it has no default range; give --range {name}=LOW:HIGH")
            low, high, log = 0.1 * node, 10.0 * node, True
        for value in (low, high):
            try:
                base.with_overrides({key: value})
            except ScenarioError as error:
                raise TuneError(f"parameter {name!r}: {key} = {value:g} (an end of its range) is not allowed: {error}") from None
        out.append(SearchParam(name=name, key=key, low=low, high=high, log=log, value=node))
    return out


def default_conditions(base: Scenario, n: int, seed: int = 0) -> list[dict[str, Any]]:
    """``n`` conditions: the nominal scenario, then seeded Monte Carlo variations.

    The variations draw the plant mass and inertia uniformly within ±20 % and each component of
    the initial pose and speed errors uniformly within ±0.1 of its value (a
    :mod:`nftsm.studies.sweep.plan` ``monte_carlo`` plan, so the draws are the same on every machine).

    Parameters
    ----------
    base : Scenario
    n : int
        Number of conditions, >= 1.
    seed : int

    Returns
    -------
    list of dict
        Dotted-key overrides per condition (the first is ``{}``).
    """
    if n < 1:
        raise TuneError(f"--conditions must be >= 1; got {n}")
    if n == 1:
        return [{}]
    pose = base.initial_error.pose
    speed = base.initial_error.speed
    spec = parse_sweep({
        "name": "tune-conditions",
        "base": base.name,
        "seed": seed,
        "monte_carlo": {
            "n": n - 1,
            "params": {
                "mismatch.m": {"dist": "uniform", "low": 0.8, "high": 1.2},
                "mismatch.I": {"dist": "uniform", "low": 0.8, "high": 1.2},
                "initial_error.pose": [{"dist": "uniform", "low": v - 0.1, "high": v + 0.1} for v in pose],
                "initial_error.speed": [{"dist": "uniform", "low": v - 0.1, "high": v + 0.1} for v in speed],
            },
        },
    })
    sweep = Sweep(spec=spec, base=base, source="<tune conditions>")
    check_axes(sweep)
    plan = build_plan(sweep)
    return [{}] + [plan.overrides(i) for i in range(plan.n_runs)]


@dataclass(frozen=True)
class Evaluation:
    """One set of gains evaluated over all conditions.

    Attributes
    ----------
    gains : dict
        Dotted key -> value.
    objective : float
        Aggregated objective (NaN if a run diverged or the metric is undefined).
    feasible : bool
        No run diverged, the objective is finite and every constraint holds.
    constraint_values : dict
        Constraint text -> worst value over the conditions.
    rows : list of dict
        Metrics of each condition (with derived metrics).
    """

    gains: dict[str, float]
    objective: float
    feasible: bool
    constraint_values: dict[str, float]
    rows: list[dict[str, float]] = field(repr=False)

    def mean(self, metric: str) -> float:
        """Mean of ``metric`` over the conditions (NaN if any is NaN or missing)."""
        values = [float(row.get(metric, math.nan)) for row in self.rows]
        return math.nan if any(math.isnan(v) for v in values) else sum(values) / len(values)

    def worst(self, metric: str) -> float:
        """Largest value of ``metric`` over the conditions (NaN if any is NaN or missing)."""
        values = [float(row.get(metric, math.nan)) for row in self.rows]
        return math.nan if any(math.isnan(v) for v in values) else max(values)


@dataclass(frozen=True)
class TuneResult:
    """Outcome of :func:`tune_gains`.

    Attributes
    ----------
    scenario : Scenario
        The scenario tuned (its own gains are the baseline).
    params : list of SearchParam
    objective : str
        Metric column.
    aggregate : str
        'mean' or 'max' over the conditions.
    constraints : list of Constraint
    conditions : list of dict
        Overrides of each condition.
    baseline : Evaluation
        The scenario's own (the paper's) gains.
    best : Evaluation or None
        The best feasible trial (None if none was feasible).
    trials : list of dict
        ``number``, gains, ``objective``, ``feasible`` of every trial.
    optimizer : str
    """

    scenario: Scenario
    params: list[SearchParam]
    objective: str
    aggregate: str
    constraints: list[Constraint]
    conditions: list[dict[str, Any]]
    baseline: Evaluation
    best: Evaluation | None
    trials: list[dict[str, Any]]
    optimizer: str
    seed: int

    def report(self) -> str:
        """Markdown comparison of the scenario's gains and the tuned gains."""
        constraint_text = ", ".join(map(str, self.constraints)) or "none"
        feasible = sum(1 for t in self.trials if t["feasible"])
        lines = [
            f"# Tuning `{self.scenario.name}`",
            "",
            f"- objective: {self.aggregate} of `{self.objective}` over {len(self.conditions)} conditions "
            f"(nominal + {len(self.conditions) - 1} seeded variations of mass, inertia, initial errors); minimised",
            f"- constraints (every condition): {constraint_text}",
            f"- {len(self.trials)} trials ({self.optimizer}, seed {self.seed}); {feasible} feasible; trial 0 = the scenario's gains",
            "",
        ]
        best = self.best
        header = "| | scenario (paper) | tuned | search range |"
        lines += [header, "|---|---:|---:|---|"]
        for p in self.params:
            tuned = _fmt(best.gains[p.key]) if best else "-"
            lines.append(f"| `{p.key}` | {_fmt(p.value)} | {tuned} | {_fmt(p.low)} to {_fmt(p.high)} ({'log' if p.log else 'linear'}) |")
        lines.append(f"| **{self.aggregate} {self.objective}** | {_fmt(self.baseline.objective)} | {_fmt(best.objective) if best else '-'} | |")
        for text in self.baseline.constraint_values:
            lines.append(f"| worst {text} | {_fmt(self.baseline.constraint_values[text])} | {_fmt(best.constraint_values[text]) if best else '-'} | |")
        lines.append(f"| feasible | {'yes' if self.baseline.feasible else 'no'} | {'yes' if best else '-'} | |")
        for metric in REPORT_METRICS:
            if metric == self.objective and self.aggregate == "mean":
                continue
            lines.append(f"| mean {metric} | {_fmt(self.baseline.mean(metric))} | {_fmt(best.mean(metric)) if best else '-'} | |")
        lines.append(f"| nominal {self.objective} | {_fmt(self.baseline.rows[0].get(self.objective, math.nan))} | {_fmt(best.rows[0].get(self.objective, math.nan)) if best else '-'} | |")
        lines.append("")
        if best is None:
            lines.append("No trial satisfied the constraints; widen the ranges, relax the constraints or run more trials.")
        elif self.baseline.feasible and math.isfinite(self.baseline.objective) and self.baseline.objective != 0:
            change = 100.0 * (best.objective - self.baseline.objective) / abs(self.baseline.objective)
            lines.append(f"Tuned gains change the objective by {change:+.1f} % against the scenario's gains.")
        return "\n".join(lines) + "\n"

    def best_scenario(self) -> Scenario:
        """The (nominal) scenario with the tuned gains; the scenario itself if none was feasible."""
        return self.scenario.with_overrides(self.best.gains) if self.best else self.scenario

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (gains, objective values, constraints, trials)."""

        def evaluation(e: Evaluation | None):
            if e is None:
                return None
            return {
                "gains": e.gains,
                "objective": e.objective,
                "feasible": e.feasible,
                "constraints": e.constraint_values,
                "mean_metrics": {m: e.mean(m) for m in REPORT_METRICS},
            }

        return {
            "scenario": self.scenario.name,
            "objective": self.objective,
            "aggregate": self.aggregate,
            "constraints": [str(c) for c in self.constraints],
            "params": [p.__dict__ for p in self.params],
            "conditions": self.conditions,
            "optimizer": self.optimizer,
            "seed": self.seed,
            "baseline": evaluation(self.baseline),
            "best": evaluation(self.best),
            "trials": self.trials,
        }


def _fmt(value: float) -> str:
    return "nan" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.4g}"


def _require_optuna():
    try:
        import optuna
    except ImportError:
        raise TuneError("nftsm tune needs Optuna: pip install 'nftsm[tune]'") from None
    return optuna


class _Evaluator:
    """Evaluates gains over the conditions with one simulate_metrics batch; memoised."""

    def __init__(self, base: Scenario, conditions, objective: str, aggregate: str, constraints, derive=None):
        self.base = base
        self.derive = derive
        self.conditions = conditions
        self.objective = objective
        self.aggregate = aggregate
        self.constraints = constraints
        self.cache: dict[tuple, Evaluation] = {}

    def __call__(self, gains: dict[str, float]) -> Evaluation:
        from nftsm.simulation.batch import simulate_metrics

        key = tuple(sorted(gains.items()))
        if key in self.cache:
            return self.cache[key]
        scenarios = [self.base.with_overrides({**condition, **gains}) for condition in self.conditions]
        rows = [add_derived_metrics(row) for row in simulate_metrics(scenarios)]
        if self.derive is not None:
            rows = [self.derive(row) for row in rows]
        values = [float(row.get(self.objective, math.nan)) for row in rows]
        diverged = any(row.get("diverged", 0.0) for row in rows)
        if diverged or any(math.isnan(v) for v in values):
            objective = math.nan
        else:
            objective = sum(values) / len(values) if self.aggregate == "mean" else max(values)
        constraint_values = {str(c): c.worst([float(r.get(c.metric, math.nan)) for r in rows]) for c in self.constraints}
        violations = [c.violation([float(r.get(c.metric, math.nan)) for r in rows]) for c in self.constraints]
        feasible = not math.isnan(objective) and all(v <= 0 for v in violations)
        evaluation = Evaluation(gains=dict(gains), objective=objective, feasible=feasible, constraint_values=constraint_values, rows=rows)
        self.cache[key] = evaluation
        return evaluation

    def violations(self, evaluation: Evaluation) -> list[float]:
        """Optuna constraint values (<= 0 feasible): one per constraint, plus divergence/NaN."""
        out = [c.violation([float(r.get(c.metric, math.nan)) for r in evaluation.rows]) for c in self.constraints]
        out.append(-1.0 if not math.isnan(evaluation.objective) else 1.0)
        return out


def tune_gains(
    scenario: str | Path | Scenario,
    params: Sequence[str] = ("k1", "k2", "k3", "alpha", "beta"),
    *,
    objective: str = "itae",
    constraints: Sequence[str | Constraint] = (),
    trials: int = 50,
    conditions: int | Sequence[dict[str, Any]] = 8,
    aggregate: str = "mean",
    ranges: Sequence[str] | dict[str, tuple] = (),
    seed: int = 0,
    overrides: dict[str, Any] | Sequence[str] | None = None,
    progress: bool = False,
    derive: Callable[[dict[str, float]], dict[str, float]] | None = None,
) -> TuneResult:
    """Tune gains of ``scenario`` for a robust objective over Monte Carlo conditions.

    Parameters
    ----------
    scenario : str, Path or Scenario
        Shipped name, TOML path or Scenario; its own gains are the baseline and trial 0.
    params : sequence of str
        Short names (:data:`PARAMETERS`) or dotted keys.
    objective : str
        Metric (or alias) to minimise; ``itae`` is ``itae_x_e + itae_y_e + itae_theta_e``.
    constraints : sequence of str or Constraint
        ``"max_abs_tau<=2"``-style, required in every condition.
    trials : int
        Optimiser trials, >= 1.
    conditions : int or sequence of dict
        Number of conditions (:func:`default_conditions`) or explicit overrides per condition.
    aggregate : {'mean', 'max'}
        Objective over the conditions.
    ranges : sequence of str or dict
        Search ranges (see :func:`search_params`).
    seed : int
        Seeds the conditions and the optimiser.
    overrides : dict or list of str, optional
        Dotted-key overrides of the scenario (e.g. ``simulation.duration=2``).
    progress : bool
        Show a progress bar over the trials.
    derive : callable, optional
        ``derive(row) -> row`` adding metrics of its own to every condition's metric row (after
        :func:`~nftsm.studies.sweep.chunks.add_derived_metrics`), so that the objective and the
        constraints may name them (the league's weighted cost, :mod:`nftsm.studies.league.spec`).

    Returns
    -------
    TuneResult

    Raises
    ------
    TuneError, ScenarioError
        Bad parameters, ranges, objective or constraints.
    """
    optuna = _require_optuna()
    base = load_scenario(scenario, overrides)
    if trials < 1:
        raise TuneError(f"--trials must be >= 1; got {trials}")
    if aggregate not in ("mean", "max"):
        raise TuneError(f"--aggregate must be 'mean' or 'max'; got {aggregate!r}")
    space = search_params(base, list(params), ranges)
    parsed = [c if isinstance(c, Constraint) else parse_constraint(c) for c in constraints]
    condition_list = default_conditions(base, conditions, seed) if isinstance(conditions, int) else [dict(c) for c in conditions]
    metric = resolve_metric(objective)
    evaluate = _Evaluator(base, condition_list, metric, aggregate, parsed, derive)
    baseline = evaluate({p.key: p.value for p in space})
    known = set(baseline.rows[0])
    if baseline.rows and "diverged" in known and len(known) > 2:
        unknown = [name for name in [metric, *(c.metric for c in parsed)] if name not in known]
        if unknown:
            raise TuneError(
                f"unknown metric {', '.join(map(repr, unknown))}; allowed: {', '.join(sorted(known))} "
                f"(aliases: {', '.join(f'{a}={m}' for a, m in METRIC_ALIASES.items())})"
            )

    native_constraints = hasattr(optuna.trial.Trial, "set_constraint")

    def objective_function(trial) -> float:
        gains = {p.key: trial.suggest_float(p.name, p.low, p.high, log=p.log) for p in space}
        evaluation = evaluate(gains)
        violations = evaluate.violations(evaluation)
        if native_constraints:  # Optuna >= 5
            for index, value in enumerate(violations):
                trial.set_constraint(f"c{index}", value)
        trial.set_user_attr("violations", violations)
        trial.set_user_attr("feasible", evaluation.feasible)
        return evaluation.objective if math.isfinite(evaluation.objective) else _PENALTY

    bar = None
    if progress:
        try:
            from tqdm.auto import tqdm

            bar = tqdm(total=trials, unit="trial", desc=f"tune {base.name}", dynamic_ncols=True)
        except ImportError:  # pragma: no cover
            bar = None
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            if native_constraints:
                sampler = optuna.samplers.TPESampler(seed=seed)
            else:  # Optuna 4: constraints through constraints_func
                sampler = optuna.samplers.TPESampler(seed=seed, constraints_func=lambda t: t.user_attrs["violations"])
            study = optuna.create_study(direction="minimize", sampler=sampler)
            if all(p.low <= p.value <= p.high for p in space):
                study.enqueue_trial({p.name: p.value for p in space})

            def callback(study_, trial_):
                if bar is not None:
                    bar.update(1)

            study.optimize(objective_function, n_trials=trials, callbacks=[callback], catch=())
    finally:
        optuna.logging.set_verbosity(verbosity)
        if bar is not None:
            bar.close()
    records, best = [], None
    for trial in study.trials:
        if trial.state != optuna.trial.TrialState.COMPLETE:
            continue
        gains = {p.key: trial.params[p.name] for p in space}
        evaluation = evaluate(gains)
        records.append({"number": trial.number, **gains, "objective": evaluation.objective, "feasible": evaluation.feasible})
        if evaluation.feasible and (best is None or evaluation.objective < best.objective):
            best = evaluation
    return TuneResult(
        scenario=base, params=space, objective=metric, aggregate=aggregate, constraints=parsed,
        conditions=condition_list, baseline=baseline, best=best, trials=records,
        optimizer=f"Optuna {optuna.__version__} TPESampler", seed=seed,
    )


def write_tune(result: TuneResult, out: str | Path, overwrite: bool = False) -> list[Path]:
    """Write ``tune.json``, ``trials.csv``, ``report.md`` and ``best.toml`` into ``out``, whole or
    not at all (:func:`nftsm.folders.staged_folder`, ending with ``manifest.json``).

    Parameters
    ----------
    result : TuneResult
    out : str or Path
    overwrite : bool
        Replace an earlier ``tune --out`` folder.

    Returns
    -------
    list of Path

    Raises
    ------
    ResultFolderError
        ``out`` holds an earlier tune output and ``overwrite`` is false, holds other files, or is being written.
    """
    from nftsm.folders import staged_folder

    out = Path(out)
    with staged_folder(out, overwrite, "tune") as stage:
        _write_tune(result, stage)
    return [out / "tune.json", out / "trials.csv", out / "report.md", out / "best.toml"]


def _write_tune(result: TuneResult, out: Path) -> list[Path]:
    from nftsm.files import write_atomic

    files = [out / "tune.json", out / "trials.csv", out / "report.md", out / "best.toml"]
    write_atomic(files[0], json.dumps(result.to_dict(), indent=2, allow_nan=True) + "\n")
    buffer = io.StringIO()
    names = ["number", *(p.key for p in result.params), "objective", "feasible"]
    writer = csv.DictWriter(buffer, fieldnames=names)
    writer.writeheader()
    writer.writerows(result.trials)
    write_atomic(files[1], buffer.getvalue())
    write_atomic(files[2], result.report())
    write_atomic(files[3], result.best_scenario().to_toml())
    return files
