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
from fva_blender.errors import FVAError, RigError
from fva_blender.io.checks import load_toml, plain_name, quote, toml_number, toml_str, toml_table
from fva_blender.retarget.humanoid import CANONICAL_JOINTS, CANONICAL_PARENT, REQUIRED_JOINTS

RIGS_DIR = Path(__file__).resolve().parents[2] / "rigs"
TIP_END = "end"        # the direction runs to the joint's End Site
TIP_PARENT = "parent"  # the direction continues the parent -> joint segment
TIP_REST = "rest"      # no usable tip: the joint's rest frame already is the canonical T-pose's
REST_ZERO = "zero"     # [rig] rest_pose: the zero pose (every rotation channel 0) is a standing figure
REST_POSED = "posed"   # ... it is not: the rest is read from the motion's posed frames (retarget.posed)
# Signed file axes, as a map's [rig] up / forward name them (retarget.rest and automap read them).
SIGNED_AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}
MAX_MAP_CHAIN = 8      # `map =` borrowing: a -> b -> ... at most this deep (and never a cycle)
_RIG_NAME = plain_name(100)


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
    posed_rest : ``[rig] rest_pose = "posed"``: the files' zero pose is not a standing figure
        (Bandai-Namco, Reallusion CC3); a standing rest is read from each motion's posed frames.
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
    posed_rest: bool = False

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
        self._check_chain(skeleton, found, where)
        return found

    def _check_chain(self, skeleton: Skeleton, found: dict[str, int], where: str) -> None:
        """Each mapped joint must lie below the joint of its nearest mapped canonical ancestor
        (a renamed file can match every name and still put the head under a foot)."""
        parents = skeleton.parents
        for c, j in found.items():
            up = CANONICAL_PARENT[c]
            while up is not None and up not in found:
                up = CANONICAL_PARENT[up]
            if up is None:
                continue
            k = int(parents[j])
            while k >= 0 and k != found[up]:
                k = int(parents[k])
            if k < 0:
                raise RigError(f"skeleton does not fit rig map '{self.name}': its roles do not form a chain "
                               f"({c} '{skeleton.names[j]}' is not below {up} '{skeleton.names[found[up]]}')",
                               path=where or None)

    def tip_index(self, canonical: str, skeleton: Skeleton) -> int | str | None:
        """Joint index named by ``[tips]``, or "end"/"parent", or None when not set or not found."""
        tip = self.tips.get(canonical)
        if tip is None or tip in (TIP_END, TIP_PARENT, TIP_REST):
            return tip
        lookup = {normalize_name(n): i for i, n in enumerate(skeleton.names)}
        return lookup.get(normalize_name(tip))


# The built-in characters' names (``--rig default``) and their definitions under rigs/.
BUILTIN = {"default": "model_a", "default-a": "model_a", "model_a": "model_a",
           "default-b": "model_b", "model_b": "model_b"}
BUILTIN_NAMES = ("default", "default-b")          # the names files and commands use (BUILTIN: also aliases)
IMPORT_EXTENSIONS = (".glb", ".gltf", ".fbx")     # character files Blender imports (blender.character)
CHARACTER_SUFFIXES = IMPORT_EXTENSIONS + (".toml",)   # ... and character definitions


def definition_path(rig: str | Path) -> Path | None:
    """The TOML of a built-in character name (``default``, ``default-b``, ``model_a``...), else None."""
    key = str(rig)
    return RIGS_DIR / f"{BUILTIN[key]}.toml" if key in BUILTIN else None


def _rig_path(name_or_path: str | Path, base: Path | None = None) -> Path:
    """A rig name (``mixamo``) -> ``rigs/mixamo.toml``; a ``.toml`` path as given (relative to
    ``base``, the folder of the file that names it, when there is one)."""
    if not isinstance(name_or_path, (str, Path)):
        raise RigError(f"a rig is named by a string, found {quote(name_or_path)}", path=base)
    p = Path(name_or_path)
    if p.suffix == ".toml":
        return p if base is None or p.is_absolute() else base / p
    if not _RIG_NAME.fullmatch(str(name_or_path)):
        raise RigError(f"no rig definition {quote(str(name_or_path))}: a rig name is up to 100 letters, "
                       f"digits, '_', '.' or '-' (known: {_known_rigs()}), or a path ending in .toml")
    return RIGS_DIR / f"{name_or_path}.toml"


def _known_rigs() -> str:
    return ", ".join(sorted(p.stem for p in RIGS_DIR.glob("*.toml")))


def read_rig_toml(name_or_path: str | Path, base: Path | None = None) -> tuple[dict, Path]:
    """Parsed TOML of a rig definition (cached per file and modification time)."""
    path = _rig_path(name_or_path, base)
    try:
        path = path.resolve()
        is_file, mtime = path.is_file(), path.stat().st_mtime_ns if path.is_file() else 0
    except (OSError, ValueError) as exc:
        raise RigError(f"cannot open rig definition: {getattr(exc, 'strerror', None) or exc}", path=path) from None
    if not is_file:
        raise RigError(f"no rig definition {quote(str(name_or_path))} (known: {_known_rigs()})", path=path)
    return _parse_toml(path, mtime), path


@functools.lru_cache(maxsize=64)
def _parse_toml(path: Path, mtime_ns: int) -> dict:
    data = load_toml(path, error=RigError, what="rig definition")
    if "rig" in data:
        toml_table(data["rig"], "rig", error=RigError, path=path)
    return data


def rig_table(data: dict, path: Path) -> dict:
    """The checked ``[rig]`` table (every key optional: name, description, map, up_axis, unit_scale_m)."""
    rig = data.get("rig", {})
    for key, limit in (("name", 100), ("description", 500), ("map", 300)):
        if key in rig:
            toml_str(rig[key], f"[rig] {key}", error=RigError, path=path, max_chars=limit)
    if "up_axis" in rig and rig["up_axis"] not in ("y", "z"):
        raise RigError(f"[rig] up_axis must be \"y\" or \"z\", found {quote(rig['up_axis'])}", path=path)
    if rig.get("rest_pose", REST_ZERO) not in (REST_ZERO, REST_POSED):
        raise RigError(f"[rig] rest_pose must be \"{REST_ZERO}\" (the zero pose stands) or \"{REST_POSED}\" "
                       f"(read it from posed frames), found {quote(rig['rest_pose'])}", path=path)
    if rig.get("rest_pose") == REST_POSED:
        # The rest is then turned to face [rig] forward with [rig] up up: both must be there.
        axes = [rig.get(k) for k in ("up", "forward")]
        if not all(a in SIGNED_AXES for a in axes) or axes[0][1] == axes[1][1]:
            raise RigError(f"[rig] rest_pose = \"{REST_POSED}\" needs [rig] up and forward, two different signed "
                           f"file axes such as \"+y\" and \"+z\"; found up = {quote(axes[0])}, forward = "
                           f"{quote(axes[1])}", path=path)
    if "unit_scale_m" in rig:
        toml_number(rig["unit_scale_m"], "[rig] unit_scale_m (metres per file unit)", error=RigError, path=path,
                    lo=0.0, hi=1000.0, lo_open=True)
    return rig


def _name_table(data: dict, key: str, path: Path) -> dict[str, str]:
    """``[joints]`` or ``[tips]``: canonical joint -> a (non-empty) name string."""
    table = toml_table(data.get(key, {}), key, error=RigError, path=path)
    unknown = sorted(set(table) - set(CANONICAL_JOINTS))
    if unknown:
        raise RigError(f"[{key}] has unknown canonical joints {quote(unknown, 120)}; expected some of "
                       + ", ".join(CANONICAL_JOINTS), path=path)
    for c, v in table.items():
        toml_str(v, f"[{key}] {c}", error=RigError, path=path)
    return dict(table)


def load_map(name_or_path: str | Path) -> RigMap:
    """The name map of ``rigs/<name>.toml`` (or a TOML path). A rig file may borrow another's
    map with ``[rig] map = "mixamo"`` (a name, or a .toml path relative to the borrowing file)."""
    data, path = read_rig_toml(name_or_path)
    rig = rig_table(data, path)
    chain, base_data, base_path = [path], data, path
    while "joints" not in base_data and "map" in base_data.get("rig", {}):
        base_data, base_path = _borrowed(base_data["rig"]["map"], base_path)
        rig_table(base_data, base_path)
        if base_path in chain or len(chain) > MAX_MAP_CHAIN:
            raise RigError(f"[rig] map: borrowing maps runs in a circle or too deep "
                           f"({' -> '.join(p.name for p in chain + [base_path])})", path=path)
        chain.append(base_path)
    if "joints" not in base_data:
        raise RigError("expected a [joints] table mapping canonical joints to joint names "
                       "(or [rig] map = \"<rig name>\" to borrow one)", path=base_path)
    base_rig = base_data.get("rig", {})
    return RigMap(name=rig.get("name", path.stem), joints=_name_table(base_data, "joints", base_path),
                  tips=_name_table(base_data, "tips", base_path),
                  up_axis=rig.get("up_axis", base_rig.get("up_axis", "z")),
                  unit_scale_m=rig.get("unit_scale_m", base_rig.get("unit_scale_m")),
                  description=rig.get("description", base_rig.get("description", "")), path=str(path), data=data,
                  rest_frames=_rest_frames(base_rig, base_path),
                  posed_rest=base_rig.get("rest_pose", REST_ZERO) == REST_POSED)


def _rest_frames(rig: dict, path: Path) -> frozenset[str]:
    """``[rig] rest_frames``: canonical joints whose rest frame is taken as the canonical one."""
    rest_frames = rig.get("rest_frames", [])
    if not isinstance(rest_frames, list) or not all(isinstance(c, str) for c in rest_frames) \
            or not set(rest_frames) <= set(CANONICAL_JOINTS):
        raise RigError(f"[rig] rest_frames must list canonical joints, found {quote(rest_frames)}", path=path)
    return frozenset(rest_frames)


def _borrowed(name: str, by: Path) -> tuple[dict, Path]:
    """The rig file that ``[rig] map = name`` in ``by`` names; a bad or missing name is ``by``'s error."""
    try:
        return read_rig_toml(name, base=by.parent)
    except RigError as exc:
        if exc.path is not None and Path(exc.path).is_file():
            raise                       # the borrowed file exists and is itself broken: name it
        raise RigError(f"[rig] map: {exc.message}", path=by) from None


_SKIPPED: dict[str, str] = {}     # broken name maps under rigs/: path -> the error (file, line, what)


def skipped_maps() -> dict[str, str]:
    """The maps under ``rigs/`` that ``available_maps`` had to skip, with the reason (a copy)."""
    return dict(_SKIPPED)


def available_maps() -> list[RigMap]:
    """Every rig TOML with its own ``[joints]`` table (name maps, not character definitions).

    A broken map is skipped (and listed by ``skipped_maps``): one bad file must not stop the
    others from working.
    """
    maps = []
    for p in sorted(RIGS_DIR.glob("*.toml")):
        try:
            data, _ = read_rig_toml(p)
            if "joints" in data:
                maps.append(load_map(p))
            _SKIPPED.pop(str(p), None)
        except FVAError as exc:
            _SKIPPED[str(p)] = str(exc)
    return maps
