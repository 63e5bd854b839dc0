"""The strict base of every scenario section: unknown fields refused, NaN and infinities
refused, no silent coercion (pydantic models, frozen); and :class:`ConfigError`, what any problem
with a scenario (its file, a field, an override) raises."""
from __future__ import annotations

from types import UnionType
from typing import Any, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, field_validator


class ConfigError(ValueError):
    """A scenario file or override is invalid; the message names the field and the problem."""


def _kinds(annotation: Any) -> set[type]:
    """The plain types a field annotation admits (``int | None`` -> {int, NoneType})."""
    args = get_args(annotation)
    if get_origin(annotation) in (Union, UnionType):
        return set().union(*(_kinds(a) for a in args))
    return {annotation} if isinstance(annotation, type) else set()


class Strict(BaseModel):
    """Unknown fields refused, NaN and infinities refused, no silent coercion: a number field
    takes a number (not ``true``, not ``"5"``), a flag takes true or false."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_coercion(cls, value: Any, info) -> Any:
        kinds = _kinds(cls.model_fields[info.field_name].annotation)
        numeric = bool(kinds & {int, float})
        if numeric and (isinstance(value, (bool, str))):
            raise ValueError(f"must be a number, not {type(value).__name__} {value!r}")
        if kinds == {bool} and not isinstance(value, bool):
            raise ValueError(f"must be true or false, not {value!r}")
        if int in kinds and float not in kinds and isinstance(value, float):
            raise ValueError(f"must be an integer, not {value!r}")
        return value
