"""Characters are measured at rest, whatever pose the file was saved in (issue 17, case 3).

Y Bot with a Mixamo walk, saved mid-stride and exported by Blender as one FBX and one GLB (built
here from the real downloads: ``conftest._build_animated_ybot``), must measure exactly as the
T-pose download ``y_bot.fbx``: the rest skeleton, leg lengths, height, the sole model, the facing
turn, the qa block's rest checks and the idle head, and so the feet cleanup. Before the fix the
FBX measured 1.72 m tall (the bounding box of the saved pose) and the GLB's rest stood on the
saved hips (tilted 3.4 deg, feet 3 cm off, soles 3 mm off); the first test shows the files really
are saved posed, so the comparison means something.
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("bpy")

from fva_blender.blender import session  # noqa: E402

import bpy  # noqa: E402

from conftest import CMU_DIR, RIGS_DIR  # noqa: E402
from fva_blender.blender import qa  # noqa: E402
from fva_blender.blender.character import build_character, world_rest  # noqa: E402
from fva_blender.blender.soles import character_sole  # noqa: E402
from fva_blender.io.bvh import read_bvh  # noqa: E402
from fva_blender.io.gltf_skin import bind_positions  # noqa: E402
from fva_blender.retarget import quality as qm  # noqa: E402
from fva_blender.retarget.rest import leg_length  # noqa: E402
from fva_blender.retarget.solve import retarget  # noqa: E402

pytestmark = pytest.mark.blender

MM = 1e-3
LEGS = ("left_leg", "left_foot", "right_leg", "right_foot")     # the shin and foot joints: thigh, shin lengths


def _measure(path) -> dict:
    session.reset()
    ch = build_character(path)
    sk = ch.skeleton
    found = ch.rig_map.resolve(sk)
    rest_pos, _ = sk.rest_world()
    sole = character_sole(ch)
    errors = qm.rest_pose_errors_deg(sk, ch.rig_map)
    walk = read_bvh(CMU_DIR / "02_01_mb.bvh")
    lock = retarget(walk, sk, target_map=ch.rig_map, fps=30, feet="lock", sole=sole)
    return {"heads": dict(zip(sk.names, rest_pos)), "height": ch.height_m, "turn": ch.rest_turn_deg,
            "segments": {c: float(np.linalg.norm(sk.offsets[found[c]])) for c in LEGS},
            "leg": leg_length(sk, found, rest_pos), "depths": sole.heights_m(), "sole": sole,
            "rest_errors": errors, "head": qa.standing_head(ch), "feet": lock.meta["feet"],
            "hips_path": lock.root_positions}


@pytest.fixture(scope="module")
def measured(animated_ybot):
    if not (CMU_DIR / "02_01_mb.bvh").is_file():
        pytest.skip(f"real mocap fixture 02_01_mb.bvh not found at {CMU_DIR}")
    return {"tpose": _measure(RIGS_DIR / "y_bot.fbx"), **{k: _measure(p) for k, p in animated_ybot.items()}}


def _raw_heads(path) -> dict[str, np.ndarray]:
    """Bone heads at rest as Blender's importer makes them, without the project's corrections."""
    session.reset()
    with session.quiet():
        if path.suffix == ".fbx":
            bpy.ops.import_scene.fbx(filepath=str(path))
        else:
            bpy.ops.import_scene.gltf(filepath=str(path))
    rig = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    names, _, heads, _ = world_rest(rig)
    basis = max(np.abs(np.array(pb.matrix_basis) - np.eye(4)).max() for pb in rig.pose.bones)
    return dict(zip(names, heads)), basis


def test_the_files_really_are_saved_posed(animated_ybot):
    _, fbx_pose = _raw_heads(animated_ybot["fbx"])
    assert fbx_pose > 0.2                      # the FBX's nodes hold the walk's pose, not the rest
    heads, _ = _raw_heads(animated_ybot["glb"])
    bind = bind_positions(animated_ybot["glb"])
    assert max(np.linalg.norm(heads[n] - bind[n]) for n in bind) > 0.02    # Blender's rest is off the bind pose


@pytest.mark.parametrize("kind", ["fbx", "glb"])
def test_every_rest_measure_equals_the_tpose_download(measured, kind):
    ref, got = measured["tpose"], measured[kind]
    common = sorted(set(ref["heads"]) & set(got["heads"]))
    assert len(common) >= 60
    assert max(np.linalg.norm(got["heads"][n] - ref["heads"][n]) for n in common) < MM
    assert abs(got["height"] - ref["height"]) < MM
    assert got["turn"] == ref["turn"] == 0.0
    assert abs(got["leg"] - ref["leg"]) < MM
    for c in LEGS:
        assert abs(got["segments"][c] - ref["segments"][c]) < MM
    for side in ("left", "right"):
        for where in ("ankle", "toe"):
            assert abs(got["depths"][side][where] - ref["depths"][side][where]) < MM
        for attr in ("foot_points", "toe_points"):
            a, b = getattr(got["sole"], attr)[side], getattr(ref["sole"], attr)[side]
            d = np.linalg.norm(a[:, None] - b[None], axis=-1)
            assert max(d.min(axis=0).max(), d.min(axis=1).max()) < MM      # the same points, either way round
    for c, e in ref["rest_errors"].items():
        assert abs(got["rest_errors"][c] - e) < 0.01
    assert abs(got["head"]["pitch_deg"] - ref["head"]["pitch_deg"]) < 0.01
    assert abs(got["head"]["roll_deg"] - ref["head"]["roll_deg"]) < 0.01


@pytest.mark.parametrize("kind", ["fbx", "glb"])
def test_feet_lock_on_the_animated_files_as_on_the_tpose(measured, kind):
    ref, got = measured["tpose"], measured[kind]
    for key in ("hips_lowered_max_m", "leg_length_m"):
        assert abs(got["feet"][key] - ref["feet"][key]) < MM
    assert got["feet"]["contacts"] == ref["feet"]["contacts"]
    assert np.abs(got["hips_path"] - ref["hips_path"]).max() < MM
