"""File digests for sidecars and manifests (sha256 read in 1 MiB blocks)."""
from __future__ import annotations

import hashlib
from pathlib import Path


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of the file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def copy_sha256(src: str | Path, dst: str | Path) -> str:
    """Copy ``src``'s bytes to ``dst`` (created or replaced) and return their hex sha256: one read
    for both, not a read to hash and another to copy."""
    h = hashlib.sha256()
    with open(src, "rb") as f, open(dst, "wb") as out:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
            out.write(block)
    return h.hexdigest()
