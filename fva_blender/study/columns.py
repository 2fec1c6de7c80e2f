"""Fast column access to a long-format CSV: the csv module splits, columns are coded as integers.

The study readers check 100,000-row files in a fraction of a second by touching each row in Python
at most once: the rows become columns with ``zip``, each text column becomes integer codes through a
dict (first-appearance order), and the checks run on numpy arrays. Stripping and lower-casing act
on the few distinct values, not on every cell, and the garbage collector pauses meanwhile
(:func:`paused_gc`). File lines are known without a scan when the text has no quoted fields (one
row per line); otherwise :meth:`Table.line` rescans, which only happens to report an error.
"""
from __future__ import annotations

import contextlib
import csv
import gc
import io
from typing import Iterator

import numpy as np

from fva_blender.io.checks import universal_newlines


@contextlib.contextmanager
def paused_gc() -> Iterator[None]:
    """Pause the cyclic garbage collector while parsing: 100,000 row lists would otherwise trigger
    collections that scan them all again and again (it halves the parse time); restores the state."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


class Table:
    """The data rows of a CSV text as columns.

    names : header names, stripped and lower-cased.
    n : data rows (empty lines are not rows).
    lines : ``(n,)`` file line of each row, or None when quoted fields may span lines.
    """

    def __init__(self, text: str, names: list[str], rows: list[list[str]], lines: np.ndarray | None):
        self.text, self.names, self.n, self.lines = text, names, len(rows), lines
        self._rows = rows
        self._cols: list[tuple[str, ...]] | None = None

    def line(self, i: int) -> int:
        """File line of row ``i`` (for messages)."""
        if self.lines is not None:
            return int(self.lines[i])
        reader = csv.reader(io.StringIO(self.text))
        next(reader, None)
        k = -1
        for row in reader:
            k += row != []
            if k == i:
                return reader.line_num
        return reader.line_num

    def drop_blank(self) -> "Table":
        """The table without rows whose cells are all blank (the slow path, for files that have them)."""
        keep = [i for i, r in enumerate(self._rows) if any(c.strip() for c in r)]
        lines = np.array([self.line(i) for i in keep], dtype=np.int64)
        return Table(self.text, self.names, [self._rows[i] for i in keep], lines)

    def width(self, i: int) -> int:
        """Cells in row ``i``."""
        return len(self._rows[i])

    def short_row(self) -> int | None:
        """Index of the first row with fewer cells than the header, or None."""
        width = len(self.names)
        if min(map(len, self._rows), default=width) >= width:
            return None
        return next(i for i, r in enumerate(self._rows) if len(r) < width)

    def column(self, name: str) -> tuple[str, ...]:
        """The raw cells of column ``name`` (needs :meth:`short_row` to be None)."""
        if self._cols is None:
            width = len(self.names)
            same = max(map(len, self._rows), default=width) == width
            self._cols = list(zip(*(self._rows if same else [r[:width] for r in self._rows])))
        return self._cols[self.names.index(name)]


def read_table(text: str) -> tuple[Table | None, str | None, int]:
    """``(table, None, 0)``, or ``(None, csv error message, line)`` for malformed CSV.

    A missing header gives an empty-names table. Empty lines are skipped; rows of empty cells
    (",,,,") are kept here and dropped by :meth:`Table.drop_blank` when a reader finds empty values.
    LF, CRLF and CR-only line ends read alike (``io.checks.universal_newlines``).
    """
    text = universal_newlines(text)
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader, [])
        rows = list(reader)
    except csv.Error as exc:
        return None, f"malformed CSV: {exc}", reader.line_num
    lines = None
    if '"' not in text:                                # one row per file line: lines by counting
        lines = np.arange(2, len(rows) + 2, dtype=np.int64)
    if [] in rows:                                     # empty lines: rare, so test before filtering
        keep = [i for i, r in enumerate(rows) if r]
        lines = None if lines is None else lines[keep]
        rows = [rows[i] for i in keep]
    return Table(text, [h.strip().lower() for h in header], rows, lines), None, 0


def code(values: tuple[str, ...], normalise=str.strip) -> tuple[np.ndarray, tuple[str, ...]]:
    """Integer codes ``(N,)`` and the distinct ``normalise``-d values in order of first appearance.

    Raw cells are coded first (a dict over N cells), then ``normalise`` runs on the distinct cells
    only, and cells that normalise alike ("Male" and "male ") share a code.
    """
    distinct = list(dict.fromkeys(values))             # first-appearance order; every loop here runs in C
    index = dict(zip(distinct, range(len(distinct))))
    raw = np.fromiter(map(index.__getitem__, values), np.int64, len(values))
    normed = list(map(normalise, distinct))
    clean = list(dict.fromkeys(normed))
    clean_index = dict(zip(clean, range(len(clean))))
    remap = np.fromiter(map(clean_index.__getitem__, normed), np.int64, len(normed))
    return remap[raw] if raw.size else raw, tuple(clean)


def combine(*codes: np.ndarray) -> np.ndarray:
    """One int64 code per row for the tuple of ``codes`` (each ``(N,)`` non-negative int): equal rows
    get equal codes. Columns are packed as mixed-radix digits while the product of their sizes fits
    in int64, and re-coded densely (a sort) only when it would not: four columns of 65,536 names
    each packed blindly would wrap (2**64 == 0) and make different rows equal."""
    key = np.asarray(codes[0], np.int64)
    if key.size == 0:
        return key
    bound = int(key.max()) + 1                         # every key is < bound
    for c in codes[1:]:
        c = np.asarray(c, np.int64)
        size = int(c.max()) + 1
        if bound * size > 2 ** 62:
            key = np.unique(key, return_inverse=True)[1].astype(np.int64, copy=False)
            bound = int(key.max()) + 1                 # now at most the number of rows
        key = key * size + c
        bound *= size
    return key


def first_repeat(keys: np.ndarray) -> tuple[int, int] | None:
    """``(first row, repeating row)`` of the earliest-repeating key in ``keys`` ``(N,)`` int, or None."""
    order = np.argsort(keys, kind="stable")
    same = keys[order][1:] == keys[order][:-1]
    if not same.any():
        return None
    second = int(order[1:][same].min())
    first = int(order[np.searchsorted(keys[order], keys[second])])
    return first, second
