"""``Motion``: a skeleton animated over frames, plus resampling."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import Skeleton, forward_kinematics, skeleton_with_rest_frames


@dataclass(frozen=True)
class Motion:
    """Per-frame local joint rotations on a skeleton.

    rotations : (F, J, 4) wxyz, local pose rotations (relative to each joint's rest frame).
    root_positions : (F, 3) root joint position in the skeleton's space and units.
    fps : frames per second (float).
    translations : optional (F, J, 3) animated local translations (BVH position channels on
        non-root joints); NaN rows for joints without them.
    meta : free-form facts about where the motion came from (file, convention, dropped T-pose...).
    """

    skeleton: Skeleton
    rotations: np.ndarray
    root_positions: np.ndarray
    fps: float
    translations: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps

    def fk(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions ``(F, J, 3)`` and orientations ``(F, J, 4)``."""
        return forward_kinematics(self.skeleton, self.rotations, self.root_positions, self.translations)

    def slice(self, start: int, stop: int | None = None) -> "Motion":
        tr = None if self.translations is None else self.translations[start:stop]
        return replace(self, rotations=self.rotations[start:stop], root_positions=self.root_positions[start:stop],
                       translations=tr)


def resample(motion: Motion, fps: float) -> Motion:
    """Resample to ``fps``: slerp for rotations, linear for positions.

    The output covers the same time span: frame times ``k / fps`` for every ``k`` with
    ``k / fps <= (F - 1) / motion.fps``.
    """
    if not (0 < fps < float("inf")):        # NaN fails too
        raise ValueError(f"fps must be a positive finite number, got {fps}")
    n_in = motion.n_frames
    t_end = (n_in - 1) / motion.fps
    n_out = int(np.floor(t_end * fps + 1e-9)) + 1
    x = np.arange(n_out) * (motion.fps / fps)
    i0 = np.clip(np.floor(x).astype(int), 0, n_in - 1)
    i1 = np.clip(i0 + 1, 0, n_in - 1)
    w = x - i0
    q = rot.make_continuous(motion.rotations)
    rotations = rot.slerp(q[i0], q[i1], np.broadcast_to(w[:, None], q[i0].shape[:2]))
    root = motion.root_positions[i0] * (1 - w[:, None]) + motion.root_positions[i1] * w[:, None]
    tr = None
    if motion.translations is not None:
        tr = motion.translations[i0] * (1 - w[:, None, None]) + motion.translations[i1] * w[:, None, None]
    meta = dict(motion.meta, resampled_from_fps=motion.fps)
    return replace(motion, rotations=rotations, root_positions=root, fps=float(fps), translations=tr, meta=meta)


def change_basis(motion: Motion, matrix: np.ndarray) -> Motion:
    """The same motion with every vector and rotation expressed in new axes ``v' = matrix @ v``.

    Used for BVH's Y-up -> the project's Z-up (``matrix = BVH_TO_WORLD``) and back.
    """
    m = np.asarray(matrix, float)
    q = rot.from_matrix(m)
    qc = rot.conj(q)

    def conj_by(x: np.ndarray) -> np.ndarray:
        return rot.mul(rot.mul(q, x), qc)

    sk = motion.skeleton
    new_sk = Skeleton(names=sk.names, parents=sk.parents, offsets=sk.offsets @ m.T,
                      rest_rotations=conj_by(sk.rest_rotations),
                      end_sites={j: m @ v for j, v in sk.end_sites.items()}, channels=sk.channels)
    tr = None if motion.translations is None else motion.translations @ m.T
    return replace(motion, skeleton=new_sk, rotations=conj_by(motion.rotations),
                   root_positions=motion.root_positions @ m.T, translations=tr)


def with_rest_frames(motion: Motion, rest_world: np.ndarray) -> Motion:
    """The same motion with new rest frames: joint ``j`` at rest has world rotation ``rest_world[j]``.

    Every frame's joint positions (and world rotations relative to the new rest) are unchanged;
    only what "rest" means moves (``skeleton_with_rest_frames``). The local rotations become
    ``rest_world[parent] * q * rest_world[j]^-1`` and animated translations are turned into the new
    parent frames, so the skeleton keeps identity rest rotations (a BVH). Used for files whose zero
    pose is not a standing figure (``retarget.posed``).

    rest_world : (J, 4) wxyz. Only skeletons with identity rest rotations (BVH files) are accepted.
    """
    sk = motion.skeleton
    new_sk = skeleton_with_rest_frames(sk, rest_world)
    ref = rot.normalize(np.asarray(rest_world, float).reshape(sk.n_joints, 4))
    par = sk.parents[1:]
    q = motion.rotations
    local = np.empty(q.shape)
    local[:, 0] = rot.mul(q[:, 0], rot.conj(ref[0])[None])
    local[:, 1:] = rot.mul(rot.mul(ref[par][None], q[:, 1:]), rot.conj(ref[1:])[None])
    tr = None
    if motion.translations is not None:
        tr = motion.translations.copy()
        tr[:, 1:] = rot.rotate(ref[par][None], motion.translations[:, 1:])     # NaN rows stay NaN
    return replace(motion, skeleton=new_sk, rotations=rot.make_continuous(local), translations=tr)


# BVH is Y-up with characters facing +Z; the project is Z-up with characters facing -Y.
BVH_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
WORLD_TO_BVH = BVH_TO_WORLD.T
