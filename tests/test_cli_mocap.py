"""`fva mocap info / retarget` and the CLI's error contract (one line, exit 2, nothing written)."""
import json

import numpy as np
from click.testing import CliRunner

from conftest import TEST_DATA
from fva_blender.cli import main
from fva_blender.io.bvh import read_bvh
from fva_blender.retarget.detect import detect_map


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_info_json_on_fixtures(cmu_dir):
    r = run("mocap", "info", cmu_dir / "02_01_mb.bvh", cmu_dir / "02_02_daz.bvh", "--json")
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)
    assert [x["convention"] for x in rows] == ["cmu_mb", "cmu_daz"]
    assert rows[0]["joints"] == 31 and rows[1]["joints"] == 43
    assert rows[0]["fps"] == 120.0 and rows[0]["tpose_frame_detected"]
    for x in rows:
        assert 1.3 < x["figure_height_m"] < 1.9
        assert np.isclose(x["duration_s"], x["frames"] / x["fps"], atol=1e-3)


def test_retarget_writes_readable_mixamo_bvh(cmu_dir, tmp_path):
    out = tmp_path / "walk.bvh"
    r = run("mocap", "retarget", cmu_dir / "02_01_mb.bvh", "--rig", "mixamo", "--fps", "30", "-o", out)
    assert r.exit_code == 0, r.output
    m = read_bvh(out)
    assert m.skeleton.names[0] == "mixamorig:Hips" and m.fps == 30.0
    assert detect_map(m.skeleton).name == "mixamo"
    pos = m.fk()[0]
    assert 0.8 < pos[:, 0, 1].mean() < 1.2            # hips about a metre up, in metres, Y-up
    assert pos[..., 1].min() > -0.02                   # nothing under the floor


def test_retarget_in_place(cmu_dir, tmp_path):
    out = tmp_path / "still.bvh"
    assert run("mocap", "retarget", cmu_dir / "02_01_mb.bvh", "--in-place", "-o", out).exit_code == 0
    root = read_bvh(out).root_positions
    assert np.ptp(root[:, 0]) < 1e-5 and np.ptp(root[:, 2]) < 1e-5


def test_bad_bvh_is_one_line_exit_2_nothing_written(tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_text((TEST_DATA / "tiny3.bvh").read_text().replace("90 0 0  0 0 -90", "90 0 x  0 0 -90"))
    out = tmp_path / "out.bvh"
    r = run("mocap", "retarget", bad, "-o", out)
    assert r.exit_code == 2
    assert r.output.strip().count("\n") == 0 and "bad.bvh:" in r.output and "not a number" in r.output
    assert "Traceback" not in r.output
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


def test_skeleton_without_required_joints(tmp_path):
    r = run("mocap", "retarget", TEST_DATA / "tiny3.bvh", "-o", tmp_path / "x.bvh")
    assert r.exit_code == 2 and "lacks the required joints" in r.output


def test_unknown_rig_and_missing_file(tmp_path):
    r = run("mocap", "info", tmp_path / "nope.bvh")
    assert r.exit_code == 2 and "no such file" in r.output
    r = run("mocap", "retarget", TEST_DATA / "tiny3.bvh", "--rig", "nope", "-o", tmp_path / "x.bvh")
    assert r.exit_code == 2 and "no rig definition 'nope'" in r.output


def test_unwritable_output_folder(cmu_dir, tmp_path):
    # A folder that cannot exist (its parent is a file): fails for root too, unlike chmod.
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = run("mocap", "retarget", cmu_dir / "xia_old_13_000.bvh", "-o", blocker / "sub" / "x.bvh")
    assert r.exit_code == 2 and "cannot create output folder" in r.output
