"""``fva mocap check``'s verdicts (retarget/pair_checks.py), its sheet (io/grid.py) and its input checks.

The verdicts get arrays a reader can follow by eye (a body 2 cm in the floor, a figure lying down,
one turned to walk sideways); the Blender side, on real files, is tests/blender/test_check_matrix.py.
Bad input must stop the command with one ``error:`` line and exit 2 before Blender starts.
"""
from __future__ import annotations

import sys

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import CMU_DIR
from fva_blender.core import rotations as rot
from fva_blender.io import grid
from fva_blender.retarget import pair_checks as pc
from fva_blender.retarget.solve import load_rig_skeleton


def test_floor_contact():
    ok = pc.floor_contact(np.r_[np.zeros(96), np.full(4, 0.05)])
    assert ok["ok"] and ok["within_share"] == 0.96
    assert not pc.floor_contact(np.r_[np.zeros(94), np.full(6, 0.05)])["ok"]        # 6 % of frames afloat
    assert not pc.floor_contact(np.r_[np.zeros(99), [-0.021]])["ok"]               # once 2.1 cm in the floor


def test_posture_kept_against_the_levelled_reference():
    top = np.full(50, 1.7)
    assert pc.posture_kept(top, top + 0.03, top + 0.2)["ok"]                        # the floor alone explains 20 cm
    assert not pc.posture_kept(top, top + 0.06, top + 0.06)["ok"]                  # median 6 cm lower
    spike = np.r_[np.zeros(49), 0.11]
    doc = pc.posture_kept(top, top + spike, top + spike)
    assert not doc["ok"] and doc["below_max_m"] == 0.11 and doc["below_median_m"] == 0.0


def _walker(n: int, yaw_deg: float, pitch_deg: float, speed: float):
    """Model A's rest skeleton carried rigidly: walking along -Y at ``speed`` m/s (30 fps), the
    body turned ``yaw_deg`` about Z and tipped ``pitch_deg`` forward about X."""
    sk, rig_map = load_rig_skeleton("model_a")
    found = rig_map.resolve(sk)
    rest_pos, rest_q = sk.rest_world()
    turn = rot.mul(rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(yaw_deg)),
                   rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), -np.radians(pitch_deg)))
    hips = rest_pos[found["hips"]]
    heads = np.stack([rot.rotate(turn, rest_pos - hips) + hips + [0.0, -speed * f / 30.0, 0.0] for f in range(n)])
    quats = np.broadcast_to(rot.mul(turn[None], rest_q), (n,) + rest_q.shape)
    return heads, quats, sk, found


def test_upright_and_facing():
    assert pc.upright_and_facing(*_walker(60, 0.0, 0.0, 1.2))["ok"]
    stooped = pc.upright_and_facing(*_walker(60, 0.0, 35.0, 1.2))
    assert stooped["ok"] and stooped["upright_deg"] == pytest.approx(35.0, abs=2.0)   # an old person's walk
    assert not pc.upright_and_facing(*_walker(60, 0.0, 90.0, 1.2))["ok"]             # lying down
    sideways = pc.upright_and_facing(*_walker(60, 90.0, 0.0, 1.2))
    assert not sideways["ok"] and sideways["facing_travel_deg"] == pytest.approx(90.0, abs=1.0)
    on_the_spot = pc.upright_and_facing(*_walker(60, 90.0, 0.0, 0.0))
    assert on_the_spot["ok"] and on_the_spot["facing_travel_deg"] is None             # no travel, no direction
    heads, quats, sk, found = _walker(5, 0.0, 0.0, 0.0)
    assert pc.left_stays_left(heads, quats, sk, found)["ok"]


def test_figure_height_and_verdict():
    assert pc.figure_height(1.8, np.zeros(10), np.full(10, 1.7))["ok"]
    assert not pc.figure_height(1.8, np.zeros(10), np.full(10, 1.0))["ok"]          # kneeling
    assert not pc.figure_height(180.0, np.zeros(10), np.full(10, 170.0))["ok"]       # centimetres
    ok, failed = pc.verdict({"retargeted": {"ok": True}, "floor": {"ok": False}, "posture": None,
                             "facing": {"ok": False}})
    assert not ok and failed == ["facing", "floor"]
    assert pc.sheet_picks(90, 3) == [16, 46, 76] and pc.sheet_picks(2, 3) == [1, 2]


def test_grid_places_cells_and_strips():
    tile = np.full((12, 16, 3), 200, np.uint8)
    cells = {(0, 0): grid.Cell((tile, tile), True, "OK"), (1, 1): grid.Cell((), False, "not retargeted: no map")}
    img = grid.grid_image(cells, ["walk one", "walk two"], ["A", "B"], (16, 12), 2)
    cell_w, cell_h = 32, 12 + grid.STRIP_PX
    label_w = img.shape[1] - 2 * (cell_w + grid.GAP_PX) - grid.GAP_PX
    assert img.shape[0] == grid.HEADER_PX + 2 * (cell_h + grid.GAP_PX) + grid.GAP_PX
    x0, y0 = label_w + grid.GAP_PX, grid.HEADER_PX + grid.GAP_PX
    assert (img[y0 + 5, x0 + 5] == 200).all()                                        # the frame
    assert tuple(img[y0 + 12 + 2, x0 + 1]) == grid.PASS                               # green strip
    x1, y1 = x0 + cell_w + grid.GAP_PX, y0 + cell_h + grid.GAP_PX
    assert tuple(img[y1 + 12 + 2, x1 + 1]) == grid.FAIL and tuple(img[y1 + 5, x1 + 5]) == grid.EMPTY
    assert grid.fit_text("a" * 200, 60).endswith("...")


@pytest.mark.parametrize("args, message", [
    (["nothere.bvh", "--rig", "default"], "nothere.bvh: no such file"),
    (["{walk}", "--rig", "hero.blend"], "unknown character 'hero.blend'"),
    (["{walk}", "--rig", "missing.fbx"], "missing.fbx: character file not found"),
    (["{walk}", "--rig", "default", "--resolution", "161x120"], "odd side"),
    (["{toml}", "--rig", "default"], "expected a .bvh file"),
    (["{notbvh}", "--rig", "default"], "notbvh.bvh"),
])
def test_bad_input_is_one_error_line_before_blender(tmp_path, args, message):
    from fva_blender.cli import main

    walk = CMU_DIR / "02_01_mb.bvh"
    if not walk.is_file():
        pytest.skip(f"real mocap fixture not found at {CMU_DIR}")
    (tmp_path / "notbvh.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    (tmp_path / "x.toml").write_text("")
    args = [a.format(walk=walk, toml=tmp_path / "x.toml", notbvh=tmp_path / "notbvh.bvh") for a in args]
    had_bpy = "bpy" in sys.modules
    result = CliRunner().invoke(main, ["mocap", "check", *args, "-o", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], result.output
    assert not (tmp_path / "out" / "check.csv").exists()
    assert had_bpy or "bpy" not in sys.modules          # refused before Blender was even imported


def test_shares_keep_characters_whole_unless_there_are_too_few():
    from fva_blender.blender.check_matrix import _units

    pairs = [{"key": f"{r}{m}", "rig": r} for r in "abc" for m in range(4)]
    shares = _units(pairs, 2)
    assert sorted(len(s) for s in shares) == [4, 8]
    assert all(len({p["rig"] for p in s}) == len(s) // 4 for s in shares)      # each rig in one share
    one = _units(pairs[:4], 2)
    assert [len(s) for s in one] == [2, 2] and {p["key"] for s in one for p in s} == {"a0", "a1", "a2", "a3"}
    assert len(_units(pairs[:1], 4)) == 1


def test_a_worker_that_cannot_start_or_dies_gives_its_pairs_a_reason(monkeypatch, tmp_path):
    """Every pair of a share comes back, with why, whether the worker could not be started, died
    while reading its input, or left without answering (no traceback from the thread, no KeyError)."""
    import subprocess

    from fva_blender.blender import check_matrix
    from fva_blender.retarget.pair_checks import CheckOptions

    share = [{"key": "m000_c000", "motion": "x.bvh", "rig": "default"}, {"key": "m001_c000", "motion": "y.bvh",
                                                                          "rig": "default"}]

    def no_python(*a, **k):
        raise FileNotFoundError(2, "No such file or directory", "python")
    monkeypatch.setattr(subprocess, "Popen", no_python)
    got = check_matrix._run_children([share], CheckOptions(), tmp_path, lambda r: None)
    assert sorted(r["key"] for r in got) == ["m000_c000", "m001_c000"]
    assert all("the worker stopped: FileNotFoundError" in r["checks"]["retargeted"]["reason"] for r in got)
    monkeypatch.undo()

    real = subprocess.Popen
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: real([sys.executable, "-c", "import sys; sys.exit(3)"],
                                                                  **{**k, "stdin": subprocess.PIPE}))
    got = check_matrix._run_children([share], CheckOptions(), tmp_path, lambda r: None)
    assert [r["checks"]["retargeted"]["reason"] for r in got] == ["the worker stopped: exit status 3"] * 2
