"""Building the gait library: from a ratings study (``fit``) or from gait features (``estimate``).

Both return the merged library and write nothing; the caller writes it (atomically) only after
every check has passed, so a bad ratings file leaves the old library untouched.
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

from fva_blender.errors import FVAError, RatingsError
from fva_blender.friendliness.estimate import estimate_friendliness
from fva_blender.friendliness.library import (GaitEntry, GaitLibrary, load_library, merge_estimates,
                                              merge_fitted)
from fva_blender.friendliness.ratings import ITEMS, read_ratings
from fva_blender.friendliness.stats import StudySummary, analyse

GAIT_SUFFIX = ".bvh"


@dataclass(frozen=True)
class FitResult:
    """The merged library, the study's statistics, and which gait files got no f from this fit."""

    library: GaitLibrary
    summary: StudySummary
    unrated_kept: tuple[str, ...]      # gait files without ratings whose earlier entry was kept
    unrated_absent: tuple[str, ...]    # gait files without ratings and without an earlier entry


def gait_files(gaits_dir: str | Path) -> dict[str, Path]:
    """``{stem: path}`` of the gait files (``*.bvh``) directly in ``gaits_dir``, sorted by stem."""
    d = Path(gaits_dir)
    try:
        files = sorted(p for p in d.iterdir() if p.is_file() and p.suffix.lower() == GAIT_SUFFIX)
    except (FileNotFoundError, NotADirectoryError):
        raise FVAError("gait folder not found (expected a folder of .bvh files)", path=d) from None
    except OSError as exc:
        raise FVAError(f"cannot read the gait folder: {exc.strerror or exc}", path=d) from None
    return {p.stem: p for p in files}


def _existing(out_path: Path) -> GaitLibrary | None:
    return load_library(out_path) if out_path.exists() else None


def _relative(path: Path, out_path: Path) -> str:
    """The gait's path as the library stores it: relative to the library's folder when the two sit
    together (so a repo or a study folder can move as a whole), absolute when they are far apart."""
    rel = Path(os.path.relpath(path.resolve(), out_path.resolve().parent))
    return rel.as_posix() if rel.parts.count("..") <= 1 else path.resolve().as_posix()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def fit_gaits(ratings_path: str | Path, gaits_dir: str | Path, out_path: str | Path) -> FitResult:
    """Eq 1-2 for every rated gait, merged over the library already at ``out_path`` (if any).

    Every stimulus must name a gait file ``<stimulus>.bvh`` in ``gaits_dir`` (``RatingsError`` on
    the stimulus's first row otherwise). Rated gaits replace earlier entries (estimates or older
    ratings); other entries are kept.
    """
    ratings_path, out_path = Path(ratings_path), Path(out_path)
    ratings = read_ratings(ratings_path)
    files = gait_files(gaits_dir)
    for stimulus, line in ratings.stimulus_lines.items():
        if stimulus not in files:
            have = ", ".join(list(files)[:8]) + (", ..." if len(files) > 8 else "") or "none"
            raise RatingsError(f"column 'stimulus': no gait file {stimulus}{GAIT_SUFFIX} in {gaits_dir} "
                               f"(gait files there: {have})", path=ratings_path, line=line)
    summary = analyse(ratings)
    digest = _sha256(ratings_path)
    fitted = []
    for s in summary.stimuli:
        provenance = {"method": "paper Eq 1-2: mean of seven item means, (f - 1) / 6",
                      "ratings_file": ratings_path.name, "ratings_sha256": digest, "f_raw": s.f_raw,
                      "item_means": {it: float(m) for it, m in zip(ITEMS, s.item_means)}}
        if s.unnatural_mean is not None:
            provenance["unnatural_mean"] = s.unnatural_mean
        fitted.append(GaitEntry(name=s.stimulus, file=_relative(files[s.stimulus], out_path), f=s.f,
                                n_raters=s.n_raters, source="ratings", provenance=provenance))
    existing = _existing(out_path)
    merged = merge_fitted(existing, fitted)
    old = set(existing.names) if existing else set()
    unrated = [n for n in files if n not in ratings.stimulus_lines]
    return FitResult(library=merged, summary=summary, unrated_kept=tuple(n for n in unrated if n in old),
                     unrated_absent=tuple(n for n in unrated if n not in old))


def estimate_entry(path: Path, out_path: Path) -> GaitEntry:
    """A ``source = "estimate"`` entry for one gait file, from its gait features."""
    # Imported here: gait features need the BVH reader and retargeting, which `pick` never does.
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.features import gait_features

    features = gait_features(read_bvh(path))
    try:
        f, explanation = estimate_friendliness(features)
    except FVAError as exc:
        # e.g. no stride rhythm (a clip that is not a walk, or under ~1.5 strides): say which file
        raise FVAError(f"{exc.message} (is this clip a walk of at least ~1.5 strides?)", path=path) from None
    explanation["gait_sha256"] = _sha256(path)
    return GaitEntry(name=path.stem, file=_relative(path, out_path), f=f, n_raters=0, source="estimate",
                     provenance=explanation)


def estimate_gaits(gaits_dir: str | Path, out_path: str | Path) -> tuple[GaitLibrary, list[str]]:
    """Estimated f for every gait file, merged over ``out_path``'s library; rated gaits keep ratings.

    Returns the merged library and the names whose ratings were kept.
    """
    out_path = Path(out_path)
    files = gait_files(gaits_dir)
    if not files:
        raise FVAError(f"no {GAIT_SUFFIX} gait files in the folder", path=gaits_dir)
    estimated = [estimate_entry(p, out_path) for p in files.values()]
    return merge_estimates(_existing(out_path), estimated)
