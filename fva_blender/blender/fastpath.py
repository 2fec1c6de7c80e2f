"""Fast skeleton / point-light videos: Blender poses the figure, OpenCV draws it, PyAV encodes.

The geometry is the same rigid style mesh Blender would render (``styles.apply_style``): each
frame, the evaluated (armature-deformed) mesh gives every part's centre or ends in world metres,
which are projected with the scene camera's own matrices (``scene.projection_matrices``), so the
drawing lands where Blender's render would put it (a test compares the two). ``evaluate`` sets
each frame once and reads the parts, the camera and the armature's pose (for the rig QA), with
the character's own meshes hidden so Blender does not skin them. Drawing is flat (no lighting),
with parts sorted far to near. H.264 yuv420p through PyAV's libx264 on one thread (the bytes do
not depend on the machine's core count; a batch runs one encoder per core), written to a
temporary name and renamed; the encoder's pictures of the contact sheet's frames are kept, so
the sheet needs no decode. About ten times faster than a Workbench render here.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property, lru_cache
from fractions import Fraction
from pathlib import Path

from fva_blender.blender import session  # noqa: F401  (first: imports bpy itself)

import bpy
import numpy as np

from fva_blender.blender.animation import PoseReader, meshes_hidden
from fva_blender.blender.styles import Figure
from fva_blender.errors import RenderError
from fva_blender.io.atomic import atomic_path
from fva_blender.synth.pointlight import POINT_JOINTS, PointLight
from fva_blender.synth.pointlight import display as pointlight_display

SUBPIXEL_BITS = 4                     # cv2 drawing with 1/16-pixel coordinates


@dataclass(frozen=True)
class Evaluated:
    """One evaluation pass over the scene's frames: what the drawing needs, and the armature's
    pose for the QA checks (``qa.qa_block(..., poses=...)``), each frame evaluated once.

    ends : ``(F, P, 2, 3)`` world ends of every part (a sphere's two ends coincide).
    cameras : ``(F, 4, 4)`` world -> clip matrices (``scene.projection_matrices``).
    poses : heads ``(F, J, 3)`` and orientations ``(F, J, 4)`` of the character's skeleton joints
    (converted when first asked for). seconds : wall time of the pass, without reading the
    armature (the QA's share: a batch counts it as overhead, not rendering).
    """

    frames: list[int]
    ends: np.ndarray
    cameras: np.ndarray
    reader: PoseReader | None
    seconds: float

    @cached_property
    def poses(self) -> tuple[np.ndarray, np.ndarray] | None:
        return None if self.reader is None else self.reader.result()


def evaluate(scene: bpy.types.Scene, figure: Figure, character=None, frames: list[int] | None = None) -> Evaluated:
    """Set each frame once and read the style mesh's parts, the camera and (with ``character``)
    the armature. The character's own meshes are hidden meanwhile (the style mesh is what is
    drawn), so Blender does not skin them per frame; nothing drawn depends on them."""
    t0 = time.perf_counter()
    frames = list(range(scene.frame_start, scene.frame_end + 1)) if frames is None else list(frames)
    ob, cam = figure.objects[0], scene.camera
    w, h = scene.render.resolution_x, scene.render.resolution_y
    buf = np.empty(len(ob.data.vertices) * 3, np.float32)
    averaging = _averaging(figure, len(ob.data.vertices))
    ends = np.empty((len(frames), len(figure.parts), 2, 3))
    cameras = np.empty((len(frames), 4, 4))
    reader = None if character is None else PoseReader(character)
    keep, reading_s = scene.frame_current, 0.0
    try:
        with meshes_hidden([] if character is None else character.meshes):
            for k, f in enumerate(frames):
                scene.frame_set(int(f))
                depsgraph = bpy.context.evaluated_depsgraph_get()
                ends[k] = _part_ends(ob.evaluated_get(depsgraph), averaging, buf)
                cameras[k] = np.array(cam.calc_matrix_camera(depsgraph, x=w, y=h)) @ np.array(cam.matrix_world.inverted())
                if reader is not None:
                    t = time.perf_counter()
                    reader.read()
                    reading_s += time.perf_counter() - t
    finally:
        scene.frame_set(keep)
    return Evaluated(frames, ends, cameras, reader, time.perf_counter() - t0 - reading_s)


def _averaging(figure: Figure, n_vertices: int) -> np.ndarray:
    """``(2P, V)``: row ``2p`` averages part ``p``'s first end (a cylinder's first ring, a sphere's
    vertices), row ``2p + 1`` its second (the other ring; a sphere's vertices again)."""
    avg = np.zeros((2 * len(figure.parts), n_vertices))
    for p, part in enumerate(figure.parts):
        if part.kind == "cylinder":
            mid = part.start + (part.stop - part.start) // 2
            avg[2 * p, part.start:mid] = 1.0 / (mid - part.start)
            avg[2 * p + 1, mid:part.stop] = 1.0 / (part.stop - mid)
        else:
            avg[2 * p:2 * p + 2, part.start:part.stop] = 1.0 / (part.stop - part.start)
    return avg


def _part_ends(ev, averaging: np.ndarray, buf: np.ndarray) -> np.ndarray:
    """``(P, 2, 3)`` world ends of the parts of the evaluated style mesh ``ev`` (one product with
    the ``_averaging`` matrix instead of a mean per part: a frame's 50 means cost 1.5 ms)."""
    ev.data.vertices.foreach_get("co", buf)
    mw = np.array(ev.matrix_world)
    local = averaging @ buf.reshape(-1, 3).astype(float)
    return (local @ mw[:3, :3].T + mw[:3, 3]).reshape(-1, 2, 3)


def part_positions(scene: bpy.types.Scene, figure: Figure, frames: list[int]) -> np.ndarray:
    """``(F, P, 2, 3)`` world ends of every part per Blender frame (a sphere's two ends coincide)."""
    return evaluate(scene, figure, frames=frames).ends


def project(matrix: np.ndarray, points: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``(..., 2)`` (x right, y down, pixel centres at +0.5) and depths ``(...)`` in metres.

    matrix : ``(4, 4)`` world -> clip (``projection_matrices``); size : (W, H).
    """
    w, h = size
    xh = np.concatenate([points, np.ones(points.shape[:-1] + (1,))], axis=-1) @ matrix.T
    ndc = xh[..., :2] / xh[..., 3:4]
    px = np.stack([(ndc[..., 0] + 1) / 2 * w, (1 - ndc[..., 1]) / 2 * h], axis=-1)
    return px, xh[..., 3]


def _rgb8(colour) -> tuple[int, int, int]:
    r, g, b = (int(round(255 * float(c))) for c in colour)
    return r, g, b


@lru_cache(maxsize=8)
def _backdrop(size: tuple[int, int], background: tuple, floor: tuple | None, floor_row: int | None) -> np.ndarray:
    """The empty frame (background, floor below ``floor_row``), made once and copied per frame:
    filling 640x480 from a colour tuple costs milliseconds a frame, a copy microseconds."""
    w, h = size
    img = np.empty((h, w, 3), np.uint8)
    img[:] = background
    if floor is not None:
        img[floor_row:] = floor
    img.flags.writeable = False
    return img


def draw_frame(px: np.ndarray, depth: np.ndarray, radii_m: np.ndarray, focal_px: float, size: tuple[int, int],
               colour, background, floor_colour=None, horizon_y: float | None = None) -> np.ndarray:
    """One ``(H, W, 3) uint8`` RGB frame: parts ``px (P, 2, 2)`` drawn far to near.

    radii_m : (P,) world radii; a part's pixel radius is ``focal_px * r / depth``. OpenCV writes a
    colour tuple's values into the channels in order, whatever it calls them, so drawing with RGB
    tuples gives the RGB frame directly (no channel-flip copy per frame).
    """
    import cv2

    w, h = size
    floor_row = None if floor_colour is None or horizon_y is None else int(np.clip(np.ceil(horizon_y), 0, h))
    img = _backdrop(size, _rgb8(background), None if floor_row is None else _rgb8(floor_colour), floor_row).copy()
    scale = 1 << SUBPIXEL_BITS
    rgb = _rgb8(colour)
    d_mean = depth.mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):     # parts behind the camera are skipped
        # LINE_AA grows a shape by about half a pixel; take it off so sizes match the render.
        r_px = np.round(scale * (focal_px * radii_m / d_mean - 0.5))
        # Pixel centres sit at +0.5 in the projection; cv2 puts pixel centres on integers.
        ends = np.round((px - 0.5) * scale).astype(int).tolist()
    in_front = (depth > 0).all(axis=1).tolist()
    for p in np.argsort(-d_mean).tolist():
        if not in_front[p]:
            continue
        r = max(scale // 2, int(r_px[p]))
        a, b = (tuple(e) for e in ends[p])
        if a == b:
            cv2.circle(img, a, r, rgb, -1, cv2.LINE_AA, SUBPIXEL_BITS)
        else:
            cv2.line(img, a, b, rgb, max(1, int(round(2 * r / scale))), cv2.LINE_AA, SUBPIXEL_BITS)
    return img


def encode_mp4(frames, out_mp4: str | Path, fps: float, size: tuple[int, int], keep: tuple[int, ...] = ()) -> dict:
    """H.264 yuv420p at constant ``fps`` through PyAV; written atomically.

    Returns ``{index: av.VideoFrame}``, the yuv420p pictures handed to the encoder of the 0-based
    frames in ``keep`` (``.to_ndarray(format="bgr24")`` gives them back as BGR: the frame as the
    video holds it, without H.264's compression error). One reformatter converts every frame,
    the same conversion the encoder would make of an RGB frame (the bytes are the same).
    """
    import av
    from av.video.reformatter import VideoReformatter

    w, h = size
    kept = {}
    to_yuv = VideoReformatter()
    with atomic_path(out_mp4) as tmp:
        with av.open(str(tmp), "w", format="mp4") as container:
            stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
            stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
            stream.options = {"crf": "18", "preset": "veryfast", "threads": "1"}
            container.metadata["encoder"] = "fva_blender"
            for k, img in enumerate(frames):
                rgb = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
                yuv = to_yuv.reformat(rgb, format="yuv420p")
                if k in keep:
                    kept[k] = yuv
                for packet in stream.encode(yuv):
                    container.mux(packet)
            for packet in stream.encode():
                container.mux(packet)
    return kept


@dataclass(frozen=True)
class FastRender:
    """What ``render_fast`` made: wall seconds (evaluation included when done there), the encoder's
    pictures of the kept frames, the clip's motion energy (``io.video.MotionEnergy`` of the frames
    as drawn) and, for a point-light display, the dots as drawn (``synth.pointlight.Display``)."""

    seconds: float
    kept: dict
    motion_energy: float
    dots: object = None


def render_fast(scene: bpy.types.Scene, figure: Figure, out_mp4: str | Path, *, colour, background,
                floor_colour=None, evaluated: Evaluated | None = None, keep: tuple[int, ...] = (),
                pointlight: PointLight | None = None, seed: int = 0) -> FastRender:
    """Draw and encode the scene's frame range (from ``evaluated``, else evaluated now).

    ``keep`` : 0-based frames whose encoder pictures are returned (``encode_mp4``: the contact
    sheet's tiles, so it needs no decode). ``pointlight`` : a 13-dot display or a control
    (``synth.pointlight``) for a ``points`` figure, its randomness from ``seed``.
    """
    from fva_blender.io.video import MotionEnergy

    if not figure.objects:
        raise RenderError("the fast path draws the skeleton and points styles only, not the character mesh")
    t0 = time.perf_counter()
    size = (scene.render.resolution_x, scene.render.resolution_y)
    ev = evaluate(scene, figure) if evaluated is None else evaluated
    mats, ends = ev.cameras, ev.ends
    radii = np.array([p.radius_m for p in figure.parts])
    fps = scene.render.fps / scene.render.fps_base
    focal = [float(np.linalg.norm(m[1, :3])) * size[1] / 2 for m in mats]   # row 1 of P @ V: the focal scale
    projected = [project(mats[k], ends[k], size) for k in range(len(ev.frames))]
    dots = None
    if pointlight is not None and not pointlight.plain:
        dots, projected, radii = _point_light(figure, projected, radii, pointlight, seed)
    energy = MotionEnergy()

    horizons: dict[bytes, float] = {}       # a still camera: one horizon for every frame
    # The scene's frame does not change while drawing: the camera object's matrix, and so the far
    # floor point, are the same for every frame (read from Blender once, not once a frame).
    far = None if floor_colour is None else _horizon_point(scene.camera)

    def drawn():
        for k, (px, depth) in enumerate(projected):
            horizon = None
            if floor_colour is not None:
                key = mats[k].tobytes()
                if key not in horizons:
                    horizons[key] = _horizon_row(mats[k], far, size)
                horizon = horizons[key]
            rgb = draw_frame(px, depth, radii, focal[k], size, colour, background, floor_colour, horizon)
            energy.add(rgb)
            yield rgb

    kept = encode_mp4(drawn(), out_mp4, fps, size, keep)
    return FastRender(seconds=time.perf_counter() - t0, kept=kept, motion_energy=energy.value, dots=dots)


def _point_light(figure: Figure, projected: list, radii: np.ndarray, spec: PointLight, seed: int):
    """The dots of ``spec`` in place of the figure's 15 joint spheres: (display, per-frame
    ``(px (D, 2, 2), depth (D, 2))`` as ``draw_frame`` takes them, radii ``(D,)``)."""
    missing = [j for j in POINT_JOINTS if j not in figure.labels]
    if missing:
        raise RenderError(f"a point-light control needs all 15 point-light joints; this figure lacks {', '.join(missing)}")
    order = [figure.labels.index(j) for j in POINT_JOINTS]
    joints_px = np.stack([px[order, 0] for px, _ in projected])           # spheres: both ends coincide
    joints_depth = np.stack([depth[order, 0] for _, depth in projected])
    shown = pointlight_display(joints_px, joints_depth, spec, seed)
    frames = [(np.repeat(shown.px[k][:, None], 2, axis=1), np.repeat(shown.depth[k][:, None], 2, axis=1))
              for k in range(len(projected))]
    return shown, frames, np.full(shown.px.shape[1], float(radii[order].mean()))


def _horizon_point(camera: bpy.types.Object) -> np.ndarray:
    """``(1, 3)``: a floor point far ahead of the (level) camera, where the floor meets the sky."""
    m = np.array(camera.matrix_world)
    fwd = -m[:3, 2]
    fwd_h = fwd[:2] / max(np.linalg.norm(fwd[:2]), 1e-9)
    return np.array([[m[0, 3] + 1e4 * fwd_h[0], m[1, 3] + 1e4 * fwd_h[1], 0.0]])


def _horizon_row(matrix: np.ndarray, far: np.ndarray, size: tuple[int, int]) -> float:
    """Image row of the floor's horizon: ``far`` (``_horizon_point``) seen by camera ``matrix``."""
    px, _ = project(matrix, far, size)
    return float(px[0, 1])
