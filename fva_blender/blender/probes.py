"""Render probes for ``fva doctor``, run in a child process: ``python -m fva_blender.blender.probes NAME``.

A Workbench render without an EGL driver aborts the whole process (SIGABRT, no Python exception),
so the doctor runs each probe in its own interpreter and reads the exit status and last line.
"""
from __future__ import annotations

import os
import sys
import tempfile

import bpy


def egl() -> str:
    """A 16x16 Workbench render; prints the OpenGL renderer it used."""
    s = bpy.context.scene
    s.render.engine = "BLENDER_WORKBENCH"
    s.render.resolution_x = s.render.resolution_y = 16
    s.world = bpy.data.worlds.new("W")
    s.render.filepath = os.path.join(tempfile.mkdtemp(), "fva_doctor_egl.png")
    bpy.ops.render.render(write_still=True)
    import gpu
    return gpu.platform.renderer_get()


def mp4() -> str:
    """Three 32x32 Cycles frames written as H.264 MP4; prints codec, pixel format, frame count."""
    s = bpy.context.scene
    s.render.engine = "CYCLES"
    s.cycles.samples = 1
    s.cycles.use_denoising = False
    s.render.resolution_x = s.render.resolution_y = 32
    s.frame_start, s.frame_end = 1, 3
    s.render.image_settings.media_type = "VIDEO"
    s.render.ffmpeg.format = "MPEG4"
    s.render.ffmpeg.codec = "H264"
    s.render.filepath = os.path.join(tempfile.mkdtemp(), "probe.mp4")
    bpy.ops.render.render(animation=True)
    import av
    with av.open(s.render.filepath) as c:
        st = c.streams.video[0]
        return f"{st.codec_context.name} {st.codec_context.pix_fmt} {sum(1 for _ in c.decode(st))}"


PROBES = {"egl": egl, "mp4": mp4, "version": lambda: bpy.app.version_string}

if __name__ == "__main__":
    print(PROBES[sys.argv[1]]())
