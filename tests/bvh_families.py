"""Test BVHs in naming conventions the project has no map for, derived from a CMU fixture.

Each family renames the CMU MotionBuilder-friendly joints, and some re-root (an extra root joint
with six channels), put six channels on every joint, mix rotation orders per joint, rescale (m,
mm, inch, cm), turn Z-up, add twist/roll/RIGMESH/face/finger helper joints (leaves and in-chain
twist joints that really twist), or give the root a non-zero offset. Every edit keeps the world
pose of the original joints exactly, so the written file's own FK is the ground truth.

Their zero pose is still CMU's T-pose. The real Bandai-Namco and Reallusion CC3 files, whose zero
pose is not a standing figure, are tested as they are in tests/test_posed_rest.py (with a CMU walk
re-expressed on random zero poses as the synthetic ground truth).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.motion import BVH_TO_WORLD, Motion, change_basis
from fva_blender.core.skeleton import Skeleton
from fva_blender.io.bvh import read_bvh, write_bvh
from fva_blender.retarget.maps import load_map

CGSPEED_M = 0.0254 / 0.45
ORDERS = ("ZYX", "XYZ", "ZXY", "YXZ", "YZX", "XZY")
# Y-up facing +Z -> Z-up facing +Y (left -X): a proper rotation, not the project's own convention.
Z_UP_FACING_PLUS_Y = np.array([[-1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])


@dataclass
class _Joint:
    parent: str | None
    offset: np.ndarray
    rot: np.ndarray                       # (F, 4) local
    end: np.ndarray | None = None
    trans: np.ndarray | None = None       # (F, 3) animated local translation (position channels)
    order: str = "ZYX"


@dataclass
class Builder:
    joints: dict[str, _Joint]
    root: np.ndarray
    fps: float
    renames: dict[str, str] = field(default_factory=dict)

    @classmethod
    def from_motion(cls, m: Motion) -> "Builder":
        sk = m.skeleton
        joints = {}
        for j, n in enumerate(sk.names):
            p = sk.parents[j]
            joints[n] = _Joint(None if p < 0 else sk.names[p], sk.offsets[j].copy(), m.rotations[:, j].copy(),
                               sk.end_sites.get(j))
        return cls(joints, m.root_positions.copy(), m.fps)

    @property
    def n_frames(self) -> int:
        return len(self.root)

    def root_name(self) -> str:
        return next(n for n, j in self.joints.items() if j.parent is None)

    def rename(self, mapping: dict[str, str]) -> None:
        self.joints = {mapping.get(n, n): j for n, j in self.joints.items()}
        for j in self.joints.values():
            if j.parent is not None:
                j.parent = mapping.get(j.parent, j.parent)
        self.renames.update(mapping)

    def add_leaf(self, parent: str, name: str, offset=(0, 0, 0), end=None, twist_deg: float = 0.0) -> None:
        f = np.linspace(0, 1, self.n_frames)
        axis = np.array([0.0, 1.0, 0.0])
        q = rot.from_axis_angle(axis, np.radians(twist_deg) * np.sin(2 * np.pi * f))
        self.joints[name] = _Joint(parent, np.asarray(offset, float), q,
                                   None if end is None else np.asarray(end, float))

    def insert_twist(self, child: str, name: str, fraction: float, twist_deg: float) -> None:
        """A joint part way along ``child``'s segment that twists about it; the child compensates."""
        c = self.joints[child]
        axis = c.offset / np.linalg.norm(c.offset)
        angle = np.radians(twist_deg) * np.sin(np.linspace(0, 3, self.n_frames))
        q = rot.from_axis_angle(axis, angle)
        self.joints[name] = _Joint(c.parent, c.offset * fraction, q)
        c.parent, c.offset = name, c.offset * (1 - fraction)
        c.rot = rot.mul(rot.conj(q), c.rot)
        self._reorder()

    def insert_parent(self, children: list[str], name: str) -> None:
        """A zero-offset, unrotated joint between ``children`` and their common parent."""
        parent = self.joints[children[0]].parent
        self.joints[name] = _Joint(parent, np.zeros(3), rot.identity((self.n_frames,)))
        for c in children:
            self.joints[c].parent = name
        self._reorder()

    def reroot(self, name: str, up: int = 1) -> None:
        """A new root joint on the floor under the old root, which gets position channels."""
        old = self.root_name()
        floor = self.root.copy()
        floor[:, up] = 0.0
        self.joints[old].parent = name
        self.joints[old].trans = self.root - floor
        self.joints = {name: _Joint(None, floor[0].copy(), rot.identity((self.n_frames,))), **self.joints}
        self.root = floor

    def six_channels(self) -> None:
        for n, j in self.joints.items():
            if j.parent is not None and j.trans is None:
                j.trans = np.tile(j.offset, (self.n_frames, 1))

    def mix_orders(self, orders=ORDERS) -> None:
        for k, j in enumerate(self.joints.values()):
            j.order = orders[k % len(orders)]

    def scale(self, s: float) -> None:
        self.root = self.root * s
        for j in self.joints.values():
            j.offset = j.offset * s
            j.end = None if j.end is None else j.end * s
            j.trans = None if j.trans is None else j.trans * s

    def _reorder(self) -> None:
        """Parents before children, children in their existing order (depth first)."""
        kids: dict[str | None, list[str]] = {}
        for n, j in self.joints.items():
            kids.setdefault(j.parent, []).append(n)
        order, stack = [], list(reversed(kids[None]))
        while stack:
            n = stack.pop()
            order.append(n)
            stack.extend(reversed(kids.get(n, [])))
        self.joints = {n: self.joints[n] for n in order}

    def motion(self, root_offset=None) -> Motion:
        self._reorder()
        names = list(self.joints)
        idx = {n: i for i, n in enumerate(names)}
        js = list(self.joints.values())
        offsets = np.stack([j.offset for j in js])
        if root_offset is not None:
            offsets[0] = root_offset
        tr = np.full((self.n_frames, len(js), 3), np.nan)
        chans = []
        for i, j in enumerate(js):
            rc = tuple(f"{a}rotation" for a in j.order)
            has_pos = i == 0 or j.trans is not None
            if j.trans is not None:
                tr[:, i] = j.trans
            chans.append((("Xposition", "Yposition", "Zposition") if has_pos else ()) + rc)
        sk = Skeleton(names=names, parents=[-1 if j.parent is None else idx[j.parent] for j in js], offsets=offsets,
                      end_sites={i: j.end for i, j in enumerate(js) if j.end is not None}, channels=tuple(chans))
        has_tr = not np.all(np.isnan(tr))
        return Motion(sk, np.stack([j.rot for j in js], axis=1), self.root, self.fps, tr if has_tr else None)


def _cmu_names(side: str) -> dict[str, str]:
    """CMU MB joint -> its role word, per side ('Left'/'L')."""
    s, c = ("Left", "L") if side == "L" else ("Right", "R")
    return {f"{c}HipJoint": "hipjoint", f"{s}UpLeg": "upleg", f"{s}Leg": "leg", f"{s}Foot": "foot",
            f"{s}ToeBase": "toe", f"{s}Shoulder": "shoulder", f"{s}Arm": "arm", f"{s}ForeArm": "forearm",
            f"{s}Hand": "hand", f"{s}FingerBase": "fingerbase", f"{s}HandIndex1": "index", f"{c}Thumb": "thumb"}


CENTRE = ("Hips", "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head")


def _sided(pattern: dict[str, str], centre: dict[str, str]) -> dict[str, str]:
    """CMU name -> family name from a per-role pattern with {S} (Left/Right) and {s} (L/R)."""
    out = dict(centre)
    for side, word in (("L", "Left"), ("R", "Right")):
        for cmu, role in _cmu_names(side).items():
            out[cmu] = pattern[role].format(S=word, s=side)
    return out


BANDAI = _sided({"hipjoint": "Pelvis_{s}", "upleg": "UpperLeg_{s}", "leg": "LowerLeg_{s}", "foot": "Foot_{s}",
                 "toe": "Toes_{s}", "shoulder": "Shoulder_{s}", "arm": "UpperArm_{s}", "forearm": "LowerArm_{s}",
                 "hand": "Hand_{s}", "fingerbase": "Finger_{s}", "index": "Index2_{s}", "thumb": "Thumb_{s}"},
                {"Hips": "Hips", "LowerBack": "Spine", "Spine": "Chest", "Spine1": "UpperChest", "Neck": "Neck",
                 "Neck1": "Neck2", "Head": "Head"})
MAX = _sided({"hipjoint": "{s}HipJoint", "upleg": "{S}Hip", "leg": "{S}Knee", "foot": "{S}Ankle", "toe": "{S}Toe",
              "shoulder": "{S}Collar", "arm": "{S}Shoulder", "forearm": "{S}Elbow", "hand": "{S}Wrist",
              "fingerbase": "{S}Fingers", "index": "{S}Index1", "thumb": "{s}Thumb"},
             {"Hips": "Hips", "LowerBack": "lowerback", "Spine": "Chest", "Spine1": "Chest2", "Neck": "LowerNeck",
              "Neck1": "Neck", "Head": "Head"})
CC = _sided({"hipjoint": "CC_Base_{s}_HipJoint", "upleg": "CC_Base_{s}_Thigh", "leg": "CC_Base_{s}_Calf",
             "foot": "CC_Base_{s}_Foot", "toe": "CC_Base_{s}_ToeBase", "shoulder": "CC_Base_{s}_Clavicle",
             "arm": "CC_Base_{s}_Upperarm", "forearm": "CC_Base_{s}_Forearm", "hand": "CC_Base_{s}_Hand",
             "fingerbase": "CC_Base_{s}_Mid1", "index": "CC_Base_{s}_Mid2", "thumb": "CC_Base_{s}_Thumb1"},
            {"Hips": "CC_Base_Hip", "LowerBack": "CC_Base_Waist", "Spine": "CC_Base_Spine01",
             "Spine1": "CC_Base_Spine02", "Neck": "CC_Base_NeckTwist01", "Neck1": "CC_Base_NeckTwist02",
             "Head": "CC_Base_Head"})
HIK = _sided({k: "Character1_{S}" + v for k, v in
              {"hipjoint": "Hip", "upleg": "UpLeg", "leg": "Leg", "foot": "Foot", "toe": "ToeBase",
               "shoulder": "Shoulder", "arm": "Arm", "forearm": "ForeArm", "hand": "Hand",
               "fingerbase": "HandMiddle1", "index": "HandMiddle2", "thumb": "HandThumb1"}.items()},
             {n: "Character1_" + n for n in CENTRE})


def _truth(rename: dict[str, str]) -> dict[str, str]:
    """Canonical role -> family joint name (the cmu_mb map's roles, renamed)."""
    return {c: rename[n] for c, n in load_map("cmu_mb").joints.items()}


def _bandai(b: Builder) -> None:
    b.rename(BANDAI)
    for s in "LR":
        b.insert_twist(f"LowerArm_{s}", f"UpperArmTwist_{s}", 0.5, 25.0)
        b.insert_twist(f"LowerLeg_{s}", f"UpperLegTwist_{s}", 0.4, 15.0)
    b.reroot("joint_Root")
    b.six_channels()
    b.mix_orders()
    b.scale(CGSPEED_M)                            # metres


def _max(b: Builder) -> None:
    b.rename(MAX)
    b.mix_orders(("ZXY", "XYZ", "YZX"))
    b.scale(CGSPEED_M / 0.0254)                   # inches


def _cc(b: Builder) -> None:
    b.rename(CC)
    b.insert_parent(["CC_Base_L_HipJoint", "CC_Base_R_HipJoint"], "CC_Base_Pelvis")
    for s in "LR":
        for seg, child in (("Upperarm", "Forearm"), ("Forearm", "Hand"), ("Thigh", "Calf"), ("Calf", "Foot")):
            off = b.joints[f"CC_Base_{s}_{child}"].offset
            b.add_leaf(f"CC_Base_{s}_{seg}", f"CC_Base_{s}_{seg}Twist01", (0, 0, 0), twist_deg=30)
            b.add_leaf(f"CC_Base_{s}_{seg}", f"CC_Base_{s}_{seg}Twist02", off * 0.5, twist_deg=40)
        b.add_leaf(f"CC_Base_{s}_Upperarm", f"CC_Base_{s}_ElbowShareBone", b.joints[f"CC_Base_{s}_Forearm"].offset)
        b.add_leaf(f"CC_Base_{s}_Thigh", f"CC_Base_{s}_KneeShareBone", b.joints[f"CC_Base_{s}_Calf"].offset)
        b.add_leaf("CC_Base_Spine02", f"CC_Base_{s}_RibsTwist", (0, -0.5, 0.8))
        b.add_leaf(f"CC_Base_{s}_RibsTwist", f"CC_Base_{s}_Breast", (0, -0.3, 0.9), end=(0, 0, 0.5))
        hand = b.joints[f"CC_Base_{s}_Hand"]
        x = np.sign(b.joints[f"CC_Base_{s}_Forearm"].offset[0])
        for k, finger in enumerate(("Index", "Ring", "Pinky")):
            b.add_leaf(f"CC_Base_{s}_Hand", f"CC_Base_{s}_{finger}1", (x * 0.6, 0, 0.25 - 0.2 * k))
            b.add_leaf(f"CC_Base_{s}_{finger}1", f"CC_Base_{s}_{finger}2", (x * 0.4, 0, 0))
            b.add_leaf(f"CC_Base_{s}_{finger}2", f"CC_Base_{s}_{finger}3", (x * 0.3, 0, 0), end=(x * 0.25, 0, 0))
        b.add_leaf(f"CC_Base_{s}_Thumb1", f"CC_Base_{s}_Thumb2", (x * 0.3, 0, 0.3), end=(x * 0.2, 0, 0.2))
        assert hand is b.joints[f"CC_Base_{s}_Hand"]
        for k, toe in enumerate(("BigToe1", "IndexToe1", "MidToe1", "RingToe1", "PinkyToe1")):
            b.add_leaf(f"CC_Base_{s}_ToeBase", f"CC_Base_{s}_{toe}", (x * 0.15 * (k - 2), 0, 0.4), end=(0, 0, 0.3))
        b.add_leaf("CC_Base_Head", f"CC_Base_{s}_Eye", (x * 0.55, 0.9, 1.3), end=(0, 0, 0.3))
        b.add_leaf("CC_Base_Head", f"CC_Base_{s}_UpperEyelid", (x * 0.55, 1.0, 1.4), end=(0, 0, 0.2))
        b.add_leaf("CC_Base_Head", f"CC_Base_{s}_Cheek", (x * 0.6, 0.5, 1.3), end=(0, 0, 0.2))
    b.add_leaf("CC_Base_Head", "CC_Base_FacialBone", (0, 0.3, 0.6))
    b.add_leaf("CC_Base_FacialBone", "CC_Base_JawRoot", (0, -0.2, 0.5))
    b.add_leaf("CC_Base_JawRoot", "CC_Base_Tongue01", (0, 0.1, 0.5))
    b.add_leaf("CC_Base_Tongue01", "CC_Base_Tongue02", (0, 0, 0.3))
    b.add_leaf("CC_Base_Tongue02", "CC_Base_Tongue03", (0, 0, 0.3), end=(0, 0, 0.2))
    b.add_leaf("CC_Base_JawRoot", "CC_Base_Teeth02", (0, 0, 0.7), end=(0, 0, 0.1))
    b.add_leaf("CC_Base_FacialBone", "CC_Base_Teeth01", (0, 0, 0.9), end=(0, 0, 0.1))
    b.add_leaf("CC_Base_FacialBone", "CC_Base_UpperJaw", (0, 0.1, 0.8), end=(0, 0, 0.2))
    b.reroot("RL_BoneRoot")
    b.mix_orders(("ZXY", "ZXY", "YXZ"))
    b.scale(CGSPEED_M / 0.01)                     # centimetres


def _hik(b: Builder) -> None:
    b.rename(HIK)
    for s in ("Left", "Right"):
        for seg, child in (("Arm", "ForeArm"), ("ForeArm", "Hand"), ("UpLeg", "Leg"), ("Leg", "Foot")):
            off = b.joints[f"Character1_{s}{child}"].offset
            b.add_leaf(f"Character1_{s}{seg}", f"Character1_{s}{seg}Roll", off * 0.5, twist_deg=20)
            b.add_leaf(f"Character1_{s}{seg}", f"Character1_{s}{seg}_RIGMESH")
    for n in ("Hips", "LowerBack", "Spine", "Spine1", "Neck", "Head"):
        b.add_leaf(f"Character1_{n}", f"Character1_{n}_RIGMESH")
    b.mix_orders(("XZY", "ZYX", "YXZ", "ZXY"))
    b.scale(CGSPEED_M / 0.001)                    # millimetres


FAMILIES = {
    # name: (builder edit, rename table, file axes from the original's Y-up, metres per unit)
    "bandai": (_bandai, BANDAI, np.eye(3), 1.0),
    "max": (_max, MAX, Z_UP_FACING_PLUS_Y, 0.0254),
    "cc": (_cc, CC, np.eye(3), 0.01),
    "hik": (_hik, HIK, np.eye(3), 0.001),
}


@dataclass(frozen=True)
class Family:
    path: Path
    truth: dict[str, str]      # canonical role -> joint name
    file_to_world: np.ndarray  # 3x3: this file's axes -> world (Z-up, facing -Y)
    unit_m: float


def write_family(name: str, cmu_mb_bvh: Path, folder: Path, frames: int = 30, unit_m: float | None = None) -> Family:
    """Write family ``name`` (cut to ``frames``, optionally in another unit) derived from a CMU MB
    file; returns where and the truth."""
    edit, rename, axes, unit = FAMILIES[name]
    b = Builder.from_motion(read_bvh(cmu_mb_bvh).slice(0, frames))
    edit(b)
    if unit_m is not None:
        b.scale(unit / unit_m)
        unit = unit_m
    m = b.motion(np.array([12.0, 950.0, -30.0]) if name == "hik" else None)   # a non-zero root OFFSET (mm)
    if not np.allclose(axes, np.eye(3)):
        m = change_basis(m, axes)
    path = write_bvh(m, folder / f"{name}{'' if unit_m is None else f'_{unit_m:g}'}.bvh")
    return Family(path, _truth(rename), BVH_TO_WORLD @ axes.T, unit)
