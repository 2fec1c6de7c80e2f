"""A retargeted motion as a plain BVH (rig joint names, metres, Y-up) that any tool can read."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from fva_blender.core.motion import WORLD_TO_BVH, Motion, change_basis
from fva_blender.core.skeleton import with_identity_rest
from fva_blender.io.bvh import write_bvh


def as_bvh_motion(motion: Motion) -> Motion:
    """``motion`` (Z-up, rest rotations) re-expressed as a BVH motion: identity rest, Y-up."""
    sk, local = with_identity_rest(motion.skeleton, motion.rotations)
    flat = replace(motion, skeleton=sk, rotations=local, translations=None)
    return change_basis(flat, WORLD_TO_BVH)


def write_retargeted_bvh(motion: Motion, path: str | Path) -> Path:
    return write_bvh(as_bvh_motion(motion), path)
