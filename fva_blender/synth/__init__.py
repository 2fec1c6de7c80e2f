"""The project's own motion data: a procedural walker on the CMU MotionBuilder-friendly skeleton.

``synthesize_gait(style, duration_s=..., seed=...)`` gives a ``Motion`` in BVH axes and cgspeed MB
units; ``GaitStyle`` holds the knobs (speed, stride, arm swing, head pitch, torso lean, bounce,
elbow flexion, ...); ``STYLES`` names the styles of the default library in ``mocap/``.
"""
from fva_blender.synth.gait import synthesize_gait
from fva_blender.synth.skeleton import UNIT_M, walker_skeleton
from fva_blender.synth.style import STYLES, GaitStyle, get_style, random_style

__all__ = ["GaitStyle", "STYLES", "UNIT_M", "get_style", "random_style", "synthesize_gait", "walker_skeleton"]
