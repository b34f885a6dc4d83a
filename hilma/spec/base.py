"""Shared building blocks of the spec language: strict frozen models, ordered ranges, finite numbers."""

from __future__ import annotations

import math
from typing import Annotated, Any, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Tag, model_validator


class FieldPathError(ValueError):
    """A ValueError from a model validator that knows which field (path relative to the model) it is about."""

    def __init__(self, path: tuple, message: str):
        self.path = tuple(path)
        super().__init__(message)


class Spec(BaseModel):
    """Base of every spec model: unknown fields are errors, values are immutable, floats finite."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, validate_default=True)


def _finite(x: float) -> float:
    if not math.isfinite(x):
        raise ValueError("must be a finite number")
    return x


Finite = Annotated[float, AfterValidator(_finite)]
PositiveFloat = Annotated[float, Field(gt=0), AfterValidator(_finite)]
NonNegFloat = Annotated[float, Field(ge=0), AfterValidator(_finite)]
PositiveInt = Annotated[int, Field(gt=0)]
NonNegInt = Annotated[int, Field(ge=0)]
Probability = Annotated[float, Field(ge=0, le=1)]


class Range(Spec):
    """A closed interval [low, high]; written in YAML as [low, high] or {low: .., high: ..}."""

    low: Finite
    high: Finite

    @model_validator(mode="before")
    @classmethod
    def _from_pair(cls, value):
        if isinstance(value, (list, tuple)):
            if len(value) != 2:
                raise ValueError("a range is [low, high]")
            return {"low": value[0], "high": value[1]}
        return value

    @model_validator(mode="after")
    def _ordered(self):
        if self.low > self.high:
            raise ValueError(f"range must have low <= high, got [{self.low}, {self.high}]")
        return self

    def as_tuple(self) -> tuple[float, float]:
        return (self.low, self.high)


def added_field(default: Any, *, description: str) -> Any:
    """A field added after specs were first hashed: at its default (the behaviour from before it existed)
    it is left out of model_dump, so resolved specs, job hashes and shipped artifacts from before keep
    matching."""
    return Field(default=default, exclude_if=lambda v: v == default, description=description)


def rng(low: float, high: float) -> Range:
    """Shorthand for defaults: `rng(-1, 1)`."""
    return Range(low=low, high=high)


def tagged_union(*models: type[BaseModel], default: str | None = None) -> Any:
    """A union of specs selected by their `kind` field; a missing kind means `default` (if any)."""

    def kind_of(value: Any) -> str | None:
        if isinstance(value, dict):
            return value.get("kind", default)
        return getattr(value, "kind", default)

    members = tuple(Annotated[m, Tag(m.model_fields["kind"].default)] for m in models)
    return Annotated[Union[members], Discriminator(kind_of)]  # type: ignore[valid-type]
