"""Motion core: rotations, skeletons, motions and forward kinematics (pure numpy, no Blender).

Conventions, stated once for the whole project
----------------------------------------------
- World space is **Z-up, metres** (Blender's). BVH files are Y-up; ``io.bvh`` keeps a BVH's own
  axes and units in its ``Motion`` and ``retarget`` converts (``BVH_TO_WORLD``).
- A character at rest faces **-Y** (Blender's front view looks along +Y at it); its left is **+X**.
- Quaternions are **wxyz** (Blender's order), unit length, shape ``(..., 4)``.
- Rotation matrices act on column vectors: ``v_parent = R @ v_local``.
- Frame indices in core are **0-based**; Blender frames are 1-based and only ``blender/`` adds 1.
- ``fps`` is a float; times carry their unit in the name (``duration_s``).
"""
