"""The stimulus-set manifest (``manifest.json`` + ``manifest.csv``): the one contract between the
batch that writes it (``fva stimuli render|skeletons``) and the study tools that read it
(``fva study assign|bundle|validate``). Format: ``docs/stimuli.md``.

Writing (:func:`write_manifest`) checks the whole contract and writes both files atomically; they
hold nothing that changes between two runs of a set (no dates, no timings), so reruns give the
same bytes. Reading (:func:`read_stimulus_set`) takes the output folder, ``manifest.json`` or
``manifest.csv`` and gives the study a checked :class:`StimulusSet`. The study needs less than the
batch writes (ids, groups, videos, rated agents), so a hand-made manifest with only those keys is
read too; every other key is checked when present. Both sides use the same key checks, so what
the batch writes the study reads, by construction.

Paths are relative to the manifest's folder, and must stay inside it: a ``file`` of ``/etc/passwd``
or ``../x.mp4`` is refused (``bundle`` copies the file), and so is a stimulus ``id`` that is not a
plain name (``bundle`` names files after it). ``f_pred`` is optional: a skeleton study has none,
it measures f. Errors are :class:`ManifestError` naming the file and the key
(``stimuli[2].agents[0].f_pred``), or the CSV line.
"""
from __future__ import annotations

import csv
import functools
import io
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from fva_blender.errors import StudyError, printable
from fva_blender.io.atomic import write_text_atomic
from fva_blender.io.checks import (INT64_MAX, MAX_NAME_CHARS, first_key, load_json, parse_count, parse_float,
                                   plain_name, quote, read_csv_text)

FORMAT = "fva-stimuli-manifest/1"
CSV_HEADER = ("id,group,file,sha256,frames,fps,width,height,duration_s,seed,rating_id,side,f_pred_lo,"
              "f_pred_hi,gait,hand,head,xi,rig,description").split(",")
SIDES = ("left", "right", "center")
ID = plain_name()          # a stimulus id names files: fullmatch only (its length: MAX_NAME_CHARS, as every name)
MAX_PATH_CHARS = 1000
MAX_TEXT_CHARS = 10_000
MAX_SIDE_PX = 16384
MAX_FRAMES = 10_000_000
MAX_FPS = 1000.0
MAX_DURATION_S = 86_400.0
_SHA256 = re.compile(r"[0-9a-f]{64}")


class ManifestError(StudyError):
    """A manifest that does not follow the format (the message names the file and the key)."""


# ---------------------------------------------------------------- what the study reads


@dataclass(frozen=True)
class Agent:
    """One rated agent of a stimulus.

    f_pred : ``(lo, hi)`` predicted friendliness in [0, 1] (``lo == hi`` for a single value), or
    None where the study measures f instead of testing a prediction (skeleton gait studies).
    """

    rating_id: str
    side: str
    f_pred: tuple[float, float] | None
    description: str = ""

    @property
    def is_range(self) -> bool:
        return self.f_pred is not None and self.f_pred[0] != self.f_pred[1]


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
    """A checked manifest; ``folder`` is where its relative paths start.

    kind : the set's kind as the batch recorded it (``"skeletons"`` for a gait study), or "".
    """

    path: Path
    folder: Path
    name: str
    stimuli: tuple[Stimulus, ...]
    kind: str = ""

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

    @property
    def has_pairs(self) -> bool:
        return any(s.is_pair for s in self.stimuli)


# ---------------------------------------------------------------- key checks (both sides)


def _show(value: object) -> str:
    """A JSON value as the file spells it, cut for a message."""
    try:
        return printable(json.dumps(value, allow_nan=False), 60)
    except (TypeError, ValueError):
        return quote(value)


class _Checker:
    """Typed look-ups into the document; every error names the file, the key (and a CSV line).

    strict : the batch's whole contract (what ``write_manifest`` guarantees), not only what the
    study needs. lines : CSV line of each ``stimuli[i]`` (when the document came from the CSV).
    """

    def __init__(self, path: Path, folder: Path, *, strict: bool, check_files: bool,
                 lines: dict[int, int] | None = None):
        self.path, self.folder, self.strict, self.check_files = path, folder, strict, check_files
        self.lines = lines or {}
        self.index: int | None = None            # the stimulus being checked (for the CSV line)

    @functools.cached_property
    def root(self) -> Path:
        """``folder`` resolved, once per document (not once per stimulus)."""
        return self.folder.resolve()

    def fail(self, key: str, message: str) -> ManifestError:
        return ManifestError(f"{key}: {message}" if key else message, path=self.path,
                             line=self.lines.get(self.index) if self.index is not None else None)

    def has(self, obj: dict, key: str, where: str, required: bool) -> bool:
        if key in obj and obj[key] is not None:
            return True
        if required:
            raise self.fail(f"{where}.{key}" if where else key, "missing (see the manifest format in docs/stimuli.md)")
        return False

    def obj(self, value, key: str) -> dict:
        if not isinstance(value, dict):
            raise self.fail(key, f"expected an object, got {_show(value)}")
        return value

    def text(self, obj: dict, key: str, where: str, *, required: bool = True, max_chars: int = MAX_NAME_CHARS,
             empty: bool = False) -> str:
        full = f"{where}.{key}" if where else key
        if not self.has(obj, key, where, required):
            return ""
        v = obj[key]
        if not isinstance(v, str):
            raise self.fail(full, f"expected a string, got {_show(v)}")
        if len(v) > max_chars:
            raise self.fail(full, f"a string of {len(v)} characters; expected at most {max_chars}")
        if not empty and required and not v.strip():
            raise self.fail(full, "must not be empty")
        return v

    def name(self, obj: dict, key: str, where: str) -> str:
        """A name shown to people and written into CSVs: printable, no spaces at either end."""
        v = self.text(obj, key, where)
        if not v.isprintable() or v != v.strip():
            raise self.fail(f"{where}.{key}", f"expected a printable name without spaces at either end, got {quote(v)}")
        return v

    def ident(self, obj: dict, key: str, where: str) -> str:
        v = self.text(obj, key, where)
        if not ID.fullmatch(v):
            raise self.fail(f"{where}.{key}", f"expected a plain name (letters, digits, '_', '.', '-', starting "
                                              f"with a letter or digit; it names files), got {quote(v)}")
        return v

    def number(self, obj: dict, key: str, where: str, *, lo: float, hi: float, required: bool,
               integer: bool = False, lo_open: bool = False):
        full = f"{where}.{key}"
        if not self.has(obj, key, where, required):
            return None
        v = obj[key]
        kind = int if integer else (int, float)
        ok = isinstance(v, kind) and not isinstance(v, bool) and math.isfinite(v) and lo <= v <= hi
        if not ok or (lo_open and v == lo):
            what = "a whole number" if integer else "a finite number"
            raise self.fail(full, f"expected {what} in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {_show(v)}")
        return v

    def relative_file(self, obj: dict, key: str, where: str, *, required: bool = True, exists: bool = False) -> str:
        """A path relative to the manifest's folder that stays inside it (and, with ``exists``, is a file)."""
        full = f"{where}.{key}"
        v = self.text(obj, key, where, required=required, max_chars=MAX_PATH_CHARS)
        if not v:
            return v
        pure = PurePosixPath(v.replace("\\", "/"))
        if "\x00" in v or not v.isprintable():
            raise self.fail(full, f"expected a file name, got {quote(v)}")
        if pure.is_absolute() or re.match(r"[A-Za-z]:", v) or ".." in pure.parts:
            raise self.fail(full, f"{quote(v)} is outside the manifest's folder; expected a path relative to "
                                  f"{self.folder} that stays inside it")
        if exists and self.check_files:
            target = self.folder / v
            try:
                inside = target.resolve().is_relative_to(self.root)
                is_file = target.is_file()
            except (OSError, ValueError) as exc:
                raise self.fail(full, f"cannot use {quote(v)}: {exc}") from None
            if not is_file:
                raise self.fail(full, f"no such video {target}")
            if not inside:
                raise self.fail(full, f"{quote(v)} leads outside the manifest's folder {self.folder} (a link?); "
                                      "copy the video into the folder")
        return v


def _f_pred(ck: _Checker, obj: dict, where: str) -> tuple[float, float] | None:
    key = f"{where}.f_pred"
    v = obj.get("f_pred")
    if v is None:
        return None
    number = (lambda x: isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x))
    if number(v):
        lo = hi = float(v)
    elif isinstance(v, list) and len(v) == 2 and all(number(x) for x in v):
        lo, hi = float(v[0]), float(v[1])
    else:
        raise ck.fail(key, f"expected a number or [lo, hi] in [0, 1], or null where nothing is predicted; "
                           f"got {_show(v)}")
    if not (0.0 <= lo <= hi <= 1.0):
        raise ck.fail(key, f"expected 0 <= lo <= hi <= 1, got {_show(v)}")
    return lo, hi


def _agent(ck: _Checker, raw, where: str) -> Agent:
    obj = ck.obj(raw, where)
    side = ck.text(obj, "side", where)
    if side not in SIDES:
        raise ck.fail(f"{where}.side", f"expected one of {', '.join(SIDES)}, got {quote(side)}")
    if ck.strict and "f_pred" not in obj:
        raise ck.fail(f"{where}.f_pred", "missing (a number, [lo, hi] for a range, or null)")
    return Agent(rating_id=ck.name(obj, "rating_id", where), side=side, f_pred=_f_pred(ck, obj, where),
                 description=ck.text(obj, "description", where, required=False, max_chars=MAX_TEXT_CHARS))


def _resolution(ck: _Checker, obj: dict, where: str) -> tuple[int, int] | None:
    if not ck.has(obj, "resolution", where, ck.strict):
        return None
    v = obj["resolution"]
    ok = isinstance(v, list) and len(v) == 2 and all(
        isinstance(x, int) and not isinstance(x, bool) and 1 <= x <= MAX_SIDE_PX for x in v)
    if not ok:
        raise ck.fail(f"{where}.resolution", f"expected [width, height], whole numbers 1..{MAX_SIDE_PX}, got {_show(v)}")
    return int(v[0]), int(v[1])


def _confounds(ck: _Checker, obj: dict, where: str) -> None:
    """``confounds``: an object of finite numbers, ``null`` where a confound has no value (the
    walking speed of a one-frame BVH)."""
    if "confounds" not in obj:
        return
    conf = ck.obj(obj["confounds"], f"{where}.confounds")
    for k, v in conf.items():
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise ck.fail(f"{where}.confounds.{k}", f"expected a finite number, or null where there is none; "
                                                    f"got {_show(v)}")


def _stimulus(ck: _Checker, raw, where: str) -> Stimulus:
    obj = ck.obj(raw, where)
    strict = ck.strict
    agents_raw = obj.get("agents")
    if not isinstance(agents_raw, list):
        raise ck.fail(f"{where}.agents", f"expected a list of the rated agents, got {_show(agents_raw)}")
    if not agents_raw:
        raise ck.fail(f"{where}.agents", "needs at least one rated agent")
    agents = tuple(_agent(ck, a, f"{where}.agents[{i}]") for i, a in enumerate(agents_raw))
    ids = [a.rating_id for a in agents]
    if len(set(ids)) != len(ids):
        raise ck.fail(f"{where}.agents", f"rating_id repeated within one stimulus: {', '.join(ids)}")
    sha = ck.text(obj, "sha256", where, required=strict)
    if sha and not _SHA256.fullmatch(sha):
        raise ck.fail(f"{where}.sha256", f"expected 64 lowercase hex digits, got {quote(sha)}")
    for key in ("sidecar", "contact_sheet"):
        ck.relative_file(obj, key, where, required=strict)
    ck.number(obj, "frames", where, lo=1, hi=MAX_FRAMES, required=strict, integer=True)
    ck.number(obj, "seed", where, lo=-INT64_MAX - 1, hi=INT64_MAX, required=strict, integer=True)
    ck.number(obj, "fps", where, lo=0.0, hi=MAX_FPS, required=strict, lo_open=True)
    duration = ck.number(obj, "duration_s", where, lo=0.0, hi=MAX_DURATION_S, required=strict, lo_open=True)
    if strict:
        _confounds(ck, obj, where)
    return Stimulus(id=ck.ident(obj, "id", where), group=ck.name(obj, "group", where),
                    file=ck.relative_file(obj, "file", where, exists=True), agents=agents,
                    description=ck.text(obj, "description", where, required=strict, max_chars=MAX_TEXT_CHARS,
                                        empty=True),
                    duration_s=None if duration is None else float(duration), resolution=_resolution(ck, obj, where),
                    sha256=sha)


def _check_set(ck: _Checker, stimuli: list[Stimulus]) -> None:
    seen: dict[str, int] = {}
    owner: dict[str, tuple[int, str]] = {}     # rating_id -> (stimulus index, group)
    for i, s in enumerate(stimuli):
        ck.index = i
        if s.id in seen:
            raise ck.fail(f"stimuli[{i}].id", f"{quote(s.id)} repeats stimuli[{seen[s.id]}]")
        seen[s.id] = i
        for j, a in enumerate(s.agents):
            first = owner.setdefault(a.rating_id, (i, s.group))
            if first[1] != s.group:
                raise ck.fail(f"stimuli[{i}].agents[{j}].rating_id",
                              f"{quote(a.rating_id)} is already rated in stimuli[{first[0]}] of group "
                              f"{quote(first[1])}; only the L/R variants of one group may share a rating_id")
    ck.index = None


def _document(ck: _Checker, doc) -> StimulusSet:
    """The checked :class:`StimulusSet` of a parsed document (``ck`` says how strictly)."""
    if not isinstance(doc, dict):
        raise ck.fail("", "expected a JSON object at the top level")
    fmt = doc.get("format")
    if fmt != FORMAT:
        raise ck.fail("format", f"expected {FORMAT!r}, got {_show(fmt)}")
    set_info = doc.get("set", {} if not ck.strict else None)
    if not isinstance(set_info, dict):
        raise ck.fail("set", f"expected an object (the set's name, file, sha256), got {_show(set_info)}")
    if ck.strict and not isinstance(doc.get("versions"), dict):
        raise ck.fail("versions", f"expected an object, got {_show(doc.get('versions'))}")
    raw = doc.get("stimuli")
    if not isinstance(raw, list):
        raise ck.fail("stimuli", f"expected a list of stimuli, got {_show(raw)}")
    if not raw and not ck.strict:
        raise ck.fail("stimuli", "the set has no stimuli")
    stimuli = []
    for i, s in enumerate(raw):
        ck.index = i
        stimuli.append(_stimulus(ck, s, f"stimuli[{i}]"))
    _check_set(ck, stimuli)
    name = set_info.get("name")
    kind = set_info.get("kind")
    return StimulusSet(path=ck.path, folder=ck.folder,
                       name=name if isinstance(name, str) and name.isprintable() and name else ck.folder.name,
                       stimuli=tuple(stimuli), kind=kind if isinstance(kind, str) else "")


# ---------------------------------------------------------------- writing


def check_manifest(doc: dict, path: Path) -> None:
    """ManifestError unless ``doc`` follows the whole contract (what the batch writes)."""
    path = Path(path)
    _document(_Checker(path, path.parent, strict=True, check_files=False), doc)


def f_pred_bounds(f_pred) -> tuple[float | str, float | str]:
    """(lo, hi) of a number or a [lo, hi] range; ("", "") when absent (skeleton studies)."""
    if f_pred is None:
        return "", ""
    if isinstance(f_pred, (list, tuple)):
        return float(f_pred[0]), float(f_pred[1])
    return float(f_pred), float(f_pred)


def csv_rows(doc: dict) -> list[list]:
    """One row per (stimulus, agent), in ``CSV_HEADER`` order."""
    rows = []
    for st in doc["stimuli"]:
        for ag in st["agents"]:
            lo, hi = f_pred_bounds(ag.get("f_pred"))
            cues = ag.get("cues") or {}
            rows.append([st["id"], st["group"], st["file"], st["sha256"], st["frames"], st["fps"],
                         st["resolution"][0], st["resolution"][1], st["duration_s"], st["seed"],
                         ag["rating_id"], ag["side"], lo, hi, cues.get("gait", ""), cues.get("hand", ""),
                         cues.get("head", ""), cues.get("xi", ""), ag.get("rig", ""), ag.get("description", "")])
    return rows


def format_csv(doc: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_HEADER)
    w.writerows(csv_rows(doc))
    return buf.getvalue()


def write_manifest(folder: str | Path, doc: dict) -> tuple[Path, Path]:
    """Check ``doc`` and write ``folder/manifest.json`` and ``folder/manifest.csv`` atomically."""
    folder = Path(folder)
    check_manifest(doc, folder / "manifest.json")
    doc = dict(doc, stimuli=sorted(doc["stimuli"], key=lambda s: s["id"]))
    try:
        text = json.dumps(doc, indent=2, sort_keys=False, allow_nan=False) + "\n"
    except ValueError:          # NaN or infinity outside the checked keys: JSON has neither
        raise ManifestError(f"{_non_finite_key(doc)}: {NON_FINITE}", path=folder / "manifest.json") from None
    js = write_text_atomic(folder / "manifest.json", text)
    cs = write_text_atomic(folder / "manifest.csv", format_csv(doc))
    return js, cs


NON_FINITE = "NaN or infinite, which JSON cannot hold (the study would refuse the manifest)"


def _non_finite_key(doc) -> str:
    """The key of the first NaN or infinite number in ``doc`` (``stimuli[0].agents[1].x``)."""
    found = first_key(doc, lambda v: isinstance(v, float) and not math.isfinite(v))
    return (found[0] if found else "") or "the document"


# ---------------------------------------------------------------- reading


def manifest_path(path: str | Path) -> Path:
    """The manifest a command was pointed at: the file itself, or the folder's manifest.json
    (its manifest.csv if there is no JSON)."""
    p = Path(path)
    try:
        if p.is_dir():
            js = p / "manifest.json"
            return js if js.exists() or not (p / "manifest.csv").exists() else p / "manifest.csv"
    except (OSError, ValueError):
        pass
    return p


def read_manifest(path: str | Path) -> dict:
    """The document of a ``manifest.json`` (or the folder holding one), checked against the whole
    contract the batch writes; ManifestError naming the key."""
    p = Path(path)
    if p.is_dir():
        p = p / "manifest.json"
    doc = load_json(p, error=ManifestError, what="manifest")
    check_manifest(doc, p)
    return doc


def read_stimulus_set(path: str | Path) -> StimulusSet:
    """The study's view of a manifest: ``path`` is the output folder, its ``manifest.json`` or its
    ``manifest.csv``. Checks what the study needs (and every other key present); the videos must
    exist inside the manifest's folder. ManifestError naming the file and key on any problem."""
    p = manifest_path(path)
    if p.suffix.lower() == ".csv":
        doc, lines = csv_document(p)
    else:
        doc, lines = load_json(p, error=ManifestError, what="manifest"), None
    folder = p.parent
    return _document(_Checker(p, folder, strict=False, check_files=True, lines=lines), doc)


def _csv_number(text: str, column: str, path: Path, line: int, integer: bool):
    if text == "":
        return None
    what = f"column '{column}'"
    if integer:
        neg = text.startswith("-")
        value = parse_count(text[1:] if neg else text, what, hi=INT64_MAX, error=ManifestError, path=path, line=line)
        return -value if neg else value
    return parse_float(text, what, error=ManifestError, path=path, line=line)


def csv_document(path: Path) -> tuple[dict, dict[int, int]]:
    """A ``manifest.csv`` as the JSON document's study keys, and the CSV line of each stimulus.

    One row per (stimulus, agent); the rows of one stimulus are consecutive and agree on its
    columns. Numbers are read with the project's ASCII-only rules.
    """
    text = read_csv_text(path, error=ManifestError, what="manifest")        # the one CSV reading rule
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader, None)
    if header is None or [c.strip() for c in header] != CSV_HEADER:
        raise ManifestError(f"expected the header {','.join(CSV_HEADER)}", path=path, line=1)
    stimuli: list[dict] = []
    lines: dict[int, int] = {}
    ids: set[str] = set()                      # every stimulus id read so far
    shared = ("id", "group", "file", "sha256", "frames", "fps", "width", "height", "duration_s", "seed")
    for cells in reader:
        n = reader.line_num
        if not any(c.strip() for c in cells):
            continue
        if len(cells) != len(CSV_HEADER):
            raise ManifestError(f"{len(cells)} columns; expected {len(CSV_HEADER)}", path=path, line=n)
        row = dict(zip(CSV_HEADER, cells))
        num = {c: _csv_number(row[c], c, path, n, c in ("frames", "width", "height", "seed"))
               for c in ("frames", "fps", "width", "height", "duration_s", "seed", "f_pred_lo", "f_pred_hi")}
        lo, hi = num["f_pred_lo"], num["f_pred_hi"]
        if (lo is None) != (hi is None):
            raise ManifestError("columns 'f_pred_lo' and 'f_pred_hi': give both or neither", path=path, line=n)
        agent = {"rating_id": row["rating_id"], "side": row["side"], "description": row["description"],
                 "f_pred": None if lo is None else (lo if lo == hi else [lo, hi])}
        key = tuple(row[c] for c in shared)
        if stimuli and stimuli[-1]["_key"] == key:
            stimuli[-1]["agents"].append(agent)
            continue
        if row["id"] in ids:
            raise ManifestError(f"stimulus {quote(row['id'])}: its rows must be consecutive and agree on columns "
                                f"{', '.join(shared)}", path=path, line=n)
        entry = {"_key": key, "id": row["id"], "group": row["group"], "file": row["file"], "agents": [agent]}
        if row["sha256"]:
            entry["sha256"] = row["sha256"]
        for c in ("frames", "fps", "duration_s", "seed"):
            if num[c] is not None:
                entry[c] = num[c]
        if num["width"] is not None or num["height"] is not None:
            entry["resolution"] = [num["width"], num["height"]]
        lines[len(stimuli)] = n
        stimuli.append(entry)
        ids.add(row["id"])
    for s in stimuli:
        del s["_key"]
    return {"format": FORMAT, "set": _sibling_set(path), "stimuli": stimuli}, lines


def _sibling_set(csv_path: Path) -> dict:
    """The ``set`` block (name, kind) of the manifest.json beside a manifest.csv, which the CSV has
    no column for; the folder's name where there is none."""
    fallback = {"name": csv_path.parent.name}
    js = csv_path.with_suffix(".json")
    try:
        if not js.is_file():
            return fallback
        doc = load_json(js, error=ManifestError, what="manifest")
    except (ManifestError, OSError):
        return fallback
    info = doc.get("set") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        return fallback
    return {k: info[k] for k in ("name", "kind") if isinstance(info.get(k), str)} or fallback
