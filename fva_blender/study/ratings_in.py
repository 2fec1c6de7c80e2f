"""A vectorised fast path in front of the project's ratings reader (``friendliness.ratings``).

``fva study validate`` reads study files of 100,000 rows; the canonical reader checks row by row
(about 0.7 s for such a file). This reader accepts only *plain* files, checked column-wise with
numpy: no quoted fields, every item one of the eight names, every rating a single digit 1..7, a
known gender that never changes per participant, non-empty ids, no repeated rating, every response
complete. It builds exactly the :class:`~fva_blender.friendliness.ratings.Ratings` the canonical
reader would. Anything else (an error, a blank row, an odd but valid cell such as " 07") goes to
``read_ratings`` itself, which raises the project's one error message or reads the file. The
rules and messages stay in one place; tests check that both paths agree.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fva_blender.errors import RatingsError
from fva_blender.friendliness.ratings import (COLUMNS, GENDERS, ITEMS, UNNATURAL_ITEM, Ratings, Response,
                                              read_ratings)
from fva_blender.io.checks import read_csv_text
from fva_blender.study.columns import code, combine, first_repeat, paused_gc, read_table

ALL_ITEMS = ITEMS + (UNNATURAL_ITEM,)
DIGITS = tuple(str(d) for d in range(1, 8))


def read_ratings_fast(path: str | Path) -> Ratings:
    """Like ``friendliness.ratings.read_ratings`` (same result, same errors), vectorised when it can."""
    p = Path(path)
    text = read_csv_text(p, error=RatingsError, what="ratings file")     # the canonical reader's own rule
    fast = parse_plain(text, str(p))
    return fast if fast is not None else read_ratings(p)    # the canonical reader reads or words the error


def parse_plain(text: str, path: str = "<ratings>") -> Ratings | None:
    """The :class:`Ratings` of a plain file (module docstring), or None to leave it to the canonical reader."""
    if "\x00" in text:
        return None
    with paused_gc():
        return _plain(text, path)


def _columns(text: str):
    """Coded columns of a plain file, or None."""
    table, error, _ = read_table(text)
    if table is None or table.lines is None or table.n == 0 or table.short_row() is not None:
        return None
    names = table.names
    if any(names.count(c) != 1 for c in COLUMNS):
        return None
    lower = (lambda v: v.strip().lower())
    cols = {c: code(table.column(c), lower if c in ("item", "gender") else str.strip) for c in COLUMNS}
    if "" in cols["participant"][1] or "" in cols["stimulus"][1]:
        return None
    if not set(cols["item"][1]) <= set(ALL_ITEMS) or not set(cols["rating"][1]) <= set(DIGITS):
        return None
    if not set(cols["gender"][1]) <= set(GENDERS):
        return None
    return table, cols


def _plain(text: str, path: str) -> Ratings | None:
    got = _columns(text)
    if got is None:
        return None
    table, cols = got
    (p, p_names), (s, s_names) = cols["participant"], cols["stimulus"]
    g, g_names = cols["gender"]
    item = np.array([ALL_ITEMS.index(n) for n in cols["item"][1]], dtype=np.int64)[cols["item"][0]]
    rating = np.array([int(n) for n in cols["rating"][1]], dtype=np.int64)[cols["rating"][0]]
    if np.unique(p * len(g_names) + g).size != len(p_names):
        return None                                # a participant with two genders
    resp_key = combine(p, s)
    if first_repeat(combine(resp_key, item)) is not None:
        return None                                # a repeated rating
    uniq, first_row, inverse = np.unique(resp_key, return_index=True, return_inverse=True)
    order = np.argsort(first_row, kind="stable")   # responses in order of first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    r = rank[inverse]
    grid = np.zeros((uniq.size, len(ALL_ITEMS)), dtype=np.int64)
    grid[r, item] = rating
    if (grid[:, :len(ITEMS)] == 0).any():
        return None                                # an incomplete response
    first = first_row[order]
    gender_of = np.zeros(len(p_names), dtype=np.int64)
    gender_of[p] = g
    lines = table.lines
    responses = tuple(
        Response(participant=p_names[p[i]], gender=g_names[gender_of[p[i]]], stimulus=s_names[s[i]],
                 items=grid[k, :len(ITEMS)], unnatural=int(grid[k, -1]) or None, line=int(lines[i]))
        for k, i in enumerate(first.tolist()))
    _, s_first = np.unique(s, return_index=True)
    stimulus_lines = {s_names[c]: int(lines[s_first[c]]) for c in range(len(s_names))}
    return Ratings(path=path, responses=responses, stimulus_lines=stimulus_lines)
