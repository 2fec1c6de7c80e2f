"""The canonical humanoid: the joint set every motion is translated through.

A source motion (any BVH convention) becomes a :class:`CanonicalMotion`: for each canonical joint
its **world orientation relative to the canonical T-pose** (Z-up, facing -Y, left = +X, arms along
+-X, legs down, feet forward), plus the hips trajectory in leg lengths. Gestures and gaze edit a
``CanonicalMotion``; retargeting turns it into bone rotations of any Mixamo-style target.

In the canonical T-pose every joint frame is aligned with the world axes, so an orientation of
identity means "as in the T-pose", and ``rotate(Q_c, CANONICAL_REST_DIR[c])`` is the current
direction of segment ``c`` (joint -> its canonical child, or its tip).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from fva_blender.core import rotations as rot

# name: (canonical parent, rest direction of the segment starting at this joint)
_TABLE: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("hips", None, (0, 0, 1)),
    ("spine", "hips", (0, 0, 1)),
    ("spine1", "spine", (0, 0, 1)),
    ("spine2", "spine1", (0, 0, 1)),
    ("neck", "spine2", (0, 0, 1)),
    ("head", "neck", (0, 0, 1)),
    ("left_shoulder", "spine2", (1, 0, 0)),
    ("left_arm", "left_shoulder", (1, 0, 0)),
    ("left_forearm", "left_arm", (1, 0, 0)),
    ("left_hand", "left_forearm", (1, 0, 0)),
    ("right_shoulder", "spine2", (-1, 0, 0)),
    ("right_arm", "right_shoulder", (-1, 0, 0)),
    ("right_forearm", "right_arm", (-1, 0, 0)),
    ("right_hand", "right_forearm", (-1, 0, 0)),
    ("left_upleg", "hips", (0, 0, -1)),
    ("left_leg", "left_upleg", (0, 0, -1)),
    ("left_foot", "left_leg", (0, -1, 0)),
    ("left_toe", "left_foot", (0, -1, 0)),
    ("right_upleg", "hips", (0, 0, -1)),
    ("right_leg", "right_upleg", (0, 0, -1)),
    ("right_foot", "right_leg", (0, -1, 0)),
    ("right_toe", "right_foot", (0, -1, 0)),
)

CANONICAL_JOINTS: tuple[str, ...] = tuple(t[0] for t in _TABLE)
CANONICAL_INDEX: dict[str, int] = {n: i for i, n in enumerate(CANONICAL_JOINTS)}
CANONICAL_PARENT: dict[str, str | None] = {t[0]: t[1] for t in _TABLE}
CANONICAL_PARENT_INDEX = np.array([-1 if t[1] is None else CANONICAL_INDEX[t[1]] for t in _TABLE])
CANONICAL_REST_DIR: dict[str, np.ndarray] = {t[0]: np.asarray(t[2], float) for t in _TABLE}

# Joints every source map must provide; the others are filled from their parent when absent.
REQUIRED_JOINTS: frozenset[str] = frozenset({
    "hips", "spine", "neck", "head",
    "left_arm", "left_forearm", "left_hand", "right_arm", "right_forearm", "right_hand",
    "left_upleg", "left_leg", "left_foot", "right_upleg", "right_leg", "right_foot",
})

# The paper's 16-joint pose P in R^48 (Section 3.1).
POSE16_JOINTS: tuple[str, ...] = (
    "hips", "spine2", "neck", "head",
    "left_arm", "left_forearm", "left_hand", "right_arm", "right_forearm", "right_hand",
    "left_upleg", "left_leg", "left_foot", "right_upleg", "right_leg", "right_foot",
)

UPPER_BODY: tuple[str, ...] = ("spine", "spine1", "spine2", "neck", "head") + tuple(
    n for n in CANONICAL_JOINTS if ("shoulder" in n or "arm" in n or "hand" in n))
LEFT_ARM: tuple[str, ...] = ("left_shoulder", "left_arm", "left_forearm", "left_hand")
RIGHT_ARM: tuple[str, ...] = ("right_shoulder", "right_arm", "right_forearm", "right_hand")
HEAD_NECK: tuple[str, ...] = ("neck", "head")


@dataclass(frozen=True)
class CanonicalMotion:
    """A motion on the canonical humanoid.

    world_rotations : (F, C, 4) wxyz, orientation of each canonical joint relative to the
        canonical T-pose (C = len(CANONICAL_JOINTS), always all joints; missing ones follow
        their parent).
    hips_positions : (F, 3) hips position, Z-up, in units of the source's leg length
        (thigh + shin), so any target scales it by its own leg length.
    fps : frames per second.
    leg_length_m : the source figure's leg length in metres (best estimate), for metric features.
    present : (C,) bool, which joints the source really had.
    meta : provenance (source file, map name, ...).
    """

    world_rotations: np.ndarray
    hips_positions: np.ndarray
    fps: float
    leg_length_m: float
    present: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.world_rotations.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps

    def local_rotations(self) -> np.ndarray:
        """(F, C, 4) rotations relative to each joint's canonical parent (hips: world)."""
        q = self.world_rotations
        local = q.copy()
        local[:, 1:] = rot.mul(rot.conj(q[:, CANONICAL_PARENT_INDEX[1:]]), q[:, 1:])
        return local

    def with_local_rotations(self, local: np.ndarray) -> "CanonicalMotion":
        """A copy whose world rotations are recomposed from ``local (F, C, 4)``."""
        world = np.empty_like(local)
        world[:, 0] = local[:, 0]
        for c in range(1, len(CANONICAL_JOINTS)):
            world[:, c] = rot.mul(world[:, CANONICAL_PARENT_INDEX[c]], local[:, c])
        return replace(self, world_rotations=rot.make_continuous(world))

    def directions(self) -> np.ndarray:
        """(F, C, 3) current world direction of every canonical segment."""
        rest = np.stack([CANONICAL_REST_DIR[n] for n in CANONICAL_JOINTS])
        return rot.rotate(self.world_rotations, rest[None])
