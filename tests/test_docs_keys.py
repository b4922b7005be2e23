"""docs/scenario.md covers every key the loaders accept: the companion side's models
(``usvlink.scenario.Scenario``) and the simulator side's (``sitl.scenario``), walked field by
field. A key is covered when its example block names it (``key = ...``, commented out or in an
inline table) in its own table's section or in the section of the table that holds it inline."""

from __future__ import annotations

import re
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from sitl.scenario import _Document
from usvlink.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent
#: a table header, or one commented out (an alternative the example does not use)
HEADER = re.compile(r"^(?:# )?\[\[?([A-Za-z_.]+)\]\]?", re.M)


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models an annotation may hold (unions, tuples, Annotated, Optional)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    out: list[type[BaseModel]] = []
    for arg in typing.get_args(annotation):
        out.extend(_models_in(arg))
    return out


def accepted_keys(model: type[BaseModel], path: str = "") -> set[tuple[str, str]]:
    """(table path, key) for every key the model accepts, nested tables included."""
    keys: set[tuple[str, str]] = set()
    for name, field in model.model_fields.items():
        if field.exclude:
            continue
        key = field.alias or name
        keys.add((path, key))
        inner = f"{path}.{key}" if path else key
        for sub in _models_in(field.annotation):
            keys |= accepted_keys(sub, inner)
    return keys


def sections(block: str) -> dict[str, str]:
    """The example block's text under each table header (``[a.b]`` and ``[[a]]``)."""
    out: dict[str, str] = {"": ""}
    matches = list(HEADER.finditer(block))
    out[""] = block[: matches[0].start()] if matches else block
    for k, m in enumerate(matches):
        end = matches[k + 1].start() if k + 1 < len(matches) else len(block)
        out[m.group(1)] = out.get(m.group(1), "") + block[m.start() : end]
    return out


def covered(secs: dict[str, str], prose: str, path: str, key: str) -> bool:
    """``key =`` in the section of ``path`` or of a table above it (inline tables); a table
    with a header of its own; or, for an alternative spelling, the key in backticks in the
    prose."""
    full = f"{path}.{key}" if path else key
    if any(name == full or name.startswith(full + ".") for name in secs):
        return True
    pattern = re.compile(rf"(^|[\s{{,#]){re.escape(key)}\s*=", re.M)
    parts = path.split(".") if path else []
    for n in range(len(parts), 0, -1):
        if pattern.search(secs.get(".".join(parts[:n]), "")):
            return True
    return re.search(rf"`{re.escape(key)}[`\s]", prose) is not None


def test_scenario_md_names_every_key_the_loaders_accept() -> None:
    text = (ROOT / "docs" / "scenario.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S)
    assert block is not None
    secs = sections(block.group(1))
    prose = text.replace(block.group(0), "")
    keys = accepted_keys(Scenario) | accepted_keys(_Document)
    missing = sorted(f"{p}.{k}" if p else k for p, k in keys if not covered(secs, prose, p, k))
    assert not missing, f"docs/scenario.md does not name: {', '.join(missing)}"


def test_the_walk_finds_nested_and_union_keys() -> None:
    keys = accepted_keys(Scenario) | accepted_keys(_Document)
    assert ("vessel.funnels.upper", "final") in keys or ("vessel.funnels", "upper") in keys
    assert ("sim.radio", "mean_burst") in keys
    assert ("mavlink", "dashboard_output") in keys
