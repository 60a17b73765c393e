"""Scenarios: the validated description of one closed-loop run (:mod:`~nftsm.scenario.schema`)
and the shipped TOML files (``shipped/``)."""

from nftsm.scenario.schema import Scenario, ScenarioError, list_scenarios, load_scenario

__all__ = ["Scenario", "ScenarioError", "list_scenarios", "load_scenario"]
