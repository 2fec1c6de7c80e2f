"""The rest skeleton of a rig TOML: its ``[[bones]]`` list, checked.

One reader for both consumers: ``retarget.solve.load_rig_skeleton`` (the numpy skeleton a motion
is retargeted onto) and ``blender.mannequin`` (the built-in characters Blender builds), so the two
agree on what a valid bone is. Each bone: ``name``, ``parent`` ("" for the root, which comes
first; parents before children), ``head`` and ``tail`` (metres, Z-up) and ``z_axis`` (where the
bone's local +Z points at rest; Blender's roll).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fva_blender.errors import RigError
from fva_blender.io.checks import quote, toml_str, toml_vec3

MAX_BONES = 10_000
MAX_COORD_M = 1000.0        # a character, in metres
MIN_BONE_LENGTH_M = 1e-4
MIN_Z_AXIS = 1e-3           # z_axis is a direction hint; shorter ones are rounding noise


@dataclass(frozen=True)
class BoneDef:
    """One ``[[bones]]`` entry: head/tail in metres, ``z_axis`` = where local +Z points (roll)."""

    name: str
    parent: str
    head: np.ndarray
    tail: np.ndarray
    z_axis: np.ndarray


def _vec3(value, what: str, path: Path) -> tuple[float, float, float]:
    return toml_vec3(value, what, error=RigError, path=path, limit=MAX_COORD_M)


def _read_entry(entry: object, k: int, seen: set[str], path: Path) -> tuple[str, str, tuple, tuple, tuple]:
    """Entry ``k`` (0-based) of ``[[bones]]``, types checked; ``seen`` holds the names before it."""
    where = f"[[bones]] #{k + 1}"
    if not isinstance(entry, dict):
        raise RigError(f"{where}: expected a table (name, parent, head, tail, z_axis), found {quote(entry)}",
                       path=path)
    name = entry.get("name")
    if not isinstance(name, str) or not name or name in seen:
        raise RigError(f"{where}: missing or duplicate bone name {quote(name)}", path=path)
    toml_str(name, f"{where} name", error=RigError, path=path)
    parent = entry.get("parent", "")
    if not isinstance(parent, str) or (parent == "") != (k == 0) or (parent and parent not in seen):
        raise RigError(f"{where} ({name}): parent {quote(parent)} must be a bone listed earlier "
                       "(only the first bone is the root, with parent = \"\")", path=path)
    return (name, parent, *(_vec3(entry.get(key), f"{where} ({name}) {key}", path)
                            for key in ("head", "tail", "z_axis")))


def read_bones(data: dict, path: Path) -> tuple[BoneDef, ...]:
    """The ``[[bones]]`` array of a rig TOML, checked: names unique, parents listed first,
    one root, non-zero length, ``z_axis`` not parallel to the bone, coordinates finite."""
    entries = data.get("bones")
    if not isinstance(entries, list) or not entries:
        raise RigError("expected a [[bones]] array (name, parent, head, tail, z_axis)", path=path)
    if len(entries) > MAX_BONES:
        raise RigError(f"{len(entries)} bones; expected at most {MAX_BONES}", path=path)
    rows, seen = [], set()
    for k, e in enumerate(entries):
        rows.append(_read_entry(e, k, seen, path))
        seen.add(rows[-1][0])
    heads, tails, zs = (np.array([r[i] for r in rows], float) for i in (2, 3, 4))
    # Geometry checked for all bones at once (one numpy pass, not one per bone).
    y = tails - heads
    length = np.linalg.norm(y, axis=1)
    short = np.flatnonzero(length < MIN_BONE_LENGTH_M)
    if len(short):
        k = int(short[0])
        raise RigError(f"[[bones]] #{k + 1} ({rows[k][0]}): head and tail coincide (a bone needs a length of "
                       f"at least {MIN_BONE_LENGTH_M} m)", path=path)
    z_len = np.linalg.norm(zs, axis=1)
    off_axis = np.linalg.norm(np.cross(y / length[:, None], zs), axis=1)
    parallel = np.flatnonzero(~(off_axis >= 1e-3 * z_len) | (z_len < MIN_Z_AXIS))
    if len(parallel):
        k = int(parallel[0])
        raise RigError(f"[[bones]] #{k + 1} ({rows[k][0]}): z_axis is (nearly) zero or parallel to the bone; "
                       "expected a direction across it", path=path)
    return tuple(BoneDef(r[0], r[1], heads[k], tails[k], zs[k]) for k, r in enumerate(rows))
