"""Which way a character faces at rest, read from its bones (issue 7, item 3).

The project's convention (``fva_blender.core``): Z up, a character at rest faces -Y with its left
at +X. Imported characters do not always follow it (glTF characters from other tools face +Y;
an FBX may lie on its back; an armature object may carry a rotation). ``rest_turn`` measures the
character's own axes from its rest skeleton, whatever its rest pose (T, A or arms down):

- up: hips -> head, snapped to the nearest world axis (a standing figure is upright; the snap
  keeps the spine's lean out of the answer);
- left: the left minus the right hip joints and shoulder joints, made horizontal;
- forward = left x up.

It returns the rotation that turns the character into the convention (identity for a character
that already follows it, within a tolerance, so those characters stay exactly as they are).
"""
from __future__ import annotations

import math

import numpy as np

from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import RigError
from fva_blender.retarget.maps import RigMap

SNAP_DEG = 1.0      # a yaw within this of a quarter turn is taken as exactly that quarter turn
_AXES = np.vstack([np.eye(3), -np.eye(3)])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def rest_axes(skeleton: Skeleton, rig_map: RigMap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(left, forward, up) unit vectors of the character at rest, in the skeleton's world axes."""
    found = rig_map.resolve(skeleton)
    pos, _ = skeleton.rest_world()
    spine = pos[found["head"]] - pos[found["hips"]]
    if np.linalg.norm(spine) < 1e-9:
        raise RigError("cannot tell which way is up: the head sits on the hips at rest")
    up = _AXES[int(np.argmax(_AXES @ _unit(spine)))]
    lateral = sum(pos[found[f"left_{p}"]] - pos[found[f"right_{p}"]] for p in ("upleg", "arm"))
    lateral = lateral - (lateral @ up) * up
    if np.linalg.norm(lateral) < 1e-9:
        raise RigError("cannot tell left from right: the left and right limbs coincide at rest")
    left = _unit(lateral)
    return left, np.cross(left, up), up


def rest_turn(skeleton: Skeleton, rig_map: RigMap) -> np.ndarray:
    """(3, 3) rotation taking the character's rest axes onto the convention (left +X, forward -Y,
    up +Z). A turn within ``SNAP_DEG`` of a quarter-turn combination is snapped to it exactly."""
    left, forward, up = rest_axes(skeleton, rig_map)
    turn = np.stack([left, -forward, up])                   # rows: the character's axes -> +X, +Y, +Z
    snapped = np.round(turn)
    if np.abs(turn - snapped).max() < math.sin(math.radians(SNAP_DEG)) and np.linalg.det(snapped) > 0.5:
        turn = snapped + 0.0                                 # + 0.0: no negative zeros
    return turn


def turn_degrees(turn: np.ndarray) -> float:
    """The angle of a rotation matrix, in degrees."""
    return math.degrees(math.acos(float(np.clip((np.trace(turn) - 1.0) / 2.0, -1.0, 1.0))))
