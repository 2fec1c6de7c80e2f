"""Build the bad-input regression corpus (issue 8) from the project's own files.

Run from the repo root: ``python tests/data/bad/make_corpus.py``. Every file is one small edit of
``mocap/default_walk.bvh`` (cut to 6 frames), ``tests/data/tiny3.bvh``, ``rigs/*.toml``,
``mocap/gaits.toml`` or ``tests/data/ratings_tiny.csv``; ``tests/test_bad_input.py`` runs each
through the CLI and checks that the corpus is what this script builds. The bytes matter (CR line
ends, latin-1 bytes, NUL), hence ``.gitattributes`` here.
"""
from __future__ import annotations

import re
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]


def walk_cut(n_frames: int = 6) -> bytes:
    lines = (REPO / "mocap" / "default_walk.bvh").read_bytes().split(b"\n")
    m = next(i for i, ln in enumerate(lines) if ln.strip() == b"MOTION")
    return b"\n".join(lines[:m + 1] + [b"Frames: %d" % n_frames, lines[m + 2]] + lines[m + 3:m + 3 + n_frames]) + b"\n"


def _sub1(pattern: bytes, repl: bytes, data: bytes) -> bytes:
    out, n = re.subn(pattern, repl, data, count=1, flags=re.M)
    assert n == 1, pattern
    return out


def _scale_offsets(data: bytes, factor: bytes) -> bytes:
    def scale(m: re.Match) -> bytes:
        return m.group(1) + b" ".join(v + factor if float(v) else v for v in m.group(2).split())
    return re.sub(rb"^(\s*OFFSET\s+)(.*?)\s*$", scale, data, flags=re.M)


def _deep(n: int) -> bytes:
    """tiny3.bvh with a chain of ``n`` channel-less joints before its first End Site (valid)."""
    tiny = (REPO / "tests" / "data" / "tiny3.bvh").read_bytes()
    at = tiny.index(b"End Site")
    chain = b"".join(b"JOINT d%d\n{\nOFFSET 0 1 0\n" % i for i in range(n))
    return tiny[:at] + chain + b"End Site\n{\nOFFSET 0 1 0\n}\n" + b"}\n" * n + tiny[at:]


def bvh_cases() -> dict[str, bytes]:
    walk = walk_cut()
    return {
        "bvh_nested_1100_joints.bvh": _deep(1100),                                   # valid: reads
        "bvh_cr_line_endings.bvh": walk.replace(b"\r\n", b"\n").replace(b"\n", b"\r"),  # valid: reads
        "bvh_channels_superscript_two.bvh": _sub1(rb"CHANNELS 3", "CHANNELS \u00b2".encode(), walk),
        "bvh_channels_5000_digits.bvh": _sub1(rb"CHANNELS 3", b"CHANNELS " + b"9" * 5000, walk),
        "bvh_frames_superscript_two.bvh": _sub1(rb"^Frames: 6", "Frames: \u00b2".encode(), walk),
        "bvh_frames_5000_digits.bvh": _sub1(rb"^Frames: 6", b"Frames: " + b"9" * 5000, walk),
        "bvh_offsets_times_1e200.bvh": _scale_offsets(walk, b"e200"),
        "bvh_no_frame_rows.bvh": walk[:walk.index(b"Frame Time:")] + walk[walk.index(b"Frame Time:"):].split(b"\n")[0] + b"\n",
        "bvh_zero_offsets.bvh": re.sub(rb"^(\s*OFFSET)\s+.*?\s*$", rb"\1 0 0 0", walk, flags=re.M),
    }


def rig_cases() -> dict[str, bytes]:
    mixamo = (REPO / "rigs" / "mixamo.toml").read_bytes()
    cmu = (REPO / "rigs" / "cmu_mb.toml").read_bytes()
    model_a = (REPO / "rigs" / "model_a.toml").read_bytes()
    borrow = _sub1(rb'^map = "mixamo"', b"MAP", model_a)
    return {
        "rig_non_utf8_byte.toml": _sub1(rb'^description = "Mixamo', b'description = "Mixamo \xe9', mixamo),
        "rig_int_5000_digits.toml": _sub1(rb"^unit_scale_m = 1.0", b"unit_scale_m = " + b"9" * 5000, mixamo),
        "rig_map_self.toml": borrow.replace(b"MAP", b'map = "rig_map_self.toml"'),
        "rig_map_number.toml": borrow.replace(b"MAP", b"map = 5"),
        "rig_map_long_name.toml": borrow.replace(b"MAP", b'map = "' + b"x" * 300 + b'"'),
        "rig_rig_array_of_tables.toml": _sub1(rb"^\[rig\]", b"[[rig]]", mixamo),
        "rig_tips_array_of_tables.toml": _sub1(rb"^\[tips\]", b"[[tips]]", mixamo),
        "rig_joint_value_number.toml": _sub1(rb'^left_forearm = "mixamorig:LeftForeArm"', b"left_forearm = -0.0", mixamo),
        "rig_joint_value_table.toml": _sub1(rb'^right_forearm = "mixamorig:RightForeArm"', b"right_forearm = {a = 1}", mixamo),
        "rig_tip_value_array.toml": _sub1(rb'^right_toe = "mixamorig:RightToe_End"', b'right_toe = ["a"]', mixamo),
        "rig_bone_head_datetime.toml": _sub1(rb"^head = \[0, 0, 1.04\]", b"head = 1979-05-27T07:32:00Z", mixamo),
        "rig_bone_tail_equals_head.toml": _sub1(rb"^tail = \[0, 0, 1.14\]", b"tail = [0, 0, 1.04]", mixamo),
        "rig_bone_coordinates_1e300.toml": _sub1(rb"^head = \[0, 0, 1.04\]", b"head = [0, 0, 1.04e300]", mixamo),
        "map_unit_scale_string.toml": _sub1(rb"^unit_scale_m = .*$", b'unit_scale_m = "Hips"', cmu),
    }


def library_cases() -> dict[str, bytes]:
    lib = (REPO / "mocap" / "gaits.toml").read_bytes()
    prov = b"[gaits.bouncy.provenance]\n"
    return {
        "library_non_utf8_byte.toml": _sub1(rb'^note = "estimated', b'note = "\xe9stimated', lib),
        "library_int_5000_digits.toml": _sub1(rb"^n_raters = 0", b"n_raters = " + b"9" * 5000, lib),
        "library_provenance_nan.toml": lib.replace(prov, prov + b"extra = nan\n", 1),
        "library_provenance_datetime.toml": lib.replace(prov, prov + b"when = 1979-05-27T07:32:00Z\n", 1),
        "library_provenance_array_of_tables.toml": lib.replace(prov, prov + b"runs = [{a = 1}]\n", 1),
    }


def ratings_cases() -> dict[str, bytes]:
    text = (REPO / "tests" / "data" / "ratings_tiny.csv").read_text(encoding="utf-8")
    return {
        "ratings_utf16.csv": text.encode("utf-16"),            # with a BOM
        "ratings_utf16le_no_bom.csv": text.encode("utf-16-le"),  # NUL after every ASCII byte
        "ratings_arabic_indic_digit.csv": text.replace("walk_a,friendly,7", "walk_a,friendly,\u0667", 1).encode(),
        "ratings_10kb_cell.csv": text.replace("p1,female", "p" + "1" * 10000 + ",female", 1).encode(),
    }


def cases() -> dict[str, bytes]:
    return {**bvh_cases(), **rig_cases(), **library_cases(), **ratings_cases()}


def main() -> None:
    for name, data in cases().items():
        (HERE / name).write_bytes(data)
        print(f"{name}: {len(data)} bytes")


if __name__ == "__main__":
    main()
