from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def case2_path() -> Path:
    return CONFIGS / "paper_case2.toml"


@pytest.fixture(scope="session")
def case1_path() -> Path:
    return CONFIGS / "paper_case1.toml"


@pytest.fixture(scope="session")
def case2_doc(case2_path: Path) -> dict[str, Any]:
    """Case 2 as a parsed TOML document (copy it before changing it: see ``mutate``)."""
    return tomllib.loads(case2_path.read_text())


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels(case2_path: Path) -> None:
    """Compile the numba kernels once, before any test, into the on-disk cache that every
    subprocess shares: a networked test must not have its simulator (or its companions)
    compiling for seconds on the cores it is timing."""
    import numpy as np

    from sitl.dynamics.fleet import advance_compiled
    from sitl.model import build_fleet_model, initial_fleet_state
    from sitl.scenario import load_world
    from sitl.sweep import warm

    warm(str(case2_path))
    world = load_world(case2_path)
    model = build_fleet_model(world)
    x = initial_fleet_state(world, model)
    advance_compiled(0.0, np.array(x), 1.0 / world.sim.physics_rate_hz, 1, model)
