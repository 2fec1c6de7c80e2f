"""The stage a character is filmed on: world colour, floor, lights, camera, resolution and fps.

Framing is computed in numpy from the character's joint positions (world metres, Z-up, ``(F, J, 3)``)
and only then written into Blender, so the same numbers drive the Blender camera and the OpenCV
fast path. Camera presets are relative to the walk: ``side`` looks at the character's left side,
``front`` at its face, ``three-quarter`` from 45 degrees front-left, ``viewer`` from a given eye
position. A following camera keeps its distance to the (smoothed) hips, moving horizontally only.

Colours are given display-referred (sRGB, 0-1) and converted to Blender's linear values, so with
the ``Standard`` view transform a world of ``(0.8, 0.8, 0.8)`` renders as pixel value 204.
"""
from __future__ import annotations

from dataclasses import dataclass

from fva_blender.blender import session  # first: the one module that imports bpy itself

import bpy
import numpy as np
from fva_blender.errors import RenderError

CAMERA_PRESETS = ("side", "front", "three-quarter", "viewer")
SENSOR_WIDTH_MM = 36.0
MARGIN = 0.10                           # room around the joints (head top, capsule radius), in heights
FLOOR_STRIP = -0.10                     # floor shown below the feet, in heights (negative z)
# The floor's far edge must sit within a pixel of the horizon, or a seam of sky shows under it
# (at 200 m it was a 1-pixel line at 160x120, which the video checks read as foreground).
FLOOR_SIZE_M = 10_000.0
FLOOR_LIT = (0.50, 0.50, 0.50)          # floor base colour for Cycles/EEVEE (sRGB)
AMBIENT = 0.35                          # world light strength for non-camera rays
FOLLOW_SMOOTH_S = 0.6                   # Gaussian sigma of the follow camera's path (seconds)


@dataclass(frozen=True)
class StageSpec:
    """How a clip is filmed.

    resolution : (width, height) pixels, both even (H.264 4:2:0 needs it).
    camera : one of ``CAMERA_PRESETS``.
    follow : the camera follows the hips horizontally; otherwise it is fixed and frames the path.
    eye_m : camera position (3,) in world metres for ``camera="viewer"``.
    background : world colour, sRGB 0-1.  floor : draw a floor at z = 0.  floor_colour : sRGB 0-1.
    lens_mm : focal length with a 36 mm wide sensor (50 mm ~ 40 degrees horizontal).
    """

    resolution: tuple[int, int] = (640, 480)
    fps: float = 30.0
    camera: str = "side"
    follow: bool = True
    eye_m: tuple[float, float, float] | None = None
    background: tuple[float, float, float] = (0.80, 0.80, 0.82)
    floor: bool = True
    floor_colour: tuple[float, float, float] = (0.85, 0.85, 0.85)
    lens_mm: float = 50.0


def srgb_to_linear(c) -> np.ndarray:
    """sRGB display values (0-1) to scene-linear, the inverse of Blender's Standard view transform."""
    c = np.asarray(c, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def check_resolution(resolution) -> tuple[int, int]:
    """``(W, H)`` as ints; ``RenderError`` unless both are positive and even."""
    try:
        w, h = (int(v) for v in resolution)
    except (TypeError, ValueError):
        raise RenderError(f"resolution must be two whole numbers (WIDTHxHEIGHT), got {resolution!r}") from None
    if w < 16 or h < 16 or w > 8192 or h > 8192:
        raise RenderError(f"resolution {w}x{h} is out of range; expected 16..8192 pixels per side")
    if w % 2 or h % 2:
        raise RenderError(f"resolution {w}x{h} has an odd side; H.264 (yuv420p) needs even width and height")
    return w, h


# ---------------------------------------------------------------- framing (numpy only)

def walk_heading(root_xy: np.ndarray) -> np.ndarray:
    """Unit horizontal direction ``(2,)`` of travel, or -Y (the rest facing) for an in-place clip."""
    d = root_xy[-1] - root_xy[0]
    if np.linalg.norm(d) < 0.3:
        return np.array([0.0, -1.0])
    return d / np.linalg.norm(d)


def view_direction(preset: str, heading: np.ndarray) -> np.ndarray:
    """Horizontal unit vector ``(2,)`` the camera looks along for a preset."""
    left = np.array([-heading[1], heading[0]])           # the character's left (+X for heading -Y)
    towards_camera = {"side": left, "front": heading, "three-quarter": heading + left}[preset]
    return -towards_camera / np.linalg.norm(towards_camera)


def smooth_path(xy: np.ndarray, fps: float, sigma_s: float = FOLLOW_SMOOTH_S) -> np.ndarray:
    """Gaussian-smoothed ``(F, 2)`` path; removes the hips' step-by-step sway from a follow camera."""
    from scipy.ndimage import gaussian_filter1d

    if len(xy) < 3:
        return xy.copy()
    return gaussian_filter1d(xy, sigma=max(sigma_s * fps, 1e-3), axis=0, mode="nearest")


def tan_half_fov(spec: StageSpec) -> tuple[float, float]:
    """tan of half the horizontal and vertical field of view (sensor fit horizontal)."""
    w, h = spec.resolution
    t_h = SENSOR_WIDTH_MM / 2 / spec.lens_mm
    return t_h, t_h * h / w


def _vertical_window(joints: np.ndarray, height_m: float) -> tuple[float, float]:
    """Lowest and highest z (metres) the shot must show: the figure, a margin, a strip of floor."""
    margin = MARGIN * height_m
    lo = min(FLOOR_STRIP * height_m, float(joints[..., 2].min()) - margin)
    hi = max(1.08 * height_m, float(joints[..., 2].max()) + margin)
    return lo, hi


def fit_distance(joints: np.ndarray, centre_xy: np.ndarray, view: np.ndarray, z_eye: float, half_z: float,
                 height_m: float, t_h: float, t_v: float) -> float:
    """Smallest camera distance from ``centre_xy (F, 2)`` along ``-view`` that keeps every joint in shot.

    A joint ``a`` metres beyond the centre (along the view) is at depth ``d + a``; it fits when its
    lateral and vertical offsets (plus a margin) are within ``(d + a) * tan(half fov)``.
    """
    right = np.array([view[1], -view[0]])
    rel = joints[..., :2] - centre_xy[:, None, :]              # (F, J, 2)
    along, lateral = rel @ view, rel @ right
    margin = MARGIN * height_m
    need_v = (np.maximum(np.abs(joints[..., 2] - z_eye), half_z) + margin) / t_v - along
    need_h = (np.abs(lateral) + margin) / t_h - along
    return float(max(need_v.max(), need_h.max()))


def camera_path(spec: StageSpec, joints: np.ndarray, height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera positions ``(F, 3)`` and look-at points ``(F, 3)`` in world metres.

    joints : ``(F, J, 3)`` world joint positions of the character (joint 0 = hips). The camera
    looks horizontally from the middle of the vertical window the clip needs (floor strip to the
    highest raised hand), at the distance where every joint of every frame is in shot.
    """
    root_xy = joints[:, 0, :2]
    n = len(joints)
    t_h, t_v = tan_half_fov(spec)
    lo, hi = _vertical_window(joints, height_m)
    z_eye = 0.5 * (lo + hi)
    if spec.camera == "viewer":
        if spec.eye_m is None:
            raise RenderError("camera 'viewer' needs an eye position (x, y, z) in metres")
        eye = np.broadcast_to(np.asarray(spec.eye_m, float), (n, 3)).copy()
        track = smooth_path(root_xy, spec.fps) if spec.follow else np.broadcast_to(root_xy.mean(0), (n, 2))
        return eye, np.c_[track, viewer_aim_z(eye, track, height_m)]
    view = view_direction(spec.camera, walk_heading(root_xy))
    if spec.follow:
        track = smooth_path(root_xy, spec.fps)
    else:
        # Centre the path's lateral extent; the distance fit below handles its depth.
        right = np.array([view[1], -view[0]])
        lateral = root_xy @ right
        track = np.broadcast_to(root_xy.mean(0) + (0.5 * (lateral.max() + lateral.min()) - lateral.mean()) * right,
                                (n, 2)).copy()
    d = fit_distance(joints, track, view, z_eye, 0.5 * (hi - lo) - MARGIN * height_m, height_m, t_h, t_v)
    eye = np.c_[track - d * view, np.full(n, z_eye)]
    return eye, np.c_[track, np.full(n, z_eye)]


def viewer_aim_z(eye: np.ndarray, track_xy: np.ndarray, height_m: float) -> np.ndarray:
    """``(F,)`` height a viewer camera aims at above ``track_xy``: the bisector of the directions to
    the figure's feet and head top, so a close viewer (a seated participant) sees the face and the
    feet equally far from the frame edges, not a fixed body height with the head cut off."""
    dh = np.maximum(np.hypot(*(track_xy - eye[:, :2]).T), 1e-3)
    lo = np.arctan2(-eye[:, 2], dh)
    hi = np.arctan2(height_m - eye[:, 2], dh)
    return eye[:, 2] + dh * np.tan(0.5 * (lo + hi))


def look_at_quaternions(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``(F, 4)`` wxyz world rotations of a Blender camera (looks down its -Z, +Y up) at ``target``."""
    from fva_blender.core import rotations as rot

    fwd = target - eye
    fwd /= np.linalg.norm(fwd, axis=-1, keepdims=True)
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(fwd, up)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(x, fwd)
    m = np.stack([x, y, -fwd], axis=-1)                  # columns: camera X, Y, Z in world axes
    return rot.make_continuous(rot.from_matrix(m))


# ---------------------------------------------------------------- Blender objects

def _link(ob: bpy.types.Object, scene: bpy.types.Scene) -> bpy.types.Object:
    scene.collection.objects.link(ob)
    return ob


def material(name: str, colour, *, emission: float = 0.0, roughness: float = 0.6,
             lit_colour=None) -> bpy.types.Material:
    """A material for Workbench (viewport colour ``colour``) and Cycles/EEVEE (node base colour
    ``lit_colour``, default the same), both sRGB 0-1."""
    lin = srgb_to_linear(colour)
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = (*lin, 1.0)
    mat.roughness = roughness
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (*srgb_to_linear(colour if lit_colour is None else lit_colour), 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    if emission > 0:
        bsdf.inputs["Emission Color"].default_value = (*lin, 1.0)
        bsdf.inputs["Emission Strength"].default_value = emission
    return mat


def key_object(ob: bpy.types.Object, path: str, values: np.ndarray, frame_start: int) -> None:
    """Key ``ob.<path>`` every frame from ``values (F, n)`` in bulk (linear interpolation)."""
    n_frames, width = values.shape
    if ob.animation_data is None or ob.animation_data.action is None:
        ob.animation_data_create()
        ob.animation_data.action = bpy.data.actions.new(f"{ob.name}Action")
    act = ob.animation_data.action
    co = np.empty((n_frames, 2), np.float32)
    co[:, 0] = np.arange(frame_start, frame_start + n_frames)
    for c in range(width):
        # Creates the slot, layer and strip of a 5.0 slotted action and assigns the slot.
        fc = act.fcurve_ensure_for_datablock(ob, path, index=c)
        fc.keyframe_points.add(n_frames)
        co[:, 1] = values[:, c]
        fc.keyframe_points.foreach_set("co", co.ravel())
        fc.keyframe_points.foreach_set("interpolation", np.ones(n_frames, np.int32))
        fc.update()


def add_camera(scene: bpy.types.Scene, spec: StageSpec, eye: np.ndarray, target: np.ndarray,
               frame_start: int = 1) -> bpy.types.Object:
    """The scene camera, keyed every frame when it moves (otherwise static)."""
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = spec.lens_mm
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.sensor_width = SENSOR_WIDTH_MM
    cam_data.clip_start, cam_data.clip_end = 0.1, FLOOR_SIZE_M
    cam = _link(bpy.data.objects.new("Camera", cam_data), scene)
    cam.rotation_mode = "QUATERNION"
    quats = look_at_quaternions(eye, target)
    cam.location, cam.rotation_quaternion = eye[0], quats[0]
    if np.ptp(eye, axis=0).max() > 1e-6 or np.ptp(quats, axis=0).max() > 1e-6:
        key_object(cam, "location", eye, frame_start)
        key_object(cam, "rotation_quaternion", quats, frame_start)
    scene.camera = cam
    return cam


def add_floor(scene: bpy.types.Scene, spec: StageSpec, centre_xy: np.ndarray,
              size_m: float = FLOOR_SIZE_M) -> bpy.types.Object:
    """A square floor at z = 0 centred under the walk."""
    half = size_m / 2
    mesh = bpy.data.meshes.new("Floor")
    mesh.from_pydata([(-half, -half, 0), (half, -half, 0), (half, half, 0), (-half, half, 0)], [], [(0, 1, 2, 3)])
    floor = _link(bpy.data.objects.new("Floor", mesh), scene)
    floor.location = (float(centre_xy[0]), float(centre_xy[1]), 0.0)
    # Workbench's studio light renders a horizontal floor much darker than the path tracers do.
    mesh.materials.append(material("Floor", spec.floor_colour, roughness=0.9, lit_colour=FLOOR_LIT))
    return floor


def add_lights(scene: bpy.types.Scene, heading_xy: np.ndarray) -> list[bpy.types.Object]:
    """Soft key and fill suns (Cycles/EEVEE; Workbench uses its studio light instead)."""
    lights = []
    yaw = float(np.arctan2(heading_xy[1], heading_xy[0]))
    suns = (("Key", 1.2, 15.0, 50.0, 35.0), ("Fill", 0.35, 40.0, 25.0, -70.0))   # W/m2, angle, elevation, azimuth
    for name, energy, angle_deg, elev_deg, az_deg in suns:
        data = bpy.data.lights.new(name, "SUN")
        data.energy = energy
        data.angle = np.radians(angle_deg)
        ob = _link(bpy.data.objects.new(name, data), scene)
        # Sun points down its -Z: tilt it from straight down, then turn it to come from the front side.
        ob.rotation_euler = (np.radians(90.0 - elev_deg), 0.0, yaw + np.radians(90.0 + az_deg))
        lights.append(ob)
    return lights


def studio_world(background) -> bpy.types.World:
    """A world seen by the camera as ``background`` (sRGB) that lights the scene only softly.

    Workbench draws ``world.color``. For Cycles/EEVEE, camera rays see the background colour at
    full strength while other rays see it at ``AMBIENT`` strength, so a light studio background
    does not flood the character and floor with light.
    """
    lin = (*srgb_to_linear(background), 1.0)
    world = bpy.data.worlds.new("Studio")
    world.color = lin[:3]
    nodes, links = world.node_tree.nodes, world.node_tree.links
    seen = nodes.get("Background")
    seen.inputs["Color"].default_value = lin
    ambient = nodes.new("ShaderNodeBackground")
    ambient.inputs["Color"].default_value = lin
    ambient.inputs["Strength"].default_value = AMBIENT
    mix = nodes.new("ShaderNodeMixShader")
    path = nodes.new("ShaderNodeLightPath")
    links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    links.new(ambient.outputs["Background"], mix.inputs[1])
    links.new(seen.outputs["Background"], mix.inputs[2])
    links.new(mix.outputs["Shader"], nodes.get("World Output").inputs["Surface"])
    return world


def setup_stage(scene: bpy.types.Scene, spec: StageSpec, joints: np.ndarray, height_m: float,
                frame_start: int = 1, camera_m: tuple[np.ndarray, np.ndarray] | None = None) -> bpy.types.Object:
    """World, floor, lights, camera, resolution, fps and frame range for a clip; returns the camera.

    joints : ``(F, J, 3)`` world joint positions over the clip (joint 0 = hips), metres.
    height_m : the character's standing height, sets the framing.
    camera_m : camera positions and look-at points ``(F, 3)`` each, when the caller framed the shot
        itself (a group of agents, ``framing.group_camera``); default ``camera_path``.
    """
    w, h = check_resolution(spec.resolution)
    if spec.camera not in CAMERA_PRESETS:
        raise RenderError(f"unknown camera '{spec.camera}'; expected one of {', '.join(CAMERA_PRESETS)}")
    joints = np.asarray(joints, float)
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = w, h, 100
    r.pixel_aspect_x = r.pixel_aspect_y = 1.0
    session.set_fps(spec.fps, scene)
    session.set_frame_range(frame_start, len(joints), scene)
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure, scene.view_settings.gamma = 0.0, 1.0
    r.film_transparent = False
    scene.world = studio_world(spec.background)
    if spec.floor:
        add_floor(scene, spec, joints[:, 0, :2].mean(axis=0))
    add_lights(scene, walk_heading(joints[:, 0, :2]))
    eye, target = camera_path(spec, joints, height_m) if camera_m is None else camera_m
    return add_camera(scene, spec, eye, target, frame_start)


def projection_matrices(scene: bpy.types.Scene, frames: range | list[int]) -> np.ndarray:
    """``(F, 4, 4)`` world -> clip matrices of the scene camera at the given Blender frames.

    ``pixel = ((x/w + 1) / 2 * W, (1 - y/w) / 2 * H)`` for ``(x, y, _, w) = P @ (X, 1)``; this is
    what Blender's renderer uses (checked against renders in the tests).
    """
    cam = scene.camera
    w, h = scene.render.resolution_x, scene.render.resolution_y
    out = []
    current = scene.frame_current
    for f in frames:
        scene.frame_set(int(f))
        depsgraph = bpy.context.evaluated_depsgraph_get()
        proj = np.array(cam.calc_matrix_camera(depsgraph, x=w, y=h))
        out.append(proj @ np.array(cam.matrix_world.inverted()))
    scene.frame_set(current)
    return np.stack(out)
