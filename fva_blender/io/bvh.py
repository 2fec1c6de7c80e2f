"""BVH reading and writing.

``read_bvh`` turns a file into a :class:`~fva_blender.core.motion.Motion` in the file's own axes
and units (BVH is Y-up; ``retarget`` converts to Z-up metres). The reader is split into a
tokenizer (words with line numbers), a hierarchy parser and a channel decoder. Every problem is a
``BVHError`` naming the file, the line and what was expected.
"""
from __future__ import annotations

import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion
from fva_blender.core.skeleton import Skeleton, forward_kinematics
from fva_blender.errors import BVHError
from fva_blender.io.atomic import atomic_path
from fva_blender.io.checks import parse_count, parse_float, universal_newlines

ROTATION_CHANNELS = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
POSITION_CHANNELS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
KNOWN_CHANNELS = set(ROTATION_CHANNELS) | set(POSITION_CHANNELS)
MAX_FRAME_TIME_S = 1.0          # slower than 1 fps is not motion capture
MIN_FRAME_TIME_S = 1e-4         # faster than 10 kHz is not either
# Sane limits: a figure in any unit (metres to micrometres) and any angle in degrees stays far
# below MAX_ABS_VALUE, so no product or sum of squares downstream can overflow.
MAX_ABS_VALUE = 1e9
MAX_JOINTS = 10_000
MAX_FRAMES = 10_000_000         # a day at 120 fps
MAX_CHANNELS_PER_JOINT = 6      # 3 positions + 3 rotations
MAX_NAME_CHARS = 200


@dataclass
class _Token:
    text: str
    line: int


@dataclass
class _JointDef:
    name: str
    parent: int
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    channels: tuple[str, ...] = ()
    end_site: tuple[float, float, float] | None = None
    line: int = 0


@dataclass
class _Hierarchy:
    joints: list[_JointDef] = field(default_factory=list)


class _Tokens:
    """Whitespace-separated words of the HIERARCHY section, each with its 1-based line number."""

    def __init__(self, lines: list[str], path: str, first_line: int = 1):
        self.path = path
        self.items = [_Token(w, n) for n, line in enumerate(lines, first_line) for w in line.split()]
        self.i = 0
        self.last_line = first_line + len(lines) - 1

    def peek(self) -> _Token | None:
        return self.items[self.i] if self.i < len(self.items) else None

    def next(self, expected: str) -> _Token:
        tok = self.peek()
        if tok is None:
            raise BVHError(f"unexpected end of hierarchy, expected {expected}", path=self.path, line=self.last_line)
        self.i += 1
        return tok

    def expect(self, word: str) -> _Token:
        tok = self.next(f"'{word}'")
        if tok.text != word:
            raise BVHError(f"expected '{word}', found '{tok.text}'", path=self.path, line=tok.line)
        return tok

    def number(self, what: str) -> float:
        tok = self.next(what)
        return parse_float(tok.text, what, error=BVHError, path=self.path, line=tok.line, limit=MAX_ABS_VALUE)

    def vector(self, what: str) -> tuple[float, float, float]:
        return (self.number(what + " x"), self.number(what + " y"), self.number(what + " z"))


def _new_joint(toks: _Tokens, hier: _Hierarchy, name_tok: _Token, parent: int) -> int:
    """Append the joint named by ``name_tok`` (checked) and consume its opening brace."""
    if len(hier.joints) >= MAX_JOINTS:
        raise BVHError(f"more than {MAX_JOINTS} joints; expected a character skeleton", path=toks.path,
                       line=name_tok.line)
    name = name_tok.text
    if len(name) > MAX_NAME_CHARS or name in ("{", "}"):
        raise BVHError(f"expected a joint name (at most {MAX_NAME_CHARS} characters), found "
                       f"'{name[:40]}'", path=toks.path, line=name_tok.line)
    hier.joints.append(_JointDef(name=name, parent=parent, line=name_tok.line))
    toks.expect("{")
    return len(hier.joints) - 1


def _parse_channels(toks: _Tokens, joint: _JointDef) -> tuple[str, ...]:
    count_tok = toks.next("channel count")
    count = parse_count(count_tok.text, f"the CHANNELS count of {joint.name}", hi=MAX_CHANNELS_PER_JOINT,
                        error=BVHError, path=toks.path, line=count_tok.line)
    names = []
    for _ in range(count):
        ch = toks.next("a channel name")
        if ch.text not in KNOWN_CHANNELS:
            raise BVHError(f"unknown channel '{ch.text}' on joint {joint.name}; expected one of "
                           + ", ".join(sorted(KNOWN_CHANNELS)), path=toks.path, line=ch.line)
        names.append(ch.text)
    return tuple(names)


def _parse_joints(toks: _Tokens, hier: _Hierarchy, root_tok: _Token) -> None:
    """The root joint and everything inside it. Iterative (a stack of open joints): the nesting
    depth is the file's to choose, so it must not be Python's recursion limit."""
    open_joints = [_new_joint(toks, hier, root_tok, -1)]
    while open_joints:
        joint = hier.joints[open_joints[-1]]
        tok = toks.next("OFFSET, CHANNELS, JOINT, End Site or '}'")
        if tok.text == "}":
            open_joints.pop()
        elif tok.text == "OFFSET":
            joint.offset = toks.vector(f"OFFSET of {joint.name}")
        elif tok.text == "CHANNELS":
            joint.channels = _parse_channels(toks, joint)
        elif tok.text == "JOINT":
            open_joints.append(_new_joint(toks, hier, toks.next("a joint name"), open_joints[-1]))
        elif tok.text == "End":
            toks.expect("Site")
            toks.expect("{")
            toks.expect("OFFSET")
            joint.end_site = toks.vector(f"End Site OFFSET of {joint.name}")
            toks.expect("}")
        else:
            raise BVHError(f"expected OFFSET, CHANNELS, JOINT, End Site or '}}' in joint {joint.name}, "
                           f"found '{tok.text[:40]}'", path=toks.path, line=tok.line)


def _parse_hierarchy(lines: list[str], path: str) -> _Hierarchy:
    toks = _Tokens(lines, path)
    toks.expect("HIERARCHY")
    hier = _Hierarchy()
    root = toks.next("ROOT")
    if root.text != "ROOT":
        raise BVHError(f"expected ROOT, found '{root.text}'", path=path, line=root.line)
    _parse_joints(toks, hier, toks.next("the root joint's name"))
    extra = toks.peek()
    if extra is not None:
        raise BVHError(f"expected MOTION after the root joint's closing brace, found '{extra.text}' "
                       "(unbalanced braces or a second ROOT)", path=path, line=extra.line)
    return hier


def _find_motion_line(lines: list[str], path: str) -> int:
    for i, line in enumerate(lines):
        if line.strip() == "MOTION":
            return i
    raise BVHError("no MOTION section; expected a line 'MOTION' after the hierarchy", path=path,
                   line=len(lines))


def _header_value(line: str, key: str, path: str, lineno: int) -> str:
    m = re.fullmatch(rf"\s*{key}\s*:\s*(\S+)\s*", line)
    if not m:
        raise BVHError(f"expected '{key}: <value>', found '{line.strip()[:40]}'", path=path, line=lineno)
    return m.group(1)


def _motion_block_start(raw: bytes) -> int:
    """Byte offset just past the 'Frame Time:' line (the first frame row), or len(raw) if absent."""
    # Any line ending: CRLF, LF, or the old Mac's lone CR.
    m = re.search(rb"(?:^|(?<=[\r\n]))[ \t]*MOTION[ \t]*(?:\r\n?|\n)[^\r\n]*(?:\r\n?|\n)[^\r\n]*(?:\r\n?|\n|$)",
                  raw)
    return m.end() if m else len(raw)


def _read_values(body: str, first_lineno: int, n_frames: int, n_channels: int, path: str) -> np.ndarray:
    """Frame rows as ``(F, C)``; a fast whole-block parse, with a per-line diagnosis on failure."""
    if n_channels == 0 and not body.strip():   # no channels: a frame row is an empty line
        return np.zeros((n_frames, 0))
    values = _load_table(body)
    if values is None and "\r" in body:     # lone CRs (old Mac files): the C reader wants LF or CRLF
        values = _load_table(universal_newlines(body))
    if values is not None and values.shape == (n_frames, n_channels) and _in_range(values):
        return values
    _diagnose_values(universal_newlines(body).split("\n"), first_lineno, n_frames,
                     n_channels, path)
    raise BVHError("motion data could not be read", path=path, line=first_lineno)  # pragma: no cover


def _load_table(body: str) -> np.ndarray | None:
    """``(F, C)`` from a block of numbers, or None when it is not a clean table."""
    if not body or body.isspace():   # loadtxt would warn about "no data" on stderr
        return None
    try:
        # numpy's C text reader (>= 1.23) is the fastest way to read a numeric table here.
        return np.loadtxt(io.StringIO(body), dtype=float, ndmin=2, comments=None)
    except ValueError:
        return None


def _in_range(values: np.ndarray) -> bool:
    """Every value finite and within the sane limit (NaN fails both comparisons; no copy made)."""
    return bool(values.size == 0 or (values.max() <= MAX_ABS_VALUE and values.min() >= -MAX_ABS_VALUE))


def _diagnose_values(lines: list[str], first_lineno: int, n_frames: int, n_channels: int, path: str) -> None:
    frame = 0
    for offset, line in enumerate(lines):
        words = line.split()
        if not words:
            continue
        lineno = first_lineno + offset
        if frame >= n_frames:
            raise BVHError(f"more frame lines than the {n_frames} declared in 'Frames:'", path=path, line=lineno)
        if len(words) != n_channels:
            raise BVHError(f"frame {frame} has {len(words)} values; expected {n_channels} "
                           "(one per channel in the hierarchy)", path=path, line=lineno)
        for col, w in enumerate(words):
            parse_float(w, f"frame {frame}, value {col + 1}", error=BVHError, path=path, line=lineno,
                        limit=MAX_ABS_VALUE)
        frame += 1
    if frame < n_frames:
        raise BVHError(f"motion data ends after {frame} frames; 'Frames:' declared {n_frames} "
                       "(truncated file?)", path=path, line=first_lineno + len(lines))


def _decode_channels(hier: _Hierarchy, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Column values -> local rotations (F, J, 4), root positions (F, 3), translations or None."""
    n_frames = values.shape[0]
    n_joints = len(hier.joints)
    rotations = rot.identity((n_frames, n_joints))
    root = np.tile(np.asarray(hier.joints[0].offset, float), (n_frames, 1))
    translations = None
    col = 0
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    for j, joint in enumerate(hier.joints):
        rot_cols, rot_axes, pos = [], [], {}
        for name in joint.channels:
            if name in ROTATION_CHANNELS:
                rot_cols.append(col)
                rot_axes.append(ROTATION_CHANNELS[name])
            else:
                pos[POSITION_CHANNELS[name]] = col
            col += 1
        if pos:
            target = np.tile(np.asarray(joint.offset, float), (n_frames, 1))
            for axis, c in pos.items():
                target[:, axis] = values[:, c]
            if j == 0:
                root = target
            else:
                if translations is None:
                    translations = np.full((n_frames, n_joints, 3), np.nan)
                translations[:, j] = target
        if rot_cols:
            order = "".join(rot_axes)
            if len(set(order)) == 3:
                joints, cols = by_order.setdefault(order, ([], []))
                joints.append(j)
                cols.append(rot_cols)
            else:  # fewer or repeated axes: compose elementary rotations in channel order
                q = rot.identity((n_frames,))
                for c, axis in zip(rot_cols, rot_axes):
                    unit = np.eye(3)["XYZ".index(axis)]
                    q = rot.mul(q, rot.from_axis_angle(unit, np.radians(values[:, c])))
                rotations[:, j] = q
    for order, (joints, cols) in by_order.items():
        angles = np.radians(values[:, np.asarray(cols)])          # (F, Jg, 3)
        rotations[:, joints] = rot.from_euler(angles, order)
    return rotations, root, translations


MAX_LEAD_IN_S = 0.25   # longest ease-out from a calibration pose that is dropped with it


def calibration_lead_in(skeleton: Skeleton, rotations: np.ndarray, root: np.ndarray, fps: float,
                        translations: np.ndarray | None = None) -> int:
    """How many leading frames are a calibration pose (0 when there is none).

    cgspeed conversions prepend a T-pose frame: it jumps to frame 1 by far more than any later
    frame moves (the largest joint displacement 0->1 is over 8x the median later per-frame
    displacement and over 5% of the figure's extent; the median, not a high percentile, because
    of what follows). Daz-friendly files then ease out of that pose over a few more frames, each
    still moving several times faster than the capture; those frames (up to ``MAX_LEAD_IN_S``)
    count as lead-in too, so the motion starts where the capture does.
    """
    n = min(rotations.shape[0], 240)
    if n < 4:
        return 0
    tr = None if translations is None else translations[:n]
    pos, _ = forward_kinematics(skeleton, rotations[:n], root[:n] - root[:1], tr)
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=-1).max(axis=1)   # (n-1,)
    extent = float(np.ptp(pos[0], axis=0).max()) or 1.0
    typical = max(float(np.median(steps[1:])), 1e-9)
    if not (steps[0] > 8.0 * typical and steps[0] > 0.05 * extent):
        return 0
    lead = 1
    while lead < min(len(steps), int(MAX_LEAD_IN_S * fps)) and steps[lead] > 4.0 * typical:
        lead += 1
    return lead


def detect_tpose_frame(skeleton: Skeleton, rotations: np.ndarray, root: np.ndarray,
                       translations: np.ndarray | None = None, fps: float = 120.0) -> bool:
    """True when the motion starts with a calibration pose (see ``calibration_lead_in``)."""
    return calibration_lead_in(skeleton, rotations, root, fps, translations) > 0


def read_bvh(path: str | Path, *, keep_tpose: bool = False) -> Motion:
    """Read a BVH file into a ``Motion`` (file axes and units).

    keep_tpose : keep a detected calibration frame 0 (cgspeed conversions prepend one) and the
        ease-out frames after it; by default they are dropped and ``meta["tpose_dropped"]`` /
        ``meta["lead_in_frames_dropped"]`` say so.
    """
    path = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise BVHError("no such file", path=path) from None
    except OSError as exc:
        raise BVHError(f"cannot read: {exc.strerror}", path=path) from None
    # Decode and split only the header; the frame block (most of the file) goes to the C table
    # reader in one piece (it is plain ASCII numbers, and the reader takes any line ending).
    head_end = _motion_block_start(raw)
    head = raw[:head_end]
    try:
        text = head.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = head.decode("latin-1")
    lines = universal_newlines(text).split("\n")
    m = _find_motion_line(lines, path)
    hier = _parse_hierarchy(lines[:m], path)
    if len(lines) < m + 3:
        raise BVHError("MOTION section ends early; expected 'Frames:' and 'Frame Time:' lines", path=path,
                       line=len(lines))
    frames_txt = _header_value(lines[m + 1], "Frames", path, m + 2)
    if frames_txt.strip("0") == "" and frames_txt:
        raise BVHError("the file has 0 frames; expected at least 1", path=path, line=m + 2)
    n_frames = parse_count(frames_txt, "'Frames:'", lo=1, hi=MAX_FRAMES, error=BVHError, path=path, line=m + 2)
    ft_txt = _header_value(lines[m + 2], "Frame Time", path, m + 3)
    frame_time = parse_float(ft_txt, "'Frame Time:' (seconds per frame)", error=BVHError, path=path, line=m + 3)
    if not (MIN_FRAME_TIME_S <= frame_time <= MAX_FRAME_TIME_S):
        raise BVHError(f"Frame Time {ft_txt} s is absurd; expected between {MIN_FRAME_TIME_S} and "
                       f"{MAX_FRAME_TIME_S} s per frame", path=path, line=m + 3)
    n_channels = sum(len(j.channels) for j in hier.joints)
    values = _read_values(raw[head_end:].decode("latin-1"), m + 4, n_frames, n_channels, path)
    skeleton = Skeleton(
        names=[j.name for j in hier.joints],
        parents=[j.parent for j in hier.joints],
        offsets=[j.offset for j in hier.joints],
        end_sites={i: np.asarray(j.end_site, float) for i, j in enumerate(hier.joints) if j.end_site is not None},
        channels=tuple(j.channels for j in hier.joints),
    )
    rotations, root, translations = _decode_channels(hier, values)
    fps = 1.0 / frame_time
    # Frame Time is often printed rounded (.0083333 for 1/120): snap to a whole rate within 0.01%.
    if abs(fps - round(fps)) < 1e-4 * fps:
        fps = float(round(fps))
    lead = calibration_lead_in(skeleton, rotations, root, fps, translations) if n_frames > 1 else 0
    meta = {"path": path, "up_axis": "y", "frame_time_s": frame_time, "tpose_detected": lead > 0,
            "tpose_dropped": False, "lead_in_frames_dropped": 0, "frames_in_file": n_frames}
    if lead and not keep_tpose:
        rotations, root = rotations[lead:], root[lead:]
        translations = None if translations is None else translations[lead:]
        meta["tpose_dropped"] = True
        meta["lead_in_frames_dropped"] = lead
    return Motion(skeleton, rotations, root, fps, translations, meta)


# ---------------------------------------------------------------- writing

DEFAULT_ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
DEFAULT_JOINT_CHANNELS = ("Zrotation", "Yrotation", "Xrotation")


def _channels_for(skeleton: Skeleton, j: int, has_translation: bool) -> tuple[str, ...]:
    chans = skeleton.channels[j] if skeleton.channels and skeleton.channels[j] else ()
    if not chans:
        chans = DEFAULT_ROOT_CHANNELS if (j == 0 or has_translation) else DEFAULT_JOINT_CHANNELS
    return chans


def format_bvh(motion: Motion, precision: int = 6) -> str:
    """BVH text for ``motion`` (its skeleton must have identity rest rotations)."""
    sk = motion.skeleton
    if not (np.isfinite(motion.rotations).all() and np.isfinite(motion.root_positions).all()
            and np.isfinite(sk.offsets).all()):
        raise BVHError("the motion holds non-finite numbers (NaN or infinity); nothing was written",
                       path=motion.meta.get("path"))
    if not np.allclose(np.abs(sk.rest_rotations[:, 0]), 1.0, atol=1e-9):
        raise BVHError("BVH has no rest rotations; convert with core.skeleton.with_identity_rest first")
    has_tr = [motion.translations is not None and not np.isnan(motion.translations[0, j, 0])
              for j in range(sk.n_joints)]
    chans = [_channels_for(sk, j, has_tr[j]) for j in range(sk.n_joints)]
    fmt = f"{{:.{precision}f}}"
    out = ["HIERARCHY"]

    children: list[list[int]] = [[] for _ in range(sk.n_joints)]
    for j in range(1, sk.n_joints):
        children[sk.parents[j]].append(j)
    # Iterative (a stack of (joint, depth, closing?)): the tree's depth may be anything.
    stack = [(0, 0, False)]
    while stack:
        j, depth, closing = stack.pop()
        pad = "\t" * depth
        if closing:
            if j in sk.end_sites:
                out.append(pad + "\tEnd Site")
                out.append(pad + "\t{")
                out.append(pad + "\t\tOFFSET " + " ".join(fmt.format(v) for v in sk.end_sites[j]))
                out.append(pad + "\t}")
            out.append(pad + "}")
            continue
        out.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {sk.names[j]}")
        out.append(pad + "{")
        out.append(pad + "\tOFFSET " + " ".join(fmt.format(v) for v in sk.offsets[j]))
        out.append(pad + f"\tCHANNELS {len(chans[j])} " + " ".join(chans[j]))
        stack.append((j, depth, True))
        stack.extend((c, depth + 1, False) for c in reversed(children[j]))
    columns = []
    for j in range(sk.n_joints):
        rot_axes = "".join(ROTATION_CHANNELS[c] for c in chans[j] if c in ROTATION_CHANNELS)
        if len(rot_axes) != 3 or len(set(rot_axes)) != 3:
            if rot_axes and not np.allclose(np.abs(motion.rotations[:, j, 0]), 1.0, atol=1e-9):
                raise BVHError(f"cannot write joint {sk.names[j]} with rotation channels '{rot_axes}'")
            angles = {}
        else:
            eul = np.degrees(rot.to_euler(motion.rotations[:, j], rot_axes))
            angles = {a: eul[:, i] for i, a in enumerate(rot_axes)}
        if j == 0:
            pos = motion.root_positions
        elif has_tr[j]:
            pos = motion.translations[:, j]
        else:
            pos = np.broadcast_to(sk.offsets[j], (motion.n_frames, 3))
        for c in chans[j]:
            if c in ROTATION_CHANNELS:
                columns.append(angles.get(ROTATION_CHANNELS[c], np.zeros(motion.n_frames)))
            else:
                columns.append(pos[:, POSITION_CHANNELS[c]])
    out.append("MOTION")
    out.append(f"Frames: {motion.n_frames}")
    out.append(f"Frame Time: {1.0 / motion.fps:.10f}")
    table = np.stack(columns, axis=1) if columns else np.zeros((motion.n_frames, 0))
    body = np.char.mod(f"%.{precision}f", table)
    out.extend(" ".join(row) for row in body)
    return "\n".join(out) + "\n"


def write_bvh(motion: Motion, path: str | Path, precision: int = 6) -> Path:
    """Write ``motion`` as BVH, atomically (temporary name, then rename)."""
    text = format_bvh(motion, precision)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="ascii")
    return Path(path)
