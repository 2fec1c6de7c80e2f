"""Engines, quality presets and the render outputs (MP4, PNG sequence, .blend, JSON sidecar).

Every output is written under a temporary name in its final folder and renamed when complete, so
a failed or interrupted render never leaves a partial file under the name the user asked for.
Stamps (date, render time, hostname...) are all off: the same scene and seed give byte-identical
Workbench frames and MP4 files. Blender's own log lines are kept out of the terminal unless
``verbose``; a tqdm bar (frames done / total, ETA) is driven by Blender's ``render_write`` handler.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from fva_blender.blender import session  # first: the one module that imports bpy itself

import bpy

from fva_blender import __version__
from fva_blender.errors import RenderError
from fva_blender.io.atomic import atomic_path, check_writable_dir, write_text_atomic
from fva_blender.io.digest import sha256_file  # noqa: F401  (re-exported: rd.sha256_file)

ENGINES = {"workbench": "BLENDER_WORKBENCH", "cycles": "CYCLES", "eevee": "BLENDER_EEVEE"}
QUALITIES = ("preview", "final")
# Per engine and quality: Workbench antialiasing, Cycles / EEVEE samples. FXAA is ~2x cheaper than
# 5-sample AA at 640x480 on llvmpipe (notes section 1); Cycles without denoising needs a few dozen.
_PRESETS = {
    ("workbench", "preview"): {"aa": "FXAA"},
    ("workbench", "final"): {"aa": "8"},
    ("cycles", "preview"): {"samples": 16},
    ("cycles", "final"): {"samples": 48},
    ("eevee", "preview"): {"samples": 4},
    ("eevee", "final"): {"samples": 32},
}
EEVEE_WARNING = ("EEVEE renders through software OpenGL on a machine without a GPU: expect several "
                 "seconds per frame (Workbench or Cycles are faster here)")


@dataclass(frozen=True)
class EngineSettings:
    """What was configured, for the sidecar: engine id, antialiasing or samples, seed, denoise."""

    engine: str
    quality: str
    blender_engine: str
    antialiasing: str | None
    samples: int | None
    seed: int
    denoise: bool
    warnings: tuple[str, ...]


def check_engine(engine: str, quality: str) -> None:
    if engine not in ENGINES:
        raise RenderError(f"unknown engine '{engine}'; expected one of {', '.join(ENGINES)}")
    if quality not in QUALITIES:
        raise RenderError(f"unknown quality '{quality}'; expected one of {', '.join(QUALITIES)}")


def configure_engine(scene: bpy.types.Scene, engine: str = "workbench", quality: str = "preview", *,
                     seed: int = 0, denoise: bool = False, flat: bool = False) -> EngineSettings:
    """Set the render engine and its quality preset.

    flat : Workbench draws material colours unlit (for the point-light style: pure white dots).
    """
    check_engine(engine, quality)
    preset = _PRESETS[(engine, quality)]
    scene.render.engine = ENGINES[engine]
    scene.render.threads_mode = "AUTO"
    warnings: tuple[str, ...] = ()
    if engine == "workbench":
        scene.display.render_aa = preset["aa"]
        shading = scene.display.shading
        shading.light = "FLAT" if flat else "STUDIO"
        # Imported characters with base-colour images show them; plain materials (the built-in
        # characters, the stage) look the same in both modes, and keep MATERIAL.
        shading.color_type = "TEXTURE" if not flat and _has_base_colour_images(scene) else "MATERIAL"
        # Specular highlights vary across a flat floor; without them the floor is one colour, which
        # keeps the stage easy to tell from the character in the video checks.
        shading.show_specular_highlight = False
        shading.show_shadows = shading.show_cavity = shading.show_object_outline = False
    elif engine == "cycles":
        cy = scene.cycles
        cy.device = "CPU"
        cy.samples = preset["samples"]
        cy.use_adaptive_sampling = False      # fixed cost per frame: predictable timing and noise
        cy.use_denoising = denoise
        cy.seed = int(seed)
        cy.use_animated_seed = False
        cy.max_bounces, cy.diffuse_bounces, cy.glossy_bounces = 4, 2, 2
        cy.transmission_bounces = cy.volume_bounces = cy.transparent_max_bounces = 2
    else:
        scene.eevee.taa_render_samples = preset["samples"]
        warnings = (EEVEE_WARNING,)
    return EngineSettings(engine=engine, quality=quality, blender_engine=ENGINES[engine],
                          antialiasing=preset.get("aa"), samples=preset.get("samples"), seed=int(seed),
                          denoise=bool(denoise and engine == "cycles"), warnings=warnings)


def _has_base_colour_images(scene: bpy.types.Scene) -> bool:
    """Whether any rendered mesh has a material whose base colour comes from an image."""
    from fva_blender.blender.character import base_colour_image

    return any(base_colour_image(slot.material) is not None
               for ob in scene.objects if ob.type == "MESH" and not ob.hide_render
               for slot in ob.material_slots)


def disable_stamps(scene: bpy.types.Scene) -> None:
    """Turn off every ``use_stamp_*`` (dates and render times make the output bytes differ)."""
    r = scene.render
    for name in dir(r):
        if name.startswith("use_stamp"):
            setattr(r, name, False)
    r.metadata_input = "SCENE"


def _set_mp4(scene: bpy.types.Scene, path: Path) -> None:
    r = scene.render
    im = r.image_settings
    im.media_type = "VIDEO"            # 5.0: must come first, then FFMPEG is a valid file_format
    im.file_format = "FFMPEG"
    r.ffmpeg.format = "MPEG4"
    r.ffmpeg.codec = "H264"
    r.ffmpeg.constant_rate_factor = "HIGH"
    r.ffmpeg.ffmpeg_preset = "GOOD"
    r.ffmpeg.gopsize = max(1, int(round(scene.render.fps / scene.render.fps_base)))
    r.ffmpeg.audio_codec = "NONE"
    im.color_mode = "RGB"
    r.use_file_extension = False
    r.filepath = str(path)


def _set_png(scene: bpy.types.Scene, folder: Path) -> None:
    r = scene.render
    im = r.image_settings
    im.media_type = "IMAGE"
    im.file_format = "PNG"
    im.color_mode = "RGB"
    im.color_depth = "8"
    im.compression = 15
    r.use_file_extension = True
    r.filepath = str(folder / "frame_####")


@contextlib.contextmanager
def _interruptible(cleanup: Callable[[], None], tty) -> Iterator[None]:
    """Make Ctrl-C (and SIGTERM) stop a render, removing its temporary output first.

    Python runs signal handlers between bytecodes of the main thread; during
    ``render(animation=True)`` that is inside our per-frame ``render_write`` handler, and Blender
    swallows any exception a handler raises, so a KeyboardInterrupt would be ignored until the
    whole clip had rendered (measured). Nothing can cancel a running render from Python, so the
    handler cleans up and ends the process with the conventional 128 + signal status.
    """
    def on_signal(signum, _frame):
        cleanup()
        tty.write("\ninterrupted: the render was stopped and its partial output removed\n")
        tty.flush()
        os._exit(128 + signum)

    try:
        saved = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:          # not the main thread: leave signals alone
        saved = {}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def _render_animation(scene: bpy.types.Scene, desc: str, verbose: bool,
                      cleanup: Callable[[], None] = lambda: None) -> float:
    """``render(animation=True)`` with a progress bar; returns wall seconds. RenderError on failure.

    cleanup : removes the partial output if the user interrupts the render.
    """
    from tqdm import tqdm

    n = scene.frame_end - scene.frame_start + 1
    # The bar writes to a duplicate of the real stderr, taken before ``quiet`` points fd 2 at /dev/null.
    tty = os.fdopen(os.dup(2), "w", buffering=1)
    bar = tqdm(total=n, desc=desc, unit="frame", file=tty, leave=True, dynamic_ncols=True,
               disable=os.environ.get("FVA_NO_PROGRESS") == "1")

    def on_write(*_args) -> None:
        bar.update(1)

    bpy.app.handlers.render_write.append(on_write)
    t0 = time.perf_counter()
    try:
        with _interruptible(cleanup, tty), session.quiet(verbose):
            bpy.ops.render.render(animation=True)
    except RuntimeError as exc:
        raise RenderError(f"Blender could not render: {str(exc).strip()}") from None
    finally:
        bpy.app.handlers.render_write.remove(on_write)
        bar.close()
        tty.close()
    return time.perf_counter() - t0


def render_mp4(scene: bpy.types.Scene, out_mp4: str | Path, *, verbose: bool = False) -> float:
    """Render the scene's frame range to an H.264 yuv420p MP4 at ``out_mp4``; returns wall seconds."""
    out_mp4 = Path(out_mp4)
    if out_mp4.suffix.lower() != ".mp4":
        raise RenderError("output must end in .mp4", path=out_mp4)
    disable_stamps(scene)
    with atomic_path(out_mp4) as tmp:
        _set_mp4(scene, tmp)
        seconds = _render_animation(scene, out_mp4.name, verbose, cleanup=lambda: tmp.unlink(missing_ok=True))
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise RenderError("Blender wrote no video", path=out_mp4)
    return seconds


def render_png_sequence(scene: bpy.types.Scene, png_dir: str | Path, *, verbose: bool = False) -> float:
    """Render the frame range as ``png_dir/frame_0001.png ...`` (a second pass); returns wall seconds.

    The frames go to a temporary folder beside ``png_dir`` first; old ``frame_*.png`` files in
    ``png_dir`` are replaced only when the whole sequence has rendered.
    """
    png_dir = Path(png_dir).expanduser().resolve()
    parent = check_writable_dir(png_dir)
    disable_stamps(scene)
    tmp = Path(tempfile.mkdtemp(prefix=f".{png_dir.name}.", dir=parent))
    try:
        _set_png(scene, tmp)
        seconds = _render_animation(scene, png_dir.name + "/", verbose,
                                    cleanup=lambda: shutil.rmtree(tmp, ignore_errors=True))
        png_dir.mkdir(exist_ok=True)
        for old in png_dir.glob("frame_*.png"):
            old.unlink()
        for f in sorted(tmp.glob("frame_*.png")):
            os.replace(f, png_dir / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return seconds


def save_blend(path: str | Path) -> Path:
    """Save the current file as a ``.blend`` copy at ``path`` (atomic; no ``.blend1`` backup)."""
    path = Path(path)
    if path.suffix.lower() != ".blend":
        raise RenderError("the scene file must end in .blend", path=path)
    with atomic_path(path) as tmp, session.quiet():
        tmp.unlink()        # an existing file would be kept as a ".blend1" backup beside it
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp), copy=True, check_existing=False, compress=True)
    return path


def sidecar_path(video: str | Path) -> Path:
    """``walk.mp4`` -> ``walk.json`` beside it."""
    return Path(video).with_suffix(".json")


def write_sidecar(video: str | Path, facts: dict, inputs: dict[str, str | Path]) -> Path:
    """Write ``video``'s JSON sidecar: ``facts`` plus each input's path and sha256, and versions."""
    doc = {
        "video": Path(video).name,
        "inputs": {k: {"path": str(Path(p).resolve()), "sha256": sha256_file(p)} for k, p in inputs.items()},
        **facts,
        "blender_version": bpy.app.version_string,
        "fva_blender_version": __version__,
        "python": sys.version.split()[0],
    }
    return write_text_atomic(sidecar_path(video), json.dumps(doc, indent=2, sort_keys=False, default=str) + "\n")
