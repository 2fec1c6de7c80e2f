"""Stimulus-set files (``scenes/*.toml``): read with tomllib, checked into frozen dataclasses.

A set names its stimuli; each stimulus (one video) shows one or more agents. An agent has an
*action* (walk, idle, wave, nod, shake, folded-arms, gaze, or ``answer``, which the friendliness
model resolves to a nod/shake or nothing), a desired friendliness ``f`` and the ``f_pred`` the
study compares ratings with (a value, or ``[lo, hi]`` as in the paper's table). Everything the
model decides from ``f`` happens later, in :mod:`fva_blender.stimuli.expand`; this module only
checks the file. Errors name the file and the key (``stimulus[3].agent[1].action``). The format
is documented in ``docs/scenes.md``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from fva_blender.errors import SceneError
from fva_blender.io.checks import load_toml

FORMAT_VERSION = 1
ACTIONS = ("walk", "idle", "wave", "nod", "shake", "folded-arms", "gaze", "answer")
OPENNESS = ("closed", "slight", "open")
CAMERAS = ("side", "front", "three-quarter", "viewer")
FRAMINGS = ("full", "upper")
SIDES = ("left", "center", "right")
ANSWERS = ("yes", "no")
QUALITIES = ("preview", "final")
STYLES = ("character", "skeleton", "points")
ENGINES = ("workbench", "cycles", "eevee", "fast")
DEFAULT_LIBRARY = Path(__file__).resolve().parents[2] / "mocap" / "gaits.toml"   # as `fva model pick`
_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class AgentDecl:
    """One agent as the set file declares it (before the friendliness model decides anything).

    f_pred : (lo, hi); lo == hi for a single value. f : the friendliness the model decides from
    (default: the value, or the middle of the range). bvh : an explicit walk (absolute path), else
    the model's gait. openness / contact : explicit wave level / eye contact, else the model's.
    look_at_m : where an agent without eye contact looks (x, y, z metres; default: the floor ahead).
    override : True lets explicit cues contradict the model (recorded in the manifest).
    """

    rating_id: str
    action: str
    f_pred: tuple[float, float]
    f: float
    description: str = ""
    side: str | None = None
    rig: str | None = None
    bvh: str | None = None
    openness: str | None = None
    contact: bool | None = None
    look_at_m: tuple[float, float, float] | None = None
    heading_deg: float = 0.0
    repeats: int | None = None
    start_s: float = 0.5
    in_place: bool = False
    override: bool = False


@dataclass(frozen=True)
class StimulusDecl:
    """One video: id, agents (file order), camera and timing; ``counterbalance`` adds the mirror order."""

    id: str
    group: str
    description: str
    agents: tuple[AgentDecl, ...]
    camera: str
    framing: str
    duration_s: float | None
    answer: str | None = None
    counterbalance: bool = False
    seed: int | None = None
    rig: str | None = None


@dataclass(frozen=True)
class SetDecl:
    """A whole stimulus set: defaults under ``[set]`` and the stimuli in file order."""

    name: str
    description: str
    path: Path
    library: Path
    seed: int
    rig: str
    style: str
    engine: str
    quality: str
    resolution: tuple[int, int]
    fps: float
    spacing_m: float
    stimuli: tuple[StimulusDecl, ...]


class _Table:
    """A TOML table with its dotted key path, so every error names the file and the key."""

    def __init__(self, data: dict, where: str, path: Path):
        self.data, self.where, self.path = data, where, path

    def key(self, k: str) -> str:
        return f"{self.where}.{k}" if self.where else k

    def bad(self, k: str, expected: str) -> SceneError:
        return SceneError(f"key '{self.key(k)}': expected {expected}, got {self.data.get(k)!r}", path=self.path)

    def get(self, k, kind, default=None, *, required=False, choices=None, expected=None):
        if k not in self.data:
            if required:
                raise SceneError(f"key '{self.key(k)}' is missing", path=self.path)
            return default
        v = self.data[k]
        ok = isinstance(v, kind) and not (kind in (int, float, (int, float)) and isinstance(v, bool))
        if ok and choices is not None:
            ok = v in choices
        if not ok:
            raise self.bad(k, expected or (" | ".join(map(repr, choices)) if choices else kind.__name__))
        return v

    def number(self, k, default=None, *, lo=-math.inf, hi=math.inf, required=False) -> float | None:
        v = self.get(k, (int, float), default, required=required, expected="a number")
        if v is not None and not (math.isfinite(v) and lo <= v <= hi):
            raise self.bad(k, f"a number in [{lo:g}, {hi:g}]")
        return None if v is None else float(v)

    def vector(self, k, n: int):
        v = self.data.get(k)
        if v is None:
            return None
        if not (isinstance(v, list) and len(v) == n and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                           and math.isfinite(x) for x in v)):
            raise self.bad(k, f"a list of {n} numbers")
        return tuple(float(x) for x in v)

    def check_keys(self, allowed: tuple[str, ...]) -> None:
        for k in self.data:
            if k not in allowed:
                raise SceneError(f"key '{self.key(k)}' is not known here; expected one of {', '.join(allowed)}",
                                 path=self.path)


def _f_pred(t: _Table) -> tuple[float, float]:
    v = t.data.get("f_pred")
    if isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0:
        return float(v), float(v)
    if (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                    for x in v) and 0.0 <= v[0] < v[1] <= 1.0):
        return float(v[0]), float(v[1])
    if "f_pred" not in t.data:
        raise SceneError(f"key '{t.key('f_pred')}' is missing (a number in [0, 1] or [lo, hi])", path=t.path)
    raise t.bad("f_pred", "a number in [0, 1] or a range [lo, hi] with 0 <= lo < hi <= 1")


_AGENT_KEYS = ("rating_id", "action", "f_pred", "f", "description", "side", "rig", "bvh", "openness", "contact",
               "look_at_m", "heading_deg", "repeats", "start_s", "in_place", "override")


def _agent(t: _Table, base: Path) -> AgentDecl:
    t.check_keys(_AGENT_KEYS)
    rating_id = t.get("rating_id", str, required=True)
    if not _ID.match(rating_id):
        raise t.bad("rating_id", "letters, digits, '_', '.' or '-'")
    lo, hi = _f_pred(t)
    f = t.number("f", (lo + hi) / 2.0, lo=0.0, hi=1.0)
    if not (lo <= f <= hi):
        raise SceneError(f"key '{t.key('f')}': {f:g} is outside f_pred [{lo:g}, {hi:g}]", path=t.path)
    bvh = t.get("bvh", str)
    if bvh is not None:
        bvh = str((base / bvh).resolve()) if not Path(bvh).is_absolute() else bvh
        if not Path(bvh).is_file():
            raise SceneError(f"key '{t.key('bvh')}': no such file {bvh}", path=t.path)
    rig = t.get("rig", str)
    if rig is not None and rig not in ("default", "default-b"):
        rig = str((base / rig).resolve()) if not Path(rig).is_absolute() else rig
    repeats = t.get("repeats", int)
    if repeats is not None and repeats < 1:
        raise t.bad("repeats", "an integer >= 1")
    return AgentDecl(
        rating_id=rating_id, action=t.get("action", str, required=True, choices=ACTIONS), f_pred=(lo, hi), f=f,
        description=t.get("description", str, ""), side=t.get("side", str, choices=SIDES), rig=rig, bvh=bvh,
        openness=t.get("openness", str, choices=OPENNESS), contact=t.get("contact", bool),
        look_at_m=t.vector("look_at_m", 3), heading_deg=t.number("heading_deg", 0.0, lo=-360, hi=360),
        repeats=repeats, start_s=t.number("start_s", 0.5, lo=0.0), in_place=t.get("in_place", bool, False),
        override=t.get("override", bool, False))


_STIM_KEYS = ("id", "group", "description", "camera", "framing", "duration_s", "answer", "counterbalance", "seed",
              "rig", "agent")


def _stimulus(t: _Table, base: Path) -> StimulusDecl:
    t.check_keys(_STIM_KEYS)
    sid = t.get("id", str, required=True)
    if not _ID.match(sid):
        raise t.bad("id", "letters, digits, '_', '.' or '-' (it becomes a file name)")
    raw = t.get("agent", list, required=True, expected="one or more [[stimulus.agent]] tables")
    if not raw or not all(isinstance(a, dict) for a in raw):
        raise t.bad("agent", "one or more [[stimulus.agent]] tables")
    agents = tuple(_agent(_Table(a, f"{t.where}.agent[{i}]", t.path), base) for i, a in enumerate(raw))
    counter = t.get("counterbalance", bool, False)
    if counter and len(agents) != 2:
        raise t.bad("counterbalance", "false unless the stimulus has exactly two agents")
    sides = [a.side for a in agents if a.side is not None]
    if 0 < len(sides) < len(agents):
        raise SceneError(f"key '{t.key('agent')}': give every agent a side, or none", path=t.path)
    if len(sides) != len(set(sides)):
        raise SceneError(f"key '{t.key('agent')}': two agents on the same side", path=t.path)
    rig = t.get("rig", str)
    if rig is not None and rig not in ("default", "default-b"):
        rig = str((base / rig).resolve()) if not Path(rig).is_absolute() else rig
    duration = t.number("duration_s", None, lo=0.1, hi=600.0)
    return StimulusDecl(
        id=sid, group=t.get("group", str, sid), description=t.get("description", str, ""), agents=agents,
        camera=t.get("camera", str, "front", choices=CAMERAS), framing=t.get("framing", str, "full", choices=FRAMINGS),
        duration_s=duration, answer=t.get("answer", str, choices=ANSWERS), counterbalance=counter,
        seed=t.get("seed", int), rig=rig)


_SET_KEYS = ("name", "description", "library", "seed", "rig", "style", "engine", "quality", "resolution", "fps",
             "spacing_m")


def load_set(path: str | Path) -> SetDecl:
    """Read and check a stimulus-set TOML; ``SceneError`` naming the file and the key."""
    p = Path(path)
    data = load_toml(p, error=SceneError, what="stimulus set")      # bytes, syntax, huge ints, depth
    top = _Table(data, "", p)
    top.check_keys(("format", "set", "stimulus"))
    if data.get("format") != FORMAT_VERSION:
        raise top.bad("format", str(FORMAT_VERSION))
    s = _Table(top.get("set", dict, required=True, expected="a [set] table"), "set", p)
    s.check_keys(_SET_KEYS)
    base = p.resolve().parent
    name = s.get("name", str, p.stem)
    library = (base / s.get("library", str, str(DEFAULT_LIBRARY))).resolve()
    if not library.is_file():
        raise SceneError(f"key 'set.library': no gait library at {library}", path=p)
    resolution = s.vector("resolution", 2) or (640.0, 480.0)
    if any(x < 16 or x % 2 for x in resolution):
        raise s.bad("resolution", "two even numbers >= 16")
    raw = top.get("stimulus", list, required=True, expected="one or more [[stimulus]] tables")
    if not raw or not all(isinstance(x, dict) for x in raw):
        raise top.bad("stimulus", "one or more [[stimulus]] tables")
    stimuli = tuple(_stimulus(_Table(x, f"stimulus[{i}]", p), base) for i, x in enumerate(raw))
    _check_unique(stimuli, p)
    rig = s.get("rig", str, "default")
    if rig not in ("default", "default-b"):
        rig = str((base / rig).resolve()) if not Path(rig).is_absolute() else rig
    return SetDecl(
        name=name, description=s.get("description", str, ""), path=p.resolve(),
        library=library, seed=s.get("seed", int, 0), rig=rig, style=s.get("style", str, "character", choices=STYLES),
        engine=s.get("engine", str, "workbench", choices=ENGINES),
        quality=s.get("quality", str, "preview", choices=QUALITIES),
        resolution=(int(resolution[0]), int(resolution[1])), fps=s.number("fps", 30.0, lo=1.0, hi=240.0),
        spacing_m=s.number("spacing_m", 1.0, lo=0.3, hi=10.0), stimuli=stimuli)


def _check_unique(stimuli: tuple[StimulusDecl, ...], path: Path) -> None:
    ids, ratings = {}, {}
    for i, st in enumerate(stimuli):
        names = [st.id] + ([f"{st.id}_lr", f"{st.id}_rl"] if st.counterbalance else [])
        for name in names:
            if name in ids:
                raise SceneError(f"key 'stimulus[{i}].id': '{name}' is already used by stimulus[{ids[name]}]",
                                 path=path)
            ids[name] = i
        for j, a in enumerate(st.agents):
            if a.rating_id in ratings:
                raise SceneError(f"key 'stimulus[{i}].agent[{j}].rating_id': '{a.rating_id}' is already used by "
                                 f"{ratings[a.rating_id]}", path=path)
            ratings[a.rating_id] = f"stimulus[{i}].agent[{j}]"
