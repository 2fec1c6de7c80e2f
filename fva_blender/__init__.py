"""fva_blender: friendly-virtual-agent animation and stimulus videos on Blender (bpy 5.0.1).

Pipeline: behaviour (friendliness model, BFSM) decides a timeline -> motion synthesis produces
arrays (``core``, ``io``, ``retarget``, ``behavior``) -> ``blender`` turns arrays into animation
data and pixels. Only ``fva_blender.blender`` imports bpy.
"""
__version__ = "0.1.0"
