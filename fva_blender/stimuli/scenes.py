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
from dataclasses import dataclass
from pathlib import Path

from fva_blender.errors import FVAError, SceneError
from fva_blender.io import sniff
from fva_blender.io.checks import input_file, load_toml, path_text, plain_name, quote, read_head
from fva_blender.retarget.maps import BUILTIN_NAMES, CHARACTER_SUFFIXES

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
BUILTIN_RIGS = BUILTIN_NAMES
RIG_SUFFIXES = CHARACTER_SUFFIXES
# An id becomes file names (<id>.mp4, <id>.sheet.png, <id>_lr...): no separator, no leading dot.
_ID = plain_name(100)
# Limits no real study reaches; beyond them a value is a typo (or a fuzzer), named in the error.
MAX_RESOLUTION = 8192          # pixels per side (8K is 7680)
MAX_REPEATS = 100              # gesture strokes
MAX_DURATION_S = 600.0         # one stimulus video
MAX_SEED = 2 ** 31 - 1         # Cycles' seed range; derived seeds are 31-bit too
MAX_TEXT_CHARS = 2000          # descriptions, names
MAX_POSITION_M = 1e4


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
        if isinstance(v, str) and len(v) > MAX_TEXT_CHARS:
            raise SceneError(f"key '{self.key(k)}': a string of {len(v)} characters; expected at most "
                             f"{MAX_TEXT_CHARS}", path=self.path)
        return v

    def integer(self, k, default=None, *, lo: int, hi: int, what: str = "") -> int | None:
        v = self.get(k, int, default, expected=f"a whole number in {lo}..{hi}{what}")
        if v is not None and not lo <= v <= hi:
            raise self.bad(k, f"a whole number in {lo}..{hi}{what}")
        return v

    def ident(self, k, what: str) -> str:
        """A required id (letters, digits, ``_ . -``; at most 100; not starting with ``.``, ``_`` or ``-``)."""
        v = self.get(k, str, required=True)
        if not _ID.fullmatch(v):
            raise SceneError(f"key '{self.key(k)}': expected letters, digits, '_', '.' or '-' (at most 100, "
                             f"starting with a letter or digit){what}, got {quote(v)}", path=self.path)
        return v

    def number(self, k, default=None, *, lo=-math.inf, hi=math.inf, required=False) -> float | None:
        v = self.get(k, (int, float), default, required=required, expected="a number")
        if v is not None and not (math.isfinite(v) and lo <= v <= hi):
            raise self.bad(k, f"a number in [{lo:g}, {hi:g}]")
        return None if v is None else float(v)

    def vector(self, k, n: int, *, limit: float = MAX_POSITION_M, what: str = ""):
        v = self.data.get(k)
        if v is None:
            return None
        if not (isinstance(v, list) and len(v) == n and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                           and math.isfinite(x) and abs(x) <= limit for x in v)):
            raise self.bad(k, f"a list of {n} numbers of magnitude at most {limit:g}{what}")
        return tuple(float(x) for x in v)

    def file(self, k, base: Path, what: str, suffixes: tuple[str, ...] | None = None) -> Path:
        """The existing regular file key ``k`` names (relative to ``base``), resolved."""
        return input_file(self.data[k], f"key '{self.key(k)}'", base=base, error=SceneError, path=self.path,
                          what=what, suffixes=suffixes)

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


class _Inputs:
    """The files a set names, each checked once at load: an existing regular file (relative to the
    set's folder) whose first bytes are of the kind the key asks for (:mod:`fva_blender.io.sniff`),
    so ``bvh = "/etc/passwd"`` or ``rig = "default-c"`` is an error naming the key, not a late
    failure in a render worker."""

    def __init__(self, base: Path):
        self.base = base
        self.seen: dict[Path, str | None] = {}          # character file -> its problem (or None)
        self.bvh_seen: dict[Path, str | None] = {}      # BVH file -> its problem (or None)

    def bvh(self, t: _Table) -> str | None:
        if t.data.get("bvh") is None:
            return None
        return str(sniff.bvh_file(t.data["bvh"], f"key '{t.key('bvh')}'", base=self.base, error=SceneError,
                                  path=t.path, cache=self.bvh_seen))

    def rig(self, t: _Table, default: str | None = None) -> str | None:
        v = t.data.get("rig", default)
        if v is None or v in BUILTIN_RIGS:
            return v
        key = f"key '{t.key('rig')}'"
        text = path_text(v, key, error=SceneError, path=t.path)
        if Path(text).suffix.lower() not in RIG_SUFFIXES:
            raise SceneError(f"{key}: {quote(text)} is neither a built-in character ({', '.join(BUILTIN_RIGS)}) "
                             f"nor a path to a {' / '.join(RIG_SUFFIXES)} file", path=t.path)
        p = input_file(text, key, base=self.base, error=SceneError, path=t.path, what="character file")
        if p.suffix.lower() == ".toml":
            self._content(t, "rig", p, _character_toml_problem, head=False)
        else:
            self._content(t, "rig", p, lambda head: sniff.character_problem(head, p.suffix))
        return str(p)

    def _content(self, t: _Table, k: str, p: Path, problem, head: bool = True) -> None:
        if p not in self.seen:
            data = read_head(p, sniff.HEAD_BYTES, key=f"key '{t.key(k)}'", error=SceneError, path=t.path) \
                if head else p
            self.seen[p] = problem(data)
        if self.seen[p] is not None:
            raise SceneError(f"key '{t.key(k)}': {p}: {self.seen[p]}", path=t.path)


def _character_toml_problem(p: Path) -> str | None:
    """A character TOML is checked by reading it as the render will (bones, body, colours)."""
    from fva_blender.blender.mannequin import load_definition     # plain data, no bpy

    try:
        load_definition(p)
    except FVAError as exc:
        return f"not a character definition: {exc.message}"
    return None


def _start_s(t: _Table, duration_s: float | None) -> float:
    start = t.number("start_s", 0.5, lo=0.0, hi=MAX_DURATION_S)
    if duration_s is not None and start >= duration_s:
        raise SceneError(f"key '{t.key('start_s')}': {start:g} s is not within the stimulus's duration_s = "
                         f"{duration_s:g} s", path=t.path)
    return start


def _agent(t: _Table, inputs: _Inputs, duration_s: float | None) -> AgentDecl:
    t.check_keys(_AGENT_KEYS)
    rating_id = t.ident("rating_id", " (the ratings CSV's stimulus column)")
    lo, hi = _f_pred(t)
    f = t.number("f", (lo + hi) / 2.0, lo=0.0, hi=1.0)
    if not (lo <= f <= hi):
        raise SceneError(f"key '{t.key('f')}': {f:g} is outside f_pred [{lo:g}, {hi:g}]", path=t.path)
    return AgentDecl(
        rating_id=rating_id, action=t.get("action", str, required=True, choices=ACTIONS), f_pred=(lo, hi), f=f,
        description=t.get("description", str, ""), side=t.get("side", str, choices=SIDES), rig=inputs.rig(t),
        bvh=inputs.bvh(t), openness=t.get("openness", str, choices=OPENNESS), contact=t.get("contact", bool),
        look_at_m=t.vector("look_at_m", 3, what=" (metres)"),
        heading_deg=t.number("heading_deg", 0.0, lo=-360, hi=360),
        repeats=t.integer("repeats", lo=1, hi=MAX_REPEATS, what=" (gesture strokes)"),
        start_s=_start_s(t, duration_s), in_place=t.get("in_place", bool, False),
        override=t.get("override", bool, False))


_STIM_KEYS = ("id", "group", "description", "camera", "framing", "duration_s", "answer", "counterbalance", "seed",
              "rig", "agent")


def _stimulus(t: _Table, inputs: _Inputs) -> StimulusDecl:
    t.check_keys(_STIM_KEYS)
    sid = t.ident("id", " (it becomes a file name)")
    duration = t.number("duration_s", None, lo=0.1, hi=MAX_DURATION_S)
    raw = t.get("agent", list, required=True, expected="one or more [[stimulus.agent]] tables")
    if not raw or not all(isinstance(a, dict) for a in raw):
        raise t.bad("agent", "one or more [[stimulus.agent]] tables")
    agents = tuple(_agent(_Table(a, f"{t.where}.agent[{i}]", t.path), inputs, duration) for i, a in enumerate(raw))
    counter = t.get("counterbalance", bool, False)
    if counter and len(agents) != 2:
        raise t.bad("counterbalance", "false unless the stimulus has exactly two agents")
    sides = [a.side for a in agents if a.side is not None]
    if 0 < len(sides) < len(agents):
        raise SceneError(f"key '{t.key('agent')}': give every agent a side, or none", path=t.path)
    if len(sides) != len(set(sides)):
        raise SceneError(f"key '{t.key('agent')}': two agents on the same side", path=t.path)
    group = t.get("group", str, sid)
    if not group.isprintable() or len(group) > 200:
        raise t.bad("group", "a printable name of at most 200 characters")
    return StimulusDecl(
        id=sid, group=group, description=t.get("description", str, ""), agents=agents,
        camera=t.get("camera", str, "front", choices=CAMERAS), framing=t.get("framing", str, "full", choices=FRAMINGS),
        duration_s=duration, answer=t.get("answer", str, choices=ANSWERS), counterbalance=counter,
        seed=t.integer("seed", lo=0, hi=MAX_SEED), rig=inputs.rig(t))


_SET_KEYS = ("name", "description", "library", "seed", "rig", "style", "engine", "quality", "resolution", "fps",
             "spacing_m")


def _resolution(s: _Table) -> tuple[int, int]:
    v = s.data.get("resolution", [640, 480])
    if not (isinstance(v, list) and len(v) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x == int(x)
            and 16 <= x <= MAX_RESOLUTION and int(x) % 2 == 0 for x in v)):
        raise s.bad("resolution", f"[width, height]: two even whole numbers in 16..{MAX_RESOLUTION} (pixels)")
    return int(v[0]), int(v[1])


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
    inputs = _Inputs(base)
    name = s.get("name", str, p.stem)
    library = s.file("library", base, "gait library", (".toml",)) if "library" in s.data else DEFAULT_LIBRARY
    resolution = _resolution(s)
    raw = top.get("stimulus", list, required=True, expected="one or more [[stimulus]] tables")
    if not raw or not all(isinstance(x, dict) for x in raw):
        raise top.bad("stimulus", "one or more [[stimulus]] tables")
    stimuli = tuple(_stimulus(_Table(x, f"stimulus[{i}]", p), inputs) for i, x in enumerate(raw))
    _check_unique(stimuli, p)
    return SetDecl(
        name=name, description=s.get("description", str, ""), path=p.resolve(),
        library=library, seed=s.integer("seed", 0, lo=0, hi=MAX_SEED), rig=inputs.rig(s, "default"),
        style=s.get("style", str, "character", choices=STYLES),
        engine=s.get("engine", str, "workbench", choices=ENGINES),
        quality=s.get("quality", str, "preview", choices=QUALITIES),
        resolution=resolution, fps=s.number("fps", 30.0, lo=1.0, hi=240.0),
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
