"""The league's held-out condition families: each draws ``n`` scenario overrides from a numpy Generator.

Every family is judged on conditions the tuning never saw. The tuning's own conditions
(:func:`nftsm.studies.tune.default_conditions`: mass and inertia of the controller's model within
±20 %, initial pose and speed errors within ±0.1 of the scenario's) are a family of their own,
``training``, which is not one of these. Runs are drawn one after another from one generator,
so the first ``k`` runs of a family of ``n > k`` runs are those of a family of ``k`` runs.

``nominal``
    Initial pose errors (x, y, theta) and speed errors (v, w) each uniform in [-0.3, 0.3]
    (m, m, rad; m/s, rad/s): wider than the training's.
``disturbance``
    The paper's disturbance kind (``disturbance.kind = "paper"``,
    :mod:`nftsm.dynamics.disturbances.paper`) with each amplitude the package's default
    (0.5, 0.5, 0.2) times a factor uniform in [0.5, 1.5] and each phase uniform in [0, 2 pi);
    initial errors as ``nominal``.
``mismatch``
    The plant's mass and yaw inertia each the scenario's times a factor uniform in [0.7, 1.3],
    while the controller's model keeps the scenario's values (``mismatch.m`` and ``mismatch.I``
    set to the inverse factor: the model is the plant's value times them); initial errors as
    ``nominal``.
``delay``
    Sampled control at the scenario's ``simulation.sample_time``, the torque applied a whole
    number of samples late (``simulation.delay``): uniform in 1..20 samples; initial errors as
    ``nominal``.
``actuator_limits``
    ``actuator.torque_limit`` uniform in [0.3, 1.0] N m (the untuned paper's law peaks near
    0.5 N m on ``paper-sine``); initial errors as ``nominal``.
``encoders``
    Sampled control, ``sensor.kind = "encoders"`` with a resolution drawn from 1024, 2048 and
    4096 ticks per revolution, Gaussian tick noise with a standard deviation uniform in
    [0, 0.5] tick, the odometry's wheel radius off by a relative error uniform in [-1 %, 1 %], the
    speeds by backward differences (``observer.kind = "none"``), a drawn ``sensor.seed``;
    initial errors as ``nominal``. Sensed runs run one by one (the compiled sensed loop, not the
    parallel batch), so a spec may judge this family with fewer runs or a shorter duration
    (``[judging.per_family.encoders]``).
``external_pose``
    Sampled control, ``sensor.kind = "external_pose"``: fixes at 10, 20, 25 or 50 Hz with a
    latency of 0-100 ms (whole milliseconds), position noise uniform in [0, 1 cm] and heading
    noise uniform in [0, 0.01 rad], a drawn ``sensor.seed``; initial errors as ``nominal``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from nftsm.errors import LeagueError
from nftsm.scenario.schema import Scenario

Overrides = dict[str, Any]


@dataclass(frozen=True)
class Family:
    """A held-out condition family.

    Attributes
    ----------
    name : str
    code : int
        Stable number of the family: the branch of its seed (:mod:`nftsm.studies.league.seeds`).
        Adding a family never changes another's draws.
    description : str
    sensed : bool
        Its runs read sensor kinds (run one by one, not in the parallel batch).
    draw_one : callable
        ``draw_one(base, rng) -> dict``: one run's dotted-key overrides.
    """

    name: str
    code: int
    description: str
    sensed: bool
    draw_one: Callable[[Scenario, np.random.Generator], Overrides]

    def draw(self, base: Scenario, rng: np.random.Generator, n: int) -> list[Overrides]:
        """``n`` runs' overrides, drawn one run after another from ``rng``.

        Parameters
        ----------
        base : Scenario
            The league's scenario (the family's values may be relative to it).
        rng : numpy.random.Generator
        n : int
            Number of runs, >= 1.

        Returns
        -------
        list of dict
        """
        if n < 1:
            raise LeagueError(f"family {self.name!r}: the number of runs must be >= 1; got {n}")
        return [self.draw_one(base, rng) for _ in range(n)]


def _initial_errors(rng: np.random.Generator) -> Overrides:
    pose = [float(v) for v in rng.uniform(-0.3, 0.3, size=3)]
    speed = [float(v) for v in rng.uniform(-0.3, 0.3, size=2)]
    return {"initial_error.pose": pose, "initial_error.speed": speed}


def _nominal(base: Scenario, rng: np.random.Generator) -> Overrides:
    return _initial_errors(rng)


def _disturbance(base: Scenario, rng: np.random.Generator) -> Overrides:
    out = _initial_errors(rng)
    amplitude = [float(a * f) for a, f in zip((0.5, 0.5, 0.2), rng.uniform(0.5, 1.5, size=3))]
    phase = [float(v) for v in rng.uniform(0.0, 2.0 * math.pi, size=3)]
    out.update({"disturbance.kind": "paper", "disturbance.paper.amplitude": amplitude, "disturbance.paper.phase": phase})
    return out


def _mismatch(base: Scenario, rng: np.random.Generator) -> Overrides:
    out = _initial_errors(rng)
    mass, inertia = (float(f) for f in rng.uniform(0.7, 1.3, size=2))
    out.update({
        "robot.m": base.robot.m * mass, "robot.I": base.robot.I * inertia,
        "mismatch.m": base.mismatch.m / mass, "mismatch.I": base.mismatch.I / inertia,
    })
    return out


def _delay(base: Scenario, rng: np.random.Generator) -> Overrides:
    out = _initial_errors(rng)
    samples = int(rng.integers(1, 21))
    out.update({"simulation.control": "sampled", "simulation.delay": samples * base.simulation.sample_time})
    return out


def _actuator_limits(base: Scenario, rng: np.random.Generator) -> Overrides:
    out = _initial_errors(rng)
    out["actuator.torque_limit"] = float(rng.uniform(0.3, 1.0))
    return out


def _encoders(base: Scenario, rng: np.random.Generator) -> Overrides:
    out = _initial_errors(rng)
    out.update({
        "simulation.control": "sampled",
        "sensor.kind": "encoders",
        "sensor.encoders.ticks_per_rev": int(rng.choice([1024, 2048, 4096])),
        "sensor.encoders.tick_noise": float(rng.uniform(0.0, 0.5)),
        "sensor.encoders.radius_error": float(rng.uniform(-0.01, 0.01)),
        "sensor.seed": int(rng.integers(0, 2**32 - 1)),
        "observer.kind": "none",
    })
    return out


def _external_pose(base: Scenario, rng: np.random.Generator) -> Overrides:
    out = _initial_errors(rng)
    out.update({
        "simulation.control": "sampled",
        "sensor.kind": "external_pose",
        "sensor.external_pose.rate": float(rng.choice([10.0, 20.0, 25.0, 50.0])),
        "sensor.external_pose.latency": int(rng.integers(0, 101)) * 1e-3,
        "sensor.external_pose.position_std": float(rng.uniform(0.0, 0.01)),
        "sensor.external_pose.heading_std": float(rng.uniform(0.0, 0.01)),
        "sensor.seed": int(rng.integers(0, 2**32 - 1)),
        "observer.kind": "none",
    })
    return out


FAMILIES: dict[str, Family] = {family.name: family for family in (
    Family("nominal", 1, "initial pose and speed errors within ±0.3", False, _nominal),
    Family("disturbance", 2, "the paper's disturbance, amplitudes x0.5-1.5, random phases", False, _disturbance),
    Family("mismatch", 3, "plant mass and inertia ±30 % against the controller's model", False, _mismatch),
    Family("delay", 4, "sampled control, torque applied 1-20 samples late", False, _delay),
    Family("actuator_limits", 5, "torque limit 0.3-1.0 N m", False, _actuator_limits),
    Family("encoders", 6, "wheel encoders (1024-4096 ticks, tick noise), speeds by differences", True, _encoders),
    Family("external_pose", 7, "external pose fixes at 10-50 Hz, 0-100 ms latency, noise", True, _external_pose),
)}
"""The held-out families by name (see the module docstring)."""

TRAINING = "training"
"""The name of the tuning's own conditions (:func:`nftsm.studies.tune.default_conditions`), not a held-out family."""


def get_family(name: str) -> Family:
    """The family called ``name``.

    Raises
    ------
    LeagueError
        For an unknown name, listing the known ones.
    """
    try:
        return FAMILIES[name]
    except KeyError:
        note = " (the tuning's own conditions are not judged)" if name == TRAINING else ""
        raise LeagueError(f"unknown family {name!r}{note}; known families: {', '.join(FAMILIES)}") from None
