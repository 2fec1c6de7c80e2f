"""Reading a comparison study's responses (the paper's AR study, Section 6) in long format.

One row per (participant, model, condition, measure)::

    participant,model,condition,measure,value
    p01,John,Default,friendliness,4.714
    p01,John,FVA,friendliness,5.143

``value`` is the participant's mean over a measure's items on the questionnaire's scale (1..7 by
default), so it may be fractional. ``model`` is the character (the paper's John and Ryan) and
``condition`` the agent type compared (Default vs FVA). Extra columns are ignored, the header may
use any order and letter case, blank lines are skipped.

The reader is vectorised (the CSV module splits, numpy checks and codes the columns), so 100,000
rows read in well under a second. Any problem raises :class:`~fva_blender.errors.StudyError` naming
the file, the line and the column; the slow line-by-line scan runs only to locate an error.
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fva_blender.errors import StudyError

COLUMNS: tuple[str, ...] = ("participant", "model", "condition", "measure", "value")


@dataclass(frozen=True)
class Responses:
    """Checked responses as coded columns (all arrays ``(N,)``, rows in file order).

    participant, model, condition, measure : int codes into the matching ``*_names`` tuples,
        whose order is the order of first appearance in the file.
    value : float, on the scale [scale_min, scale_max].
    """

    path: str
    participant: np.ndarray
    model: np.ndarray
    condition: np.ndarray
    measure: np.ndarray
    value: np.ndarray
    names: dict[str, tuple[str, ...]]

    def __len__(self) -> int:
        return int(self.value.size)


def _code(values: list[str]) -> tuple[np.ndarray, tuple[str, ...]]:
    """Integer codes and the distinct names in order of first appearance."""
    arr = np.asarray(values, dtype=object)
    uniq, first, inverse = np.unique(arr.astype(str), return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")                  # sorted-unique index -> appearance rank
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return rank[inverse], tuple(str(u) for u in uniq[order])


def _line_of(text: str, row_index: int) -> int:
    """File line of the ``row_index``-th non-blank data row (only used to report an error)."""
    reader = csv.reader(io.StringIO(text))
    next(reader, None)
    i = -1
    for row in reader:
        if any(row):
            i += 1
            if i == row_index:
                return reader.line_num
    return reader.line_num


def _split(text: str, path: str) -> tuple[dict[str, int], list[list[str]]]:
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader)
        rows = [r for r in reader if any(r)]
    except StopIteration:
        raise StudyError("empty file: expected a header row " + ", ".join(COLUMNS), path=path, line=1) from None
    except csv.Error as exc:
        raise StudyError(f"malformed CSV: {exc}", path=path, line=reader.line_num) from None
    names = [h.strip().lower() for h in header]
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise StudyError(f"missing column(s) {', '.join(missing)}: the header must name {', '.join(COLUMNS)} "
                         f"(found {', '.join(names) or 'nothing'})", path=path, line=1)
    if not rows:
        raise StudyError("no responses: the file has a header but no data rows", path=path, line=1)
    short = next((i for i, r in enumerate(rows) if len(r) < len(names)), None)
    if short is not None:
        raise StudyError(f"row has {len(rows[short])} cells, the header has {len(names)}",
                         path=path, line=_line_of(text, short))
    return {c: names.index(c) for c in COLUMNS}, rows


def _values(raw: list[str], text: str, path: str, scale: tuple[float, float]) -> np.ndarray:
    try:
        value = np.array(raw, dtype=float)
    except ValueError:
        bad = next(i for i, v in enumerate(raw) if not _is_float(v))
        raise StudyError(f"column 'value': {raw[bad]!r} is not a number", path=path,
                         line=_line_of(text, bad)) from None
    outside = ~np.isfinite(value) | (value < scale[0]) | (value > scale[1])
    if outside.any():
        bad = int(np.argmax(outside))
        raise StudyError(f"column 'value': {raw[bad]} is outside the scale {scale[0]:g}..{scale[1]:g} "
                         f"(set --scale-min/--scale-max for another scale)", path=path, line=_line_of(text, bad))
    return value


def _is_float(v: str) -> bool:
    try:
        float(v)
    except ValueError:
        return False
    return True


def parse_responses(text: str, path: str = "<responses>", scale: tuple[float, float] = (1.0, 7.0)) -> Responses:
    """Parse CSV text (see the module docstring) into checked, coded :class:`Responses`."""
    index, rows = _split(text, path)
    cols = {c: [r[i].strip() for r in rows] for c, i in index.items()}
    for c in ("participant", "model", "condition", "measure"):
        empty = next((i for i, v in enumerate(cols[c]) if not v), None)
        if empty is not None:
            raise StudyError(f"column {c!r} is empty", path=path, line=_line_of(text, empty))
    value = _values(cols["value"], text, path, scale)
    coded = {c: _code(cols[c]) for c in ("participant", "model", "condition", "measure")}
    names = {c: coded[c][1] for c in coded}
    _check_unique(coded, names, text, path)
    return Responses(path=path, value=value, names=names,
                     **{c: coded[c][0] for c in ("participant", "model", "condition", "measure")})


def _check_unique(coded: dict, names: dict, text: str, path: str) -> None:
    """One value per (participant, model, condition, measure); else an error at the repeat."""
    keys = np.zeros(coded["participant"][0].size, dtype=np.int64)
    for c in ("participant", "model", "condition", "measure"):
        keys = keys * len(names[c]) + coded[c][0]
    order = np.argsort(keys, kind="stable")
    repeat = keys[order][1:] == keys[order][:-1]
    if repeat.any():
        rows_at = order[1:][repeat]
        second = int(rows_at.min())
        first = int(order[np.searchsorted(keys[order], keys[second])])
        who = ", ".join(f"{c} {names[c][coded[c][0][second]]!r}" for c in ("participant", "model", "condition",
                                                                             "measure"))
        raise StudyError(f"duplicate response: {who} already has a value on line {_line_of(text, first)}",
                         path=path, line=_line_of(text, second))


def read_responses(path: str | Path, scale: tuple[float, float] = (1.0, 7.0)) -> Responses:
    """Read and check a responses CSV; ``StudyError`` naming file, line and column on any problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise StudyError("responses file not found", path=p) from None
    except UnicodeDecodeError as exc:
        raise StudyError(f"not UTF-8 text (byte {exc.start})", path=p) from None
    except OSError as exc:
        raise StudyError(f"cannot read: {exc.strerror}", path=p) from None
    return parse_responses(text, str(p), scale)
