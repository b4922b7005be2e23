from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def case2_path() -> Path:
    return CONFIGS / "paper_case2.toml"


@pytest.fixture(scope="session")
def case1_path() -> Path:
    return CONFIGS / "paper_case1.toml"
