"""Shared test helpers: where the real fixtures are, and the bpy tier marker."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO.parent / "shared" / "fixtures"
CMU_DIR = FIXTURES / "cmu"
OTHER_DIR = FIXTURES / "other"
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
def other_dir() -> Path:
    """Real BVH files in other conventions (Bandai-Namco, Reallusion CC3 from iClone)."""
    if not OTHER_DIR.is_dir():
        pytest.skip(f"real mocap fixtures not found at {OTHER_DIR} (they sit beside the repo in ../shared)")
    return OTHER_DIR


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


# ---------------------------------------------------------------- test tiers
# `pytest` runs the fast pure-Python tier (seconds). `pytest --tier all` adds the slow tier
# (real Blender renders/imports, a Dask LocalCluster, headless Chromium; what CI runs);
# `--tier blender` runs only that. Naming a file under tests/blender/ on the command line runs it
# whatever the tier. Every marker in SLOW_MARKERS puts a test in the slow tier.
SLOW_MARKERS = ("blender", "browser", "cluster")

def pytest_addoption(parser):
    parser.addoption("--tier", choices=("fast", "blender", "all"), default="fast",
                     help="fast: pure-Python tests (default); blender: the bpy tier; all: both (CI)")


def pytest_collection_modifyitems(config, items):
    tier = config.getoption("--tier")
    explicit = any("blender" in Path(str(a)).parts for a in config.args)
    keep, drop = [], []
    for item in items:
        is_bpy = any(item.get_closest_marker(m) is not None for m in SLOW_MARKERS)
        wanted = tier == "all" or (tier == "blender") == is_bpy or (explicit and is_bpy)
        (keep if wanted else drop).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep


def pytest_report_header(config):
    return f"fva_blender test tier: {config.getoption('--tier')} (--tier all runs the bpy tier too)"
