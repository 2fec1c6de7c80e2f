"""Reading a stimulus-set manifest (``manifest.json``, contract in docs/study.md) for the study tools.

The batch engine writes the manifest (``fva stimuli render``); the study tools only read it. This is
the study side's own small reader against the shared contract: it checks what the study needs
(ids, video files, the rated agents and their predicted f) and ignores keys it does not use.
Errors are :class:`~fva_blender.errors.StudyError` naming the file and the key
(``stimuli[2].agents[0].f_pred``).

A ``rating_id`` names what a participant rates (an agent, e.g. ``nodding.nod``). The L/R orders of
one pair (``nodding_lr``, ``nodding_rl``) share their ``group`` and their agents' rating ids; any
other reuse of a rating id across stimuli is an error, because the ratings would be pooled.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from fva_blender.errors import StudyError

FORMAT = "fva-stimuli-manifest/1"
SIDES = ("left", "right", "center")


@dataclass(frozen=True)
class Agent:
    """One rated agent of a stimulus.

    f_pred : ``(lo, hi)`` predicted friendliness in [0, 1]; ``lo == hi`` for a single value.
    """

    rating_id: str
    side: str
    f_pred: tuple[float, float]
    description: str = ""

    @property
    def is_range(self) -> bool:
        return self.f_pred[0] != self.f_pred[1]


@dataclass(frozen=True)
class Stimulus:
    """One video of the set; ``agents`` ordered left to right as seen on screen."""

    id: str
    group: str
    file: str
    agents: tuple[Agent, ...]
    description: str = ""
    duration_s: float | None = None
    resolution: tuple[int, int] | None = None
    sha256: str = ""

    @property
    def is_pair(self) -> bool:
        return len(self.agents) > 1


@dataclass(frozen=True)
class StimulusSet:
    """A checked manifest; ``folder`` is where its relative paths start."""

    path: Path
    folder: Path
    name: str
    stimuli: tuple[Stimulus, ...]

    def video(self, stimulus: Stimulus) -> Path:
        return self.folder / stimulus.file

    def groups(self) -> dict[str, tuple[Stimulus, ...]]:
        """``{group: its stimuli}`` (the L/R variants of one pair share a group), sorted by group."""
        out: dict[str, list[Stimulus]] = {}
        for s in self.stimuli:
            out.setdefault(s.group, []).append(s)
        return {g: tuple(v) for g, v in sorted(out.items())}

    def agents(self) -> dict[str, Agent]:
        """``{rating_id: agent}`` in manifest order (one entry per rated agent)."""
        out: dict[str, Agent] = {}
        for s in self.stimuli:
            for a in s.agents:
                out.setdefault(a.rating_id, a)
        return out

    def agent_stimuli(self) -> dict[str, tuple[Stimulus, ...]]:
        """``{rating_id: the stimuli showing that agent}``."""
        out: dict[str, list[Stimulus]] = {}
        for s in self.stimuli:
            for a in s.agents:
                out.setdefault(a.rating_id, []).append(s)
        return {k: tuple(v) for k, v in out.items()}


class _Checker:
    """Typed look-ups into the JSON document that raise errors naming the file and key."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, key: str, message: str) -> StudyError:
        return StudyError(f"{key}: {message}" if key else message, path=self.path)

    def get(self, obj: dict, key: str, where: str, kind, required: bool = True, default=None):
        full = f"{where}.{key}" if where else key
        if key not in obj:
            if required:
                raise self.fail(full, "missing (see the manifest contract in docs/study.md)")
            return default
        value = obj[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if isinstance(value, bool) and bool not in kinds or not isinstance(value, kinds):
            names = " or ".join(k.__name__ for k in kinds)
            raise self.fail(full, f"expected {names}, got {json.dumps(value)[:60]}")
        return value

    def text(self, obj: dict, key: str, where: str, required: bool = True) -> str:
        value = self.get(obj, key, where, str, required, "")
        if required and not value.strip():
            raise self.fail(f"{where}.{key}", "must not be empty")
        return value


def _f_pred(ck: _Checker, value, key: str) -> tuple[float, float]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        lo = hi = float(value)
    elif (isinstance(value, list) and len(value) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        lo, hi = float(value[0]), float(value[1])
    else:
        raise ck.fail(key, f"expected a number or [lo, hi] in [0, 1], got {json.dumps(value)[:60]}")
    if not (0.0 <= lo <= hi <= 1.0):
        raise ck.fail(key, f"expected 0 <= lo <= hi <= 1, got {json.dumps(value)}")
    return lo, hi


def _agent(ck: _Checker, obj, where: str) -> Agent:
    if not isinstance(obj, dict):
        raise ck.fail(where, "expected an object")
    side = ck.text(obj, "side", where)
    if side not in SIDES:
        raise ck.fail(f"{where}.side", f"expected one of {', '.join(SIDES)}, got {side!r}")
    if "f_pred" not in obj:
        raise ck.fail(f"{where}.f_pred", "missing (a number, or [lo, hi] for a range)")
    return Agent(rating_id=ck.text(obj, "rating_id", where), side=side,
                 f_pred=_f_pred(ck, obj["f_pred"], f"{where}.f_pred"),
                 description=ck.text(obj, "description", where, required=False))


def _stimulus(ck: _Checker, obj, where: str) -> Stimulus:
    if not isinstance(obj, dict):
        raise ck.fail(where, "expected an object")
    agents_raw = ck.get(obj, "agents", where, list)
    if not agents_raw:
        raise ck.fail(f"{where}.agents", "needs at least one rated agent")
    agents = tuple(_agent(ck, a, f"{where}.agents[{i}]") for i, a in enumerate(agents_raw))
    ids = [a.rating_id for a in agents]
    if len(set(ids)) != len(ids):
        raise ck.fail(f"{where}.agents", f"rating_id repeated within one stimulus: {', '.join(ids)}")
    res = ck.get(obj, "resolution", where, list, required=False)
    dur = ck.get(obj, "duration_s", where, (int, float), required=False)
    return Stimulus(id=ck.text(obj, "id", where), group=ck.text(obj, "group", where),
                    file=ck.text(obj, "file", where), agents=agents,
                    description=ck.text(obj, "description", where, required=False),
                    duration_s=None if dur is None else float(dur),
                    resolution=tuple(int(v) for v in res) if res else None,
                    sha256=ck.text(obj, "sha256", where, required=False))


def _check_set(ck: _Checker, stimuli: list[Stimulus], folder: Path) -> None:
    seen: dict[str, int] = {}
    owner: dict[str, tuple[int, str]] = {}     # rating_id -> (stimulus index, group)
    for i, s in enumerate(stimuli):
        if s.id in seen:
            raise ck.fail(f"stimuli[{i}].id", f"{s.id!r} repeats stimuli[{seen[s.id]}]")
        seen[s.id] = i
        if not (folder / s.file).is_file():
            raise ck.fail(f"stimuli[{i}].file", f"no such video {folder / s.file}")
        for j, a in enumerate(s.agents):
            first = owner.setdefault(a.rating_id, (i, s.group))
            if first[1] != s.group:
                raise ck.fail(f"stimuli[{i}].agents[{j}].rating_id",
                              f"{a.rating_id!r} is already rated in stimuli[{first[0]}] of group "
                              f"{first[1]!r}; only the L/R variants of one group may share a rating_id")


def read_stimulus_set(path: str | Path) -> StimulusSet:
    """Read and check ``manifest.json`` (or a folder holding one); ``StudyError`` on any problem."""
    p = Path(path)
    if p.is_dir():
        p = p / "manifest.json"
    ck = _Checker(p)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyError("manifest not found (expected the manifest.json of `fva stimuli render`)",
                         path=p) from None
    except UnicodeDecodeError as exc:
        raise StudyError(f"not UTF-8 text (byte {exc.start})", path=p) from None
    except json.JSONDecodeError as exc:
        raise StudyError(f"column {exc.colno}: not valid JSON: {exc.msg}", path=p, line=exc.lineno) from None
    if not isinstance(doc, dict):
        raise ck.fail("", "expected a JSON object at the top level")
    fmt = ck.get(doc, "format", "", str)
    if fmt != FORMAT:
        raise ck.fail("format", f"expected {FORMAT!r}, got {fmt!r}")
    raw = ck.get(doc, "stimuli", "", list)
    if not raw:
        raise ck.fail("stimuli", "the set has no stimuli")
    stimuli = [_stimulus(ck, s, f"stimuli[{i}]") for i, s in enumerate(raw)]
    _check_set(ck, stimuli, p.parent)
    name = ck.get(doc, "set", "", dict, required=False, default={}).get("name") or p.parent.name
    return StimulusSet(path=p, folder=p.parent, name=str(name), stimuli=tuple(stimuli))
