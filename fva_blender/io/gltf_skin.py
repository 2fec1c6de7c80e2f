"""The bind pose a glTF file's skin was made in, read from its inverse bind matrices (numpy only).

A glTF skin stores, per joint, the inverse of the joint's world matrix at the moment the mesh was
bound (``skins[i].inverseBindMatrices``); the nodes' own TRS are whatever pose the file was saved
in. Blender's importer rebuilds the rest pose from these matrices only where a joint's parent is a
joint too: a root joint (Mixamo's Hips, under an ``Armature`` node) keeps its saved TRS, so a
character saved mid-walk comes in tilted and shifted by the walk's hips. ``bind_positions`` gives
the joints' bind positions, so ``blender/character.py`` can put the character back on its bind pose.

Conventions: glTF's Y-up axes are turned into the project's Z-up (Blender's importer does the
same: ``(x, y, z) -> (x, -z, y)``); positions are in the file's units, metres for glTF.
"""
from __future__ import annotations

import base64
import json
import struct
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from fva_blender.core.motion import BVH_TO_WORLD
from fva_blender.errors import RigError

GLB_MAGIC = b"glTF"
CHUNK_JSON, CHUNK_BIN = 0x4E4F534A, 0x004E4942
FLOAT = 5126
MAX_JSON_BYTES = 64_000_000
Y_UP_TO_Z_UP = BVH_TO_WORLD        # (x, y, z) -> (x, -z, y), as for a Y-up BVH


def _glb_chunks(data: bytes, path: Path) -> tuple[dict, bytes | None]:
    if len(data) < 20:
        raise RigError("not a GLB file: shorter than its header", path=path)
    version, total = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise RigError(f"GLB version {version}; expected 2", path=path)
    doc, binary, offset = None, None, 12
    while offset + 8 <= min(total, len(data)):
        length, kind = struct.unpack_from("<II", data, offset)
        body = data[offset + 8:offset + 8 + length]
        if len(body) != length:
            raise RigError("GLB chunk runs past the end of the file", path=path)
        if kind == CHUNK_JSON and doc is None:
            doc = _json(body, path)
        elif kind == CHUNK_BIN and binary is None:
            binary = body
        offset += 8 + length + (-length % 4)
    if doc is None:
        raise RigError("GLB file has no JSON chunk", path=path)
    return doc, binary


def _json(raw: bytes, path: Path) -> dict:
    if len(raw) > MAX_JSON_BYTES:
        raise RigError(f"glTF JSON is {len(raw)} bytes; more than {MAX_JSON_BYTES} is not a character", path=path)
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise RigError(f"glTF JSON cannot be read: {exc}", path=path) from None
    if not isinstance(doc, dict):
        raise RigError("glTF JSON is not an object", path=path)
    return doc


def _buffer(doc: dict, index: int, binary: bytes | None, path: Path) -> bytes:
    buffers = doc.get("buffers") or []
    if not 0 <= index < len(buffers):
        raise RigError(f"glTF buffer {index} does not exist", path=path)
    uri = buffers[index].get("uri")
    if uri is None:
        if binary is None:
            raise RigError("glTF buffer refers to a GLB binary chunk the file lacks", path=path)
        return binary
    if uri.startswith("data:"):
        return base64.b64decode(uri.split(",", 1)[1])
    target = (path.parent / unquote(uri)).resolve()      # a URI: "my%20body.bin" names "my body.bin"
    try:
        return target.read_bytes()
    except OSError as exc:
        raise RigError(f"glTF buffer file cannot be read: {exc.strerror or exc}", path=target) from None


def _matrices(doc: dict, accessor: int, binary: bytes | None, path: Path) -> np.ndarray:
    """(N, 4, 4) float64 matrices of a MAT4 float accessor (row-major here; glTF stores columns)."""
    acc = (doc.get("accessors") or [])[accessor]
    if acc.get("type") != "MAT4" or acc.get("componentType") != FLOAT:
        raise RigError("glTF inverse bind matrices are not float MAT4", path=path)
    view = (doc.get("bufferViews") or [])[acc["bufferView"]]
    data = _buffer(doc, view["buffer"], binary, path)
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    count, stride = int(acc["count"]), int(view.get("byteStride") or 64)
    if start + stride * (count - 1) + 64 > len(data):
        raise RigError("glTF inverse bind matrices run past the end of their buffer", path=path)
    rows = [np.frombuffer(data, "<f4", 16, start + k * stride) for k in range(count)]
    return np.array(rows, float).reshape(count, 4, 4).transpose(0, 2, 1)


def read_document(path: str | Path) -> tuple[dict, bytes | None]:
    """The JSON document of a ``.glb`` or ``.gltf`` file and its GLB binary chunk (None for .gltf)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RigError(f"cannot read the glTF file: {exc.strerror or exc}", path=path) from None
    if data[:4] == GLB_MAGIC:
        return _glb_chunks(data, path)
    return _json(data, path), None


def bind_positions(path: str | Path) -> dict[str, np.ndarray]:
    """{joint node name: (3,) its position when the skin was bound}, Z up, every skin's joints.

    Empty for a file without skins or inverse bind matrices. ``RigError`` naming the file for a
    file whose skin data cannot be read.
    """
    path = Path(path)
    doc, binary = read_document(path)
    nodes = doc.get("nodes") or []
    out = {}
    try:
        for skin in doc.get("skins") or []:
            if skin.get("inverseBindMatrices") is None:
                continue
            inverse = _matrices(doc, int(skin["inverseBindMatrices"]), binary, path)
            for node, ibm in zip(skin["joints"], inverse):
                bind = np.linalg.inv(ibm)
                out[str(nodes[node].get("name", f"node{node}"))] = Y_UP_TO_Z_UP @ bind[:3, 3]
    except (KeyError, IndexError, TypeError, ValueError, np.linalg.LinAlgError) as exc:
        raise RigError(f"glTF skin cannot be read: {type(exc).__name__} {exc}", path=path) from None
    return out


def rigid_fit(moved: np.ndarray, original: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Rotation ``R (3, 3)``, translation ``t (3,)`` with ``moved ~ original @ R.T + t`` (least
    squares, Kabsch) for point sets ``(N, 3)``, and the largest residual in the same units."""
    moved, original = np.asarray(moved, float), np.asarray(original, float)
    cm, co = moved.mean(axis=0), original.mean(axis=0)
    u, _, vt = np.linalg.svd((original - co).T @ (moved - cm))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    t = cm - r @ co
    residual = float(np.linalg.norm(original @ r.T + t - moved, axis=1).max()) if len(moved) else 0.0
    return r, t, residual
