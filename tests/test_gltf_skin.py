"""The bind pose of a glTF skin (io/gltf_skin.py): read from the inverse bind matrices, Z up.

The real file (Mixamo's X Bot as three.js ships it) must give the joint positions Blender imports
for it (shared/notes/blender5.md: hips at 1.04 m, the left foot at 0.084 m); a two-joint file
written here checks the parser's corners (a .gltf with a data URI, a byte stride); broken files
are a RigError naming the file.
"""
from __future__ import annotations

import base64
import json
import struct

import numpy as np
import pytest

from conftest import XBOT
from fva_blender.errors import RigError
from fva_blender.io.gltf_skin import bind_positions, rigid_fit


def test_xbot_bind_pose_is_the_standing_figure():
    if not XBOT.is_file():
        pytest.skip(f"Mixamo fixture not found at {XBOT}")
    bind = bind_positions(XBOT)
    assert len(bind) == 67
    np.testing.assert_allclose(bind["mixamorig:Hips"], [0.0, -0.0208, 1.0399], atol=1e-3)
    np.testing.assert_allclose(bind["mixamorig:LeftFoot"], [0.0821, 0.0222, 0.0844], atol=1e-3)
    assert bind["mixamorig:LeftUpLeg"][0] > 0 > bind["mixamorig:RightUpLeg"][0]        # left is +X


def _two_joint_gltf(tmp_path, stride: int = 64):
    """Hips at (0, 1, 0) and a child at (0, 1.5, 0.2) in glTF's Y-up axes, as a .gltf with a data URI."""
    binds = [np.eye(4), np.eye(4)]
    binds[0][:3, 3] = [0.0, 1.0, 0.0]
    binds[1][:3, 3] = [0.0, 1.5, 0.2]
    ibm = b"".join(np.linalg.inv(m).T.astype("<f4").tobytes() + b"\0" * (stride - 64) for m in binds)
    doc = {"asset": {"version": "2.0"}, "nodes": [{"name": "Hips"}, {"name": "Head"}],
           "skins": [{"joints": [0, 1], "inverseBindMatrices": 0}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "MAT4"}],
           "bufferViews": [{"buffer": 0, "byteLength": len(ibm), **({"byteStride": stride} if stride != 64 else {})}],
           "buffers": [{"byteLength": len(ibm), "uri": "data:application/octet-stream;base64,"
                        + base64.b64encode(ibm).decode()}]}
    path = tmp_path / "two.gltf"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("stride", [64, 80])
def test_two_joint_file_is_read_and_turned_z_up(tmp_path, stride):
    bind = bind_positions(_two_joint_gltf(tmp_path, stride))
    np.testing.assert_allclose(bind["Hips"], [0.0, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(bind["Head"], [0.0, -0.2, 1.5], atol=1e-6)     # glTF +Z (front) is -Y here


def test_broken_files_name_the_file(tmp_path):
    bad = tmp_path / "cut.glb"
    bad.write_bytes(b"glTF" + struct.pack("<II", 2, 400) + struct.pack("<II", 300, 0x4E4F534A) + b"{")
    with pytest.raises(RigError, match="cut.glb.*chunk runs past"):
        bind_positions(bad)
    doc = json.loads(_two_joint_gltf(tmp_path).read_text())
    doc["accessors"][0]["count"] = 9
    bad = tmp_path / "short.gltf"
    bad.write_text(json.dumps(doc))
    with pytest.raises(RigError, match="short.gltf.*past the end"):
        bind_positions(bad)
    (tmp_path / "text.gltf").write_text("not json")
    with pytest.raises(RigError, match="text.gltf.*JSON"):
        bind_positions(tmp_path / "text.gltf")


def test_rigid_fit_recovers_a_turn_and_a_shift():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(20, 3))
    a = np.radians(25.0)
    r = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    moved = pts @ r.T + [0.1, -0.2, 0.05]
    r_fit, t_fit, residual = rigid_fit(moved, pts)
    np.testing.assert_allclose(r_fit, r, atol=1e-9)
    np.testing.assert_allclose(t_fit, [0.1, -0.2, 0.05], atol=1e-9)
    assert residual < 1e-9
    assert rigid_fit(moved + rng.normal(scale=0.01, size=moved.shape), pts)[2] > 0.005


def test_a_buffer_file_named_by_a_percent_encoded_uri_is_read(tmp_path):
    """A glTF ``uri`` is a URI: ``my%20body.bin`` names the file ``my body.bin`` (as Blender reads it)."""
    doc = json.loads(_two_joint_gltf(tmp_path).read_text())
    (tmp_path / "my body.bin").write_bytes(base64.b64decode(doc["buffers"][0]["uri"].split(",", 1)[1]))
    doc["buffers"][0]["uri"] = "my%20body.bin"
    path = tmp_path / "external.gltf"
    path.write_text(json.dumps(doc))
    np.testing.assert_allclose(bind_positions(path)["Head"], [0.0, -0.2, 1.5], atol=1e-6)


def test_a_singular_bind_matrix_is_a_rig_error(tmp_path):
    """character.stand_on_bind_pose leaves a file it cannot read as Blender imported it: the reader
    must fail only with RigError (never LinAlgError) for that to hold."""
    doc = json.loads(_two_joint_gltf(tmp_path).read_text())
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(b"\0" * 128).decode()
    path = tmp_path / "singular.gltf"
    path.write_text(json.dumps(doc))
    with pytest.raises(RigError, match="singular.gltf.*skin cannot be read"):
        bind_positions(path)
