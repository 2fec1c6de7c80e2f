"""Retargeting through the canonical humanoid (the world-delta method).

Source -> canonical: for a source joint ``s`` mapped to canonical joint ``c``,
``Q_c = D_s * A_s`` where ``D_s`` is the source joint's world rotation relative to its rest world
rotation and ``A_s`` the shortest arc taking the canonical rest direction onto the source's rest
segment direction. Canonical -> target bone ``b``: ``M_b = Q_c * A_b * Rest_b`` with ``A_b`` taking
the target's rest segment direction onto the canonical one, so every mapped segment points exactly
where the source's does, and twist follows the source's world rotation. Joints a map lists in
``[rig] rest_frames`` take ``A = identity`` on that side: the canonical T-pose is then the rig's
rest pose (torso, head, legs and feet of standing rigs), and those segments differ from the
source's directions by their constant rest difference (``quality.segment_offsets_deg``). Unmapped target bones keep
their rest pose relative to their parent. Root translation is scaled by the leg-length ratio and
the feet are put on the floor.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.motion import Motion, resample
from fva_blender.core.skeleton import Skeleton, bone_matrix, forward_kinematics, skeleton_from_bones
from fva_blender.errors import RigError
from fva_blender.retarget.humanoid import (
    CANONICAL_INDEX, CANONICAL_JOINTS, CANONICAL_PARENT, CANONICAL_PARENT_INDEX, CANONICAL_REST_DIR,
    CanonicalMotion,
)
from fva_blender.retarget.bones import read_bones
from fva_blender.retarget import detect
from fva_blender.retarget.detect import detect_map
from fva_blender.retarget.maps import TIP_END, TIP_PARENT, TIP_REST, RigMap, load_map, read_rig_toml
from fva_blender.retarget.rest import file_to_world, leg_length, plausible_unit_scale

DEFAULT_LEG_LENGTH_M = 0.85   # used only when a source's units are unknown
CONTACT_JOINTS = ("left_foot", "left_toe", "right_foot", "right_toe")
_CHILDREN = {c: [k for k in CANONICAL_JOINTS if CANONICAL_PARENT[k] == c] for c in CANONICAL_JOINTS}


def _chain_descendants(c: str, found: dict[str, int]) -> list[str]:
    """Present canonical joints down ``c``'s main chain (first child first), nearest first."""
    out = []
    while _CHILDREN[c]:
        c = _CHILDREN[c][0]
        if c in found:
            out.append(c)
    return out


def segment_directions(skeleton: Skeleton, rig_map: RigMap, found: dict[str, int],
                       rest_pos: np.ndarray, rest_q: np.ndarray, where: str = "") -> dict[str, np.ndarray]:
    """Rest-pose world direction of every mapped canonical segment (unit vectors); ``where``:
    the file the skeleton came from, for the error."""
    dirs = {}
    for c, j in found.items():
        candidates = []
        tip = rig_map.tip_index(c, skeleton)
        if isinstance(tip, (int, np.integer)):
            candidates.append(rest_pos[tip] - rest_pos[j])
        elif tip == TIP_END and j in skeleton.end_sites:
            candidates.append(rot.rotate(rest_q[j], skeleton.end_sites[j]))
        elif tip == TIP_PARENT and skeleton.parents[j] >= 0:
            candidates.append(rest_pos[j] - rest_pos[skeleton.parents[j]])
        # Down the chain: a zero-length first link (CMU's Hips -> LowerBack) falls through to the next.
        candidates.extend(rest_pos[found[k]] - rest_pos[j] for k in _chain_descendants(c, found))
        if j in skeleton.end_sites:
            candidates.append(rot.rotate(rest_q[j], skeleton.end_sites[j]))
        if skeleton.parents[j] >= 0:
            candidates.append(rest_pos[j] - rest_pos[skeleton.parents[j]])
        scale = float(np.ptp(rest_pos, axis=0).max()) or 1.0
        for v in candidates:
            n = np.linalg.norm(v)
            if n > 1e-6 * scale:
                dirs[c] = v / n
                break
        else:
            raise RigError(f"cannot tell which way segment '{c}' ({skeleton.names[j]}) points at rest: every "
                           "candidate bone direction has zero length", path=where or None)
    return dirs


def to_canonical(motion: Motion, rig_map: RigMap | None = None) -> CanonicalMotion:
    """Express ``motion`` on the canonical humanoid (Z-up; hips in leg lengths)."""
    where = motion.meta.get("path", "")
    motion, rig_map = detect.source_map(motion, rig_map, where=where)   # (retarget's source_map is a RigMap)
    sk = motion.skeleton
    found = rig_map.resolve(sk, where=where)
    pos, quat = motion.fk()
    rest_pos, rest_q = sk.rest_world()
    dirs = segment_directions(sk, rig_map, found, rest_pos, rest_q, where)
    # Only the results are converted to world axes, not the whole motion.
    axes = file_to_world(rig_map, motion.meta)
    q_axes = rot.from_matrix(axes)
    names = [c for c in CANONICAL_JOINTS if c in found]
    js = np.array([found[c] for c in names])
    canon_dirs = np.stack([CANONICAL_REST_DIR[c] for c in names])
    align = rot.between(canon_dirs, np.stack([axes @ dirs[c] for c in names]))
    # A "rest" tip: the source's rest pose of that joint is taken as the canonical one.
    align[[rig_map.uses_rest_frame(c) for c in names]] = rot.IDENTITY
    # Q_c = Ax * (R_s * Rest_s^-1) * Ax^-1 * A_s (Ax: file axes -> world): one product per side,
    # with the constant factors folded together first.
    right = rot.mul(rot.mul(rot.conj(rest_q[js]), rot.conj(q_axes)[None]), align)
    world = np.empty((motion.n_frames, len(CANONICAL_JOINTS), 4))
    world[:, [CANONICAL_INDEX[c] for c in names]] = rot.mul(rot.mul(q_axes, quat[:, js]), right[None])
    for ci, c in enumerate(CANONICAL_JOINTS):
        if c not in found:
            world[:, ci] = world[:, CANONICAL_PARENT_INDEX[ci]]
    legs = leg_length(sk, found, rest_pos)
    if not legs > 1e-9 * (float(np.ptp(rest_pos, axis=0).max()) or 1.0):
        raise RigError(f"the legs of this skeleton have no length at rest ({legs:g} units)", path=where or None)
    scale = plausible_unit_scale(legs, rig_map.unit_scale_m)
    leg_m = legs * scale if scale else DEFAULT_LEG_LENGTH_M
    present = np.array([c in found for c in CANONICAL_JOINTS])
    meta = dict(motion.meta, source_map=rig_map.name)
    hips = pos[:, found["hips"]] @ axes.T / legs
    return CanonicalMotion(rot.make_continuous(world), hips, motion.fps, leg_m, present, meta)


def _target_setup(target: Skeleton, rig_map: RigMap) -> tuple:
    """The constant factors of a target rig, computed once per (skeleton, map) and kept on the skeleton.

    Returns ``(found, rest_pos, rest_q, mapped (J,) bool, canon_of (J,), right (J, 4), legs)`` with
    ``right`` the per-bone factor of ``M_b``: ``A_b * Rest_b`` (mapped) or ``Rest_p^-1 * Rest_b``.
    A live runtime retargets one frame at a time; re-measuring the rig every frame cost more than
    the frame itself.
    """
    cache = target.__dict__.get("_solve_cache")
    if cache is None:
        cache = {}
        object.__setattr__(target, "_solve_cache", cache)
    hit = cache.get(id(rig_map))
    if hit is not None and hit[0] is rig_map:       # the entry holds the map, so its id is not reused
        return hit[1]
    found = rig_map.resolve(target)
    if target.parents[found["hips"]] != -1:
        raise RigError(f"the hips bone ({target.names[found['hips']]}) must be the root of the target skeleton")
    rest_pos, rest_q = target.rest_world()
    dirs = segment_directions(target, rig_map, found, rest_pos, rest_q, rig_map.path)
    by_joint = {j: c for c, j in found.items()}
    mapped = np.array([j in by_joint for j in range(target.n_joints)])
    canon_of = np.array([CANONICAL_INDEX[by_joint[j]] if mapped[j] else 0 for j in range(target.n_joints)])
    # Mapped: M_b = Q_c * (A_b * Rest_b); unmapped: M_b = M_p * (Rest_p^-1 * Rest_b).
    right = np.empty((target.n_joints, 4))
    for j in range(target.n_joints):
        if mapped[j]:
            c = by_joint[j]
            align = rot.IDENTITY if rig_map.uses_rest_frame(c) else rot.between(dirs[c], CANONICAL_REST_DIR[c])
            right[j] = rot.mul(align, rest_q[j])
        elif target.parents[j] >= 0:
            right[j] = rot.mul(rot.conj(rest_q[target.parents[j]]), rest_q[j])
        else:
            right[j] = rest_q[j]
    setup = (found, rest_pos, rest_q, mapped, canon_of, right, leg_length(target, found, rest_pos))
    cache[id(rig_map)] = (rig_map, setup)
    return setup


def _target_world_rotations(canon: CanonicalMotion, target: Skeleton, mapped: np.ndarray, canon_of: np.ndarray,
                            right: np.ndarray) -> np.ndarray:
    """(F, J, 4) world rotations ``M_b`` of every target bone, a tree level at a time."""
    world = np.empty((canon.n_frames, target.n_joints, 4))
    world[:, 0] = rot.mul(canon.world_rotations[:, canon_of[0]], right[0]) if mapped[0] else right[0]
    for js in target.levels:
        m, u = js[mapped[js]], js[~mapped[js]]
        if len(m):
            world[:, m] = rot.mul(canon.world_rotations[:, canon_of[m]], right[m][None])
        if len(u):
            world[:, u] = rot.mul(world[:, target.parents[u]], right[u][None])
    return world


def _basis_from_world(target: Skeleton, world: np.ndarray) -> np.ndarray:
    """Local pose (basis) rotations from world rotations: ``Rest_local^-1 * M_p^-1 * M_b``."""
    basis = np.empty_like(world)
    basis[:, 0] = rot.mul(rot.conj(target.rest_rotations[0]), world[:, 0])
    par = target.parents[1:]
    basis[:, 1:] = rot.mul(rot.conj(target.rest_rotations[1:])[None],
                           rot.mul(rot.conj(world[:, par]), world[:, 1:]))
    return rot.make_continuous(basis)     # products of unit quaternions stay unit to ~1e-15


def _positions_from_world(target: Skeleton, world: np.ndarray, root: np.ndarray) -> np.ndarray:
    """FK joint positions when the world rotations are already known (saves a full FK pass)."""
    pos = np.empty(world.shape[:2] + (3,))
    pos[:, 0] = root
    for js in target.levels:
        ps = target.parents[js]
        pos[:, js] = pos[:, ps] + rot.rotate(world[:, ps], target.offsets[js][None])
    return pos


def foot_clearance(motion: Motion, found: dict[str, int], positions: np.ndarray | None = None) -> np.ndarray:
    """(F,) height of the lowest foot contact above its rest height (metres, Z-up target).

    Contacts are the mapped foot and toe joints; each is measured against its own height in the
    rest pose (the rest pose stands on z = 0), so a flat foot on the floor reads 0.
    ``positions`` : the motion's FK joint positions, when already known.
    """
    pos = motion.fk()[0] if positions is None else positions
    rest_pos, _ = motion.skeleton.rest_world()
    joints = [found[c] for c in CONTACT_JOINTS if c in found]
    floor_z = min(0.0, float(rest_pos[:, 2].min()))
    heights = pos[:, joints, 2] - (rest_pos[joints, 2] - floor_z)[None]
    return heights.min(axis=1)


def from_canonical(canon: CanonicalMotion, target: Skeleton, target_map: RigMap, *,
                   in_place: bool = False, floor: bool = True, feet: str = "off", sole=None) -> Motion:
    """Bone rotations of ``target`` (world metres, Z-up, facing -Y) that reproduce ``canon``.

    Returns a Motion whose rotations are Blender basis quaternions and whose root_positions are the
    root head in world metres. The clip starts with the hips above the rest hips' ground point;
    ``in_place`` removes all horizontal travel; ``floor`` puts the lowest foot contact of the clip
    on z = 0. ``feet`` (``off|floor|lock``) runs the footskate cleanup (``footskate.clean_feet``)
    with the character's ``sole`` (a ``soles.SoleModel``; default: measured from the joints).
    """
    found, rest_pos, rest_q, mapped, canon_of, right, legs = _target_setup(target, target_map)
    world = _target_world_rotations(canon, target, mapped, canon_of, right)
    hips = canon.hips_positions * legs
    hips = hips.copy()
    hips[:, :2] -= hips[:1, :2]
    if in_place:
        hips[:, :2] = 0.0
    hips[:, :2] += rest_pos[found["hips"], :2]
    meta = dict(canon.meta, target_map=target_map.name, in_place=in_place, up_axis="z")
    positions = _positions_from_world(target, world, hips) if floor or feet != "off" else None
    if floor:    # (foot_clearance reads only the skeleton of the motion when given the positions)
        lift = np.array([0.0, 0.0, -float(foot_clearance(Motion(target, world, hips, canon.fps), found,
                                                         positions).min())])
        hips, positions = hips + lift, positions + lift
    if feet != "off":
        # Imported here, not above: footskate brings scipy.ndimage (0.2 s), needed only when feet are cleaned.
        from fva_blender.retarget.footskate import clean_world
        from fva_blender.retarget.soles import sole_from_joints

        # Walking on the spot slides the feet backwards by design: they go to the floor, unpinned.
        mode = "floor" if in_place and feet == "lock" else feet
        world, hips, meta["feet"] = clean_world(target, world, positions, hips, canon.fps, found,
                                                sole or sole_from_joints(target, found), mode, in_place=True)
    return Motion(target, _basis_from_world(target, world), hips, canon.fps, meta=meta)


def retarget(source: Motion, target: Skeleton, *, source_map: RigMap | None = None,
             target_map: RigMap | None = None, fps: float | None = None, in_place: bool = False,
             floor: bool = True, feet: str = "off", sole=None) -> Motion:
    """Source motion (any mapped convention) -> bone rotations of ``target``; see ``from_canonical``."""
    if fps is not None and abs(fps - source.fps) > 1e-9:
        source = resample(source, fps)
    canon = to_canonical(source, source_map)
    target_map = target_map or detect_map(target)
    return from_canonical(canon, target, target_map, in_place=in_place, floor=floor, feet=feet, sole=sole)


def retarget_with_reference(source: Motion, target: Skeleton, *, target_map: RigMap | None = None,
                            fps: float | None = None, in_place: bool = False, feet: str = "off",
                            sole=None) -> tuple[Motion, Motion | None]:
    """``retarget(..., feet=feet)`` and, when the feet are cleaned, the same clip with ``feet="off"``
    (None otherwise): the yardstick of the posture checks (``footskate.levelled_reference``). Both
    come from one canonical motion, so the source is resampled and read once."""
    if fps is not None and abs(fps - source.fps) > 1e-9:
        source = resample(source, fps)
    canon = to_canonical(source)
    target_map = target_map or detect_map(target)
    motion = from_canonical(canon, target, target_map, in_place=in_place, feet=feet, sole=sole)
    off = None if feet == "off" else from_canonical(canon, target, target_map, in_place=in_place)
    return motion, off


def load_rig_skeleton(name_or_path: str | Path) -> tuple[Skeleton, RigMap]:
    """The rest skeleton in a rig TOML's ``[[bones]]`` (metres, Z-up) and its name map."""
    data, path = read_rig_toml(name_or_path)
    if not data.get("bones"):
        raise RigError("no [[bones]] in this rig definition (it is a name map only)", path=path)
    bones = read_bones(data, path)
    index = {b.name: j for j, b in enumerate(bones)}
    parents = [index[b.parent] if b.parent else -1 for b in bones]
    mats = [bone_matrix(b.head, b.tail, b.z_axis) for b in bones]
    leaves = set(range(len(bones))) - set(parents)
    # A leaf's tail is the segment's end.
    ends = {j: np.array([0.0, np.linalg.norm(bones[j].tail - bones[j].head), 0.0]) for j in leaves}
    skeleton = skeleton_from_bones([b.name for b in bones], parents, [b.head for b in bones], mats, ends)
    return skeleton, load_map(path)
