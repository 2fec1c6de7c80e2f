"""What a file's first bytes say it is: the content check behind a path read from a file.

A stimulus set (or any file that names other files) may point a ``bvh`` or ``rig`` key at the
wrong file: ``/etc/passwd``, a renamed PNG, an ASCII FBX. Checking existence alone lets that
through to a render worker, where it fails late and far from the key that named it. Each kind
here has a cheap signature read from the first bytes (no parsing of the whole file):

- BVH: the first word is ``HIERARCHY`` (after an optional UTF-8 BOM), as ``io.bvh`` requires;
- glTF binary (``.glb``): the magic ``glTF`` and container version 2;
- glTF JSON (``.gltf``): a JSON object (the first non-blank byte is ``{``);
- FBX: the binary header ``Kaydara FBX Binary``; Blender's importer refuses ASCII FBX, so an
  ASCII one (``; FBX`` comment) is named as such.
"""
from __future__ import annotations

import struct
from pathlib import Path

from fva_blender.io.checks import Error, input_file, read_head

HEAD_BYTES = 64
_BOM = b"\xef\xbb\xbf"
_FBX_BINARY = b"Kaydara FBX Binary  \x00"


def _text_start(head: bytes) -> bytes:
    return head[len(_BOM):] if head.startswith(_BOM) else head


def bvh_problem(head: bytes) -> str | None:
    """None if ``head`` (a file's first bytes) starts like a BVH file, else what is wrong."""
    words = _text_start(head).split(None, 1)
    if not words or words[0] != b"HIERARCHY":
        return "not a BVH file (it does not begin with HIERARCHY)"
    return None


def bvh_file(value: object, key: str, *, base: str | Path, error: Error, path=None,
             cache: dict[Path, str | None] | None = None) -> Path:
    """The existing BVH file that ``value`` (a path written in the file ``path``, relative to
    ``base``) names, resolved (``io.checks.input_file``), whose first bytes start like a BVH;
    ``error`` naming ``key`` (and the file, for its content) otherwise. cache : ``{file: its
    problem or None}``, so a file that many keys name is read once."""
    p = input_file(value, key, base=base, error=error, path=path, what="BVH file")
    if cache is not None and p in cache:
        problem = cache[p]
    else:
        problem = bvh_problem(read_head(p, HEAD_BYTES, key=key, error=error, path=path))
        if cache is not None:
            cache[p] = problem
    if problem is not None:
        raise error(f"{key}: {p}: {problem}", path=path)
    return p


def character_problem(head: bytes, suffix: str) -> str | None:
    """None if ``head`` starts like a character file of type ``suffix`` (.glb, .gltf, .fbx), else
    what is wrong."""
    suffix = suffix.lower()
    if suffix == ".glb":
        if len(head) < 12 or head[:4] != b"glTF":
            return "not a binary glTF file (no 'glTF' magic at its start)"
        if struct.unpack("<I", head[4:8])[0] != 2:
            return f"a binary glTF of container version {struct.unpack('<I', head[4:8])[0]}; expected 2"
        return None
    if suffix == ".gltf":
        start = _text_start(head).lstrip()
        return None if start.startswith(b"{") else "not a glTF file (a .gltf is a JSON object)"
    if suffix == ".fbx":
        if head.startswith(_FBX_BINARY):
            return None
        if _text_start(head).lstrip().startswith(b";"):
            return "an ASCII FBX file; Blender imports binary FBX only (re-export it as binary)"
        return "not an FBX file (no 'Kaydara FBX Binary' header)"
    return f"unknown character file type {suffix!r}"
