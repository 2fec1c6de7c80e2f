"""Built-in characters as data: rig definitions (``rigs/model_*.toml``) and the procedural body.

Pure numpy + trimesh (no ``bpy``): this module reads a character definition (bones, body
proportions, colours) and builds a skinned mannequin mesh for it, as arrays. ``character.py``
turns the arrays into Blender objects. Keeping it pure means the body can be checked (closed
parts, weights summing to one, proportions) in the fast test tier.

Frame conventions are the project's (``fva_blender.core``): metres, Z-up, facing -Y, left = +X.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fva_blender.errors import RigError
from fva_blender.retarget.bones import BoneDef, read_bones  # noqa: F401  (BoneDef: part of this API)
from fva_blender.io.checks import quote, toml_table, toml_vec3
from fva_blender.retarget.maps import BUILTIN, definition_path, read_rig_toml, rig_table  # noqa: F401 (BUILTIN: part of this API)



@dataclass(frozen=True)
class CharacterDef:
    """A built-in character: its bones (parents first), body proportions and colours.

    body : the ``[body]`` table (radii and half-widths in metres, see ``rigs/README.md``).
    colors : {part: (r, g, b) linear 0..1} for parts ``skin``, ``top``, ``bottom``, ``shoes``.
    """

    name: str
    bones: tuple[BoneDef, ...]
    body: dict
    colors: dict[str, tuple[float, float, float]]
    path: str = ""
    description: str = ""

    def bone(self, name: str) -> BoneDef:
        for b in self.bones:
            if b.name == name:
                return b
        raise KeyError(name)

    def heads(self) -> dict[str, np.ndarray]:
        return {b.name: b.head for b in self.bones}


def load_definition(name_or_path: str | Path) -> CharacterDef:
    """Read ``rigs/model_a.toml`` (or another character TOML) into a :class:`CharacterDef`."""
    path = definition_path(name_or_path) or Path(name_or_path)
    data, path = read_rig_toml(path)
    bones = read_bones(data, path)
    body = _check_body(data.get("body"), path)
    colors_table = toml_table(data.get("colors", {}), "colors", error=RigError, path=path)
    colors = {}
    for part in COLOR_PARTS:
        value = colors_table.get(part, DEFAULT_COLORS.get(part))
        rgb = toml_vec3(value, f"[colors] {part}", error=RigError, path=path) if value is not None else None
        if rgb is None or min(rgb) < 0 or max(rgb) > 1:
            raise RigError(f"[colors] {part} must be [r, g, b] in 0..1, found {quote(value)}", path=path)
        colors[part] = tuple(float(c) for c in rgb)
    rig = rig_table(data, path)
    return CharacterDef(name=rig.get("name", path.stem), bones=bones, body=dict(body), colors=colors,
                        path=str(path), description=rig.get("description", ""))


def _is_length(x: object) -> bool:
    return not isinstance(x, bool) and isinstance(x, (int, float)) and abs(x) <= 10     # NaN fails too


def _body_value_ok(value: object, shape: tuple) -> bool:
    """``shape``: () a number, (n,) n numbers, (-1, n) at least two rows of n numbers."""
    if shape == ():
        return _is_length(value)
    if not isinstance(value, list):
        return False
    if shape[0] == -1:
        return len(value) >= 2 and all(isinstance(r, list) and len(r) == shape[1] and all(map(_is_length, r))
                                       for r in value)
    return len(value) == shape[0] and all(map(_is_length, value))


def _check_body(body: object, path: Path) -> dict:
    """The ``[body]`` table: every key present, each a finite number or array of the right shape."""
    if not isinstance(body, dict):
        raise RigError("expected a [body] table of proportions", path=path)
    missing = sorted(set(BODY_KEYS) - set(body))
    if missing:
        raise RigError(f"[body] lacks {', '.join(missing)}", path=path)
    for key, shape in BODY_SHAPES.items():
        if not _body_value_ok(body[key], shape):
            want = ("a number" if shape == () else f"rows of {shape[1]} numbers" if shape[0] == -1
                    else f"{shape[0]} numbers")
            raise RigError(f"[body] {key}: expected {want} (metres, magnitude at most 10), found "
                           f"{quote(body[key])}", path=path)
    u = [row[0] for row in body["torso"]]
    if any(b <= a for a, b in zip(u, u[1:])):
        raise RigError(f"[body] torso: the first column u must increase strictly from row to row, "
                       f"found {quote(u)}", path=path)
    return body


COLOR_PARTS = ("skin", "top", "bottom", "shoes", "eye_white", "iris")
# Colours a character file may leave out (files written before the built-ins had eyes).
DEFAULT_COLORS = {"eye_white": [0.95, 0.94, 0.92], "iris": [0.035, 0.022, 0.014]}
BODY_KEYS = ("head_radii", "neck_radius", "torso", "arm_radii", "hand", "leg_radii", "foot")
BODY_SHAPES = {"head_radii": (3,), "neck_radius": (), "torso": (-1, 4), "arm_radii": (5,), "hand": (2,),
               "leg_radii": (5,), "foot": (2,)}


# ----------------------------------------------------------------------------- body mesh

N_AROUND = 32          # vertices per ring: smooth silhouettes at 640x480
WAIST_U = 0.36         # torso height fraction where trousers end and the top begins


@dataclass(frozen=True)
class Body:
    """A skinned mannequin mesh as arrays (rest pose, metres).

    vertices : (V, 3) float. faces : (T, 3) int, outward winding.
    bones : bone names; weights : (V, len(bones)) float32, rows sum to 1.
    material_index : (T,) int into ``materials`` (part names of ``COLOR_PARTS``).
    parts : {part name: (first face, end face)} for checks (each part is a closed surface).
    """

    vertices: np.ndarray
    faces: np.ndarray
    bones: tuple[str, ...]
    weights: np.ndarray
    material_index: np.ndarray
    materials: tuple[str, ...] = COLOR_PARTS
    parts: dict = field(default_factory=dict)


@dataclass
class _Part:
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    weights: dict[str, np.ndarray]           # bone -> (V,) weights
    face_material: np.ndarray                # (T,) index into COLOR_PARTS


def smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    """0 below ``e0``, 1 above ``e1``, a C1 cubic in between."""
    t = np.clip((np.asarray(x, float) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def chain_weights(s: np.ndarray, joints: list[float], blend: float) -> np.ndarray:
    """Weights ``(N, len(joints) + 1)`` of the bones of a chain along a coordinate ``s``.

    Bone ``k`` owns ``joints[k-1] < s < joints[k]``; across each joint the weight passes from one
    bone to the next with a smoothstep of half-width ``blend`` (smooth bends at elbows/knees).
    """
    s = np.asarray(s, float)
    out = np.zeros((len(s), len(joints) + 1))
    cum = np.ones(len(s))
    for k, j in enumerate(joints):
        beyond = smoothstep(j - blend, j + blend, s)
        out[:, k] = cum - beyond
        cum = beyond
    out[:, -1] = cum
    return out


def _section(n: int, exponent: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit superellipse ring ``(cos, sin)``-like coordinates; exponent 2 = ellipse."""
    theta = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    c, s = np.cos(theta), np.sin(theta)
    p = 2.0 / exponent
    return np.sign(c) * np.abs(c) ** p, np.sign(s) * np.abs(s) ** p


def _cap(length: float, n_rings: int) -> tuple[np.ndarray, np.ndarray]:
    """Rings of a quarter-circle cap beyond an end ring: distances past it and radius factors,
    end ring and pole excluded, nearest first."""
    phis = np.linspace(0.0, np.pi / 2, n_rings + 1)[1:-1]
    return length * np.sin(phis), np.cos(phis)


def _tube_faces(n_rings: int, n_around: int) -> np.ndarray:
    """Triangles joining consecutive rings, plus fans to the two poles stored after the rings."""
    i = np.arange(n_rings - 1)[:, None] * n_around
    k = np.arange(n_around)[None]
    a, b = i + k, i + (k + 1) % n_around
    c, d = a + n_around, b + n_around
    quads = np.stack([np.stack([a, b, d], -1), np.stack([a, d, c], -1)], 2).reshape(-1, 3)
    kk = np.arange(n_around)
    p0, p1 = n_rings * n_around, n_rings * n_around + 1
    last = (n_rings - 1) * n_around
    fan0 = np.stack([np.full(n_around, p0), (kk + 1) % n_around, kk], -1)
    fan1 = np.stack([np.full(n_around, p1), last + kk, last + (kk + 1) % n_around], -1)
    return np.vstack([fan0, quads, fan1])


def loft(centers, u_axes, v_axes, half_u, half_v, *, exponent=2.0, cap_start=0.0, cap_end=0.0,
         n_around=N_AROUND, cap_rings=6):
    """A closed tube through ring ``centers (R, 3)``; ring ``i`` spans ``half_u[i] * u_axes[i]``
    and ``half_v[i] * v_axes[i]`` (a superellipse of ``exponent``; 2 = ellipse). Each end gets
    a rounded cap of length ``cap_*`` ending in a pole vertex (0 = flat fan). Returns vertices
    ``(V, 3)``, faces ``(T, 3)`` and ``ring_of (V,)``, the station each vertex belongs to."""
    centers, u_axes, v_axes = (np.asarray(a, float) for a in (centers, u_axes, v_axes))
    half_u, half_v = np.asarray(half_u, float), np.asarray(half_v, float)
    last = len(centers) - 1
    out_s = -(centers[1] - centers[0]) / np.linalg.norm(centers[1] - centers[0])
    out_e = (centers[-1] - centers[-2]) / np.linalg.norm(centers[-1] - centers[-2])
    d_s, f_s = _cap(cap_start, cap_rings) if cap_start > 0 else (np.zeros(0), np.zeros(0))
    d_e, f_e = _cap(cap_end, cap_rings) if cap_end > 0 else (np.zeros(0), np.zeros(0))
    station = np.r_[np.zeros(len(d_s), int), np.arange(last + 1), np.full(len(d_e), last)]
    factor = np.r_[f_s[::-1], np.ones(last + 1), f_e]
    shift = np.r_[d_s[::-1][:, None] * out_s, np.zeros((last + 1, 3)), d_e[:, None] * out_e]
    ring_c = centers[station] + shift
    ring_u = u_axes[station] * (half_u[station] * factor)[:, None]
    ring_v = v_axes[station] * (half_v[station] * factor)[:, None]
    cu, cv = _section(n_around, exponent)
    verts = ring_c[:, None] + cu[None, :, None] * ring_u[:, None] + cv[None, :, None] * ring_v[:, None]
    poles = np.array([centers[0] + out_s * cap_start, centers[-1] + out_e * cap_end])
    verts = np.vstack([verts.reshape(-1, 3), poles])
    ring_of = np.r_[np.repeat(station, n_around), 0, last]
    return verts, _tube_faces(len(station), n_around), ring_of


def _pchip(knots, values, x) -> np.ndarray:
    from scipy.interpolate import PchipInterpolator  # smooth, no overshoot between knots
    return PchipInterpolator(np.asarray(knots, float), np.asarray(values, float), axis=0)(x)


def _frames(tangents: np.ndarray, hint) -> tuple[np.ndarray, np.ndarray]:
    """Ring axes: ``u`` = ``hint`` made perpendicular to each tangent, ``v = t x u``."""
    t = tangents / np.linalg.norm(tangents, axis=-1, keepdims=True)
    h = np.broadcast_to(np.asarray(hint, float), t.shape)
    u = h - np.sum(h * t, axis=-1, keepdims=True) * t
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return u, np.cross(t, u)


def _signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.sum(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6.0)


def _part(name, verts, faces, weights, material, face_material=None) -> _Part:
    """A part with outward winding; ``weights`` {bone: (V,)}, ``material`` a COLOR_PARTS name."""
    faces = np.asarray(faces, np.int64)
    if _signed_volume(verts, faces) < 0:
        faces = faces[:, ::-1].copy()
    if face_material is None:
        face_material = np.full(len(faces), COLOR_PARTS.index(material))
    return _Part(name, np.asarray(verts, float), faces, weights, face_material)


def _polyline(points: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points along a joint polyline at chain coordinate ``s`` (joint k sits at s = k)."""
    k = np.clip(np.floor(s).astype(int), 0, len(points) - 2)
    t = (s - k)[:, None]
    return points[k] * (1 - t) + points[k + 1] * t


def _limb(name, points, bones, radii, hint, depth_ratio, material, n_rings=40, blend=0.12, root_cap=1.0):
    """A limb tube from joint 0 to joint 2 of ``points (3, 3)``; ball caps centred on the end
    joints (so the limb can swing about them without gaps) and a smooth blend at the middle.
    ``root_cap`` < 1 flattens the cap at joint 0 (a raised arm's cap would poke above the
    shoulder line otherwise)."""
    s = np.linspace(0.0, 2.0, n_rings)
    centers = _polyline(points, s)
    r = _pchip([0, 0.5, 1.0, 1.45, 2.0], radii, s)
    tangents = np.gradient(centers, axis=0)
    u, v = _frames(tangents, hint)
    verts, faces, ring = loft(centers, u, v, r, r * depth_ratio, cap_start=root_cap * r[0], cap_end=r[-1])
    w = chain_weights(s[ring], [1.0], blend)
    return _part(name, verts, faces, {bones[0]: w[:, 0], bones[1]: w[:, 1]}, material)


def _torso(defn: CharacterDef, body: dict) -> _Part:
    h = defn.heads()
    prof = np.asarray(body["torso"], float)
    z0 = h["mixamorig:LeftUpLeg"][2] - 0.6 * body["leg_radii"][0]
    z1 = h["mixamorig:Neck"][2]
    u = np.linspace(0.0, 1.0, 44)
    hw, hd, fwd = _pchip(prof[:, 0], prof[:, 1:], u).T
    centers = np.c_[np.zeros_like(u), -fwd + h["mixamorig:Hips"][1], z0 + u * (z1 - z0)]
    ax = np.tile([1.0, 0, 0], (len(u), 1))
    ay = np.tile([0, 1.0, 0], (len(u), 1))
    verts, faces, ring = loft(centers, ax, ay, hw, hd, exponent=2.3, cap_start=0.045, cap_end=0.03)
    spine = ["mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2", "mixamorig:Neck"]
    w = chain_weights(verts[:, 2], [h[b][2] for b in spine[1:]], 0.04)
    weights = {b: w[:, k] for k, b in enumerate(spine)}
    # The upper outer chest follows the clavicles a little, so shrugs move the shoulder line.
    z_sh = h["mixamorig:LeftShoulder"][2]
    shoulder = 0.7 * smoothstep(0.08, 0.17, np.abs(verts[:, 0])) * smoothstep(z_sh - 0.14, z_sh - 0.03, verts[:, 2])
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        ws = shoulder * (np.sign(verts[:, 0]) == sign)
        for b in spine:
            weights[b] = weights[b] * (1 - ws)
        weights[f"mixamorig:{side}Shoulder"] = ws
    top = u[ring[faces[:, 0]]] >= WAIST_U
    face_mat = np.where(top, COLOR_PARTS.index("top"), COLOR_PARTS.index("bottom"))
    return _part("torso", verts, faces, weights, "top", face_mat)


def _hand(defn: CharacterDef, body: dict, side: str) -> list[_Part]:
    hand, mid = defn.bone(f"mixamorig:{side}Hand"), defn.bone(f"mixamorig:{side}HandMiddle1")
    half_w, half_t = body["hand"]
    t = np.linspace(0.0, 1.0, 18)
    centers = hand.head[None] + t[:, None] * (mid.tail - hand.head)[None]
    wf, tf = _pchip([0, 0.25, 0.55, 0.8, 1.0], [[0.72, 0.9], [1.0, 1.0], [1.0, 0.85], [0.85, 0.62], [0.7, 0.5]], t).T
    u, v = _frames(np.gradient(centers, axis=0), [0, 0, 1.0])   # u: thickness (palm down), v: width
    verts, faces, ring = loft(centers, u, v, half_t * tf, half_w * wf, exponent=2.6,
                              cap_start=0.7 * half_t, cap_end=0.8 * half_t)
    along = (verts - hand.head) @ ((mid.tail - hand.head) / np.linalg.norm(mid.tail - hand.head))
    w = chain_weights(along, [float(np.linalg.norm(mid.head - hand.head))], 0.015)
    palm = _part(f"{side}_hand", verts, faces, {hand.name: w[:, 0], mid.name: w[:, 1]}, "skin")
    # Thumb: a short capsule forward (-Y) of the palm, angled toward the fingers.
    d = (mid.head - hand.head) / np.linalg.norm(mid.head - hand.head)
    base = hand.head + 0.3 * (mid.head - hand.head) + np.array([0, -0.7 * half_w, -0.4 * half_t])
    tip = base + 0.065 * (0.55 * d + np.array([0, -0.55, -0.2]))
    tc = base[None] + np.linspace(0, 1, 8)[:, None] * (tip - base)[None]
    tu, tv = _frames(np.gradient(tc, axis=0), [0, 0, 1.0])
    rr = np.full(8, 0.55 * half_t + 0.004)
    tverts, tfaces, _ = loft(tc, tu, tv, rr, rr * 1.1, cap_start=rr[0], cap_end=rr[-1], n_around=16)
    thumb = _part(f"{side}_thumb", tverts, tfaces, {hand.name: np.ones(len(tverts))}, "skin")
    return [palm, thumb]


def _foot(defn: CharacterDef, body: dict, side: str) -> _Part:
    foot, toe = defn.bone(f"mixamorig:{side}Foot"), defn.bone(f"mixamorig:{side}ToeBase")
    half_w, ankle_h = body["foot"]
    heel_y = foot.head[1] + 0.035
    tip_y = toe.tail[1] - 0.005
    t = np.linspace(0.0, 1.0, 28)
    wf, hf = _pchip([0, 0.2, 0.45, 0.75, 1.0], [[0.72, 0.78], [0.85, 1.0], [1.0, 0.78], [1.0, 0.46], [0.8, 0.4]], t).T
    height = ankle_h * hf
    centers = np.c_[np.full_like(t, foot.head[0]), heel_y + t * (tip_y - heel_y), height / 2]
    ax = np.tile([1.0, 0, 0], (len(t), 1))
    az = np.tile([0, 0, 1.0], (len(t), 1))
    verts, faces, _ = loft(centers, ax, az, half_w * wf, height / 2, exponent=3.0,
                           cap_start=0.022, cap_end=0.022)
    verts[:, 2] = np.maximum(verts[:, 2], 0.0)  # flat sole on the floor
    w = chain_weights(-verts[:, 1], [-toe.head[1]], 0.02)
    return _part(f"{side}_foot", verts, faces, {foot.name: w[:, 0], toe.name: w[:, 1]}, "shoes")


def _ellipsoid(center, radii, subdivisions=3) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(sphere.vertices) * np.asarray(radii) + np.asarray(center), np.asarray(sphere.faces)


def _head(defn: CharacterDef, body: dict) -> list[_Part]:
    head, top = defn.bone("mixamorig:Head"), defn.bone("mixamorig:HeadTop_End")
    rx, ry, rz = body["head_radii"]
    # The skull sits a little forward of the neck, which joins it at the back (as in people).
    center = np.array([head.head[0], head.head[1] - 0.12 * ry, top.head[2] - rz])
    verts, faces = _ellipsoid(center, (rx, ry, rz), subdivisions=4)
    local = verts - center
    below = np.clip(-local[:, 2] / rz, 0, 1)
    local[:, 0] *= 1 - 0.15 * below ** 1.5          # narrower toward the jaw
    verts = center + local
    solid = lambda name, v, f: _part(name, v, f, {head.name: np.ones(len(v))}, "skin")  # noqa: E731
    parts = [solid("head", verts, faces)]
    jv, jf = _ellipsoid(center + np.array([0, -0.42 * ry, -0.5 * rz]), (0.62 * rx, 0.55 * ry, 0.45 * rz))
    parts.append(solid("jaw", jv, jf))
    nv, nf = _ellipsoid(center + np.array([0, -0.95 * ry, -0.16 * rz]), (0.12 * rx, 0.2 * ry, 0.28 * rz), 2)
    parts.append(solid("nose", nv, nf))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        ev, ef = _ellipsoid(center + np.array([sign * 0.96 * rx, 0.08 * ry, -0.12 * rz]),
                            (0.13 * rx, 0.22 * ry, 0.28 * rz), subdivisions=2)
        parts.append(solid(f"{side}_ear", ev, ef))
    neck, hb = defn.bone("mixamorig:Neck"), head
    a, b = neck.head - np.array([0, 0, 0.03]), hb.head + np.array([0, 0, 0.04])
    s = np.linspace(0, 1, 12)
    nc = a[None] + s[:, None] * (b - a)[None]
    nu, nvx = _frames(np.gradient(nc, axis=0), [1.0, 0, 0])
    r = body["neck_radius"] * (1.08 - 0.12 * s)
    vv, ff, _ = loft(nc, nu, nvx, r, r * 1.05, cap_start=0.01, cap_end=0.01)
    w = chain_weights(vv[:, 2], [hb.head[2]], 0.02)
    parts.append(_part("neck", vv, ff, {neck.name: w[:, 0], hb.name: w[:, 1]}, "skin"))
    return parts


EYE_RADIUS = 0.20          # eyeball radius, in head half-widths (a little larger than life: reads at 640x480)
IRIS_RADIUS = 0.45         # iris radius, in eyeball radii
_FORWARD = np.array([0.0, -1.0, 0.0])


def _eyes(defn: CharacterDef, body: dict) -> list[_Part]:
    """An eyeball and an iris per eye bone, centred on the bone's head so that turning the bone
    turns the eye in place; the iris sits on the eyeball's front (the rest facing, -Y).

    The eye bones' heads (``rigs/model_*.toml``) sit a third of an eyeball radius behind the face,
    so most of each eyeball shows. Rigs without eye bones get no eyes.
    """
    r = EYE_RADIUS * body["head_radii"][0]
    ri = IRIS_RADIUS * r
    parts = []
    for side in ("Left", "Right"):
        try:
            eye = defn.bone(f"mixamorig:{side}Eye")
        except KeyError:
            continue
        ev, ef = _ellipsoid(eye.head, (r, r, r), subdivisions=3)
        parts.append(_part(f"{side.lower()}_eye", ev, ef, {eye.name: np.ones(len(ev))}, "eye_white"))
        iv, if_ = _ellipsoid(eye.head + (r - 0.6 * ri) * _FORWARD, (ri, ri, ri), subdivisions=2)
        parts.append(_part(f"{side.lower()}_iris", iv, if_, {eye.name: np.ones(len(iv))}, "iris"))
    return parts


def build_body(defn: CharacterDef) -> Body:
    """The mannequin of ``defn`` in its rest pose: torso, neck, head with eyes, arms, hands, legs, feet."""
    body, h = defn.body, defn.heads()
    parts = [_torso(defn, body), *_head(defn, body), *_eyes(defn, body)]
    for side in ("Left", "Right"):
        arm = [f"mixamorig:{side}{b}" for b in ("Arm", "ForeArm", "Hand")]
        parts.append(_limb(f"{side}_arm", np.array([h[b] for b in arm]), arm[:2], body["arm_radii"],
                           [0, 0, 1.0], 0.9, "top", root_cap=0.55))
        leg = [f"mixamorig:{side}{b}" for b in ("UpLeg", "Leg", "Foot")]
        parts.append(_limb(f"{side}_leg", np.array([h[b] for b in leg]), leg[:2], body["leg_radii"],
                           [1.0, 0, 0], 0.95, "bottom", n_rings=48))
        parts.extend(_hand(defn, body, side))
        parts.append(_foot(defn, body, side))
    return _assemble(parts, [b.name for b in defn.bones])


def _assemble(parts: list[_Part], bone_order: list[str]) -> Body:
    used = [b for b in bone_order if any(b in p.weights for p in parts)]
    col = {b: k for k, b in enumerate(used)}
    verts, faces, mats, weights, spans = [], [], [], [], {}
    n_v = n_f = 0
    for p in parts:
        w = np.zeros((len(p.vertices), len(used)), np.float32)
        for b, wb in p.weights.items():
            w[:, col[b]] += wb
        w /= w.sum(axis=1, keepdims=True)
        verts.append(p.vertices), faces.append(p.faces + n_v), mats.append(p.face_material), weights.append(w)
        key = p.name if p.name not in spans else f"{p.name}_{len(spans)}"
        spans[key] = (n_f, n_f + len(p.faces))
        n_v += len(p.vertices)
        n_f += len(p.faces)
    return Body(vertices=np.vstack(verts), faces=np.vstack(faces), bones=tuple(used),
                weights=np.vstack(weights), material_index=np.concatenate(mats), parts=spans)
