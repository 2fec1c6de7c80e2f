"""Atomic file output: write to a temporary name beside the target, rename when complete."""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

from fva_blender.errors import FVAError


def check_writable_dir(path: str | Path) -> Path:
    """The folder ``path`` will be written into, created if needed; ``FVAError`` if unwritable."""
    folder = Path(path).expanduser().resolve().parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FVAError(f"cannot create output folder: {exc.strerror}", path=folder) from None
    if not os.access(folder, os.W_OK):
        raise FVAError("output folder is not writable", path=folder)
    return folder


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it to ``path`` if the block succeeds.

    The temporary name keeps the extension (``suffix`` or the target's) so writers that pick a
    format from the extension still work. On any exception the temporary file is removed and the
    target is left as it was.
    """
    target = Path(path).expanduser().resolve()
    folder = check_writable_dir(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=suffix or target.suffix, dir=folder)
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp makes the file 0600; give the result the permissions a plain open() would.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text_atomic(path: str | Path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
