"""The shared readers of io.checks: what they refuse before reading, and how much they read."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from fva_blender.errors import FVAError
from fva_blender.io.checks import MAX_CSV_BYTES, load_json, load_toml, read_bytes, read_csv_text

READERS = {"json": load_json, "toml": load_toml, "csv": read_csv_text}


@pytest.fixture
def fifo(tmp_path) -> Path:
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    p = tmp_path / "pipe.json"
    os.mkfifo(p)
    return p


@pytest.mark.parametrize("reader", READERS)
def test_a_device_is_refused_before_reading(reader):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    with pytest.raises(FVAError, match="not a regular file") as exc:
        READERS[reader]("/dev/zero", error=FVAError)
    assert "/dev/zero" in str(exc.value)


@pytest.mark.parametrize("reader", READERS)
def test_a_fifo_is_refused_without_opening_it(reader, fifo):
    with pytest.raises(FVAError, match="not a regular file") as exc:      # opening it would wait for a writer
        READERS[reader](fifo, error=FVAError)
    assert str(fifo) in str(exc.value)


@pytest.mark.parametrize("reader", READERS)
def test_a_folder_is_refused(reader, tmp_path):
    with pytest.raises(FVAError, match="is a folder"):
        READERS[reader](tmp_path, error=FVAError)


def test_a_file_over_the_limit_names_the_file_and_the_limit(tmp_path):
    p = tmp_path / "big.csv"
    p.write_bytes(b"x" * 101)
    with pytest.raises(FVAError, match=r"101 bytes is too large for a CSV file \(at most 100\)") as exc:
        read_bytes(p, error=FVAError, limit=100, what="CSV file")
    assert str(p) in str(exc.value)
    assert read_bytes(p, error=FVAError, limit=101) == b"x" * 101


def test_at_most_limit_plus_one_bytes_are_read():
    status = Path("/proc/self/status")         # a regular file whose stat says 0 bytes
    if not status.is_file() or status.stat().st_size != 0:
        pytest.skip("no /proc")
    with pytest.raises(FVAError, match=r"more than 10 bytes is too large .*at most 10"):
        read_bytes(status, error=FVAError, limit=10)


def test_a_study_file_of_100000_rows_reads(tmp_path):
    p = tmp_path / "responses.csv"
    p.write_text("pid,stimulus,item,rating\n" + "".join(f"p{i},s{i % 40},friendly,{i % 7 + 1}\n"
                                                       for i in range(100_000)), encoding="utf-8")
    assert read_csv_text(p, error=FVAError).count("\n") == 100_001
    assert p.stat().st_size < MAX_CSV_BYTES


@pytest.mark.parametrize("which", ["zero", "fifo"])
def test_study_assign_refuses_a_device_or_fifo_in_one_line(which, tmp_path):
    if which == "zero":
        if not Path("/dev/zero").exists():
            pytest.skip("no /dev/zero")
        src = "/dev/zero"
    else:
        if not hasattr(os, "mkfifo"):
            pytest.skip("no FIFOs here")
        src = str(tmp_path / "manifest.json")
        os.mkfifo(src)
    proc = subprocess.run([sys.executable, "-m", "fva_blender.cli", "study", "assign", src, "-o",
                           str(tmp_path / "a.json")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and src in lines[0], proc.stderr
    assert "is not a regular file (a device or pipe); expected a manifest" in lines[0]
    assert not (tmp_path / "a.json").exists()


def test_load_json_walks_only_a_document_holding_a_bad_number(tmp_path, monkeypatch):
    from fva_blender.io import checks

    good = tmp_path / "good.json"
    good.write_text('{"a": [1, 2.5, -3, {"b": 1e300}], "c": null}')
    bad = tmp_path / "bad.json"
    bad.write_text('{"a": [1, {"b": [0, NaN]}], "c": 1e400, "d": ' + "9" * 30 + "}")
    walk = checks.first_key
    monkeypatch.setattr(checks, "first_key", lambda doc, test: pytest.fail("walked a good document"))
    assert load_json(good, error=FVAError) == {"a": [1, 2.5, -3, {"b": 1e300}], "c": None}
    monkeypatch.setattr(checks, "first_key", walk)
    with pytest.raises(FVAError, match=r"bad.json: a\[1\]\.b\[1\]: NaN is not a number"):      # the first one
        load_json(bad, error=FVAError)
    for text, message in (('{"c": 1e400}', "c: 1e400 is out of range"),
                          ('[' + "9" * 30 + "]", "[0]: a 30-digit number"), ("-Infinity", "the document: -Infinity")):
        bad.write_text(text)
        with pytest.raises(FVAError, match=re.escape(message)):
            load_json(bad, error=FVAError)


def test_one_plain_name_pattern_with_each_readers_length():
    from fva_blender.io import manifest
    from fva_blender.io.checks import plain_name
    from fva_blender.retarget import maps
    from fva_blender.stimuli import scenes

    for pattern, longest in ((scenes._ID, 100), (maps._RIG_NAME, 100), (manifest.ID, None)):
        for ok in ("a", "A0", "0_a.b-c", "x" * 100):
            assert pattern.fullmatch(ok), (pattern, ok)
        for bad in ("", ".a", "_a", "-a", "a b", "a/b", "a\n", "\u0661", "a\u00e9", "\uff21"):
            assert not pattern.fullmatch(bad), (pattern, bad)
        assert bool(pattern.fullmatch("x" * 101)) is (longest is None)
    assert plain_name(3).fullmatch("abc") and not plain_name(3).fullmatch("abcd")
