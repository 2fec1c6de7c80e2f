"""Merging what a web study sends back into one ratings CSV (``fva study collect``).

Participants' answers arrive as one file each: the CSV the page downloads
(``fva-ratings-<pid>-<time>.csv``) or the JSON body it POSTs (``fva-study-result/1``, whose
``ratings_csv`` is the same CSV). Each file is checked with the project's ratings reader, so a
broken file is named with its line. A participant who appears in two files is an error, unless the
two are identical (the "Save my answers" button downloads the same file again), which is
skipped and reported. ``exclude_failed_attention`` drops participants whose attention check failed.
"""
from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

from fva_blender.errors import StudyError
from fva_blender.friendliness.ratings import parse_ratings
from fva_blender.io.checks import read_csv_text, universal_newlines
from fva_blender.study.webconfig import CSV_COLUMNS

RESULT_FORMAT = "fva-study-result/1"


@dataclass
class Collected:
    header: list[str] = field(default_factory=lambda: list(CSV_COLUMNS))
    rows: list[dict[str, str]] = field(default_factory=list)
    participants: dict[str, Path] = field(default_factory=dict)     # participant -> file
    duplicates: list[Path] = field(default_factory=list)
    excluded: list[str] = field(default_factory=list)

    def csv_text(self) -> str:
        out = io.StringIO()
        w = csv.DictWriter(out, fieldnames=self.header, lineterminator="\n", extrasaction="ignore")
        w.writeheader()
        w.writerows(self.rows)
        return out.getvalue()


def result_files(paths: list[Path]) -> list[Path]:
    """The given files, and the *.csv / *.json files directly inside given folders, sorted."""
    out = []
    for p in paths:
        if p.is_dir():
            out += sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in (".csv", ".json"))
        elif p.is_file():
            out.append(p)
        else:
            raise StudyError("no such file or folder", path=p)
    if not out:
        raise StudyError(f"no result files (*.csv downloads or *.json POST bodies) in {', '.join(map(str, paths))}")
    return out


def _ratings_text(path: Path) -> str:
    """A result file's ratings CSV text, by the CSV rule of every reader (``io.checks.read_csv_text``)."""
    text = read_csv_text(path, error=StudyError, what="result file")
    if path.suffix.lower() != ".json":
        return text
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise StudyError(f"column {exc.colno}: not valid JSON: {exc.msg}", path=path, line=exc.lineno) from None
    if not isinstance(doc, dict) or doc.get("format") != RESULT_FORMAT or not isinstance(doc.get("ratings_csv"), str):
        raise StudyError(f"not a study result: expected a JSON object with format {RESULT_FORMAT!r} and "
                         f"ratings_csv (the body the study page POSTs)", path=path)
    return universal_newlines(doc["ratings_csv"])


def collect(paths: list[Path], exclude_failed_attention: bool = False) -> Collected:
    """Merge the result files ``paths`` (see the module docstring)."""
    got = Collected()
    seen_text: dict[str, str] = {}                    # participant -> the text that brought them
    for path in result_files(paths):
        text = _ratings_text(path)
        ratings = parse_ratings(text, str(path))      # checks the file; errors name it and the line
        reader = csv.DictReader(io.StringIO(text))
        names = [n.strip().lower() for n in reader.fieldnames or []]
        got.header += [n for n in names if n not in got.header]
        people = {r.participant for r in ratings.responses}
        repeats = people & set(got.participants)
        if repeats:
            if all(seen_text[p] == text for p in repeats) and people == repeats:
                got.duplicates.append(path)
                continue
            p = sorted(repeats)[0]
            raise StudyError(f"participant {p!r} is also in {got.participants[p]}; keep one of the two files",
                             path=path)
        for p in people:
            got.participants[p] = path
            seen_text[p] = text
        for row in reader:
            clean = {k.strip().lower(): (v or "").strip() for k, v in row.items() if k is not None}
            if any(clean.values()):
                got.rows.append(clean)
    if exclude_failed_attention:
        failed = {r["participant"] for r in got.rows if r.get("attention") == "failed"}
        got.rows = [r for r in got.rows if r["participant"] not in failed]
        got.excluded = sorted(failed)
    if not got.rows:
        raise StudyError("no ratings left to write")
    return got
