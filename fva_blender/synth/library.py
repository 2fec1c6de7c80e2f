"""Writing synthetic gaits to BVH files: batches of random styles, and the default library.

Every gait gets its own generator, derived from the batch seed and the gait's index
(``SeedSequence([seed, index])``; a random style is drawn from ``SeedSequence([seed, index, 1])``),
so a file can be regenerated alone and adding gaits to a batch does not change the earlier ones. A ``synth_manifest.json`` beside the files records, for each,
the style, the derived seed entropy and the foot slide measured on the written file.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from fva_blender.errors import FVAError
from fva_blender.io.atomic import check_writable_dir, write_text_atomic
from fva_blender.io.bvh import read_bvh, write_bvh
from fva_blender.retarget.contacts import foot_slide
from fva_blender.synth.gait import synthesize_gait
from fva_blender.synth.style import STYLES, GaitStyle, get_style, random_style

MANIFEST_NAME = "synth_manifest.json"
DEFAULT_WALK = ("default_walk", "neutral", 6.0)   # (file stem, style, duration_s) of the main job's walk
LIBRARY_DURATION_S = 5.0


@dataclass(frozen=True)
class GaitJob:
    """One file to write: its stem, style, length, and its index in the batch (for the seed)."""

    stem: str
    style_name: str
    style: GaitStyle
    duration_s: float
    index: int


def batch_jobs(count: int, seed: int, *, duration_s: float, styles: tuple[str, ...] = ()) -> list[GaitJob]:
    """``count`` jobs: cycling through the named ``styles``, or random styles when none are given."""
    if count < 1:
        raise FVAError(f"--count must be at least 1, got {count}")
    jobs = []
    for i in range(count):
        if styles:
            name = styles[i % len(styles)]
            style = get_style(name)
            repeats = -(-count // len(styles))
            stem = name if repeats == 1 else f"{name}_{i // len(styles):02d}"
        else:
            name, stem = "random", f"gait_{i:03d}"
            style = random_style(np.random.default_rng(np.random.SeedSequence([seed, i, 1])))
        jobs.append(GaitJob(stem, name, style, duration_s, i))
    return jobs


def library_jobs() -> list[GaitJob]:
    """The default library: ``default_walk`` (6 s, neutral) and one 5 s file per named style."""
    stem, name, dur = DEFAULT_WALK
    jobs = [GaitJob(stem, name, get_style(name), dur, 0)]
    for i, name in enumerate(STYLES, start=1):
        jobs.append(GaitJob(name, name, STYLES[name], LIBRARY_DURATION_S, i))
    return jobs


def write_jobs(jobs: list[GaitJob], seed: int, out_dir: str | Path, *, fps: float = 120.0) -> list[dict]:
    """Synthesize and write every job as ``out_dir/<stem>.bvh``; returns the manifest records.

    Each file is read back and its foot slide measured, so the manifest reports what is on disk.
    """
    out = Path(out_dir)
    check_writable_dir(out / "x.bvh")
    records = []
    for job in tqdm(jobs, desc="synth", unit="gait", disable=len(jobs) < 2):
        seq = np.random.SeedSequence([seed, job.index])
        motion = synthesize_gait(job.style, duration_s=job.duration_s, fps=fps, seed=np.random.default_rng(seq))
        path = write_bvh(motion, out / f"{job.stem}.bvh")
        slide = foot_slide(read_bvh(path))
        records.append({"file": path.name, "style_name": job.style_name, "style": asdict(job.style),
                        "duration_s": job.duration_s, "fps": fps, "seed": seed, "index": job.index,
                        "frames": motion.n_frames, "foot_slide": slide.as_dict()})
    _update_manifest(out / MANIFEST_NAME, records)
    return records


def _update_manifest(path: Path, records: list[dict]) -> None:
    """Add ``records`` to the folder's manifest, replacing older entries for the same files."""
    old = []
    if path.is_file():
        try:
            old = json.loads(path.read_text(encoding="utf-8")).get("gaits", [])
        except (json.JSONDecodeError, AttributeError):
            old = []   # an unreadable manifest only described earlier files; start afresh
    new_files = {r["file"] for r in records}
    gaits = [r for r in old if isinstance(r, dict) and r.get("file") not in new_files] + records
    gaits.sort(key=lambda r: r["file"])
    write_text_atomic(path, json.dumps({"generator": "fva_blender.synth", "gaits": gaits}, indent=2) + "\n")
