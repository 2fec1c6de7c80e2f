"""The synthetic walker's skeleton: the CMU MotionBuilder-friendly joint layout, our own proportions.

The joint names, hierarchy and channels are those of the cgspeed "MotionBuilder-friendly" CMU
release, so every tool that reads those files (and ``rigs/cmu_mb.toml``) reads ours. The segment
lengths are the project's own: a 1.70 m adult, written in the same file units as that release
(1 unit = 0.056444 m). Axes are BVH's: Y up, the figure faces +Z, its left is +X. The rest pose is
a T-pose with identity rest rotations: legs straight down, arms out along +-X, feet forward.
"""
from __future__ import annotations

import numpy as np

from fva_blender.core.skeleton import Skeleton

UNIT_M = 0.056444  # metres per file unit (cgspeed MB: 0.0254 / 0.45)

ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
JOINT_CHANNELS = ("Zrotation", "Yrotation", "Xrotation")

# Foot geometry in metres, in the foot's rest frame (origin at the ankle joint). The heel and the
# sole under the ball are the points the foot rolls over; the ball joint is ToeBase.
ANKLE_HEIGHT_M = 0.075
BALL_OFFSET_M = np.array([0.0, -0.055, 0.125])     # ankle -> ball joint (LeftToeBase)
HEEL_OFFSET_M = np.array([0.0, -ANKLE_HEIGHT_M, -0.045])  # ankle -> heel point on the sole
TOE_TIP_M = np.array([0.0, 0.0, 0.06])             # ball joint -> toe tip (End Site)

THIGH_M = 0.41
SHIN_M = 0.41
HIP_HALF_WIDTH_M = 0.09
PELVIS_TO_HIP_M = 0.065   # hip joints sit this far below the pelvis root
PELVIS_HEIGHT_M = ANKLE_HEIGHT_M + SHIN_M + THIGH_M + PELVIS_TO_HIP_M  # root height at rest
SPINE_SEGMENTS_M = (0.10, 0.12, 0.26)   # LowerBack -> Spine -> Spine1 -> Neck, straight up at rest

# (name, parent, offset in metres for the LEFT side / centre line, end site or None).
# Right-side joints mirror the left ones in X.
_LEFT_AND_CENTRE: tuple[tuple[str, str | None, tuple[float, float, float], tuple | None], ...] = (
    ("Hips", None, (0.0, 0.0, 0.0), None),
    ("LHipJoint", "Hips", (0.0, 0.0, 0.0), None),
    ("LeftUpLeg", "LHipJoint", (HIP_HALF_WIDTH_M, -PELVIS_TO_HIP_M, 0.0), None),
    ("LeftLeg", "LeftUpLeg", (0.0, -THIGH_M, 0.0), None),
    ("LeftFoot", "LeftLeg", (0.0, -SHIN_M, 0.0), None),
    ("LeftToeBase", "LeftFoot", tuple(BALL_OFFSET_M), tuple(TOE_TIP_M)),
    ("LowerBack", "Hips", (0.0, 0.0, 0.0), None),
    ("Spine", "LowerBack", (0.0, SPINE_SEGMENTS_M[0], 0.0), None),
    ("Spine1", "Spine", (0.0, SPINE_SEGMENTS_M[1], 0.0), None),
    ("Neck", "Spine1", (0.0, SPINE_SEGMENTS_M[2], 0.0), None),
    ("Neck1", "Neck", (0.0, 0.06, 0.0), None),
    ("Head", "Neck1", (0.0, 0.06, 0.0), (0.0, 0.14, 0.0)),
    ("LeftShoulder", "Spine1", (0.02, 0.21, -0.01), None),
    ("LeftArm", "LeftShoulder", (0.15, 0.02, 0.0), None),
    ("LeftForeArm", "LeftArm", (0.29, 0.0, 0.0), None),
    ("LeftHand", "LeftForeArm", (0.25, 0.0, 0.0), None),
    ("LeftFingerBase", "LeftHand", (0.0, 0.0, 0.0), None),
    ("LeftHandIndex1", "LeftFingerBase", (0.09, 0.0, 0.0), (0.07, 0.0, 0.0)),
    ("LThumb", "LeftHand", (0.0, 0.0, 0.0), (0.04, 0.0, 0.04)),
)

_MIRROR = {"LHipJoint": "RHipJoint", "LThumb": "RThumb"}


def _right_name(name: str) -> str:
    return _MIRROR.get(name, name.replace("Left", "Right"))


def _joint_table() -> list[tuple[str, str | None, tuple, tuple | None]]:
    """All 31 joints in the cgspeed MB file order: left leg, right leg, spine/head, left arm, right arm."""
    rows = {r[0]: r for r in _LEFT_AND_CENTRE}
    left_leg = ["LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"]
    centre = ["LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head"]
    left_arm = ["LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftFingerBase", "LeftHandIndex1",
                "LThumb"]

    def mirrored(name: str) -> tuple:
        _, parent, off, end = rows[name]
        flip = lambda v: None if v is None else (-v[0], v[1], v[2])  # noqa: E731
        parent_r = parent if parent in ("Hips", "Spine1") else _right_name(parent)
        return (_right_name(name), parent_r, flip(off), flip(end))

    table = [rows["Hips"]] + [rows[n] for n in left_leg] + [mirrored(n) for n in left_leg]
    table += [rows[n] for n in centre] + [rows[n] for n in left_arm] + [mirrored(n) for n in left_arm]
    return table


def walker_skeleton() -> Skeleton:
    """The synthetic walker in BVH axes and cgspeed MB units (a ~30-unit = 1.70 m tall figure)."""
    table = _joint_table()
    names = [r[0] for r in table]
    parents = [-1 if r[1] is None else names.index(r[1]) for r in table]
    offsets = np.array([r[2] for r in table]) / UNIT_M
    end_sites = {i: np.asarray(r[3], float) / UNIT_M for i, r in enumerate(table) if r[3] is not None}
    channels = tuple(ROOT_CHANNELS if i == 0 else JOINT_CHANNELS for i in range(len(names)))
    return Skeleton(names=names, parents=parents, offsets=offsets, end_sites=end_sites, channels=channels)
