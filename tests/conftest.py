from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PARAMS = sorted((REPO / "params").glob("*.toml"))


@pytest.fixture(scope="session")
def scenario1() -> Path:
    return REPO / "params" / "scenario1.toml"
