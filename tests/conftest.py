import functools

import pytest

from nftsm.simulation.single import simulate


@functools.cache
def _cached(name: str, overrides: tuple[tuple[str, object], ...]):
    return simulate(name, {k: list(v) if isinstance(v, tuple) else v for k, v in overrides})


@pytest.fixture(scope="session")
def run():
    """``run(name, **dotted_overrides)`` -> Result, cached across the session (results are immutable data)."""

    def _run(name: str = "paper-sine", overrides: dict | None = None):
        items = ((k, tuple(v) if isinstance(v, list) else v) for k, v in (overrides or {}).items())
        return _cached(name, tuple(sorted(items)))

    return _run
