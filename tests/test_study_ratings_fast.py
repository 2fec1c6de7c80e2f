"""The vectorised ratings fast path (study.ratings_in) agrees with the canonical reader on every file.

Property: for a valid study file mutated in random ways, whenever the fast path accepts the text,
the canonical ``parse_ratings`` accepts it too and gives the same Ratings; when the fast path
declines, ``read_ratings_fast`` returns exactly what the canonical reader returns or raises.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from fva_blender.errors import RatingsError
from fva_blender.friendliness.ratings import parse_ratings, read_ratings
from fva_blender.friendliness.synthetic import synthetic_ratings_csv
from fva_blender.study.ratings_in import parse_plain, read_ratings_fast

BASE = synthetic_ratings_csv({"walk_a": 0.3, "walk_b": 0.7, "walk_c": 0.5}, n_participants=5, per_participant=2,
                             seed=3)


def _same(a, b) -> None:
    assert a.path == b.path and a.stimulus_lines == b.stimulus_lines and len(a.responses) == len(b.responses)
    for x, y in zip(a.responses, b.responses):
        assert (x.participant, x.gender, x.stimulus, x.unnatural, x.line) == \
            (y.participant, y.gender, y.stimulus, y.unnatural, y.line)
        assert x.items.dtype == y.items.dtype and np.array_equal(x.items, y.items)


MUTATIONS = [
    lambda ls, i: ls.__setitem__(i, ls[i].upper()),                         # case of every cell
    lambda ls, i: ls.__setitem__(i, ls[i].replace(",", " , ")),             # spaces around cells
    lambda ls, i: ls.pop(i),                                                # a missing row
    lambda ls, i: ls.insert(i, ls[i]),                                      # a repeated row
    lambda ls, i: ls.insert(i, ""),                                         # an empty line
    lambda ls, i: ls.insert(i, ",,,,"),                                     # a row of empty cells
    lambda ls, i: ls.__setitem__(i, ls[i].rsplit(",", 1)[0] + ",07"),       # an odd but valid rating
    lambda ls, i: ls.__setitem__(i, ls[i].rsplit(",", 1)[0] + ",8"),        # off the scale
    lambda ls, i: ls.__setitem__(i, ls[i].rsplit(",", 1)[0] + ",x"),
    lambda ls, i: ls.__setitem__(i, ls[i].replace("female", "male").replace("other", "female")),
    lambda ls, i: ls.__setitem__(i, ls[i].replace("friendly", "warm")),
    lambda ls, i: ls.__setitem__(i, '"' + ls[i].replace(",", '","') + '"'),  # quoted cells
    lambda ls, i: ls.__setitem__(i, ls[i] + ",extra"),
    lambda ls, i: ls.__setitem__(i, ls[i].rsplit(",", 1)[0]),               # a short row
    lambda ls, i: ls.__setitem__(0, "Participant, Gender ,STIMULUS,item,rating,age"),
    lambda ls, i: ls.__setitem__(i, ls[i].replace("synthetic", " synthetic")),
]


@settings(max_examples=150, derandomize=True, deadline=None)
@given(ops=st.lists(st.tuples(st.integers(0, len(MUTATIONS) - 1), st.integers(0, 10 ** 6)), max_size=3))
def test_fast_path_agrees_with_canonical(ops):
    lines = BASE.splitlines()
    for op, at in ops:
        MUTATIONS[op](lines, at % len(lines) if op == 14 else 1 + at % (len(lines) - 1))
    text = "\n".join(lines) + "\n"
    fast = parse_plain(text, "r.csv")
    if fast is not None:
        _same(fast, parse_ratings(text, "r.csv"))


def test_plain_file_takes_the_fast_path_and_matches(tmp_path):
    f = tmp_path / "r.csv"
    f.write_text(BASE.replace("\n", "\r\n"))                         # spreadsheet line ends are plain too
    assert parse_plain(f.read_text(), str(f)) is not None
    _same(read_ratings_fast(f), read_ratings(f))


@pytest.mark.parametrize("text", ["", "participant,gender\n", BASE.replace(",friendly,", ",warm,", 1),
                                  BASE + "p9,female,walk_a,pleasant,4\n", "\ufeff" + BASE])
def test_declined_files_get_the_canonical_answer(tmp_path, text):
    f = tmp_path / "r.csv"
    f.write_text(text, encoding="utf-8")
    try:
        want = read_ratings(f)
    except RatingsError as exc:
        with pytest.raises(RatingsError) as got:
            read_ratings_fast(f)
        assert str(got.value) == str(exc)
    else:
        _same(read_ratings_fast(f), want)
    with pytest.raises(RatingsError, match="not found"):
        read_ratings_fast(tmp_path / "missing.csv")
