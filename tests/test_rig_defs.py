"""The built-in character definitions (rigs/model_a.toml, rigs/model_b.toml) and their mannequin
bodies, checked without Blender."""
from __future__ import annotations

import subprocess
import sys
import tomllib

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from fva_blender.blender import mannequin
from fva_blender.errors import RigError
from fva_blender.retarget.maps import RIGS_DIR, load_map
from fva_blender.retarget.solve import load_rig_skeleton

MODELS = ["model_a", "model_b"]


def mixamo_bones() -> list[dict]:
    return tomllib.loads((RIGS_DIR / "mixamo.toml").read_text())["bones"]


@pytest.mark.parametrize("model", MODELS)
def test_definition_parses_parents_first_with_mixamo_names(model):
    defn = mannequin.load_definition(model)
    names = [b.name for b in defn.bones]
    for k, b in enumerate(defn.bones):
        assert b.parent == "" if k == 0 else b.parent in names[:k]
    reference = {b["name"]: b["parent"] for b in mixamo_bones()}
    assert {b.name: b.parent for b in defn.bones} == reference  # same names and hierarchy as Mixamo
    assert all(n.startswith("mixamorig:") for n in names)
    assert "mixamorig:LeftHandMiddle1" in names and "mixamorig:HeadTop_End" in names


@pytest.mark.parametrize("model", MODELS)
def test_numpy_loader_and_name_map_accept_it(model):
    sk, rig_map = load_rig_skeleton(model)
    assert rig_map.joints == load_map("mixamo").joints  # borrowed, not duplicated
    found = rig_map.resolve(sk)
    assert len(found) == 22
    heads = sk.rest_world()[0]
    defn = mannequin.load_definition(model)
    np.testing.assert_allclose(heads, [b.head for b in defn.bones], atol=1e-9)


def test_aliases_and_distinct_proportions():
    assert mannequin.definition_path("default").name == "model_a.toml"
    assert mannequin.definition_path("default-b").name == "model_b.toml"
    assert mannequin.definition_path("Xbot.glb") is None
    a, b = mannequin.load_definition("default"), mannequin.load_definition("default-b")
    top = "mixamorig:HeadTop_End"
    assert a.bone(top).head[2] == pytest.approx(1.78) and b.bone(top).head[2] < 1.70
    span = lambda d: d.bone("mixamorig:LeftHand").head[0] - d.bone("mixamorig:RightHand").head[0]  # noqa: E731
    assert span(b) < span(a) - 0.05
    assert a.colors["top"] != b.colors["top"] and a.colors["skin"] != b.colors["skin"]


@pytest.mark.parametrize("model", MODELS)
def test_mannequin_body_is_closed_skinned_and_standing(model):
    defn = mannequin.load_definition(model)
    body = mannequin.build_body(defn)
    assert set(body.bones) <= {b.name for b in defn.bones}
    np.testing.assert_allclose(body.weights.sum(axis=1), 1.0, atol=1e-5)
    assert body.weights.min() >= 0
    for name, (f0, f1) in body.parts.items():
        part = trimesh.Trimesh(body.vertices, body.faces[f0:f1], process=False)
        assert part.is_watertight and part.is_winding_consistent, name
        assert part.volume > 0, f"{name} is inside out"
    assert body.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-9)  # soles on the floor
    assert body.vertices[:, 2].max() == pytest.approx(defn.bone("mixamorig:HeadTop_End").head[2], abs=0.002)
    # left/right mirror images: every vertex has a mirrored partner
    mirrored = body.vertices * np.array([-1.0, 1.0, 1.0])
    dist, _ = cKDTree(body.vertices).query(mirrored)
    assert dist.max() < 1e-6
    assert set(body.material_index.tolist()) == set(range(len(mannequin.COLOR_PARTS)))
    assert 10_000 < len(body.vertices) < 60_000


def test_weights_blend_smoothly_across_the_elbow():
    body = mannequin.build_body(mannequin.load_definition("default"))
    col = {b: k for k, b in enumerate(body.bones)}
    upper, fore = body.weights[:, col["mixamorig:LeftArm"]], body.weights[:, col["mixamorig:LeftForeArm"]]
    on_arm = (upper + fore) > 0.999
    x = body.vertices[on_arm, 0]
    elbow_x = mannequin.load_definition("default").bone("mixamorig:LeftForeArm").head[0]
    order = np.argsort(x)
    w = fore[on_arm][order]
    assert w[x[order] < elbow_x - 0.06].max() < 1e-6 and w[x[order] > elbow_x + 0.06].min() > 1 - 1e-6
    blend = (x > elbow_x - 0.03) & (x < elbow_x + 0.03)
    assert np.any((fore[on_arm][blend] > 0.2) & (fore[on_arm][blend] < 0.8))  # a gradient, not a cut


def test_chain_weights_partition_of_unity():
    s = np.linspace(-1, 4, 101)
    w = mannequin.chain_weights(s, [1.0, 2.0, 3.0], 0.2)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    assert w[s < 0.8, 0].min() == 1.0 and w[(s > 1.2) & (s < 1.8), 1].min() == 1.0
    assert np.all(np.diff(w[:, 0]) <= 1e-12)  # monotone fade-out of the first bone


def write(tmp_path, text):
    p = tmp_path / "char.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("old, new, message", [
    ('parent = "mixamorig:Hips"\nhead = [0, 0, 1.14]', 'parent = "mixamorig:Spine9"\nhead = [0, 0, 1.14]',
     "must be a bone listed earlier"),
    ("head_radii = [0.078, 0.095, 0.112]\n", "", "[body] lacks head_radii"),
    ("top = [0.06, 0.17, 0.42]", "top = [6, 17, 42]", "[colors] top must be [r, g, b] in 0..1"),
    ("tail = [0, 0, 1.14]", "tail = [0, 0, 1.04]", "head and tail coincide"),
    ('name = "mixamorig:Spine"\n', 'name = "mixamorig:Hips"\n', "duplicate bone name"),
])
def test_malformed_definitions_name_file_and_field(tmp_path, old, new, message):
    text = (RIGS_DIR / "model_a.toml").read_text()
    assert old in text
    path = write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(RigError) as info:
        mannequin.load_definition(path)
    assert message in str(info.value) and str(path) in str(info.value)


def test_mannequin_module_does_not_import_bpy():
    code = "import sys, fva_blender.blender.mannequin as m; m.load_definition('default'); print('bpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
