"""Ratings CSV reading: the tiny fixture parses as written; every malformed input names its row."""
from __future__ import annotations

import pytest

from conftest import TEST_DATA
from fva_blender.errors import RatingsError
from fva_blender.friendliness.ratings import ITEMS, parse_ratings, read_ratings

TINY = TEST_DATA / "ratings_tiny.csv"
HEADER = "participant,gender,stimulus,item,rating\n"


def _response(p="p1", g="female", s="walk_a", value=4) -> str:
    return "".join(f"{p},{g},{s},{it},{value}\n" for it in ITEMS)


def _error(text: str) -> RatingsError:
    with pytest.raises(RatingsError) as info:
        parse_ratings(text, "study.csv")
    return info.value


def test_tiny_fixture_reads_as_written():
    r = read_ratings(TINY)
    assert r.stimuli == ("walk_a", "walk_b")
    assert len(r.responses) == 4
    first = r.responses[0]
    assert (first.participant, first.gender, first.stimulus, first.unnatural) == ("p1", "female", "walk_a", 2)
    assert first.items.tolist() == [5, 5, 7, 5, 5, 5, 5]
    assert r.responses[1].gender == "male"          # "Male" in the file: case-insensitive
    assert r.responses[3].unnatural is None
    assert r.stimulus_lines == {"walk_a": 2, "walk_b": 18}


def test_columns_any_order_extra_columns_and_blank_lines():
    rows = "".join(f"{it},5,30,walk_a,p1,male\n" for it in ITEMS)
    r = parse_ratings("Item, Rating ,age,Stimulus,PARTICIPANT,gender\n\n" + rows)
    assert r.responses[0].items.tolist() == [5] * 7
    assert r.responses[0].gender == "male"


def test_bom_is_accepted(tmp_path):
    p = tmp_path / "bom.csv"
    p.write_bytes(("\ufeff" + HEADER + _response()).encode("utf-8"))
    assert read_ratings(p).responses[0].participant == "p1"


def test_missing_column_names_it():
    e = _error("participant,stimulus,item,rating\np1,walk_a,friendly,3\n")
    assert e.line == 1 and "gender" in str(e) and str(e).startswith("study.csv:1: ")


def test_unknown_item_names_row_and_column():
    text = HEADER + _response() + "p1,female,walk_a,warm,4\n"
    e = _error(text)
    assert e.line == 9 and "'item'" in str(e) and "'warm'" in str(e)


@pytest.mark.parametrize("value, word", [("8", "outside"), ("0", "outside"), ("-1", "outside"),
                                         ("4.5", "not an integer"), ("four", "not an integer"),
                                         ("", "not an integer")])
def test_bad_rating_values(value, word):
    lines = (HEADER + _response()).splitlines()
    lines[4] = lines[4].rsplit(",", 1)[0] + "," + value
    e = _error("\n".join(lines) + "\n")
    assert e.line == 5 and "'rating'" in str(e) and word in str(e)


def test_duplicate_row_names_both_lines():
    text = HEADER + _response() + "p1,female,walk_a,friendly,6\n"
    e = _error(text)
    assert e.line == 9 and "duplicate" in str(e) and "line 4" in str(e)


def test_same_item_for_other_stimulus_or_participant_is_not_duplicate():
    r = parse_ratings(HEADER + _response() + _response(s="walk_b") + _response(p="p2"))
    assert len(r.responses) == 3


def test_incomplete_response_lists_missing_items():
    text = HEADER + "".join(f"p1,female,walk_a,{it},4\n" for it in ITEMS[:5])
    e = _error(text)
    assert e.line == 2 and "5 of the 7" in str(e) and "approachable, sociable" in str(e)


def test_unnatural_only_response_is_incomplete():
    e = _error(HEADER + "p1,female,walk_a,unnatural,4\n")
    assert "0 of the 7" in str(e)


def test_bad_gender_and_inconsistent_gender():
    e = _error(HEADER + _response(g="femal"))
    assert e.line == 2 and "'gender'" in str(e)
    e = _error(HEADER + _response() + _response(g="male", s="walk_b"))
    assert e.line == 9 and "participant 'p1'" in str(e)


def test_empty_participant_or_stimulus():
    e = _error(HEADER + _response(p=""))
    assert e.line == 2 and "'participant'" in str(e)
    e = _error(HEADER + _response(s=""))
    assert "'stimulus'" in str(e)


def test_empty_file_header_only_and_short_row():
    assert _error("").line == 1
    assert "no data rows" in str(_error(HEADER))
    e = _error(HEADER + "p1,female,walk_a,friendly\n")
    assert e.line == 2 and "4 cells" in str(e)


def test_missing_file(tmp_path):
    with pytest.raises(RatingsError, match="not found"):
        read_ratings(tmp_path / "nope.csv")
