"""Validation shared by every settings model (scenario tables, law settings, sweep files).

* :class:`NestedFieldErrors`: field errors found by a model-level validator, each with its own
  location, so messages still name the field.
* :func:`refuse_booleans`: a ``before`` model validator that refuses ``true``/``false`` given for
  an integer or float field (pydantic's lax mode would read them as 1 and 0), showing the value
  as given.
* :func:`shown`: a value spelt as in TOML (``true``, ``[1, 2]``, ``"text"``), for messages.
"""

from __future__ import annotations

import functools
import math
import types
import typing
from typing import Any


class NestedFieldErrors(ValueError):
    """Errors of fields inside a table that a before-validator checks itself: ``(location, message)`` pairs,
    locations relative to the table; :func:`format_validation_error` prints each on its own line."""

    def __init__(self, problems: list[tuple[str, str]]):
        self.problems = problems
        super().__init__("; ".join(f"{location}: {message}" for location, message in problems))


def shown(value: Any) -> str:
    """``value`` spelt as TOML would (booleans ``true``/``false``, strings quoted, lists bracketed)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(shown(v) for v in value) + "]"
    if isinstance(value, str):
        return repr(value)
    return repr(value)


def _numeric(annotation: Any) -> bool:
    """Whether ``annotation`` accepts an int or float anywhere (and is not itself ``bool``)."""
    if annotation is bool:
        return False
    if annotation in (int, float):
        return True
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        return False
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType, tuple, list, typing.Annotated) or args:
        return any(_numeric(arg) for arg in args if arg is not Ellipsis)
    return False


def _has_boolean(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)):
        return any(_has_boolean(v) for v in value)
    return False


def refuse_booleans(model: type, data: Any) -> Any:
    """``data`` unchanged, or :class:`NestedFieldErrors` naming every numeric field given a boolean.

    Use as the body of a ``@model_validator(mode="before")``. A field is numeric if its annotation
    contains ``int`` or ``float`` (tuples of numbers included); ``bool`` fields are not touched.
    """
    if not isinstance(data, dict):
        return data
    problems = []
    for name, kind in _numeric_fields(model):
        if name in data and _has_boolean(data[name]):
            problems.append((name, f"must be {kind}, not a boolean (true/false are not numbers); got {name}={shown(data[name])}"))
    if problems:
        raise NestedFieldErrors(problems)
    return data


@functools.cache
def _numeric_fields(model: type) -> tuple[tuple[str, str], ...]:
    """``(name, "an integer" or "a number")`` of each numeric field of ``model``: its annotations
    read once per model class, not once per validation."""
    return tuple((name, "an integer" if info.annotation is int else "a number")
                 for name, info in model.model_fields.items() if _numeric(info.annotation))


from pydantic import BaseModel, ConfigDict, ValidationError, model_validator  # noqa: E402


class SettingsModel(BaseModel):
    """Base of the scenario's tables and of the laws' settings models.

    Frozen, unknown fields refused, every default validated; ``true``/``false`` refused for
    numeric fields (:func:`refuse_booleans`); and :meth:`model_copy` with ``update`` validates the
    copy, so a changed scenario cannot skip the checks a loaded one passes.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)

    @model_validator(mode="before")
    @classmethod
    def _refuse_booleans(cls, data: Any) -> Any:
        return refuse_booleans(cls, data)

    def model_copy(self, *, update: dict[str, Any] | None = None, deep: bool = False):
        """A copy, with ``update`` applied and validated like a new model.

        Raises
        ------
        nftsm.errors.ScenarioError
            If the updated copy is not valid; the message names each bad field.
        """
        if not update:
            return super().model_copy(deep=deep)
        from nftsm.errors import ScenarioError

        fields = {**dict(self), **update}
        try:
            return type(self).model_validate(fields)
        except ValidationError as error:
            title = f"invalid {type(self).__name__} from model_copy(update={sorted(update)})"
            raise ScenarioError(format_validation_error(error, title, type(self))) from None


class SpecModel(BaseModel):
    """Base of the tables of a study's spec file (sweeps, leagues): frozen; an unknown field is refused
    with the fields allowed in its table; ``true``/``false`` refused for numeric fields
    (:func:`refuse_booleans`)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    @model_validator(mode="before")
    @classmethod
    def _known_fields(cls, data: Any) -> Any:
        if isinstance(data, dict):
            unknown = [key for key in data if key not in cls.model_fields]
            if unknown:
                allowed = ", ".join(cls.model_fields)
                raise ValueError(f"unknown field {', '.join(map(repr, unknown))}; allowed fields here: {allowed}")
        return refuse_booleans(cls, data)


def validation_problems(error: ValidationError, root: type[BaseModel] | None = None) -> list[tuple[str, str]]:
    """``(dotted location, message)`` for every bad field of a pydantic error.

    With ``root``, an unknown field's message lists the fields allowed in its table.
    """
    problems = []
    for item in error.errors():
        location = ".".join(str(part) for part in item["loc"])
        nested = (item.get("ctx") or {}).get("error")
        if isinstance(nested, NestedFieldErrors):
            problems.extend((f"{location}.{inner}" if location else inner, message) for inner, message in nested.problems)
            continue
        message = item["msg"].removeprefix("Value error, ")
        if item["type"] == "missing":
            message = "required field is missing"
        elif item["type"] == "extra_forbidden":
            table = _table_of(root, item["loc"][:-1]) if root else None
            message = f"unknown field; allowed fields here: {', '.join(table.model_fields)}" if table else "unknown field"
        elif "; got" not in message and not isinstance(item.get("input"), dict):
            message = f"{message}; got {shown(item.get('input'))}"
        problems.append((location, message))
    return problems


def format_validation_error(error: ValidationError, title: str, root: type[BaseModel] | None = None) -> str:
    """One line per bad field: its dotted location, what is wrong, and the value given.

    With ``root``, an unknown field's line lists the fields allowed in its table.
    """
    lines = [f"{location}: {message}" if location else message for location, message in validation_problems(error, root)]
    return f"{title}:\n  " + "\n  ".join(lines)


def _table_of(root: type[BaseModel], location: tuple) -> type[BaseModel] | None:
    model = root
    for part in location:
        field = model.model_fields.get(str(part))
        if field is None or not (isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel)):
            return None
        model = field.annotation
    return model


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


def finite_values(name: str, value):
    """``value`` (a number or a sequence of numbers) if every number is finite, else ``ValueError``."""
    values = value if isinstance(value, (tuple, list)) else (value,)
    if not all(math.isfinite(v) for v in values):
        shown_value = list(value) if isinstance(value, (tuple, list)) else value
        raise ValueError(f"must be finite; got {name}={shown_value!r}")
    return value


def integer_in(name: str, value: int, low: int, high: int | None = None) -> int:
    """``value`` if ``low <= value <= high`` (no upper bound when ``high`` is None), else ``ValueError``."""
    if value < low or (high is not None and value > high):
        allowed = f"an integer from {low} to {high}" if high is not None else f"an integer >= {low}"
        raise ValueError(f"must be {allowed}; got {name}={value}")
    return value
