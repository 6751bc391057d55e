"""Base pieces of the experiment schema: strict tables and fields that carry their unit."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

Vec = float | list[float]


def f(default: Any, unit: str, description: str, **kw: Any) -> Any:
    """A field with its unit (quoted in errors and in ``describe``)."""
    return Field(default, description=description, json_schema_extra={"unit": unit}, **kw)


class Spec(BaseModel):
    """A table of a scenario file: unknown keys are rejected."""

    model_config = ConfigDict(extra="forbid")
