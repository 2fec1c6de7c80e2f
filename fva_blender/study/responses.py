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

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fva_blender.errors import StudyError
from fva_blender.io.checks import is_decimal, quote, read_csv_text
from fva_blender.study.columns import Table, code, combine, first_repeat, paused_gc, read_table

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


TEXT_COLUMNS = ("participant", "model", "condition", "measure")


def _table(text: str, path: str) -> Table:
    table, error, line = read_table(text)
    if table is None:
        raise StudyError(error, path=path, line=line)
    if not table.names:
        raise StudyError("empty file: expected a header row " + ", ".join(COLUMNS), path=path, line=1)
    missing = [c for c in COLUMNS if c not in table.names]
    if missing:
        raise StudyError(f"missing column(s) {', '.join(missing)}: the header must name {', '.join(COLUMNS)} "
                         f"(found {', '.join(table.names) or 'nothing'})", path=path, line=1)
    if table.n == 0:
        raise StudyError("no responses: the file has a header but no data rows", path=path, line=1)
    short = table.short_row()
    if short is not None:
        raise StudyError(f"row has {table.width(short)} cells, the header has {len(table.names)}",
                         path=path, line=table.line(short))
    return table


_NOT_IN_NUMBERS = re.compile(r"[^0-9.eE+\-\s]", re.ASCII)


def _values(table: Table, path: str, scale: tuple[float, float]) -> np.ndarray:
    """The value column by the project's one number rule (``io.checks.is_decimal``: ASCII digits,
    one '.', an exponent; not '١', '１', '1_0', 'nan', 'inf'), checked once per distinct cell."""
    raw = table.column("value")
    value = None
    if not _NOT_IN_NUMBERS.search("".join(raw)):
        # Only ASCII digits, '.', 'e', signs and blanks: numpy's parse then reads exactly what the rule
        # reads (or fails, and the check below finds the cell), ten times faster than a check per cell.
        try:
            value = np.array(raw, dtype=float)
        except ValueError:
            pass
    if value is None:
        codes, distinct = code(raw)
        ok = np.fromiter(map(is_decimal, distinct), bool, len(distinct))
        if not ok.all():
            bad = int(np.argmax(~ok[codes]))
            raise StudyError(f"column 'value': {quote(distinct[codes[bad]])} is not a number (digits 0-9, one "
                             f"'.', an optional exponent)", path=path, line=table.line(bad))
        value = np.array(distinct, dtype=float)[codes] if len(distinct) else np.zeros(0)
    outside = ~np.isfinite(value) | (value < scale[0]) | (value > scale[1])
    if outside.any():
        bad = int(np.argmax(outside))
        raise StudyError(f"column 'value': {raw[bad].strip()} is outside the scale {scale[0]:g}..{scale[1]:g} "
                         f"(set --scale-min/--scale-max for another scale)", path=path,
                         line=table.line(bad))
    return value


def _coded(table: Table) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
    return {c: code(table.column(c)) for c in TEXT_COLUMNS}


def _empty_row(coded: dict) -> tuple[str, int] | None:
    """The first (column, row) whose cell is empty, or None."""
    hits = [(int(np.argmax(codes == names.index(""))), c) for c, (codes, names) in coded.items()
            if "" in names]
    return None if not hits else min(hits)[::-1]


def parse_responses(text: str, path: str = "<responses>", scale: tuple[float, float] = (1.0, 7.0)) -> Responses:
    """Parse CSV text (see the module docstring) into checked, coded :class:`Responses`."""
    with paused_gc():
        return _parse(text, path, scale)


def _parse(text: str, path: str, scale: tuple[float, float]) -> Responses:
    table = _table(text, path)
    coded = _coded(table)
    if _empty_row(coded) is not None:                  # rows of blank cells are skipped, like blank lines
        table = table.drop_blank()
        if table.n == 0:
            raise StudyError("no responses: the file has a header but no data rows", path=path, line=1)
        coded = _coded(table)
        empty = _empty_row(coded)
        if empty is not None:
            raise StudyError(f"column {empty[0]!r} is empty", path=path, line=table.line(empty[1]))
    value = _values(table, path, scale)
    names = {c: coded[c][1] for c in coded}
    _check_unique(coded, names, table, path)
    return Responses(path=path, value=value, names=names, **{c: coded[c][0] for c in TEXT_COLUMNS})


def _check_unique(coded: dict, names: dict, table: Table, path: str) -> None:
    """One value per (participant, model, condition, measure); else an error at the repeat."""
    repeat = first_repeat(combine(*(coded[c][0] for c in TEXT_COLUMNS)))
    if repeat is not None:
        first, second = repeat
        who = ", ".join(f"{c} {names[c][coded[c][0][second]]!r}" for c in TEXT_COLUMNS)
        raise StudyError(f"duplicate response: {who} already has a value on line "
                         f"{table.line(first)}", path=path,
                         line=table.line(second))


def read_responses(path: str | Path, scale: tuple[float, float] = (1.0, 7.0)) -> Responses:
    """Read and check a responses CSV; ``StudyError`` naming file, line and column on any problem."""
    p = Path(path)
    return parse_responses(read_csv_text(p, error=StudyError, what="responses file"), str(p), scale)
