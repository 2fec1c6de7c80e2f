"""Joint name maps: which joint of a skeleton plays which canonical role.

The knowledge lives in ``rigs/*.toml`` (``[rig]``, ``[joints]``, ``[tips]``, optional ``[[bones]]``);
this module reads it, matches names after normalising them (case, ``mixamorig:``/``Beta:``-style
prefixes, separators), and picks the map that fits a skeleton.
"""
from __future__ import annotations

import functools
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import RigError
from fva_blender.retarget.humanoid import CANONICAL_JOINTS, REQUIRED_JOINTS

RIGS_DIR = Path(__file__).resolve().parents[2] / "rigs"
TIP_END = "end"        # the direction runs to the joint's End Site
TIP_PARENT = "parent"  # the direction continues the parent -> joint segment
TIP_REST = "rest"      # no usable tip: the joint's rest frame already is the canonical T-pose's


@functools.lru_cache(maxsize=4096)
def normalize_name(name: str) -> str:
    """``'mixamorig:LeftUpLeg'`` -> ``'leftupleg'``: drop a namespace prefix, case and separators."""
    base = re.split(r"[:|]", name)[-1]
    return re.sub(r"[^0-9a-z]", "", base.lower())


@dataclass(frozen=True)
class RigMap:
    """A name map from one rig TOML.

    joints : {canonical joint: joint name in the rig}.
    tips : {canonical joint: joint name | "end" | "parent"} overriding how a segment's direction
        is measured (default: to the next mapped canonical child).
    up_axis : "y" (BVH files) or "z" (Blender armatures).
    unit_scale_m : metres per unit of the rig's files (None when unknown).
    rest_frames : canonical joints whose rest frame is taken as the canonical one (``[rig]
        rest_frames``; like tip "rest", but the tip still says where the segment ends).
    """

    name: str
    joints: dict[str, str]
    tips: dict[str, str] = field(default_factory=dict)
    up_axis: str = "z"
    unit_scale_m: float | None = None
    description: str = ""
    path: str = ""
    data: dict = field(default_factory=dict, repr=False, compare=False)
    rest_frames: frozenset[str] = frozenset()

    def uses_rest_frame(self, canonical: str) -> bool:
        """Whether ``canonical``'s rest frame is the canonical one (no direction alignment)."""
        return canonical in self.rest_frames or self.tips.get(canonical) == TIP_REST

    def is_y_up(self, meta: dict) -> bool:
        """Whether a motion with this ``meta`` is Y-up: the file format decides (a BVH is Y-up
        whatever its joint names, and ``read_bvh`` records it); the map's axis is the fallback."""
        return meta.get("up_axis", self.up_axis) == "y"

    def resolve(self, skeleton: Skeleton, *, where: str = "") -> dict[str, int]:
        """{canonical joint: joint index} for ``skeleton``; ``RigError`` listing missing required joints."""
        lookup = {normalize_name(n): i for i, n in enumerate(skeleton.names)}
        found = {c: lookup[normalize_name(n)] for c, n in self.joints.items() if normalize_name(n) in lookup}
        missing = sorted(REQUIRED_JOINTS - set(found), key=CANONICAL_JOINTS.index)
        if missing:
            names = ", ".join(f"{c} ({self.joints.get(c, 'unmapped')})" for c in missing)
            raise RigError(f"skeleton does not fit rig map '{self.name}': missing required joints {names}",
                           path=where or None)
        return found

    def tip_index(self, canonical: str, skeleton: Skeleton) -> int | str | None:
        """Joint index named by ``[tips]``, or "end"/"parent", or None when not set or not found."""
        tip = self.tips.get(canonical)
        if tip is None or tip in (TIP_END, TIP_PARENT, TIP_REST):
            return tip
        lookup = {normalize_name(n): i for i, n in enumerate(skeleton.names)}
        return lookup.get(normalize_name(tip))


def _rig_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml":
        return p
    return RIGS_DIR / f"{name_or_path}.toml"


def read_rig_toml(name_or_path: str | Path) -> tuple[dict, Path]:
    """Parsed TOML of a rig definition (cached per file and modification time)."""
    path = _rig_path(name_or_path).resolve()
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in RIGS_DIR.glob("*.toml")))
        raise RigError(f"no rig definition '{name_or_path}' (known: {known})", path=path)
    return _parse_toml(path, path.stat().st_mtime_ns), path


@functools.lru_cache(maxsize=64)
def _parse_toml(path: Path, mtime_ns: int) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise RigError(f"malformed TOML: {exc}", path=path) from None


def load_map(name_or_path: str | Path) -> RigMap:
    """The name map of ``rigs/<name>.toml`` (or a TOML path). A rig file may borrow another's
    map with ``[rig] map = "mixamo"``."""
    data, path = read_rig_toml(name_or_path)
    rig = data.get("rig", {})
    if "joints" not in data and "map" in rig:
        base = load_map(rig["map"])
        return RigMap(name=rig.get("name", path.stem), joints=base.joints, tips=base.tips,
                      up_axis=rig.get("up_axis", base.up_axis),
                      unit_scale_m=rig.get("unit_scale_m", base.unit_scale_m),
                      description=rig.get("description", base.description), path=str(path), data=data,
                      rest_frames=base.rest_frames)
    joints = data.get("joints")
    if not isinstance(joints, dict):
        raise RigError("expected a [joints] table mapping canonical joints to joint names", path=path)
    unknown = sorted(set(joints) - set(CANONICAL_JOINTS))
    if unknown:
        raise RigError(f"[joints] has unknown canonical joints {unknown}; expected some of "
                       + ", ".join(CANONICAL_JOINTS), path=path)
    up = rig.get("up_axis", "z")
    if up not in ("y", "z"):
        raise RigError(f"[rig] up_axis must be \"y\" or \"z\", found {up!r}", path=path)
    rest_frames = rig.get("rest_frames", [])
    if not isinstance(rest_frames, list) or not set(rest_frames) <= set(CANONICAL_JOINTS):
        raise RigError(f"[rig] rest_frames must list canonical joints, found {rest_frames!r}", path=path)
    return RigMap(name=rig.get("name", path.stem), joints=dict(joints), tips=dict(data.get("tips", {})),
                  up_axis=up, unit_scale_m=rig.get("unit_scale_m"), description=rig.get("description", ""),
                  path=str(path), data=data, rest_frames=frozenset(rest_frames))


def available_maps() -> list[RigMap]:
    """Every rig TOML with its own ``[joints]`` table (name maps, not character definitions)."""
    maps = []
    for p in sorted(RIGS_DIR.glob("*.toml")):
        data, _ = read_rig_toml(p)
        if "joints" in data:
            maps.append(load_map(p))
    return maps


def detect_map(skeleton: Skeleton, *, where: str = "") -> RigMap:
    """The map that fits ``skeleton`` best (most joints matched, all required present).

    Raises ``RigError`` naming, for the closest map, the required joints it could not find.
    """
    best, best_score, best_missing = None, float("-inf"), None
    for m in available_maps():
        lookup = {normalize_name(n) for n in skeleton.names}
        matched = {c for c, n in m.joints.items() if normalize_name(n) in lookup}
        missing = REQUIRED_JOINTS - matched
        score = len(matched) - 100 * len(missing)
        if score > best_score:
            best, best_score, best_missing = m, score, missing
    if best is None:
        raise RigError("no rig maps found in " + str(RIGS_DIR))
    if best_missing:
        from fva_blender.retarget.automap import infer_map   # no map fits: infer one from the skeleton
        try:
            return infer_map(skeleton, where=where).rig_map
        except RigError as auto:
            inferred = f" ({auto.message})"
        names = ", ".join(f"{c} (expected '{best.joints.get(c, '?')}')"
                          for c in sorted(best_missing, key=CANONICAL_JOINTS.index))
        raise RigError(f"no rig map fits this skeleton; closest is '{best.name}', which lacks the required "
                       f"joints {names}. Add a map under rigs/ for this naming convention{inferred}.",
                       path=where or None)
    return best
