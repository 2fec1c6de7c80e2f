"""The project's error hierarchy.

Every error a user can cause (a bad file, a bad option, a rig without the bones a motion needs)
is an ``FVAError``. The CLI turns one into a single readable line and a non-zero exit; anything
else escaping is a bug.
"""
from __future__ import annotations

from pathlib import Path

MAX_MESSAGE_CHARS = 400     # a message longer than this is cut: one error is one readable line


def printable(text: object, limit: int = MAX_MESSAGE_CHARS) -> str:
    """``text`` as one line: control characters escaped (``\\x00``, ``\\n``), cut to ``limit``
    characters with ``...`` in the middle, so input echoed into a message cannot flood or garble
    a terminal."""
    s = str(text)
    if s.isprintable():
        out = s
    else:
        out = "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in s)
    if len(out) > limit:
        keep = limit - 5
        out = out[: keep - keep // 4] + " ... " + out[len(out) - keep // 4:]
    return out


class FVAError(Exception):
    """Base of every user-facing error. ``where`` is a file (and line) the error points at."""

    def __init__(self, message: str, *, path: str | Path | None = None, line: int | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        where = ""
        if self.path is not None:
            where = printable(self.path, 160) + (f":{self.line}" if self.line is not None else "") + ": "
        return where + printable(self.message)


class BVHError(FVAError):
    """A BVH file that cannot be read (or a motion that cannot be written as BVH)."""


class RigError(FVAError):
    """A skeleton or rig that lacks bones, or a rig definition that is malformed."""


class SceneError(FVAError):
    """A scene/stimulus/scenario file that is malformed."""


class RatingsError(FVAError):
    """A ratings CSV that is malformed."""


class RenderError(FVAError):
    """A render job that cannot run as asked (engine, resolution, output folder...)."""


class StudyError(FVAError):
    """A stimulus manifest, study assignment or responses file that is malformed."""
