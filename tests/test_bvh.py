"""BVH reading, writing and resampling on tiny hand-written files and on the real fixtures."""
import re

import numpy as np
import pytest

from conftest import TEST_DATA, cmu_params
from fva_blender.core.motion import resample
from fva_blender.errors import BVHError
from fva_blender.io.bvh import format_bvh, read_bvh, write_bvh

TINY = TEST_DATA / "tiny3.bvh"


def tiny_text():
    return TINY.read_text()


def write(tmp_path, text, name="t.bvh"):
    p = tmp_path / name
    p.write_bytes(text.encode())
    return p


def test_tiny_reads_exact_values():
    m = read_bvh(TINY)
    assert m.skeleton.names == ("Hips", "Knee", "Ankle")
    assert list(m.skeleton.parents) == [-1, 0, 1]
    assert m.fps == 2.0 and m.n_frames == 3 and m.duration_s == 1.5
    pos, _ = m.fk()
    assert np.allclose(pos[0], [[0, 2, 0], [0, 1, 0], [0, 0, 0]])
    assert np.allclose(pos[1], [[1, 2, 0], [2, 2, 0], [3, 2, 0]])
    assert np.allclose(pos[2], [[2, 2, 0], [3, 2, 0], [3, 2, 1]])
    assert np.allclose(m.skeleton.end_sites[2], [0, 0, 0.5])
    assert m.meta["tpose_detected"] is False


def test_prefixes_crlf_tabs_and_six_channels_everywhere(tmp_path):
    text = tiny_text().replace("ROOT Hips", "ROOT Beta:Hips").replace("JOINT Knee", "JOINT Beta:Knee")
    text = text.replace("CHANNELS 3 Zrotation Yrotation Xrotation",
                        "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation")
    lines = text.split("\n")
    start = lines.index("MOTION") + 3
    # Non-root joints now carry positions too: set them to their offsets (0 -1 0), leave rotations.
    rows = [r.split() for r in lines[start:] if r.strip()]
    new_rows = ["\t".join(r[:6] + ["0", "-1", "0"] + r[6:9] + ["0", "-1", "0"] + r[9:12]) for r in rows]
    text = "\n".join(lines[:start] + new_rows) + "\n"
    text = text.replace("Frame Time: 0.5", "Frame Time: 0.500000000000")
    m = read_bvh(write(tmp_path, text.replace("\n", "\r\n")))
    ref = read_bvh(TINY)
    assert m.skeleton.names[0] == "Beta:Hips"
    assert np.allclose(m.fk()[0], ref.fk()[0])
    assert m.translations is not None


def test_write_read_round_trip_tiny(tmp_path):
    m = read_bvh(TINY)
    out = write_bvh(m, tmp_path / "rt.bvh")
    back = read_bvh(out)
    assert back.skeleton.names == m.skeleton.names
    assert np.allclose(back.fk()[0], m.fk()[0], atol=1e-6)
    assert back.fps == m.fps


@pytest.mark.parametrize("path", cmu_params())
def test_real_fixture_reads_and_round_trips(path, tmp_path):
    m = read_bvh(path)
    assert m.n_frames > 100 and m.fps == 120.0
    assert np.all(np.isfinite(m.rotations)) and np.all(np.isfinite(m.root_positions))
    assert m.meta["tpose_detected"] == ("_mb" in path.name or "_daz" in path.name)
    assert m.meta["frames_in_file"] == m.n_frames + m.meta["lead_in_frames_dropped"]
    # cgspeed MB: just the T-pose frame; Daz-friendly: the T-pose plus a short ease-out.
    if "_mb" in path.name:
        assert m.meta["lead_in_frames_dropped"] == 1
    elif "_daz" in path.name:
        assert 1 < m.meta["lead_in_frames_dropped"] <= 30
    back = read_bvh(write_bvh(m, tmp_path / path.name))  # same channel orders as the source
    assert back.skeleton.channels == m.skeleton.channels
    p0, p1 = m.fk()[0], back.fk()[0]
    extent = np.ptp(p0[0], axis=0).max()
    assert np.abs(p0 - p1).max() < 1e-5 * extent


def test_keep_tpose(cmu_dir):
    kept = read_bvh(cmu_dir / "02_01_mb.bvh", keep_tpose=True)
    dropped = read_bvh(cmu_dir / "02_01_mb.bvh")
    assert kept.n_frames == dropped.n_frames + 1
    assert np.allclose(kept.rotations[1:], dropped.rotations)


def test_daz_lead_in_is_dropped_whole(cmu_dir):
    """After the drop, the first frame moves like the rest of the capture, not like an ease-out."""
    m = read_bvh(cmu_dir / "07_01_daz.bvh")
    pos = m.fk()[0]
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=-1).max(axis=1)
    assert steps[0] < 4.0 * np.median(steps)


def test_resample_every_fourth_frame_and_midpoints():
    m = read_bvh(TINY)                     # 2 fps
    up = resample(m, 4.0)
    assert up.n_frames == 5 and up.fps == 4.0
    assert np.allclose(up.rotations[::2], m.rotations)
    assert np.allclose(up.root_positions[1], [0.5, 2, 0])
    # the hips turn 0 -> 90 deg about z between frames 0 and 1: the midpoint is 45 deg
    w = up.rotations[1, 0, 0]
    assert np.isclose(2 * np.degrees(np.arccos(abs(w))), 45.0)
    down = resample(up, 2.0)
    assert np.allclose(down.rotations, m.rotations) and np.allclose(down.root_positions, m.root_positions)


def test_resample_real_120_to_30(cmu_dir):
    m = read_bvh(cmu_dir / "02_01_mb.bvh")
    r = resample(m, 30.0)
    assert r.n_frames == (m.n_frames - 1) // 4 + 1
    assert np.allclose(np.abs(np.sum(r.rotations * m.rotations[::4], -1)), 1.0, atol=1e-9)


def _motion_line(text):
    return text.split("\n").index("MOTION") + 1


BAD_CASES = {
    "truncated": (lambda t: t.rsplit("\n", 2)[0] + "\n", r"ends after 2 frames; 'Frames:' declared 3"),
    "value_count": (lambda t: t.replace("1 2 0  90 0 0  0 0 0  0 0 0", "1 2 0  90 0 0  0 0 0  0 0"),
                    r"has 11 values; expected 12"),
    "unknown_channel": (lambda t: t.replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 3 Zrotation Yrotation Wrotation", 1),
                        r"unknown channel 'Wrotation'"),
    "non_numeric": (lambda t: t.replace("90 0 0  0 0 -90", "90 0 x  0 0 -90"), r"'x' is not a number"),
    "nan": (lambda t: t.replace("90 0 0  0 0 -90", "90 0 nan  0 0 -90"), r"expected a finite number"),
    "inf": (lambda t: t.replace("OFFSET 0 -1 0", "OFFSET 0 -inf 0", 1), r"expected a finite number"),
    "missing_brace": (lambda t: t.replace("}\n}\nMOTION", "}\nMOTION"), r"unexpected end of hierarchy"),
    "extra_brace": (lambda t: t.replace("}\nMOTION", "}\n}\nMOTION"), r"unbalanced braces"),
    "zero_frames": (lambda t: t.split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.5\n", r"0 frames"),
    "absurd_frame_time": (lambda t: t.replace("Frame Time: 0.5", "Frame Time: 40"), r"Frame Time 40 s is absurd"),
    "no_motion": (lambda t: t.split("MOTION")[0], r"no MOTION section"),
    "bad_frames": (lambda t: t.replace("Frames: 3", "Frames: three"), r"'Frames:' must be a whole number"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_malformed_files_raise_bvh_error_with_file_and_line(case, tmp_path):
    edit, message = BAD_CASES[case]
    path = write(tmp_path, edit(tiny_text()))
    with pytest.raises(BVHError, match=message) as info:
        read_bvh(path)
    err = info.value
    assert err.path == str(path)
    assert err.line is not None and err.line >= 1
    assert str(err).startswith(f"{path}:{err.line}: ")


def test_error_lines_point_at_the_bad_line(tmp_path):
    text = tiny_text().replace("90 0 0  0 0 -90", "90 0 x  0 0 -90")
    bad_line = next(i for i, ln in enumerate(text.split("\n"), 1) if " x " in ln)
    with pytest.raises(BVHError) as info:
        read_bvh(write(tmp_path, text))
    assert info.value.line == bad_line
    text = tiny_text().replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 3 Zrotation Yrotation Wrotation", 1)
    bad_line = next(i for i, ln in enumerate(text.split("\n"), 1) if "Wrotation" in ln)
    with pytest.raises(BVHError) as info:
        read_bvh(write(tmp_path, text))
    assert info.value.line == bad_line


def test_missing_file():
    with pytest.raises(BVHError, match="no such file"):
        read_bvh("/nonexistent/walk.bvh")


def test_format_is_plain_text_with_declared_frames():
    text = format_bvh(read_bvh(TINY))
    assert re.search(r"^Frames: 3$", text, re.M)
    assert text.count("{") == text.count("}")
