"""Shared test helpers: where the real fixtures are, and the bpy tier marker."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO.parent / "shared" / "fixtures"
CMU_DIR = FIXTURES / "cmu"
XBOT = FIXTURES / "rigs" / "Xbot.glb"
TEST_DATA = Path(__file__).resolve().parent / "data"


def cmu_files() -> list[Path]:
    return sorted(CMU_DIR.glob("*.bvh")) if CMU_DIR.is_dir() else []


@pytest.fixture
def cmu_dir() -> Path:
    if not CMU_DIR.is_dir():
        pytest.skip(f"real mocap fixtures not found at {CMU_DIR} (they sit beside the repo in ../shared)")
    return CMU_DIR


@pytest.fixture
def xbot_path() -> Path:
    if not XBOT.is_file():
        pytest.skip(f"Mixamo fixture not found at {XBOT} (it sits beside the repo in ../shared)")
    return XBOT


def cmu_params():
    """Parametrize over the real CMU fixtures, or one skipped case saying why."""
    files = cmu_files()
    if not files:
        return [pytest.param(None, marks=pytest.mark.skip(reason=f"no fixtures at {CMU_DIR}"))]
    return [pytest.param(f, id=f.stem) for f in files]
