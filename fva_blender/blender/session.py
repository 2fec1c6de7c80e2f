"""The Blender session: the one place that imports ``bpy`` first.

Every other ``fva_blender.blender`` module imports ``bpy`` after this one, so the process-wide
facts live here: resetting to an empty scene, keeping Blender's own log noise (render lines on
stdout, EGL warnings on stderr, written by C code) out of the user's terminal, and the scene's
frame rate and frame range. Blender frames are 1-based; core frames are 0-based (see
``fva_blender.core``), so a motion of ``F`` frames starting at ``frame_start`` covers
``frame_start .. frame_start + F - 1``.
"""
from __future__ import annotations

import contextlib
import io
import os
import sys
from fractions import Fraction
from typing import Iterator

import bpy

BLENDER_VERSION: str = bpy.app.version_string


def reset() -> bpy.types.Scene:
    """Factory settings with an empty scene (no cube, camera or light); returns the scene.

    The bundled importers/exporters (glTF, FBX, BVH) stay enabled. Any data of a previous job
    in this process is gone afterwards.
    """
    with quiet():
        bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


@contextlib.contextmanager
def quiet(verbose: bool = False) -> Iterator[None]:
    """Silence everything written to file descriptors 1 and 2 inside the block.

    Blender's render log (stdout) and the EGL warnings (stderr) come from C code, so replacing
    ``sys.stdout`` does not catch them; duplicating ``/dev/null`` onto fds 1 and 2 does. Python's
    own buffered streams are flushed first so nothing written before the block is lost or
    reordered, and ``sys.stdout``/``sys.stderr`` are redirected too (add-ons ``print()``). With ``verbose=True`` this does nothing (the ``--verbose`` CLI flag).
    """
    if verbose:
        yield
        return
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    sink = io.StringIO()
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        # Add-ons also print() through Python's streams, which may not be fds 1/2 (pytest, click).
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            yield
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def set_fps(fps: float, scene: bpy.types.Scene | None = None) -> None:
    """Set the scene's frame rate; fractional rates (29.97) go through ``fps_base``."""
    scene = scene or bpy.context.scene
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    frac = Fraction(fps).limit_denominator(1001)
    if abs(float(frac) - fps) > 1e-9 or frac.numerator > 32767:
        frac = Fraction(round(fps * 1000), 1000)
    scene.render.fps = frac.numerator
    scene.render.fps_base = float(frac.denominator)


def get_fps(scene: bpy.types.Scene | None = None) -> float:
    """The scene's frame rate as a float (``fps / fps_base``)."""
    scene = scene or bpy.context.scene
    return scene.render.fps / scene.render.fps_base


def set_frame_range(frame_start: int, n_frames: int, scene: bpy.types.Scene | None = None) -> tuple[int, int]:
    """Make the scene play ``n_frames`` frames from ``frame_start`` (1-based, inclusive end)."""
    scene = scene or bpy.context.scene
    if n_frames < 1:
        raise ValueError(f"need at least one frame, got {n_frames}")
    scene.frame_start = int(frame_start)
    scene.frame_end = int(frame_start) + int(n_frames) - 1
    scene.frame_set(scene.frame_start)
    return scene.frame_start, scene.frame_end

