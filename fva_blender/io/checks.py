"""Checks at the edge, shared by every reader: text files, TOML values, numbers, output paths.

Readers turn whatever a file holds into plain, checked data before any math runs. The rules here
are the project's one way of doing that:

- numbers are parsed with explicit ASCII patterns (``int()``/``float()`` also accept Unicode
  digits, ``_`` separators, ``nan``/``inf`` and numbers thousands of digits long) and limits;
- a text file is UTF-8; a TOML file is parsed with its failures (bad bytes, huge integers, deep
  nesting) turned into the caller's error class, naming the file and, where known, the line;
- TOML values are checked by type, range and finiteness (``toml_str``, ``toml_number``...);
- an output that is one of the command's inputs (same path or a hard link) is refused up front.

Every function takes the error class to raise (a subclass of :class:`FVAError`), so a BVH
problem stays a ``BVHError`` and a rig problem a ``RigError``.
"""
from __future__ import annotations

import datetime
import math
import os
import re
import stat
import tomllib
from pathlib import Path
from typing import Iterable

from fva_blender.errors import FVAError, printable

Error = type[FVAError]

_DIGITS = re.compile(r"[0-9]+", re.ASCII)
_FLOAT = re.compile(r"[+-]?(?:[0-9]{1,400}\.?[0-9]{0,400}|\.[0-9]{1,400})(?:[eE][+-]?[0-9]{1,4})?", re.ASCII)
INT64_MAX = 2 ** 63 - 1
MAX_NAME_CHARS = 200         # names (joints, bones, rigs, keys) longer than this are not names
MAX_TOML_BYTES = 10_000_000  # a rig or library TOML is a few kB
MAX_CSV_BYTES = 2_000_000_000  # a CSV (ratings, responses, manifest.csv) of tens of millions of rows
MAX_PATH_CHARS = 4096        # Linux's PATH_MAX
MAX_FILE_NAME_BYTES = 255    # one path component, on every common file system


def plain_name(max_chars: int | None = None) -> re.Pattern:
    """The one pattern of a plain name (an id, a built-in rig's name: it becomes file names):
    ASCII letters, digits, ``_``, ``.`` and ``-``, starting with a letter or digit (no separator,
    no leading dot), at most ``max_chars`` characters (None: any length). Use with ``fullmatch``."""
    rest = "*" if max_chars is None else f"{{0,{max_chars - 1}}}"
    return re.compile(rf"[A-Za-z0-9][A-Za-z0-9_.-]{rest}", re.ASCII)


def quote(value: object, limit: int = 60) -> str:
    """``value`` for a message: ``'text'`` for strings, ``repr`` otherwise, escaped and cut."""
    if isinstance(value, (datetime.date, datetime.time)):
        value = value.isoformat()
    text = f"'{value}'" if isinstance(value, str) else repr(value)
    return printable(text, limit)


def parse_count(text: str, what: str, *, hi: int, error: Error, path=None, line=None, lo: int = 0) -> int:
    """A whole number ``lo..hi`` written with ASCII digits only; ``error`` naming ``what`` otherwise."""
    if not _DIGITS.fullmatch(text):
        raise error(f"{what} must be a whole number written with digits 0-9, found {quote(text)}",
                    path=path, line=line)
    if len(text) > max(15, len(str(hi))):      # int() of 5000 digits is slow, and no count is that long
        raise error(f"{what} is a number {len(text)} digits long; expected {lo}..{hi}", path=path, line=line)
    value = int(text)
    if not lo <= value <= hi:
        raise error(f"{what} is {value}; expected {lo}..{hi}", path=path, line=line)
    return value


def is_decimal(text: str) -> bool:
    """True for a number ``parse_float`` reads (ASCII digits, one ``.``, an ``e`` exponent), before
    its range check: the one number rule, for readers that check many cells at once."""
    return _FLOAT.fullmatch(text) is not None


def parse_float(text: str, what: str, *, error: Error, path=None, line=None, limit: float = 1e300) -> float:
    """A finite decimal number (ASCII, optional exponent) with ``|x| <= limit``."""
    if not _FLOAT.fullmatch(text):
        if text.strip("+-").lower() in ("nan", "inf", "infinity"):
            raise error(f"{what} is {quote(text)}; expected a finite number", path=path, line=line)
        raise error(f"{what}: {quote(text)} is not a number", path=path, line=line)
    value = float(text)
    if not math.isfinite(value) or abs(value) > limit:
        raise error(f"{what} is {quote(text)}; expected a finite number of magnitude at most {limit:g}",
                    path=path, line=line)
    return value


# ---------------------------------------------------------------- files


def read_bytes(path: str | Path, *, error: Error, limit: int, what: str = "file") -> bytes:
    """The bytes of ``path``, at most ``limit`` of them; ``error`` for a missing file, a folder, a
    device or FIFO (reading ``/dev/zero`` would never end), a bad name, a file larger than
    ``limit`` bytes or a read failure. Never reads more than ``limit + 1`` bytes."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{what} not found", path=path) from None
    except (OSError, ValueError) as exc:        # a part is a file, a link loop, a NUL in the name
        raise error(f"cannot read {what}: {getattr(exc, 'strerror', None) or exc}", path=path) from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"is a folder; expected a {what}", path=path)
    if not stat.S_ISREG(st.st_mode):
        raise error(f"is not a regular file (a device or pipe); expected a {what}", path=path)
    if st.st_size > limit:
        raise error(f"{st.st_size} bytes is too large for a {what} (at most {limit})", path=path)
    try:
        with open(path, "rb") as f:
            raw = f.read(limit + 1)
    except IsADirectoryError:
        raise error(f"is a folder; expected a {what}", path=path) from None
    except OSError as exc:
        raise error(f"cannot read {what}: {exc.strerror or exc}", path=path) from None
    if len(raw) > limit:                        # it grew after the stat
        raise error(f"more than {limit} bytes is too large for a {what} (at most {limit})", path=path)
    return raw


def path_text(value: object, key: str, *, error: Error, path=None) -> str:
    """A path written in a file: a non-empty string without NUL bytes that the operating system can
    take (at most ``MAX_PATH_CHARS`` characters, each part at most ``MAX_FILE_NAME_BYTES`` bytes),
    so that no ``OSError``/``ValueError`` from ``pathlib`` can reach the caller."""
    if not isinstance(value, str) or not value:
        raise error(f"{key}: expected a path (a non-empty string), found {_found(value)}", path=path)
    if "\x00" in value:
        raise error(f"{key}: {quote(value)} holds a NUL byte; expected a path", path=path)
    if len(value) > MAX_PATH_CHARS:
        raise error(f"{key}: a path of {len(value)} characters {quote(value)}; expected at most "
                    f"{MAX_PATH_CHARS}", path=path)
    longest = max(value.split("/"), key=lambda part: len(part.encode("utf-8", "surrogatepass")))
    if len(longest.encode("utf-8", "surrogatepass")) > MAX_FILE_NAME_BYTES:
        raise error(f"{key}: the file name {quote(longest)} is too long for a file system (at most "
                    f"{MAX_FILE_NAME_BYTES} bytes)", path=path)
    return value


def input_file(value: object, key: str, *, base: str | Path, error: Error, path=None, what: str = "file",
               suffixes: tuple[str, ...] | None = None) -> Path:
    """The existing regular file that ``value`` (a path written in the file ``path``, relative to
    ``base``) names, resolved; ``error`` naming ``key`` for a bad name, a missing file, a folder, a
    device or FIFO (reading ``/dev/zero`` would never end) or a suffix not in ``suffixes``."""
    text = path_text(value, key, error=error, path=path)
    p = Path(base) / text
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise error(f"{key}: {quote(text)} is not a {what} (expected a name ending in "
                    f"{', '.join(suffixes)})", path=path)
    try:
        st = os.stat(p)
        p = p.resolve()
    except FileNotFoundError:
        raise error(f"{key}: no such {what} {quote(str(p), 300)}", path=path) from None
    except (OSError, ValueError, RuntimeError) as exc:      # a part is a file, a link loop, no permission
        raise error(f"{key}: cannot use {quote(str(p), 300)}: {getattr(exc, 'strerror', None) or exc}",
                    path=path) from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{key}: {quote(str(p), 300)} is a folder; expected a {what}", path=path)
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{key}: {quote(str(p), 300)} is not a regular file (a device or pipe); expected a {what}",
                    path=path)
    return p


def read_head(p: Path, n: int, *, key: str, error: Error, path=None) -> bytes:
    """The first ``n`` bytes of ``p`` (for a content check); ``error`` naming ``key`` if unreadable."""
    try:
        with open(p, "rb") as f:
            return f.read(n)
    except OSError as exc:
        raise error(f"{key}: cannot read {quote(str(p), 300)}: {exc.strerror or exc}", path=path) from None


def decode_utf8(raw: bytes, *, error: Error, path=None) -> str:
    """UTF-8 text (a leading BOM dropped); ``error`` naming the line and byte of the first bad byte."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise error(f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at offset {exc.start} "
                    "(save the file as UTF-8)", path=path, line=line) from None


def universal_newlines(text: str) -> str:
    """LF, CRLF and CR-only (old Mac) line ends all become LF: the one line-end rule of every text
    reader (BVH, CSV), as Python's own text mode reads them. A CR-only file is well-formed."""
    return text.replace("\r\n", "\n").replace("\r", "\n") if "\r" in text else text


def read_csv_text(path: str | Path, *, error: Error, what: str = "CSV file") -> str:
    """The text of a CSV file, read by the one rule every CSV reader uses: the file checked
    (``read_bytes``, at most ``MAX_CSV_BYTES``), no NUL bytes (a UTF-16 export), UTF-8 with a BOM dropped, universal line ends."""
    raw = read_bytes(path, error=error, limit=MAX_CSV_BYTES, what=what)
    if b"\x00" in raw:
        at = raw.index(b"\x00")
        raise error("the file contains NUL bytes (UTF-16 text?); save it as UTF-8 CSV", path=path,
                    line=raw.count(b"\n", 0, at) + 1)
    return universal_newlines(decode_utf8(raw, error=error, path=path))


def load_toml(path: str | Path, *, error: Error, what: str = "TOML file") -> dict:
    """Parse a TOML file; every failure (bytes, syntax, huge or deep values) is ``error``."""
    raw = read_bytes(path, error=error, limit=MAX_TOML_BYTES, what=what)
    text = decode_utf8(raw, error=error, path=path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"not valid TOML: {exc}", path=path) from None
    except ValueError:        # an integer with more digits than Python converts (4300)
        m = re.search(r"[0-9_]{4000,}", text)
        line = text.count("\n", 0, m.start()) + 1 if m else None
        raise error("an integer thousands of digits long; expected a 64-bit integer", path=path, line=line) from None
    except RecursionError:
        raise error("arrays or inline tables nested too deeply", path=path) from None
    _check_integers(data, error, path)
    return data


def _check_integers(data: dict, error: Error, path) -> None:
    """TOML integers are 64-bit (the spec says to reject larger ones); tomllib does not check."""
    stack: list[tuple[str, object]] = [("", data)]
    while stack:
        key, value = stack.pop()
        if isinstance(value, dict):
            stack.extend((f"{key}.{k}" if key else str(k), v) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((f"{key}[{i}]", v) for i, v in enumerate(value))
        elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > INT64_MAX:
            raise error(f"key {quote(key)}: integer out of the 64-bit range", path=path)


# ---------------------------------------------------------------- JSON files

MAX_JSON_BYTES = 64_000_000  # a manifest of thousands of stimuli is a few MB
MAX_JSON_DIGITS = 18         # an integer literal longer than this is out of the 64-bit range anyway


class _NotANumber:
    """What a JSON literal that is no usable number (``NaN``, ``Infinity``, a 5000-digit integer,
    ``1e400``) parses to, so the check after parsing can name its key."""

    def __init__(self, text: str):
        self.text = text

    def problem(self) -> str:
        t = self.text
        if t in ("NaN", "Infinity", "-Infinity"):
            return f"{t} is not a number (JSON has no NaN or Infinity); expected a finite number"
        digits = len(t.lstrip("-"))
        if digits > 24:
            return f"a {digits}-digit number; expected a finite number of at most {MAX_JSON_DIGITS} digits"
        return f"{t} is out of range; expected a finite number of at most {MAX_JSON_DIGITS} digits"


def _json_int(text: str):
    return _NotANumber(text) if len(text.lstrip("-")) > MAX_JSON_DIGITS else int(text)


def _json_float(text: str):
    x = float(text)
    return x if math.isfinite(x) else _NotANumber(text)


class _Numbers:
    """``json.loads``'s number hooks for one document; ``bad`` is set when one of them gave a
    :class:`_NotANumber`, so only a document holding one is walked to find its key."""

    def __init__(self):
        self.bad = False

    def constant(self, text: str) -> _NotANumber:
        self.bad = True
        return _NotANumber(text)

    def integer(self, text: str):
        value = _json_int(text)
        if type(value) is _NotANumber:
            self.bad = True
        return value

    def real(self, text: str):
        value = _json_float(text)
        if type(value) is _NotANumber:
            self.bad = True
        return value


def first_key(doc: object, test) -> tuple[str, object] | None:
    """The first value (in document order) of a JSON-like document for which ``test(value)`` holds,
    with its key path (``stimuli[0].resolution[0]``; "" for the document itself); None if none."""
    stack: list[tuple[str, object]] = [("", doc)]
    while stack:
        key, value = stack.pop()
        if test(value):
            return key, value
        if isinstance(value, dict):
            stack.extend(reversed([(f"{key}.{k}" if key else str(k), v) for k, v in value.items()]))
        elif isinstance(value, (list, tuple)):
            stack.extend(reversed([(f"{key}[{i}]", v) for i, v in enumerate(value)]))
    return None


def load_json(path: str | Path, *, error: Error, what: str = "JSON file") -> object:
    """Parse a JSON file; every failure is ``error`` naming the file (and the line or the key).

    Stricter than ``json.loads``: ``NaN``/``Infinity`` (not JSON, but Python accepts them),
    integers of more than 18 digits and numbers that overflow a float are refused, naming the key
    that holds them (``stimuli[0].resolution[0]``); so is nesting too deep for the parser.
    """
    import json

    raw = read_bytes(path, error=error, limit=MAX_JSON_BYTES, what=what)
    text = decode_utf8(raw, error=error, path=path)
    numbers = _Numbers()
    try:
        doc = json.loads(text, parse_constant=numbers.constant, parse_int=numbers.integer, parse_float=numbers.real)
    except json.JSONDecodeError as exc:
        raise error(f"column {exc.colno}: not valid JSON: {exc.msg}", path=path, line=exc.lineno) from None
    except RecursionError:
        raise error("arrays or objects nested too deeply to read", path=path) from None
    found = first_key(doc, lambda v: isinstance(v, _NotANumber)) if numbers.bad else None
    if found is not None:
        key, value = found
        raise error(f"{key or 'the document'}: {value.problem()}", path=path)
    return doc


# ---------------------------------------------------------------- TOML values


def type_name(value: object) -> str:
    """What a TOML value is, in TOML's words (for "expected X, found Y" messages)."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (datetime.date, datetime.time)):
        return "a date/time"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array" if not all(isinstance(v, dict) for v in value) or not value else "an array of tables"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    return type(value).__name__


def _found(value: object) -> str:
    return type_name(value) + (f" {quote(value)}" if isinstance(value, (str, int, float)) else "")


def toml_table(value: object, key: str, *, error: Error, path=None) -> dict:
    """``value`` if it is a table (``[key]``); an array of tables (``[[key]]``) or anything else is not."""
    if not isinstance(value, dict):
        raise error(f"{key}: expected a table [{key}], found {_found(value)}", path=path)
    return value


def toml_str(value: object, key: str, *, error: Error, path=None, max_chars: int = MAX_NAME_CHARS,
             empty: bool = False) -> str:
    """``value`` if it is a string of at most ``max_chars`` characters (non-empty unless ``empty``)."""
    if not isinstance(value, str):
        raise error(f"{key}: expected a string, found {_found(value)}", path=path)
    if not value and not empty:
        raise error(f"{key}: expected a non-empty string", path=path)
    if len(value) > max_chars:
        raise error(f"{key}: a string of {len(value)} characters; expected at most {max_chars}", path=path)
    return value


def toml_number(value: object, key: str, *, error: Error, path=None, lo: float = -math.inf,
                hi: float = math.inf, lo_open: bool = False) -> float:
    """``value`` as a float if it is a finite number (not a boolean) in ``[lo, hi]`` (``(lo, hi]``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise error(f"{key}: expected a number, found {_found(value)}", path=path)
    x = float(value)
    if not math.isfinite(x) or x < lo or x > hi or (lo_open and x == lo):
        span = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise error(f"{key}: expected a finite number in {span}, found {quote(value)}", path=path)
    return x


def toml_vec3(value: object, key: str, *, error: Error, path=None, limit: float = 1e4) -> tuple[float, float, float]:
    """``[x, y, z]``: three finite numbers of magnitude at most ``limit``."""
    if not isinstance(value, list) or len(value) != 3:
        raise error(f"{key}: expected [x, y, z] (3 numbers), found {_found(value)}", path=path)
    x, y, z = (toml_number(v, f"{key}[{i}]", error=error, path=path, lo=-limit, hi=limit)
               for i, v in enumerate(value))
    return x, y, z


# ---------------------------------------------------------------- outputs


def _stat(path: Path) -> os.stat_result | None:
    """``os.stat``, or None for a path that does not exist or cannot exist (too long, NUL...)."""
    try:
        return os.stat(path)
    except (OSError, ValueError):
        return None


def _identity(path: Path) -> tuple[int, int] | None:
    st = _stat(path)
    return None if st is None else (st.st_dev, st.st_ino)


def _is_dir(path: Path) -> bool:
    st = _stat(path)
    return st is not None and stat.S_ISDIR(st.st_mode)


def refuse_overwrite(outputs: Iterable[str | Path | None], inputs: Iterable[str | Path | None]) -> None:
    """``FVAError`` if an output would replace one of the inputs (the same file, reached by any
    path or through a hard link: same device and inode), or is an existing folder.

    A folder among ``inputs`` stands for the files directly in it. Call before any work starts.
    """
    known: dict[tuple[int, int], Path] = {}
    for item in inputs:
        if item is None:
            continue
        p = Path(item).expanduser()
        members = [p]
        if _is_dir(p):
            try:
                members = list(p.iterdir())
            except OSError:
                members = []
        for m in members:
            ident = _identity(m)
            if ident is not None:
                known.setdefault(ident, m)
    for item in outputs:
        if item is None:
            continue
        out = Path(item).expanduser()
        if _is_dir(out):
            raise FVAError("the output is an existing folder; expected a file name", path=out)
        ident = _identity(out)
        if ident is not None and ident in known:
            same = known[ident]
            how = "is" if same.resolve() == out.resolve() else "is the same file (a hard link or link) as"
            raise FVAError(f"refusing to overwrite an input: this output {how} the input {same}", path=out)


def check_outputs(outputs: Iterable[str | Path | None], inputs: Iterable[str | Path | None]) -> None:
    """Before any work: no output replaces an input (``refuse_overwrite``), and every output's
    folder exists (created if needed) and really takes new files (``check_writable_dir``)."""
    from fva_blender.io.atomic import check_writable_dir

    outputs = [o for o in outputs if o is not None]
    refuse_overwrite(outputs, inputs)
    for out in outputs:
        check_writable_dir(out)
        try:
            os.stat(out)
        except FileNotFoundError:
            pass
        except (OSError, ValueError) as exc:     # e.g. a name longer than the file system takes
            raise FVAError(f"cannot use this output name: {getattr(exc, 'strerror', None) or exc}", path=out) from None
