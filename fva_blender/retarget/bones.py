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


@dataclass(frozen=True)
class BoneDef:
    """One ``[[bones]]`` entry: head/tail in metres, ``z_axis`` = where local +Z points (roll)."""

    name: str
    parent: str
    head: np.ndarray
    tail: np.ndarray
    z_axis: np.ndarray


def _vec3(value, what: str, path: Path) -> np.ndarray:
    return np.array(toml_vec3(value, what, error=RigError, path=path, limit=MAX_COORD_M))


def read_bone(entry: object, k: int, seen: set[str], path: Path) -> BoneDef:
    """Entry ``k`` (0-based) of ``[[bones]]``; ``seen`` holds the names listed before it."""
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
    head = _vec3(entry.get("head"), f"{where} ({name}) head", path)
    tail = _vec3(entry.get("tail"), f"{where} ({name}) tail", path)
    z_axis = _vec3(entry.get("z_axis"), f"{where} ({name}) z_axis", path)
    y = tail - head
    if np.linalg.norm(y) < MIN_BONE_LENGTH_M:
        raise RigError(f"{where} ({name}): head and tail coincide (a bone needs a length of at least "
                       f"{MIN_BONE_LENGTH_M} m)", path=path)
    if np.linalg.norm(np.cross(y / np.linalg.norm(y), z_axis)) < 1e-3 * max(np.linalg.norm(z_axis), 1e-300):
        raise RigError(f"{where} ({name}): z_axis is zero or parallel to the bone", path=path)
    return BoneDef(name, parent, head, tail, z_axis)


def read_bones(data: dict, path: Path) -> tuple[BoneDef, ...]:
    """The ``[[bones]]`` array of a rig TOML, checked: names unique, parents listed first,
    one root, non-zero length, ``z_axis`` not parallel to the bone, coordinates finite."""
    entries = data.get("bones")
    if not isinstance(entries, list) or not entries:
        raise RigError("expected a [[bones]] array (name, parent, head, tail, z_axis)", path=path)
    if len(entries) > MAX_BONES:
        raise RigError(f"{len(entries)} bones; expected at most {MAX_BONES}", path=path)
    bones: list[BoneDef] = []
    seen: set[str] = set()
    for k, e in enumerate(entries):
        bones.append(read_bone(e, k, seen, path))
        seen.add(bones[-1].name)
    return tuple(bones)
