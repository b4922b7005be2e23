"""Validated configuration models: one base, one TOML reader, one error format.

Every section of a scenario file is a frozen pydantic model built on ``Model``: unknown keys are
refused, numbers must be finite, types are strict (no ``"5"`` for 5). ``validate`` turns
pydantic's errors into one ``ScenarioError`` naming the dotted key (``vessel[1].gains.k7``) and
the reason in the project's words.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError
from pydantic_core import ErrorDetails

from usvlink.errors import ScenarioError

M = TypeVar("M", bound=BaseModel)

#: Tags of discriminated unions: left out of key paths (``vessel[1].follower.x`` -> ``vessel[1].x``)
UNION_TAGS = frozenset({"leader", "follower"})


class Model(BaseModel):
    """Frozen, strict, closed: the base of every configuration section."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, strict=True, allow_inf_nan=False, populate_by_name=True
    )


def as_tuple(value: Any) -> Any:
    """TOML arrays arrive as lists; frozen models keep tuples."""
    return tuple(value) if isinstance(value, list) else value


Positive = Annotated[float, Field(gt=0.0)]
NonNegative = Annotated[float, Field(ge=0.0)]
Port = Annotated[int, Field(ge=1, le=65535)]
Triple = Annotated[tuple[float, float, float], BeforeValidator(as_tuple)]
Strings = Annotated[tuple[str, ...], BeforeValidator(as_tuple)]
Weights = Annotated[tuple[NonNegative, ...], BeforeValidator(as_tuple)]


def angle_from_degrees(data: Any, name: str) -> Any:
    """``name_deg`` becomes ``name_rad`` (for a ``mode="before"`` model validator)."""
    if not isinstance(data, Mapping):
        return data
    rad, deg = f"{name}_rad", f"{name}_deg"
    if deg not in data:
        return data
    if rad in data:
        raise ValueError(f"give {rad} or {deg}, not both")
    out = {k: v for k, v in data.items() if k != deg}
    value = data[deg]
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = math.radians(value)
    out[rad] = value
    return out


def key_path(loc: tuple[int | str, ...]) -> str:
    """``("vessel", 1, "follower", "gains", "k7")`` -> ``vessel[1].gains.k7``."""
    out = ""
    previous: int | str | None = None
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in UNION_TAGS and isinstance(previous, int):
            pass
        elif not part.startswith("function-"):
            out += f".{part}" if out else part
        previous = part
    return out


_NUMBER_TYPES = {"float_type", "float_parsing", "int_from_float"}


def reason(error: ErrorDetails) -> str:
    """One error in the project's words."""
    kind = error["type"]
    ctx = error.get("ctx", {})
    got = error.get("input")
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "missing required value"
    if kind in _NUMBER_TYPES:
        return f"expected a number, got {got!r}"
    if kind in {"int_type", "int_parsing"}:
        return f"expected an integer, got {got!r}"
    if kind == "bool_type":
        return f"expected true or false, got {got!r}"
    if kind == "string_type":
        return f"expected a string, got {got!r}"
    if kind in {"model_type", "model_attributes_type", "dict_type"}:
        return f"expected a table, got {type(got).__name__}"
    if kind in {"list_type", "tuple_type"}:
        return f"expected an array, got {got!r}"
    if kind == "too_short" or kind == "too_long":
        return f"expected {ctx.get('min_length', ctx.get('max_length'))} items, got {got!r}"
    if kind == "finite_number":
        return f"must be finite, got {got!r}"
    bounds = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<"}
    bounds["less_than_equal"] = "<="
    if kind in bounds:
        limit = next(iter(ctx.values()))
        return f"must be {bounds[kind]} {limit}, got {got!r}"
    if kind in {"literal_error", "enum"}:
        return f"must be one of {ctx.get('expected', '')}; got {got!r}"
    if kind == "union_tag_invalid":
        return f"must be one of {ctx.get('expected_tags', '')}; got {ctx.get('tag')!r}"
    message = str(error["msg"])
    return message.removeprefix("Value error, ").removeprefix("Assertion failed, ")


def validate(model: type[M], data: Any, prefix: str = "") -> M:
    """``model`` from parsed TOML, or a ``ScenarioError`` for the first problem."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        # a misspelt key is reported as unknown, not as the required key it fails to be
        unknown = [e for e in errors if e["type"] == "extra_forbidden"]
        first = (unknown or errors)[0]
        key = key_path(tuple(first["loc"]))
        if prefix:
            key = f"{prefix}.{key}" if key else prefix
        raise ScenarioError(key or "(file)", reason(first)) from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file as a dict; unreadable or invalid files are a ``ScenarioError``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(str(p), f"cannot read scenario file: {exc.strerror}") from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(p), f"not valid TOML: {exc}") from exc
