"""The league's seeds: training, judging and bootstrap draws from distinct branches of numpy's SeedSequence.

A branch is the first entry of a :class:`numpy.random.SeedSequence` spawn key:

- ``(0,)`` of ``[tuning] seed``: the training seed, which seeds the tuning's conditions
  (:func:`nftsm.studies.tune.default_conditions`) and its optimiser;
- ``(1, family code)`` of ``[judging] seed``: one seed per held-out family, whose generator
  draws that family's runs (:mod:`nftsm.studies.league.families`);
- ``(2, ...)`` of ``[judging] seed``: the bootstrap resamples of the summary's intervals.

Sequences of different spawn keys are independent streams even when the two seeds are equal;
:func:`check_disjoint` also checks that no judging seed equals the training seed as an integer.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from nftsm.errors import LeagueError

TRAINING_BRANCH = 0
JUDGING_BRANCH = 1
BOOTSTRAP_BRANCH = 2


def _integer(sequence: np.random.SeedSequence) -> int:
    """A 32-bit integer of ``sequence``'s state (a valid seed of every nftsm seed field and of Optuna's sampler)."""
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def training_seed(seed: int) -> int:
    """The seed of the tuning's conditions and optimiser: branch ``(0,)`` of ``[tuning] seed``."""
    return _integer(np.random.SeedSequence(seed, spawn_key=(TRAINING_BRANCH,)))


def family_seed(seed: int, code: int) -> int:
    """The seed of one held-out family's draws: branch ``(1, code)`` of ``[judging] seed``."""
    return _integer(np.random.SeedSequence(seed, spawn_key=(JUDGING_BRANCH, code)))


def bootstrap_generator(seed: int, *key: int) -> np.random.Generator:
    """The generator of one interval's bootstrap resamples: branch ``(2, *key)`` of ``[judging] seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(BOOTSTRAP_BRANCH, *key)))


def check_disjoint(training: int, judging: Iterable[int]) -> None:
    """Raise unless no judging seed equals the training seed.

    Raises
    ------
    LeagueError
        Naming the seed both use.
    """
    shared = sorted({int(s) for s in judging} & {int(training)})
    if shared:
        raise LeagueError(f"a judging seed equals the training seed ({shared[0]}); choose another [judging] seed")
