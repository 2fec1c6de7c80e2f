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


# ---------------------------------------------------------------- a Mixamo character saved with an animation
RIGS_DIR = FIXTURES / "rigs"
SAVED_FRAME = 20        # mid-stride in Walking_InPlace (62 frames): the pose the files are saved in


def _build_animated_ybot(out_dir: Path) -> dict[str, Path]:
    """Y Bot (``y_bot.fbx``, a T-pose download) with the Mixamo walk ``Walking_InPlace.fbx`` (no skin)
    assigned, at frame ``SAVED_FRAME``, exported by Blender as one FBX (its default settings: the
    nodes carry the current pose, the bind pose is the rest) and as one GLB saved in that pose (the
    nodes' TRS are the current pose, as exporters that write the scene as it stands do; the skin's
    inverse bind matrices are the T-pose). That is how a character downloaded "With Skin" plus a
    motion arrives. Built with real Blender from real parts; nothing is written into the repo."""
    from fva_blender.blender import session

    import bpy

    session.reset()
    with session.quiet():
        bpy.ops.import_scene.fbx(filepath=str(RIGS_DIR / "y_bot.fbx"))
        rig = next(o for o in bpy.data.objects if o.type == "ARMATURE")
        before, actions = set(bpy.data.objects), set(bpy.data.actions)
        bpy.ops.import_scene.fbx(filepath=str(RIGS_DIR / "Walking_InPlace.fbx"))
        walk = next(a for a in bpy.data.actions if a not in actions)
        for ob in set(bpy.data.objects) - before:
            bpy.data.objects.remove(ob)
        rig.animation_data_create()
        rig.animation_data.action = walk
        rig.animation_data.action_slot = walk.slots[0]
        scene = bpy.context.scene
        scene.frame_start, scene.frame_end = 1, int(walk.frame_range[1])
        scene.frame_set(SAVED_FRAME)
        for ob in bpy.data.objects:
            ob.select_set(True)
        out = {"fbx": out_dir / "y_bot_walking.fbx", "glb": out_dir / "y_bot_walking.glb"}
        bpy.ops.export_scene.fbx(filepath=str(out["fbx"]))
        bpy.ops.export_scene.gltf(filepath=str(out["glb"]), export_format="GLB", export_rest_position_armature=False)
    session.reset()
    return out


@pytest.fixture(scope="session")
def animated_ybot(tmp_path_factory) -> dict[str, Path]:
    """{"fbx": path, "glb": path}: Y Bot saved mid-walk (``_build_animated_ybot``), made once a session."""
    pytest.importorskip("bpy")
    for name in ("y_bot.fbx", "Walking_InPlace.fbx"):
        if not (RIGS_DIR / name).is_file():
            pytest.skip(f"Mixamo fixture {name} not found at {RIGS_DIR}")
    return _build_animated_ybot(tmp_path_factory.mktemp("animated_ybot"))
