"""Quality checks of a motion on a character, as numbers a user can read (the sidecar's ``qa`` block).

Pure numpy; ``fva_blender.blender.qa`` evaluates the rig (and its mesh) in Blender and hands the
arrays here. Conventions as in ``fva_blender.core``: world metres, Z up, a character at rest faces
-Y with its left at +X (``blender.character`` turns imported characters that way), quaternions wxyz.

- ``rest_pose_errors_deg``: the canonical T-pose (identity) retargeted onto a rig must give every
  mapped bone its rest orientation; the angle by which each bone misses it.
- ``segment_offsets_deg``: how far a retargeted segment's direction is from the source's (constant:
  the rest difference of the segments that use their rest frame, 0 for the others).
- ``head_pitch_roll_deg``: the face direction is the rig's level forward at rest carried by the
  head bone's rotation from its rest pose; pitch + = looking up, roll + = the head's left side up.
- ``left_stays_left``: the left shoulder, hip and elbow stay on the body's left of the right ones.
- ``width_ratios``: shoulder (arm heads) and hip (up-leg heads) widths over their rest widths.
- ``mesh_drift_m``: skin vertices weighted mostly to one bone keep their place in its frame.
"""
from __future__ import annotations

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import Skeleton
from fva_blender.core.motion import Motion
from fva_blender.retarget.humanoid import CANONICAL_JOINTS, CANONICAL_REST_DIR, CanonicalMotion
from fva_blender.retarget.maps import RigMap
from fva_blender.retarget.rest import file_to_world
from fva_blender.retarget.solve import from_canonical, segment_directions

UP = np.array([0.0, 0.0, 1.0])
FORWARD = np.array([0.0, -1.0, 0.0])
LEFT = np.array([1.0, 0.0, 0.0])
WIDTH_TOLERANCE = 0.20          # shoulder/hip widths within 20 % of rest
MESH_DRIFT_LIMIT_M = 0.03       # skin vertices keep their place in their bone's frame within 3 cm
HEAD_LEVEL_LIMIT_DEG = 1.0      # standing idle: head pitch and roll within 1 degree of level
RIGID_PARTS = ("left_hand", "right_hand", "left_forearm", "right_forearm", "head", "left_foot", "right_foot")
PAIRS = (("left_arm", "right_arm"), ("left_upleg", "right_upleg"))       # shoulder and hip joints
# Joints that stay on their own side whatever the gesture (hands may cross: folded arms).
SIDE_PAIRS = PAIRS + (("left_forearm", "right_forearm"),)                   # + elbows


def canonical_tpose(n_frames: int = 1, fps: float = 30.0) -> CanonicalMotion:
    """The canonical T-pose: identity orientations, hips one leg length up."""
    c = len(CANONICAL_JOINTS)
    hips = np.tile([0.0, 0.0, 1.0], (n_frames, 1))
    return CanonicalMotion(rot.identity((n_frames, c)), hips, float(fps), 0.9, np.ones(c, bool),
                           {"source": "canonical T-pose"})


def rest_pose_errors_deg(skeleton: Skeleton, rig_map: RigMap) -> dict[str, float]:
    """{canonical joint: degrees} between each mapped bone's world frame under the canonical
    T-pose and its rest frame (0 everywhere when the T-pose retargets to the rig's rest pose)."""
    motion = from_canonical(canonical_tpose(), skeleton, rig_map, floor=False)
    _, world = motion.fk()
    _, rest = skeleton.rest_world()
    found = rig_map.resolve(skeleton)
    err = np.degrees(rot.angle_between(world[0], rest))
    return {c: float(err[j]) for c, j in found.items()}


def segment_offsets_deg(source: Motion, source_map: RigMap, target: Skeleton, target_map: RigMap) -> dict[str, float]:
    """{canonical joint: degrees} by which each mapped segment of a retarget of ``source`` onto
    ``target`` differs in direction from the source's, the same in every frame.

    A segment aligned on both sides points exactly where the source's does (0). A rest-framed one
    (``RigMap.uses_rest_frame``) brings its rest direction: on the target, the target's rest
    direction stands where the canonical one would; on the source, the source's. So the offset is
    the angle between the two sides' rest directions, each replaced by the canonical direction
    where that side aligns it (e.g. Xbot's shin: its 3.8 deg lean from vertical).
    """
    sk = source.skeleton
    s_found, t_found = source_map.resolve(sk), target_map.resolve(target)
    s_dirs = segment_directions(sk, source_map, s_found, *sk.rest_world())
    t_dirs = segment_directions(target, target_map, t_found, *target.rest_world())
    axes = file_to_world(source_map, source.meta)
    out = {}
    for c in sorted(set(s_found) & set(t_found), key=CANONICAL_JOINTS.index):
        e_s = axes @ s_dirs[c] if source_map.uses_rest_frame(c) else CANONICAL_REST_DIR[c]
        e_t = t_dirs[c] if target_map.uses_rest_frame(c) else CANONICAL_REST_DIR[c]
        out[c] = float(np.degrees(np.arccos(np.clip(e_s @ e_t / np.linalg.norm(e_s) / np.linalg.norm(e_t), -1, 1))))
    return out


def head_pitch_roll_deg(head_world: np.ndarray, head_rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pitch and roll ``(F,)`` in degrees of a head with world frames ``(F, 4)`` and rest ``(4,)``."""
    change = rot.mul(np.asarray(head_world, float), rot.conj(np.asarray(head_rest, float)))
    face = rot.rotate(change, FORWARD)
    left = rot.rotate(change, LEFT)
    return (np.degrees(np.arcsin(np.clip(face @ UP, -1.0, 1.0))),
            np.degrees(np.arcsin(np.clip(left @ UP, -1.0, 1.0))))


def face_directions(head_world: np.ndarray, head_rest: np.ndarray) -> np.ndarray:
    """(F, 3) unit face directions: the rest level forward carried by the head's change from rest."""
    change = rot.mul(np.asarray(head_world, float), rot.conj(np.asarray(head_rest, float)))
    return rot.rotate(change, FORWARD)


def angles_to_targets_deg(directions: np.ndarray, origins: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(F,) degrees between ``directions (F, 3)`` and the rays from ``origins`` to ``targets``."""
    to = np.asarray(targets, float) - np.asarray(origins, float)
    cos = np.sum(directions * to, axis=-1) / (np.linalg.norm(directions, axis=-1) * np.linalg.norm(to, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def left_stays_left(positions: np.ndarray, hips_world: np.ndarray, skeleton: Skeleton,
                    found: dict[str, int]) -> dict:
    """Frames where a left shoulder, hip or elbow is not on the body's left of its right partner.

    positions : (F, J, 3) world joint positions; hips_world : (F, 4) the hips' world frames. The
    body's left is the rest left (left minus right hip joints at rest) carried by the hips.
    """
    rest_pos, rest_q = skeleton.rest_world()
    lat = rest_pos[found["left_upleg"]] - rest_pos[found["right_upleg"]]
    lat = lat / np.linalg.norm(lat)
    hips = found["hips"]
    left_axis = rot.rotate(rot.mul(hips_world, rot.conj(rest_q[hips])[None]), lat)
    bad = np.zeros(positions.shape[0], bool)
    for a, b in SIDE_PAIRS:
        side = np.sum((positions[:, found[a]] - positions[:, found[b]]) * left_axis, axis=-1)
        bad |= side <= 0.0
    return {"ok": not bool(bad.any()), "frames_failed": int(bad.sum())}


def width_ratios(positions: np.ndarray, skeleton: Skeleton, found: dict[str, int]) -> dict:
    """Shoulder and hip widths over the clip as min/max ratios to their rest widths."""
    rest_pos, _ = skeleton.rest_world()
    out, ok = {}, True
    for name, (a, b) in zip(("shoulder", "hip"), PAIRS):
        rest = np.linalg.norm(rest_pos[found[a]] - rest_pos[found[b]])
        w = np.linalg.norm(positions[:, found[a]] - positions[:, found[b]], axis=-1) / rest
        out[f"{name}_ratio_min"], out[f"{name}_ratio_max"] = round(float(w.min()), 4), round(float(w.max()), 4)
        ok &= bool(np.all(np.abs(w - 1.0) <= WIDTH_TOLERANCE))
    out["ok"] = ok
    return out


def mesh_drift_m(vertices: np.ndarray, bone_matrices: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """(V,) largest drift of each vertex from its place in its owner bone's frame, over samples.

    vertices : (S, V, 3) world positions at S sampled frames (sample 0 is the reference);
    bone_matrices : (S, B, 4, 4) world matrices of the owner bones; owner : (V,) index into B.
    """
    inv = np.linalg.inv(bone_matrices)                      # (S, B, 4, 4)
    homo = np.concatenate([vertices, np.ones(vertices.shape[:2] + (1,))], axis=-1)
    local = np.einsum("svij,svj->svi", inv[:, owner], homo)[..., :3]
    return np.linalg.norm(local - local[:1], axis=-1).max(axis=0)
