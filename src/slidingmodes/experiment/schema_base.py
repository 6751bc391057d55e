"""Base pieces of the experiment schema: strict tables and fields that carry their unit."""

from __future__ import annotations

import json
import typing
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

#: the error type of a boolean given for a number (files.schema_error names the field and the fix)
BOOL_FOR_NUMBER = "bool_for_number"

Vec = float | list[float]


def f(default: Any, unit: str, description: str, **kw: Any) -> Any:
    """A field with its unit (quoted in errors and in ``describe``)."""
    return Field(default, description=description, json_schema_extra={"unit": unit}, **kw)


class Spec(BaseModel):
    """A table of a scenario file: unknown keys are rejected."""

    model_config = ConfigDict(extra="forbid")

    @model_validator(mode="before")
    @classmethod
    def _no_bool_for_numbers(cls, data: Any) -> Any:
        """A boolean where a number is expected is refused (pydantic would take true as 1)."""
        if isinstance(data, dict):
            for name, value in data.items():
                fld = cls.model_fields.get(name) if isinstance(name, str) else None
                if fld is not None and holds_bool(value) and not accepts_bool(fld.annotation):
                    unit = (fld.json_schema_extra or {}).get("unit", "")  # type: ignore[union-attr]
                    example = (fld.default if isinstance(fld.default, (int, float))
                               and not isinstance(fld.default, bool) else None)
                    raise PydanticCustomError(
                        BOOL_FOR_NUMBER,
                        "'{field}' = {value}: expected a number, not a boolean (true/false)",
                        {"field": name, "value": json.dumps(value), "unit": str(unit),
                         "example": example})
        return data


def holds_bool(value: Any) -> bool:
    """True for a boolean, or a list holding one."""
    if isinstance(value, bool):
        return True
    return isinstance(value, list) and any(holds_bool(x) for x in value)


def accepts_bool(annotation: Any) -> bool:
    """True when a field of this annotation may take a boolean (bool, Any, str or a table)."""
    stack = [annotation]
    while stack:
        a = stack.pop()
        if a is bool or a is Any or a is str or a is object:
            return True
        if isinstance(a, type) and issubclass(a, BaseModel):
            return True
        origin = typing.get_origin(a)
        if origin is typing.Literal:
            if any(isinstance(x, bool) for x in typing.get_args(a)):
                return True
            continue
        if origin is dict:
            return True
        stack.extend(x for x in typing.get_args(a) if not isinstance(x, (int, float, str)))
    return False
