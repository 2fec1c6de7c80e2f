"""The gait library: each gait file with its friendliness f and where f came from (a TOML file).

Layout (``mocap/gaits.toml``)::

    format = 1

    [gaits.brisk_walk]          # the gait's name: its file stem
    file = "brisk_walk.bvh"     # relative to the library's folder
    f = 0.71                    # friendliness in [0, 1]
    n_raters = 0                # participants who rated it (0 for estimates)
    source = "estimate"         # "ratings" (perception study, Eq 1-2) or "estimate" (gait features)

    [gaits.brisk_walk.provenance]   # what produced f: the ratings file and item means, or the
    method = "..."                  # estimator version and the gait features it used

``source = "estimate"`` means f was *not* measured: it is a heuristic from gait features
(:mod:`fva_blender.friendliness.estimate`). Fitted ratings replace estimates (:func:`merge_fitted`);
estimates never replace ratings (:func:`merge_estimates`).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from fva_blender.errors import FVAError
from fva_blender.io.atomic import write_text_atomic
from fva_blender.io.checks import load_toml, quote, toml_str, type_name

FORMAT_VERSION = 1
SOURCES = ("ratings", "estimate")
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")
MAX_PROVENANCE_DEPTH = 3       # provenance.features.x: tables inside provenance, at most this deep
MAX_TEXT_CHARS = 10_000


class GaitLibraryError(FVAError):
    """A gait library file that is malformed, or a library that cannot answer (e.g. empty)."""


@dataclass(frozen=True)
class GaitEntry:
    """One gait of the library.

    file : path of the gait file relative to the library's folder (POSIX separators).
    f : friendliness in [0, 1]. n_raters : participants behind f (0 for an estimate).
    source : "ratings" or "estimate". provenance : scalars and one level of nested tables.
    """

    name: str
    file: str
    f: float
    n_raters: int
    source: str
    provenance: dict = field(default_factory=dict)


@dataclass(frozen=True)
class GaitLibrary:
    """Gaits by name, plus the library file's location (to resolve relative gait paths)."""

    entries: tuple[GaitEntry, ...]
    path: Path | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.entries)

    def get(self, name: str) -> GaitEntry:
        for e in self.entries:
            if e.name == name:
                return e
        raise GaitLibraryError(f"no gait named {name!r} (have: {', '.join(self.names) or 'none'})",
                               path=self.path)

    def resolve(self, entry: GaitEntry) -> Path:
        """The gait file's absolute path (relative paths are relative to the library's folder)."""
        base = self.path.parent if self.path is not None else Path.cwd()
        return (base / entry.file).resolve()


def load_library(path: str | Path) -> GaitLibrary:
    """Read and check a gait library TOML; ``GaitLibraryError`` naming the file and key."""
    p = Path(path)
    data = load_toml(p, error=GaitLibraryError, what="gait library")
    if isinstance(data.get("format"), bool) or data.get("format") != FORMAT_VERSION:
        raise GaitLibraryError(f"key 'format': expected {FORMAT_VERSION}, got {data.get('format')!r}", path=p)
    gaits = data.get("gaits", {})
    if not isinstance(gaits, dict):
        raise GaitLibraryError("key 'gaits': expected a table of gaits", path=p)
    entries = tuple(_entry_from_toml(name, table, p) for name, table in gaits.items())
    return GaitLibrary(entries=entries, path=p.resolve())


def _entry_from_toml(name: str, table: object, path: Path) -> GaitEntry:
    where = f"gaits.{name}"

    def bad(key: str, expected: str, got: object) -> GaitLibraryError:
        return GaitLibraryError(f"key '{where}.{key}': expected {expected}, got {got!r}", path=path)

    if not isinstance(table, dict):
        raise GaitLibraryError(f"key '{where}': expected a table", path=path)
    toml_str(name, f"gait name {quote(name)}", error=GaitLibraryError, path=path, max_chars=255)
    file, f, n, source = (table.get(k) for k in ("file", "f", "n_raters", "source"))
    if not isinstance(file, str) or not file or len(file) > 4096 or "\x00" in file:
        raise bad("file", "a non-empty path string", file)
    if isinstance(f, bool) or not isinstance(f, (int, float)) or not (0.0 <= f <= 1.0):
        raise bad("f", "a number in [0, 1]", f)
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise bad("n_raters", "an integer >= 0", n)
    if source not in SOURCES:
        raise bad("source", " or ".join(repr(s) for s in SOURCES), source)
    if source == "ratings" and n < 1:
        raise bad("n_raters", "at least 1 when source = 'ratings'", n)
    provenance = table.get("provenance", {})
    if not isinstance(provenance, dict):
        raise bad("provenance", "a table", provenance)
    _check_provenance(provenance, f"{where}.provenance", path)
    return GaitEntry(name=name, file=file, f=float(f), n_raters=n, source=source, provenance=provenance)


def _check_provenance(table: dict, where: str, path: Path) -> None:
    """Only what the library can write back: strings, booleans, 64-bit integers, finite numbers,
    arrays of those, and tables of them (at most ``MAX_PROVENANCE_DEPTH`` deep); no dates."""
    stack = [(where, table, 1)]
    while stack:
        key, tab, depth = stack.pop()
        for k, v in tab.items():
            name = f"{key}.{k}"
            if isinstance(v, dict):
                if depth >= MAX_PROVENANCE_DEPTH:
                    raise GaitLibraryError(f"key {quote(name)}: tables nested deeper than {MAX_PROVENANCE_DEPTH} "
                                           "levels", path=path)
                stack.append((name, v, depth + 1))
            else:
                for i, x in enumerate(v if isinstance(v, list) else [v]):
                    if not _storable_scalar(x):
                        at = f"{name}[{i}]" if isinstance(v, list) else name
                        raise GaitLibraryError(f"key {quote(at)}: expected a string, boolean, integer or finite "
                                               f"number, found {type_name(x)} {quote(x)}", path=path)


def _storable_scalar(x: object) -> bool:
    if isinstance(x, str):
        return len(x) <= MAX_TEXT_CHARS
    if isinstance(x, float):
        return math.isfinite(x)
    return isinstance(x, (bool, int))


def format_library(library: GaitLibrary) -> str:
    """TOML text of ``library``, gaits sorted by name (stable diffs)."""
    lines = [
        "# fva_blender gait library: perceived friendliness f in [0, 1] for each gait file.",
        "# source = \"ratings\": f fitted from a perception study (paper Eq 1-2, `fva model fit`).",
        "# source = \"estimate\": f ESTIMATED from gait features (`fva model estimate`); not a measurement.",
        f"format = {FORMAT_VERSION}",
    ]
    for e in sorted(library.entries, key=lambda e: e.name):
        key = f"gaits.{_key(e.name)}"
        lines += ["", f"[{key}]"]
        lines += [f"{k} = {_value(v)}" for k, v in
                  (("file", e.file), ("f", e.f), ("n_raters", e.n_raters), ("source", e.source))]
        lines += _table(f"{key}.provenance", e.provenance)
    return "\n".join(lines) + "\n"


def write_library(library: GaitLibrary, path: str | Path) -> Path:
    """Write ``library`` atomically as TOML; returns the path."""
    return write_text_atomic(path, format_library(library))


def merge_fitted(existing: GaitLibrary | None, fitted: list[GaitEntry]) -> GaitLibrary:
    """``existing`` with every gait in ``fitted`` replaced or added (ratings override estimates)."""
    new = {e.name: e for e in fitted}
    kept = [e for e in (existing.entries if existing else ()) if e.name not in new]
    return GaitLibrary(entries=tuple(kept) + tuple(fitted), path=existing.path if existing else None)


def merge_estimates(existing: GaitLibrary | None, estimated: list[GaitEntry]) -> tuple[GaitLibrary, list[str]]:
    """``existing`` plus ``estimated``, except gaits that already have ratings (those are kept).

    Returns the merged library and the names whose ratings were kept instead of the estimate.
    """
    old = {e.name: e for e in (existing.entries if existing else ())}
    rated = [e.name for e in estimated if e.name in old and old[e.name].source == "ratings"]
    fresh = [e for e in estimated if e.name not in rated]
    fresh_names = {e.name for e in fresh}
    kept = [e for e in old.values() if e.name not in fresh_names]
    return GaitLibrary(entries=tuple(kept) + tuple(fresh), path=existing.path if existing else None), rated


def _key(name: str) -> str:
    return name if _BARE_KEY.match(name) else _string(name)


def _string(s: str) -> str:
    """A TOML basic string; escapes quotes, backslashes and control characters."""
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot store a non-finite number ({v}) in the gait library")
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if hasattr(v, "item"):  # numpy scalars
        return _value(v.item())
    raise TypeError(f"cannot store {type(v).__name__} in the gait library")


def _table(key: str, table: dict) -> list[str]:
    """``[key]`` with its scalar entries, then its sub-tables (TOML requires that order)."""
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
    subtables = {k: v for k, v in table.items() if isinstance(v, dict)}
    lines = ["", f"[{key}]"] + [f"{_key(k)} = {_value(v)}" for k, v in scalars.items()]
    for k, v in subtables.items():
        lines += _table(f"{key}.{_key(k)}", v)
    return lines
