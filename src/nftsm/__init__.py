"""nftsm: finite-time trajectory tracking control of wheeled mobile robots.

The public API is loaded lazily, so ``import nftsm`` (and ``nftsm --help``) stays fast and
nothing is compiled at import. A name, once loaded, is bound in this module, so it stays what
it is however often it is used (no public name is also the name of a subpackage).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "Scenario": "nftsm.scenario.schema",
    "ScenarioError": "nftsm.errors",
    "load_scenario": "nftsm.scenario.schema",
    "list_scenarios": "nftsm.scenario.schema",
    "simulate": "nftsm.simulation.single",
    "NftsmError": "nftsm.errors",
    "SimulationDiverged": "nftsm.errors",
    "SingularControl": "nftsm.errors",
    "Result": "nftsm.result",
    "summary_metrics": "nftsm.metrics",
    "settle_times": "nftsm.control.finite_time",
    "SettleTimes": "nftsm.control.finite_time",
    "reproduce_paper": "nftsm.studies.paper",
    "simulate_batch": "nftsm.simulation.batch",
    "simulate_metrics": "nftsm.simulation.batch",
    "compare": "nftsm.studies.compare",
    "Controller": "nftsm.simulation.component",
    "Plant": "nftsm.simulation.component",
    "register_law": "nftsm.control.registry",
    "register_tracker": "nftsm.control.tracking",
    "Law": "nftsm.control.registry",
    "LawSettings": "nftsm.control.settings",
}
_MODULES = {"plots": "nftsm.outputs.plots"}

__all__ = sorted([*_EXPORTS, *_MODULES])


def __getattr__(name: str):
    if name in _MODULES:
        value = importlib.import_module(_MODULES[name])
    elif name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    else:
        raise AttributeError(f"module 'nftsm' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
