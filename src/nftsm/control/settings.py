"""Validation shared by the laws' settings models: the base model and the range checks whose
messages name the field, the value and what is allowed."""

from __future__ import annotations

import math

from nftsm.validation import SettingsModel


class LawSettings(SettingsModel):
    """Base of a law's settings model: frozen, unknown fields refused, every field with a default;
    ``true``/``false`` refused for numeric fields, and ``model_copy(update=...)`` validated
    (:class:`nftsm.validation.SettingsModel`)."""


class NoSettings(LawSettings):
    """A law without settings."""


def finite_positive(name: str, value: float) -> float:
    """``value`` if it is a finite number > 0, else ``ValueError`` naming ``name`` and ``value``."""
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"must be a finite number > 0; got {name}={value!r}")
    return value


def finite_non_negative(name: str, value: float) -> float:
    """``value`` if it is a finite number >= 0, else ``ValueError`` naming ``name`` and ``value``."""
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"must be a finite number >= 0; got {name}={value!r}")
    return value
