"""The companion side never depends on the simulator (design.md: usvlink never imports sitl)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def imported_modules(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_usvlink_never_imports_sitl() -> None:
    offenders = {
        str(p.relative_to(ROOT)): sorted(
            m for m in imported_modules(p) if m.split(".")[0] == "sitl"
        )
        for p in (ROOT / "usvlink").rglob("*.py")
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_pure_core_touches_no_io() -> None:
    """Controller and dynamics take and return plain values: no sockets, clocks, Zenoh."""
    forbidden = {"socket", "time", "zenoh", "pymavlink", "selectors", "threading", "subprocess"}
    for folder in (ROOT / "usvlink" / "control", ROOT / "sitl" / "dynamics"):
        for p in folder.rglob("*.py"):
            bad = {m for m in imported_modules(p) if m.split(".")[0] in forbidden}
            assert not bad, f"{p.relative_to(ROOT)} imports {sorted(bad)}"
