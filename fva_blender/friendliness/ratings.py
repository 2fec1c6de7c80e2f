"""Reading and checking a friendliness-ratings CSV (the perception study of paper Section 4.1).

The file is in long format, one rating per row, with a header naming at least these columns
(any order, case-insensitive; extra columns such as ``age`` are ignored)::

    participant, gender, stimulus, item, rating

``item`` is one of the seven friendliness items (:data:`ITEMS`) or ``unnatural`` (the optional
"this gait looks unnatural" question, which is not a friendliness item). ``rating`` is an integer
on the 7-point Likert scale, 1..7. ``gender`` is ``female``, ``male``, ``other`` or blank
(case-insensitive); only female/male enter the gender t-test.

Every response (one participant rating one stimulus) must rate all seven items, because
Cronbach's alpha and the per-response score need complete responses. Every problem raises a
:class:`~fva_blender.errors.RatingsError` naming the file, the line and the column.
The full format is documented in ``docs/ratings_format.md``.
"""
from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fva_blender.errors import RatingsError
from fva_blender.io.checks import quote, read_csv_text, universal_newlines

# The seven items of the friendliness scale (paper Section 3.2, after Bergmann et al. 2012).
ITEMS: tuple[str, ...] = ("pleasant", "sensitive", "friendly", "helpful", "likable", "approachable",
                          "sociable")
UNNATURAL_ITEM = "unnatural"
COLUMNS: tuple[str, ...] = ("participant", "gender", "stimulus", "item", "rating")
GENDERS: tuple[str, ...] = ("female", "male", "other", "")
RATING_MIN, RATING_MAX = 1, 7


@dataclass(frozen=True)
class Response:
    """One participant's ratings of one stimulus.

    items : (7,) int ratings in :data:`ITEMS` order, each 1..7.
    unnatural : the unnaturalness rating 1..7, or None when not asked.
    line : file line of the response's first row (for messages).
    """

    participant: str
    gender: str
    stimulus: str
    items: np.ndarray
    unnatural: int | None
    line: int

    @property
    def score(self) -> float:
        """The response's friendliness score on the 1..7 scale: the mean of its seven items."""
        return float(self.items.mean())


@dataclass(frozen=True)
class Ratings:
    """A checked ratings file: its complete responses in file order.

    ``stimulus_lines`` maps each stimulus to the line where it first appears, so later checks
    (e.g. "no gait file for this stimulus") can point at a row.
    """

    path: str
    responses: tuple[Response, ...]
    stimulus_lines: dict[str, int]

    @property
    def stimuli(self) -> tuple[str, ...]:
        """Stimulus names in order of first appearance."""
        return tuple(self.stimulus_lines)

    def item_matrix(self) -> np.ndarray:
        """All responses' item ratings, ``(N, 7)`` float, rows in file order."""
        return np.stack([r.items for r in self.responses]).astype(float)


def read_ratings(path: str | Path) -> Ratings:
    """Read and check a ratings CSV; ``RatingsError`` naming file, line and column on any problem."""
    p = Path(path)
    return parse_ratings(read_csv_text(p, error=RatingsError, what="ratings file"), str(p))


def parse_ratings(text: str, path: str = "<ratings>") -> Ratings:
    """Parse CSV text (see the module docstring) into checked :class:`Ratings`; LF, CRLF and CR-only
    line ends read alike (``io.checks.universal_newlines``)."""
    rows = _read_rows(universal_newlines(text), path)
    cells = _collect_cells(rows, path)
    return _assemble(cells, path)


def _read_rows(text: str, path: str) -> list[tuple[int, dict[str, str]]]:
    """``(line, {column: stripped value})`` for every non-blank data row; checks the header."""
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        raise RatingsError("empty file: expected a header row " + ", ".join(COLUMNS), path=path, line=1) from None
    except csv.Error as exc:
        raise RatingsError(f"malformed CSV: {exc}", path=path, line=reader.line_num) from None
    names = [h.strip().lower() for h in header]
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise RatingsError(f"missing column(s) {', '.join(missing)}: the header must name "
                           f"{', '.join(COLUMNS)} (found {', '.join(names) or 'nothing'})", path=path, line=1)
    dupes = sorted({n for n in names if n in COLUMNS and names.count(n) > 1})
    if dupes:
        raise RatingsError(f"column(s) {', '.join(dupes)} appear more than once in the header", path=path, line=1)
    index = {c: names.index(c) for c in COLUMNS}
    out = []
    try:
        for row in reader:
            if not any(cell.strip() for cell in row):
                continue
            if len(row) < len(names):
                raise RatingsError(f"row has {len(row)} cells, the header has {len(names)}",
                                   path=path, line=reader.line_num)
            out.append((reader.line_num, {c: row[i].strip() for c, i in index.items()}))
    except csv.Error as exc:
        raise RatingsError(f"malformed CSV: {exc}", path=path, line=reader.line_num) from None
    if not out:
        raise RatingsError("no ratings: the file has a header but no data rows", path=path, line=1)
    return out


@dataclass
class _Cells:
    """Checked rows grouped by (participant, stimulus), in order of first appearance."""

    ratings: dict[tuple[str, str], dict[str, tuple[int, int]]]   # key -> item -> (rating, line)
    gender: dict[str, tuple[str, int]]                            # participant -> (gender, line)
    stimulus_lines: dict[str, int]


def _collect_cells(rows: list[tuple[int, dict[str, str]]], path: str) -> _Cells:
    cells = _Cells({}, {}, {})
    for line, row in rows:
        for col in ("participant", "stimulus"):
            if not row[col]:
                raise RatingsError(f"column {col!r} is empty", path=path, line=line)
        item = row["item"].lower()
        if item not in ITEMS and item != UNNATURAL_ITEM:
            raise RatingsError(f"column 'item': unknown item {row['item']!r}; expected one of "
                               f"{', '.join(ITEMS)} or {UNNATURAL_ITEM}", path=path, line=line)
        rating = _parse_rating(row["rating"], path, line)
        gender = _check_gender(cells, row["participant"], row["gender"], path, line)
        cells.gender.setdefault(row["participant"], (gender, line))
        cells.stimulus_lines.setdefault(row["stimulus"], line)
        by_item = cells.ratings.setdefault((row["participant"], row["stimulus"]), {})
        if item in by_item:
            raise RatingsError(f"duplicate rating: participant {row['participant']!r} already rated item "
                               f"{item!r} of stimulus {row['stimulus']!r} on line {by_item[item][1]}",
                               path=path, line=line)
        by_item[item] = (rating, line)
    return cells


def _parse_rating(value: str, path: str, line: int) -> int:
    # ASCII digits only: int() would also take '٣', '+3', '0_3' and 5000-digit numbers.
    if not re.fullmatch(r"[+-]?[0-9]{1,3}", value, re.ASCII):
        raise RatingsError(f"column 'rating': {quote(value)} is not an integer; expected {RATING_MIN}..{RATING_MAX}",
                           path=path, line=line)
    rating = int(value)
    if not RATING_MIN <= rating <= RATING_MAX:
        raise RatingsError(f"column 'rating': {rating} is outside the 7-point scale {RATING_MIN}..{RATING_MAX}",
                           path=path, line=line)
    return rating


def _check_gender(cells: _Cells, participant: str, value: str, path: str, line: int) -> str:
    gender = value.lower()
    if gender not in GENDERS:
        raise RatingsError(f"column 'gender': {value!r} is not one of female, male, other or blank "
                           f"(use 'other' for any other answer)", path=path, line=line)
    earlier = cells.gender.get(participant)
    if earlier is not None and earlier[0] != gender:
        raise RatingsError(f"column 'gender': participant {participant!r} was {earlier[0] or 'blank'!r} on line "
                           f"{earlier[1]}, here {gender or 'blank'!r}", path=path, line=line)
    return gender


def _assemble(cells: _Cells, path: str) -> Ratings:
    responses = []
    for (participant, stimulus), by_item in cells.ratings.items():
        first_line = min(line for _, line in by_item.values())
        missing = [it for it in ITEMS if it not in by_item]
        if missing:
            raise RatingsError(f"incomplete response: participant {participant!r} rated stimulus {stimulus!r} "
                               f"on {len(ITEMS) - len(missing)} of the 7 friendliness items; missing: "
                               f"{', '.join(missing)}", path=path, line=first_line)
        unnatural = by_item.get(UNNATURAL_ITEM)
        responses.append(Response(
            participant=participant, gender=cells.gender[participant][0], stimulus=stimulus,
            items=np.array([by_item[it][0] for it in ITEMS], dtype=np.int64),
            unnatural=None if unnatural is None else unnatural[0], line=first_line))
    return Ratings(path=path, responses=tuple(responses), stimulus_lines=dict(cells.stimulus_lines))
