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
    # os.access says yes to root for /proc, /sys and read-only mounts: try for real, before any work.
    os.unlink(_temp_file(folder, ".fva-probe.", ""))
    return folder


def _temp_file(folder: Path, prefix: str, suffix: str) -> str:
    """An empty temporary file in ``folder``; ``FVAError`` when the folder takes no new files."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=folder)
    except OSError as exc:
        raise FVAError(f"cannot create a file in the output folder: {exc.strerror or exc}", path=folder) from None
    os.close(fd)
    return tmp


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it to ``path`` if the block succeeds.

    The temporary name keeps the extension (``suffix`` or the target's) so writers that pick a
    format from the extension still work. On any exception the temporary file is removed and the
    target is left as it was.
    """
    target = Path(path).expanduser().resolve()
    folder = check_writable_dir(target)
    tmp_path = Path(_temp_file(folder, f".{target.stem[:80]}.", (suffix or target.suffix)[:20]))
    # mkstemp makes the file 0600; give the result the permissions a plain open() would.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)
    try:
        try:
            yield tmp_path
        except OSError as exc:        # disk full, quota...: the body's own errors stay as they are
            raise FVAError(f"cannot write the output: {exc.strerror or exc}", path=target) from None
        try:
            os.replace(tmp_path, target)
        except OSError as exc:
            raise FVAError(f"cannot write the output: {exc.strerror or exc}", path=target) from None
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text_atomic(path: str | Path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
