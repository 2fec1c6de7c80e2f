"""The ``qa`` block of every render sidecar and export: checks measured on the rig in Blender.

``qa_block(character, motion)`` evaluates the animated armature (and, for the mesh check, the
skinned meshes) at the scene's frames and returns a plain dict plus the warnings of failed checks
(the job prints them at its end). The numpy math is ``fva_blender.retarget.quality``.

- ``left_stays_left``, ``widths``: over every frame of the clip (armature only, cheap);
- ``mesh_follows_bones``: skin vertices weighted mostly (>= 75 %) to a hand, forearm, head or foot
  keep their rest place in that bone's frame within 3 cm, at a dozen frames spread over the clip;
- ``standing_head``: head pitch/roll in the first frame of a standing idle, posed on the rig;
- ``rest_pose``: the canonical T-pose retargeted onto the rig, largest miss of a bone's rest frame;
- ``posture`` (when the job passes the ``--feet off`` motion it cleaned): the top of the rendered
  body against the same body posed by the uncleaned motion on the levelled floor, at a couple of
  dozen frames: foot locking must not lower it by more than 5 cm (``POSTURE_LIMIT_M``).

``gaze_on_rig`` measures eye contact on the rendered character (the head as Blender evaluates it,
from the eyes' midpoint where the rig has eye bones).
"""
from __future__ import annotations

from fva_blender.blender import session  # first: the one module that imports bpy itself

import contextlib

import bpy
import numpy as np

from fva_blender.blender.animation import root_locations, sample_world_pose
from fva_blender.blender.character import evaluated_coords, evaluated_vertices
from fva_blender.core import rotations as rot
from fva_blender.retarget import quality as qm
from fva_blender.retarget.maps import normalize_name

MOSTLY = 0.75           # a vertex belongs to a bone when that bone carries >= 75 % of its weight
MESH_SAMPLES = 12       # frames sampled for the mesh check
MAX_VERTS_PER_BONE = 400
POSTURE_SAMPLES = 24    # frames sampled for the posture check
POSTURE_LIMIT_M = 0.05  # the top of the body may sit this much lower than without foot locking


def _frames(n: int, k: int | None = None) -> np.ndarray:
    """Blender frames 1..n, or ``k`` of them spread evenly."""
    if k is None or n <= k:
        return np.arange(1, n + 1)
    return np.unique(np.round(np.linspace(1, n, k)).astype(int))


@contextlib.contextmanager
def _muted(rig):
    """Animation off and the pose saved; everything restored afterwards."""
    ad = rig.animation_data
    saved = [(pb.rotation_quaternion.copy(), pb.location.copy()) for pb in rig.pose.bones]
    action = slot = None
    mutes = []
    if ad is not None:
        action, slot = ad.action, ad.action_slot
        mutes = [(t, t.mute) for t in ad.nla_tracks]
        ad.action = None
        for t, _ in mutes:
            t.mute = True
    try:
        yield
    finally:
        if ad is not None:
            ad.action = action
            if action is not None:
                ad.action_slot = slot
            for t, m in mutes:
                t.mute = m
        for pb, (q, loc) in zip(rig.pose.bones, saved):
            pb.rotation_quaternion, pb.location = q, loc
        bpy.context.scene.frame_set(bpy.context.scene.frame_current)


def _pose(character, motion, k: int) -> None:
    """Pose the (muted) rig by frame ``k`` of ``motion`` (on the character's skeleton) and update."""
    sk, rig = character.skeleton, character.rig
    for j, name in enumerate(sk.names):
        rig.pose.bones[name].rotation_quaternion = motion.rotations[k, j].tolist()
    rig.pose.bones[sk.names[0]].location = root_locations(rig, sk.names[0], motion.root_positions[k:k + 1])[0].tolist()
    bpy.context.view_layer.update()


def standing_head(character, fps: float = 30.0) -> dict:
    """Head pitch/roll (degrees) of the rig in the first frame of the standing idle."""
    from fva_blender.behavior.idle import idle
    from fva_blender.retarget.solve import from_canonical

    sk, rig = character.skeleton, character.rig
    motion = from_canonical(idle(1.0, fps), sk, character.rig_map, in_place=True)
    head = character.rig_map.resolve(sk)["head"]
    with _muted(rig):
        _pose(character, motion, 0)
        _, quats = sample_world_pose(character, [bpy.context.scene.frame_current], [sk.names[head]])
    pitch, roll = qm.head_pitch_roll_deg(quats[:, 0], sk.rest_world()[1][head])
    ok = abs(pitch[0]) <= qm.HEAD_LEVEL_LIMIT_DEG and abs(roll[0]) <= qm.HEAD_LEVEL_LIMIT_DEG
    return {"pitch_deg": round(float(pitch[0]), 3), "roll_deg": round(float(roll[0]), 3), "ok": bool(ok)}


def _motion_checks(character, n_frames: int, poses=None) -> dict:
    sk = character.skeleton
    found = character.rig_map.resolve(sk)
    heads, quats = sample_world_pose(character, _frames(n_frames)) if poses is None else poses
    return {"left_stays_left": qm.left_stays_left(heads, quats[:, found["hips"]], sk, found),
            "widths": qm.width_ratios(heads, sk, found)}


_MEMO: dict = {}       # what depends on the character alone, for the one kept by blender/reuse.py


def _memo(character, key, compute):
    """``compute()``, remembered for ``character`` (the same Python object: a figure reused across
    jobs keeps its rest pose, meshes and weights); a different character clears the memory."""
    if _MEMO.get("character") is not character:
        _MEMO.clear()
        _MEMO["character"] = character
    if key not in _MEMO:
        _MEMO[key] = compute()
    return _MEMO[key]


def _rigid_vertices_of(character, ob, bone_names: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """``_rigid_vertices``, remembered for ``character``."""
    return _memo(character, ("rigid", ob.name, tuple(sorted(bone_names.items()))),
                 lambda: _rigid_vertices(ob, bone_names))


def _rigid_vertices(ob, bone_names: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """Indices of ``ob``'s vertices weighted mostly to one of ``bone_names`` and that bone's slot."""
    groups = {vg.index: bone_names[vg.name] for vg in ob.vertex_groups if vg.name in bone_names}
    idx, owner, count = [], [], {}
    for v in ob.data.vertices:
        total = sum(g.weight for g in v.groups)
        best = max(v.groups, key=lambda g: g.weight, default=None)
        if best is None or best.group not in groups or best.weight < MOSTLY * total:
            continue
        slot = groups[best.group]
        if count.get(slot, 0) < MAX_VERTS_PER_BONE:
            count[slot] = count.get(slot, 0) + 1
            idx.append(v.index)
            owner.append(slot)
    return np.array(idx, int), np.array(owner, int)


def _matrices(heads: np.ndarray, quats: np.ndarray) -> np.ndarray:
    m = np.zeros(heads.shape[:-1] + (4, 4))
    m[..., :3, :3] = rot.to_matrix(quats)
    m[..., :3, 3] = heads
    m[..., 3, 3] = 1.0
    return m


def mesh_follows_bones(character, n_frames: int, poses=None) -> dict:
    """Largest drift (metres) of rigid skin vertices from their rest place in their bone's frame.

    poses : the armature's heads and orientations at frames 1..n_frames, when already evaluated."""
    sk = character.skeleton
    found = character.rig_map.resolve(sk)
    parts = [c for c in qm.RIGID_PARTS if c in found]
    names = [sk.names[found[c]] for c in parts]
    slots = {n: k for k, n in enumerate(names)}
    rest_pos, rest_q = sk.rest_world()
    rest_m = _matrices(rest_pos[[found[c] for c in parts]], rest_q[[found[c] for c in parts]])
    frames = _frames(n_frames, MESH_SAMPLES)
    if poses is None:
        heads, quats = sample_world_pose(character, frames, names)
    else:
        cols = [found[c] for c in parts]
        heads, quats = poses[0][frames - 1][:, cols], poses[1][frames - 1][:, cols]
    scene, depsgraph = bpy.context.scene, bpy.context.evaluated_depsgraph_get()
    worst, keep = {}, scene.frame_current
    try:
        for ob in character.meshes:
            idx, owner = _rigid_vertices_of(character, ob, slots)
            if not len(idx):
                continue
            mw = np.array(ob.matrix_world)
            co = np.empty(len(ob.data.vertices) * 3, np.float32)
            ob.data.vertices.foreach_get("co", co)
            samples = [co.reshape(-1, 3)[idx].astype(float) @ mw[:3, :3].T + mw[:3, 3]]
            for f in frames:
                scene.frame_set(int(f))
                samples.append(evaluated_vertices(ob, depsgraph)[idx])
            mats = np.concatenate([rest_m[None], _matrices(heads, quats)])
            drift = qm.mesh_drift_m(np.stack(samples), mats, owner)
            for k, name in enumerate(parts):
                if np.any(owner == k):
                    worst[name] = max(worst.get(name, 0.0), float(drift[owner == k].max()))
    finally:
        scene.frame_set(keep)
    top = max(worst.values(), default=0.0)
    return {"max_drift_m": round(top, 4), "per_part_m": {k: round(v, 4) for k, v in worst.items()},
            "limit_m": qm.MESH_DRIFT_LIMIT_M, "frames_sampled": int(len(frames)),
            "ok": bool(top <= qm.MESH_DRIFT_LIMIT_M)}


def body_extent(character) -> tuple[float, float]:
    """Lowest and highest point (world metres) of the character's meshes as Blender evaluates them now."""
    dg = bpy.context.evaluated_depsgraph_get()
    lo, hi = np.inf, -np.inf
    for ob in character.meshes:
        co, mw = evaluated_coords(ob, dg)
        row = mw[2]
        z = co @ row[:3] + row[3]          # world heights only: one row of the transform
        lo, hi = min(lo, float(z.min())), max(hi, float(z.max()))
    return lo, hi


def animated_extents(character, frames) -> np.ndarray:
    """(S, 2) lowest and highest mesh point at Blender ``frames`` of the character's animation."""
    scene, keep = bpy.context.scene, bpy.context.scene.frame_current
    try:
        out = []
        for f in frames:
            scene.frame_set(int(f))
            out.append(body_extent(character))
    finally:
        scene.frame_set(keep)
    return np.array(out).reshape(-1, 2)


def posed_extents(character, motion, frames) -> np.ndarray:
    """(S, 2) lowest and highest mesh point with the rig posed by ``motion`` at Blender ``frames``
    (its frame f - 1), the animation muted meanwhile and restored after."""
    with _muted(character.rig):
        out = []
        for f in frames:
            _pose(character, motion, int(f) - 1)
            out.append(body_extent(character))
    return np.array(out).reshape(-1, 2)


def posture(character, motion, reference) -> dict:
    """The top of the rendered body against ``reference`` (the same clip without foot locking, on
    the levelled floor: ``footskate.levelled_reference``) at up to ``POSTURE_SAMPLES`` frames."""
    n = min(motion.n_frames, reference.n_frames)
    frames = _frames(n, POSTURE_SAMPLES)
    below = posed_extents(character, reference, frames)[:, 1] - animated_extents(character, frames)[:, 1]
    return {"top_below_off_median_m": round(float(np.median(below)), 4),
            "top_below_off_max_m": round(float(below.max()), 4), "limit_m": POSTURE_LIMIT_M,
            "frames_sampled": int(len(frames)), "ok": bool(below.max() <= POSTURE_LIMIT_M)}


def qa_block(character, motion, poses=None, reference=None) -> tuple[dict, list[str]]:
    """The ``qa`` dict for a sidecar and the warnings of the checks that failed.

    poses : heads ``(F, J, 3)`` and orientations ``(F, J, 4)`` of the skeleton's joints at frames
    1..F = 1..n_frames, when the caller evaluated them already (the fast path's single pass).
    reference : the motion before foot locking (``footskate.levelled_reference``), for ``posture``."""
    n = motion.n_frames
    if poses is not None and len(poses[0]) != n:
        poses = None
    rest = _memo(character, "rest", lambda: qm.rest_pose_errors_deg(character.skeleton, character.rig_map))
    framed = {c: e for c, e in rest.items() if character.rig_map.uses_rest_frame(c)}
    aligned = {c: e for c, e in rest.items() if c not in framed}
    doc = {"rest_turn_deg": getattr(character, "rest_turn_deg", 0.0), **_motion_checks(character, n, poses),
           "mesh_follows_bones": mesh_follows_bones(character, n, poses) if character.meshes else None,
           "standing_head": dict(_memo(character, "head", lambda: standing_head(character))),
           "rest_pose": {"rest_frame_joints_max_deg": round(max(framed.values(), default=0.0), 3),
                         "aligned_joints_max_deg": round(max(aligned.values(), default=0.0), 3),
                         "aligned_worst_joint": max(aligned, key=aligned.get) if aligned else None}}
    if getattr(character, "rest_from_bind", None):
        doc["rest_from_bind"] = character.rest_from_bind
    if reference is not None and character.meshes:
        doc["posture"] = posture(character, motion, reference)
    warnings = []
    if not doc["left_stays_left"]["ok"]:
        warnings.append(f"qa: the left shoulder/hip crossed to the body's right in "
                        f"{doc['left_stays_left']['frames_failed']} frames")
    if not doc["widths"]["ok"]:
        warnings.append(f"qa: shoulder or hip width left 80-120 % of rest ({doc['widths']})")
    mesh = doc["mesh_follows_bones"]
    if mesh is not None and not mesh["ok"]:
        warnings.append(f"qa: skin drifts {mesh['max_drift_m'] * 100:.1f} cm from its bone "
                        f"(limit {qm.MESH_DRIFT_LIMIT_M * 100:.0f} cm): {mesh['per_part_m']}")
    kept = doc.get("posture")
    if kept is not None and not kept["ok"]:
        warnings.append(f"qa: foot locking lowered the top of the body {kept['top_below_off_max_m'] * 100:.1f} cm "
                        f"below the --feet off render (limit {POSTURE_LIMIT_M * 100:.0f} cm): the posture changed")
    head = doc["standing_head"]
    if not head["ok"]:
        warnings.append(f"qa: standing head not level (pitch {head['pitch_deg']:+.2f} deg, "
                        f"roll {head['roll_deg']:+.2f} deg)")
    return doc, warnings


def eye_bones(character) -> list[str]:
    """Bones below the head whose names say eye (the midpoint is where the character looks from)."""
    sk = character.skeleton
    head = character.rig_map.resolve(sk)["head"]
    out = []
    for j, name in enumerate(sk.names):
        k = j
        while k >= 0 and k != head:
            k = int(sk.parents[k])
        if k == head and j != head and "eye" in normalize_name(name):
            out.append(name)
    return out


def gaze_on_rig(character, user_eye_m: np.ndarray, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame angle (degrees) between the rig's face direction and its eyes -> the user's eye,
    and the eye midpoints ``(F, 3)``, evaluated in Blender at frames 1..n_frames."""
    from fva_blender.behavior.gaze import HeadGeometry

    sk = character.skeleton
    head = sk.names[character.rig_map.resolve(sk)["head"]]
    eyes = eye_bones(character)
    heads, quats = sample_world_pose(character, _frames(n_frames), [head, *eyes])
    rest_q = sk.rest_world()[1][sk.index(head)]
    if eyes:
        eye = heads[:, 1:].mean(axis=1)
    else:
        offset = HeadGeometry.from_rig(sk, character.rig_map).eye_m
        eye = heads[:, 0] + rot.rotate(rot.mul(quats[:, 0], rot.conj(rest_q)[None]), offset)
    face = qm.face_directions(quats[:, 0], rest_q)
    target = np.broadcast_to(np.asarray(user_eye_m, float), eye.shape)
    return qm.angles_to_targets_deg(face, eye, target), eye


GAZE_DISAGREEMENT_DEG = 1.0     # rig against canonical gaze error: more is a warning
GAZE_SETTLE_S = 0.8             # as the canonical summary (behavior.stimulus)


def _gaze_facts(character, n_frames: int, facts: dict, fps: float) -> list[str]:
    """Add the rig-measured gaze error beside the canonical one in a gaze job's ``facts``."""
    from fva_blender.behavior.gaze import settled_mask

    per = facts["per_frame"]
    rig_err, _ = gaze_on_rig(character, np.asarray(facts["user_eye_m"], float), n_frames)
    canon = np.asarray(per["error_deg"][:n_frames], float)
    ok = np.asarray(per["active"][:n_frames], bool) & np.asarray(per["within_limits"][:n_frames], bool)
    settled = settled_mask(ok, GAZE_SETTLE_S, fps)
    per["rig_error_deg"] = np.round(rig_err, 3).tolist()
    gap = np.abs(rig_err - canon)
    facts["gaze_error_deg"].update({
        "rig_max_error_deg": round(float(rig_err[settled].max()), 3) if settled.any() else None,
        "rig_mean_error_deg": round(float(rig_err[settled].mean()), 3) if settled.any() else None,
        "rig_vs_canonical_max_deg": round(float(gap.max()), 3)})
    if gap.max() > GAZE_DISAGREEMENT_DEG:
        k = int(np.argmax(gap))
        return [f"qa: eye contact on the rig differs from the canonical gaze by {gap[k]:.2f} deg "
                f"(frame {k + 1}: rig {rig_err[k]:.2f}, canonical {canon[k]:.2f} deg)"]
    return []


def annotate(character, motion, facts: dict, poses=None, reference=None) -> list[str]:
    """Put the ``qa`` block (and, for a gaze job, the rig's own gaze error) into ``facts``;
    return the warnings of failed checks. poses, reference : see ``qa_block``."""
    doc, warnings = qa_block(character, motion, poses, reference)
    facts["qa"] = doc
    if facts.get("job") == "gaze" and "per_frame" in facts:
        warnings += _gaze_facts(character, motion.n_frames, facts, motion.fps)
    return warnings
