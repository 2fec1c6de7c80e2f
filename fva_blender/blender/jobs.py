"""Render jobs: a BVH (or any Motion) on a character, filmed and written as MP4 + sidecar + sheet.

``render_gait`` reads and retargets a BVH, then hands "a Motion for the character" to
``render_motion``, which every job kind (gait, gesture, gaze) shares: apply the motion, build the
stage, apply the style, render, and write the optional PNG sequence and ``.blend``, the JSON
sidecar and the contact sheet. Options are checked before any expensive work so a bad option costs
no render time and leaves no file behind.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from fva_blender.blender import session  # first: the one module that imports bpy itself

import bpy

from fva_blender.blender import render as rd
from fva_blender.blender import scene as stage
from fva_blender.blender import fastpath, qa, styles
from fva_blender.blender.animation import apply_motion
from fva_blender.blender.character import Character, build_character
from fva_blender.core.motion import Motion
from fva_blender.errors import BVHError, RenderError
from fva_blender.io import video
from fva_blender.io.atomic import check_writable_dir
from fva_blender.io.bvh import read_bvh
from fva_blender.synth.pointlight import DEFAULT_LIFETIME_FRAMES, PointLight


FAST_ENGINE = "fast"
# The fast path draws unlit colours; these match what Workbench's studio light makes of the stage
# and the skeleton (measured medians: floor ~100/255 seen from eye height, bones (30, 45, 84)).
FAST_FLOOR = (0.39, 0.39, 0.40)
FAST_SKELETON = (0.12, 0.18, 0.33)


@dataclass(frozen=True)
class RenderOptions:
    """How to film a motion (everything but the motion, the character and the output paths).

    resolution : (width, height), even.  fps : output frame rate (the motion is resampled to it).
    camera : ``side|front|three-quarter|viewer``; ``eye_m`` for ``viewer``.  follow : camera follows.
    max_frames : render only the first N frames (quick previews and tests); None = all.
    control, dots, lifetime_frames : a point-light display's control (``synth.pointlight``:
    none, inverted, scrambled, limited-lifetime), 13 or 15 dots, a dot's lifetime (frames);
    style ``points`` on the ``fast`` engine only.
    """

    style: str = "character"
    engine: str = "workbench"
    quality: str = "preview"
    resolution: tuple[int, int] = (640, 480)
    fps: float = 30.0
    camera: str = "side"
    follow: bool = True
    eye_m: tuple[float, float, float] | None = None
    seed: int = 0
    denoise: bool = False
    max_frames: int | None = None
    verbose: bool = False
    lens_mm: float = 50.0
    control: str = "none"
    dots: int = 15
    lifetime_frames: int = DEFAULT_LIFETIME_FRAMES

    @property
    def pointlight(self) -> PointLight | None:
        return PointLight(self.control, self.dots, self.lifetime_frames) if self.style == "points" else None

    def check(self) -> None:
        """RenderError for any option that cannot work, before Blender does anything."""
        styles.check_style(self.style)
        spec = PointLight(self.control, self.dots, self.lifetime_frames).check(RenderError)
        if not spec.plain and (self.style != "points" or self.engine != FAST_ENGINE):
            raise RenderError(f"{spec.describe()} needs --style points and --engine fast (Workbench draws the "
                              f"plain 15-dot display)")
        if self.engine == FAST_ENGINE:
            if self.style == "character":
                raise RenderError("engine 'fast' (OpenCV drawing) renders the skeleton and points styles only")
        else:
            rd.check_engine(self.engine, self.quality)
        stage.check_resolution(self.resolution)
        if self.camera not in stage.CAMERA_PRESETS:
            raise RenderError(f"unknown camera '{self.camera}'; expected one of {', '.join(stage.CAMERA_PRESETS)}")
        if self.camera == "viewer" and self.eye_m is None:
            raise RenderError("camera 'viewer' needs an eye position (x, y, z) in metres")
        if not (1.0 <= float(self.fps) <= 240.0):
            raise RenderError(f"fps {self.fps} is out of range; expected 1..240")
        if self.max_frames is not None and self.max_frames < 1:
            raise RenderError(f"max_frames must be at least 1, got {self.max_frames}")


@dataclass(frozen=True)
class Outputs:
    """Where a job writes: the MP4 (required) and optional ``.blend`` and PNG folder."""

    mp4: Path
    blend: Path | None = None
    png_dir: Path | None = None

    def check(self) -> "Outputs":
        """Absolute paths; RenderError for a wrong extension, FVAError for an unwritable folder."""
        mp4 = Path(self.mp4).expanduser().resolve()
        if mp4.suffix.lower() != ".mp4":
            raise RenderError("output video must end in .mp4", path=mp4)
        check_writable_dir(mp4)
        blend = None if self.blend is None else Path(self.blend).expanduser().resolve()
        if blend is not None:
            if blend.suffix.lower() != ".blend":
                raise RenderError("the scene file must end in .blend", path=blend)
            check_writable_dir(blend)
        png = None if self.png_dir is None else Path(self.png_dir).expanduser().resolve()
        if png is not None:
            if png.exists() and not png.is_dir():
                raise RenderError("the PNG folder exists and is not a folder", path=png)
            check_writable_dir(png)
        return Outputs(mp4=mp4, blend=blend, png_dir=png)


@dataclass(frozen=True)
class RenderResult:
    """What a job produced, and how long each stage took (wall seconds)."""

    mp4: Path
    sidecar: Path
    contact_sheet: Path
    blend: Path | None
    png_dir: Path | None
    n_frames: int
    fps: float
    resolution: tuple[int, int]
    timings_s: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    sheet_image: np.ndarray | None = field(default=None, repr=False)     # the contact sheet as written (BGR)
    motion_energy: float | None = None        # the fast path measures it on the frames it draws
    dots: object = field(default=None, repr=False)   # a point-light control's dots as drawn (synth.pointlight.Display)

    def paths(self) -> list[Path]:
        return [p for p in (self.mp4, self.sidecar, self.contact_sheet, self.blend, self.png_dir) if p is not None]


def load_bvh(src: str | Path) -> Motion:
    """``read_bvh`` with the checks a render job needs first (exists, ``.bvh`` extension)."""
    src = Path(src).expanduser()
    if src.suffix.lower() != ".bvh":
        raise BVHError(f"unsupported motion file type '{src.suffix}'; expected a .bvh file", path=src)
    if not src.is_file():
        raise BVHError("no such file", path=src)
    return read_bvh(src)


def render_gait(src_bvh: str | Path, *, rig: str | Path = "default", style: str = "character",
                engine: str = "workbench", quality: str = "preview", resolution=(640, 480), fps: float = 30.0,
                camera: str = "side", out_mp4: str | Path, blend: str | Path | None = None,
                png_dir: str | Path | None = None, seed: int = 0, in_place: bool = False,
                verbose: bool = False, follow: bool = True, max_frames: int | None = None,
                eye_m: tuple[float, float, float] | None = None, feet: str = "lock", control: str = "none",
                dots: int = 15, lifetime_frames: int = DEFAULT_LIFETIME_FRAMES) -> RenderResult:
    """Render the walk in ``src_bvh`` on character ``rig`` (``default``, ``default-b`` or a file).

    ``camera="viewer"`` films from ``eye_m`` (world metres; the walk starts at the origin facing -Y).
    ``feet`` : footskate cleanup ``off|floor|lock`` (``retarget.footskate``), with the character's
    soles measured from its mesh; the detected stances go into the sidecar. ``control``, ``dots``,
    ``lifetime_frames`` : a point-light display's control (``RenderOptions``), seeded by ``seed``.
    """
    from fva_blender.blender.soles import character_sole
    from fva_blender.retarget.footskate import check_mode, levelled_reference, report_for_frames
    from fva_blender.retarget.solve import retarget_with_reference

    options = RenderOptions(style=style, engine=engine, quality=quality, resolution=tuple(resolution),
                            fps=float(fps), camera=camera, follow=follow, eye_m=eye_m, seed=seed,
                            max_frames=max_frames, verbose=verbose, control=control, dots=dots,
                            lifetime_frames=lifetime_frames)
    outputs = check_job(options, Outputs(mp4=Path(out_mp4), blend=blend, png_dir=png_dir))
    check_mode(feet)
    t0 = time.perf_counter()
    source = load_bvh(src_bvh)
    session.reset()
    character = build_character(rig)
    sole = character_sole(character) if feet != "off" else None
    t1 = time.perf_counter()
    motion, off = retarget_with_reference(source, character.skeleton, target_map=character.rig_map, fps=options.fps,
                                          in_place=in_place, feet=feet, sole=sole)
    # the posture check's yardstick: the same clip without the cleanup, on the floor it levelled
    reference = None if off is None else levelled_reference(off, motion.meta["feet"])
    if options.max_frames is not None:
        motion = motion.slice(0, options.max_frames)
    inputs = {"motion": Path(src_bvh)}
    facts = {"job": "gait", "rig": str(rig), "in_place": in_place,
             "source": {"frames": source.n_frames, "fps": source.fps,
                        "tpose_dropped": source.meta.get("tpose_dropped")},
             "feet": report_for_frames(motion.meta.get("feet", {"mode": "off"}), motion.n_frames)}
    timings = {"load_s": t1 - t0, "retarget_s": time.perf_counter() - t1}
    return render_motion(character, motion, options, outputs, inputs=inputs, facts=facts, timings=timings,
                         reference=reference)


def check_job(options: RenderOptions, outputs: Outputs) -> Outputs:
    """Every option and output path checked together, before any work; returns absolute outputs."""
    options.check()
    outputs = outputs.check()
    if options.engine == FAST_ENGINE and outputs.png_dir is not None:
        raise RenderError("--png-dir needs a Blender engine (workbench, cycles, eevee), not 'fast'")
    return outputs


def render_motion(character: Character, motion: Motion, options: RenderOptions, outputs: Outputs, *,
                  inputs: dict[str, Path], facts: dict | None = None, timings: dict | None = None,
                  animate: Callable[[Character], None] | None = None,
                  style_with: Callable[[Character, str], styles.Figure] = styles.apply_style,
                  reference: Motion | None = None) -> RenderResult:
    """Film ``motion`` (on ``character.skeleton``, world metres) and write every output.

    The shared back half of all render jobs. ``motion`` is written as the base animation (and
    frames the camera); ``animate(character)``, when given, runs next, e.g. to add gesture or gaze
    layers on top (``animation.add_override`` / ``add_rotation_offsets``). ``inputs`` are hashed
    into the sidecar; ``facts`` (job kind, rig, ...) are copied into it. ``style_with`` dresses
    the character in the style (``reuse.styled`` keeps a reused character's figure). ``reference``:
    the motion before foot locking, for the qa block's posture check (``qa.posture``).
    """
    outputs = check_job(options, outputs)
    timings = dict(timings or {})
    t0 = time.perf_counter()
    scene = bpy.context.scene
    apply_motion(character, motion)
    if animate is not None:
        animate(character)
    facts = dict(facts or {})
    look = styles.check_style(options.style)
    spec = stage_spec(options, look)
    stage.setup_stage(scene, spec, motion.fk()[0], character.height_m)
    figure = style_with(character, options.style)
    evaluated = None
    if options.engine == FAST_ENGINE:       # one pass over the frames feeds the QA and the drawing
        evaluated = fastpath.evaluate(scene, figure, character)
    poses = None if evaluated is None else evaluated.poses
    qa_warnings = tuple(qa.annotate(character, motion, facts, poses=poses,      # measured on the rig, before filming
                                    reference=reference))
    doc = dict(facts)
    doc["character"] = {"name": character.name, "source": character.source, "height_m": character.height_m}
    inputs = dict(inputs)
    if "rig" not in inputs and character.source and Path(character.source).is_file():
        inputs["rig"] = Path(character.source)       # a built-in's definition (rigs/model_a.toml)
    return film_and_record(scene, figure, look, options, outputs, n_frames=motion.n_frames, doc=doc,
                           inputs=inputs, timings=timings, t0=t0, warnings=qa_warnings, evaluated=evaluated)


def stage_spec(options: RenderOptions, look: styles.Look) -> stage.StageSpec:
    """The stage a job's options and style ask for."""
    return stage.StageSpec(resolution=options.resolution, fps=options.fps, camera=options.camera,
                           follow=options.follow, eye_m=options.eye_m, background=look.background,
                           floor=look.floor, lens_mm=options.lens_mm)


def film_and_record(scene, figure: styles.Figure, look: styles.Look, options: RenderOptions, outputs: Outputs, *,
                    n_frames: int, doc: dict, inputs: dict[str, Path], timings: dict, t0: float,
                    warnings: tuple[str, ...] = (), evaluated: fastpath.Evaluated | None = None) -> RenderResult:
    """Render the staged ``scene`` and write the optional ``.blend``, the contact sheet and the sidecar.

    The back half every job shares (one character or a group). ``doc`` holds the job's own facts
    (job kind, characters, agents...); the options, engine, frames, outputs and timings are added
    after them. ``t0`` is when the job started building the scene (for ``timings["scene_s"]``);
    ``warnings`` are the job's own, returned after the engine's. ``evaluated`` : the fast path's
    evaluation pass, when the job made it already (its seconds count as rendering).
    """
    picks = tuple(int(i) for i in video.sheet_picks(n_frames))        # the contact sheet's frames
    settings, fast = _film(scene, figure, look, options, outputs, timings, t0, evaluated, picks)
    t1 = time.perf_counter()
    if outputs.blend is not None:
        rd.save_blend(outputs.blend)
    tiles = None if fast is None else {k: pic.to_ndarray(format="bgr24") for k, pic in fast.kept.items()}
    sheet_image = video.sheet_image(outputs.mp4, n_frames=n_frames, frames=tiles)
    sheet = video.write_png(sheet_image, video.sheet_path(outputs.mp4))
    timings["outputs_s"] = time.perf_counter() - t1
    doc = dict(doc)
    doc.update({
        "options": {k: v for k, v in asdict(options).items() if k != "verbose"},
        "engine": asdict(settings),
        "frames": {"count": n_frames, "start": scene.frame_start, "end": scene.frame_end, "fps": options.fps},
        "resolution": list(options.resolution),
        "seed": options.seed,
        **({"pointlight": _pointlight_facts(options, fast)} if options.style == "points" else {}),
        "outputs": {"mp4": outputs.mp4.name, "contact_sheet": sheet.name,
                    "blend": outputs.blend and outputs.blend.name, "png_dir": outputs.png_dir and str(outputs.png_dir)},
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
    })
    sidecar = rd.write_sidecar(outputs.mp4, doc, inputs)
    return RenderResult(mp4=outputs.mp4, sidecar=sidecar, contact_sheet=sheet, blend=outputs.blend,
                        png_dir=outputs.png_dir, n_frames=n_frames, fps=options.fps,
                        resolution=tuple(options.resolution), timings_s=timings,
                        warnings=settings.warnings + tuple(warnings), sheet_image=sheet_image,
                        motion_energy=None if fast is None else fast.motion_energy,
                        dots=None if fast is None else fast.dots)


def _pointlight_facts(options: RenderOptions, fast) -> dict:
    """The sidecar's record of a point-light display: control, dots, lifetime, where the figure was."""
    facts = {"control": options.control, "dots": options.dots, "seed": options.seed}
    if options.control == "limited-lifetime":
        facts["lifetime_frames"] = options.lifetime_frames
    shown = None if fast is None else fast.dots
    if shown is not None:
        facts.update(centre_px=[round(c, 3) for c in shown.centre_px], box_px=[round(c, 3) for c in shown.box_px])
    return facts


def _film(scene, figure: styles.Figure, look: styles.Look, options: RenderOptions, outputs: Outputs,
          timings: dict, t0: float, evaluated: fastpath.Evaluated | None = None, picks: tuple[int, ...] = ()
          ) -> tuple[rd.EngineSettings, fastpath.FastRender | None]:
    """Render the MP4 (and PNG sequence) with the chosen engine; fills ``timings``. Returns the
    engine settings and, on the fast path, what it drew (``FastRender``: the encoder's pictures
    of the frames ``picks``, 0-based, the contact sheet's; motion energy; dots), else None."""
    if options.engine == FAST_ENGINE:
        settings = rd.EngineSettings(engine=FAST_ENGINE, quality=options.quality, blender_engine="",
                                     antialiasing="LINE_AA", samples=None, seed=options.seed, denoise=False,
                                     warnings=())
        before = 0.0 if evaluated is None else evaluated.seconds
        timings["scene_s"] = time.perf_counter() - t0 - before
        colour = styles.POINT_COLOUR if options.style == "points" else FAST_SKELETON
        fast = fastpath.render_fast(scene, figure, outputs.mp4, colour=colour, background=look.background,
                                    floor_colour=FAST_FLOOR if look.floor else None, evaluated=evaluated, keep=picks,
                                    pointlight=options.pointlight, seed=options.seed)
        timings["render_s"] = before + fast.seconds
        return settings, fast
    settings = rd.configure_engine(scene, options.engine, options.quality, seed=options.seed,
                                   denoise=options.denoise, flat=look.flat)
    timings["scene_s"] = time.perf_counter() - t0
    timings["render_s"] = rd.render_mp4(scene, outputs.mp4, verbose=options.verbose)
    if outputs.png_dir is not None:
        timings["png_s"] = rd.render_png_sequence(scene, outputs.png_dir, verbose=options.verbose)
    return settings, None
