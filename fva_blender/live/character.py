"""The character for the live page: a rest-pose ``.glb`` exported by Blender once, then cached.

The cache key is the rig (a built-in name or a file and its sha256) and the project version, so a
changed character file is exported again. The export runs in a child interpreter
(``python -m fva_blender.live.character RIG OUT``) so the server process never loads bpy; it
takes ~10-30 s on the shared 2-core machine (``export_s`` in the sidecar), a cache hit ~0.
Beside ``<key>.glb``: ``<key>.json`` with the bones (names, parents, offsets, rest rotations),
the skeleton the server poses and the page reads.
"""
from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

from fva_blender import __version__
from fva_blender.errors import FVAError

DEFAULT_CACHE = Path.home() / ".cache" / "fva_blender" / "live"
# Fraction of the mesh's triangles the page gets: headsets have GPUs, but the preview in a
# software-rendered browser (and the tests' SwiftShader) skins every vertex on the CPU.
DETAIL = 0.3


def cache_key(rig: str | Path) -> str:
    """A file name for ``rig``'s export: the rig's name and a hash of its definition and the version."""
    from fva_blender.retarget.maps import definition_path

    path = definition_path(rig) or (Path(rig) if Path(rig).is_file() else None)
    h = hashlib.sha256(f"{rig}|{__version__}|{DETAIL}".encode())
    if path is not None:
        h.update(Path(path).read_bytes())
    stem = Path(str(rig)).stem.replace(" ", "_") or "character"
    return f"{stem}-{h.hexdigest()[:12]}"


def ensure_character(rig: str | Path, cache_dir: str | Path | None = None, *, echo=None) -> tuple[Path, dict]:
    """The cached ``.glb`` of ``rig`` and its facts, exporting it first if needed."""
    cache_dir = Path(cache_dir or DEFAULT_CACHE)
    cache_dir.mkdir(parents=True, exist_ok=True)
    key = cache_key(rig)
    glb, facts_path = cache_dir / f"{key}.glb", cache_dir / f"{key}.json"
    if glb.is_file() and facts_path.is_file():
        facts = json.loads(facts_path.read_text())
        facts["cached"] = True
        return glb, facts
    if echo:
        echo(f"exporting the character '{rig}' with Blender (once; cached in {cache_dir}) ...")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "fva_blender.live.character", str(rig), str(glb)],
                          capture_output=True, text=True)
    if proc.returncode != 0 or not facts_path.is_file():
        last = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        raise FVAError(f"the character export failed: {last[0]}", path=rig if Path(str(rig)).is_file() else None)
    facts = json.loads(facts_path.read_text())
    facts.update(cached=False, wall_s=round(time.perf_counter() - t0, 2))
    return glb, facts


def main(argv: list[str]) -> int:
    """Child process: export ``RIG`` to ``OUT.glb`` and write ``OUT.json`` (the bones)."""
    from fva_blender.blender.export import export_rest_character
    from fva_blender.io.atomic import write_text_atomic

    rig, out = argv
    facts = export_rest_character(rig, out, detail=DETAIL)
    write_text_atomic(Path(out).with_suffix(".json"), json.dumps(facts))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
