"""Byte-level mutations of real input files, for the property-based bad-input tests.

A mutation is a short list of edits drawn by Hypothesis (so failures shrink to one or two edits):
replace a word (a number, a keyword, a name) by a value from ``PAYLOADS`` or random bytes, insert
or delete bytes, duplicate, drop or swap lines, change every line ending, cut the file short, or
scale every number on a line. ``PAYLOADS`` holds what broke the readers before (issue 8):
Unicode digits, numbers thousands of digits long, NaN/inf, 1e200, dates, tables and arrays where
a string belongs, bytes that are not UTF-8, NUL, lone CRs.
"""
from __future__ import annotations

import re

from hypothesis import strategies as st

PAYLOADS: tuple[bytes, ...] = (
    b"1e200", b"-1e308", b"1.7e308", b"1e-320", b"nan", b"inf", b"-inf", b"-0", b"0", b"1", b"-1", b"7", b"8",
    b"6", b"2", b"3", b"31", "\u00b2".encode(), "\u0663".encode(), "\u00b2".encode("latin-1"), b"9" * 5000,
    b"12345678901234567890", b"1_0", b"0x10", b"", b" ", b"{", b"}", b"JOINT", b"JOINT j {", b"End", b"Site",
    b"ROOT", b"MOTION", b"Frames:", b"Frame Time:", b"CHANNELS", b"OFFSET", b"Xrotation", b"Yposition",
    b"\x00", b"\xff", b"\xe9", b"\r", b"\n", b"\r\n", b'"', b"'", b"[", b"]", b"[[", b"]]", b"=", b",",
    b"1979-05-27T07:32:00Z", b"07:32:00", b"true", b"{a = 1}", b"[1, 2]", b"[[1]]", b'"x"', b'"' + b"x" * 300 + b'"',
    b"#", b"\t", b"map", b"bones", b"joints", b"tips", b"[rig]", b"[[rig]]", b"[[tips]]", b"[joints]",
    b'"mixamo"', b'"end"', b'"parent"', b'"rest"', b"hips", b"unit_scale_m", b"up_axis", b'"y"', b"provenance",
    b"source", b'"ratings"', b'"estimate"', b"n_raters", b"f", b"format", b"participant", b"rating",
    b"pleasant", b"unnatural", b"female", b"male", b"walk_a", b'"a,b"', b'"', b"\xef\xbb\xbf", b"\xff\xfe",
)
# What replaces a number ("number" edit): the values int()/float() mishandle or the math cannot take.
EVIL_NUMBERS: tuple[bytes, ...] = (
    "\u00b2".encode(), "\u0663".encode(), b"9" * 5000, b"1" + b"0" * 400, b"nan", b"inf", b"-inf", b"1e200",
    b"-1e200", b"1e308", b"1e-320", b"1_0", b"+7", b"-1", b"0", b"7.0", b"1e9", b"99999999", b"0x1F", b"\xb2",
    b"1979-05-27", b"true", b"[1]", b"{}", b'"1"', b"",
    # odd but valid: the file still reads, and the value travels on into the math
    b"0.5", b"-12.25", b"123456", b"1e-5", b"359.99", b"-720", b"1", b"4", b"5", b"0.0",
)
OPS = ("word", "header_word", "number", "number", "insert", "delete", "dup_line", "drop_line", "swap_lines",
       "line_endings", "truncate", "scale_line", "deepen")
_WORD = re.compile(rb"[^\s,=\[\]{}\"']+")
_NUMBER = re.compile(rb"(?<![\w.])[+-]?\d+(?:\.\d*)?(?:[eE][+-]?\d+)?(?![\w.])")


def _words(data: bytes, limit: int) -> list[re.Match]:
    return list(_WORD.finditer(data, 0, limit))


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def apply(data: bytes, edits: list[tuple[str, int, bytes]]) -> bytes:
    """``data`` with every edit applied in order (positions taken modulo what is there)."""
    for op, pos, payload in edits:
        data = _apply_one(data, op, pos, payload)
    return data


def _apply_one(data: bytes, op: str, pos: int, payload: bytes) -> bytes:
    if op == "number":
        numbers = list(_NUMBER.finditer(data))
        if not numbers:
            return data
        m = numbers[pos % len(numbers)]
        return data[:m.start()] + EVIL_NUMBERS[(pos // len(numbers)) % len(EVIL_NUMBERS)] + data[m.end():]
    if op == "deepen":
        return _deepen(data, pos)
    if op in ("word", "header_word"):
        # header_word: words before the motion block, where structure lives (BVH) or the first
        # third of the file (TOML, CSV)
        cut = data.find(b"MOTION")
        limit = cut if op == "header_word" and cut > 0 else (len(data) // 3 or len(data))
        words = _words(data, limit if op == "header_word" else len(data))
        if not words:
            return data + payload
        m = words[pos % len(words)]
        return data[:m.start()] + payload + data[m.end():]
    if op == "insert":
        i = pos % (len(data) + 1)
        return data[:i] + payload + data[i:]
    if op == "delete":
        i = pos % (len(data) + 1)
        return data[:i] + data[i + 1 + len(payload) * 3:]
    if op == "truncate":
        return data[:pos % (len(data) + 1)]
    lines = _lines(data)
    k = pos % len(lines)
    if op == "dup_line":
        lines.insert(k, lines[k])
    elif op == "drop_line":
        del lines[k]
    elif op == "swap_lines":
        j = (pos // 7 + len(payload)) % len(lines)
        lines[k], lines[j] = lines[j], lines[k]
    elif op == "line_endings":
        return data.replace(b"\r\n", b"\n").replace(b"\n", (b"\r", b"\r\n", b"\n\n")[pos % 3])
    elif op == "scale_line":
        factor = (b"e200", b"e9", b"e-9", b"0000000000")[pos % 4]
        lines[k] = re.sub(rb"(?<![\w.])(-?\d+\.?\d*)(?![\w.])", lambda m: m.group(1) + factor, lines[k])
    return b"\n".join(lines)


def _deepen(data: bytes, pos: int) -> bytes:
    """A BVH whose tree is 1100 joints deep (valid: a chain of channel-less joints before an End
    Site), beyond Python's recursion limit; for other files, a TOML array nested as deep. Rare
    (one in 8 of these edits; the others duplicate a line): reading a deep tree takes ~0.15 s."""
    if pos % 8:
        return _apply_one(data, "dup_line", pos, b"")
    depth = 1100
    at = data.find(b"End Site")
    if at < 0:
        return data + b"\nx = " + b"[" * depth + b"]" * depth + b"\n"
    chain = b"".join(b"JOINT d%d\n{\nOFFSET 0 1 0\n" % i for i in range(depth))
    return data[:at] + chain + b"End Site\n{\nOFFSET 0 1 0\n}\n" + b"}\n" * depth + data[at:]


def edits(max_edits: int = 3):
    """Hypothesis strategy: a list of 1..max_edits edits."""
    payload = st.one_of(st.sampled_from(PAYLOADS), st.binary(max_size=6))
    edit = st.tuples(st.sampled_from(OPS), st.integers(0, 2 ** 20), payload)
    return st.lists(edit, min_size=1, max_size=max_edits)
