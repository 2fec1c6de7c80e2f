"""``fva stimuli``: render a study's stimulus set in batch (one machine or a Dask cluster).

Thin: read the set (a scene file or a folder of gaits), expand it into jobs, hand them to
``fva_blender.stimuli.batch``, print where the files are and how long it took.
"""
from __future__ import annotations

import os
from pathlib import Path

import click

from fva_blender.cli.params import FPS, FiniteFloat, WholeNumber, pointlight_options
from fva_blender.errors import SceneError


def executor_options(f):
    for deco in reversed([
        click.option("-o", "--out", "out", required=True, type=click.Path(file_okay=False), metavar="DIR",
                     help="Output folder (shared by every worker): videos, contact sheets, sidecars, manifest."),
        click.option("--jobs", "jobs_n", type=WholeNumber(1, 256), default=None, metavar="N",
                     help="Tasks run at once on this machine, each in a fresh worker interpreter (never forked) "
                          "[default: the cores this process may use, as far as memory allows (1 GB each)]."),
        click.option("--dask-local", type=WholeNumber(1, 256), default=None, metavar="N",
                     help="Start a Dask LocalCluster of N worker processes (1 thread each) and run on it."),
        click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
                     help="Submit to a running Dask scheduler; workers must see the output folder."),
        click.option("--shard", default=None, metavar="i/N",
                     help="Render only shard i of N (every N-th job), e.g. $SLURM_ARRAY_TASK_ID/N."),
        click.option("--chunk", type=WholeNumber(1, 10000), default=None, metavar="K",
                     help="Jobs per task (one interpreter start each); default: 2 tasks per worker."),
        click.option("--frames", "max_frames", type=WholeNumber(1, 1_000_000), default=None, metavar="N",
                     help="Render only the first N frames of each video (quick checks)."),
    ]):
        f = deco(f)
    return f


def _executor(jobs_n: int | None, dask_local: int | None, scheduler: str | None) -> tuple[str, int]:
    if dask_local and scheduler:
        raise SceneError("give either --dask-local N or --scheduler ADDRESS, not both")
    if scheduler:
        return "dask", 0
    if dask_local:
        return "dask", dask_local
    if jobs_n is None:
        from fva_blender.stimuli.executors import default_workers

        jobs_n = default_workers()
    return ("pool", jobs_n) if jobs_n > 1 else ("serial", 1)


def _run(all_jobs, set_info, out, jobs_n, dask_local, scheduler, shard, chunk) -> None:
    from fva_blender.stimuli.batch import run_batch
    from fva_blender.stimuli.expand import parse_shard, shard as take_shard

    executor, workers = _executor(jobs_n, dask_local, scheduler)
    jobs, label = all_jobs, None
    if shard:
        i, n = parse_shard(shard)
        jobs, label = take_shard(all_jobs, i, n), f"{i}-of-{n}"
    where = scheduler or (f"Dask LocalCluster of {workers}" if executor == "dask" else f"{workers} process(es)")
    click.echo(f"{len(jobs)} stimuli{f' (shard {shard} of {len(all_jobs)})' if shard else ''} -> {out} on {where}",
               err=True)
    s = run_batch(jobs, all_jobs, out, set_info, executor=executor, workers=workers, scheduler=scheduler,
                  chunk=chunk, shard_label=label)
    _summary(s)


def _summary(s) -> None:
    m, sec = divmod(s.wall_s, 60)
    click.echo(f"rendered {s.rendered}, already done {s.skipped}, failed {len(s.failed)} of {s.total} "
               f"in {int(m)} min {sec:.1f} s")
    click.echo(f"videos, contact sheets, sidecars: {s.out_dir}{os.sep}<id>.mp4 / .sheet.png / .json")
    click.echo(f"manifest: {s.manifest} and {s.manifest.with_suffix('.csv')}"
               + ("" if s.complete else f" (incomplete: {len(s.missing)} stimuli missing)"))
    if (s.out_dir / "confounds.csv").is_file():
        click.echo(f"confounds: {s.out_dir / 'confounds.csv'} and {s.out_dir / 'confounds.png'}")
    for line in _gait_picks(s.manifest):
        click.echo(line)
    for sid, err in sorted(s.failed.items()):
        click.echo(f"failed: {sid}: {err}", err=True)
    if s.failed:
        raise SystemExit(1)


def _gait_picks(manifest: Path) -> list[str]:
    """One line per walking agent of a rendered set: the gait the model picked, its f and |f - f_des|."""
    import json

    try:
        doc = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    lines = []
    for st in doc.get("stimuli", []):
        for a in st.get("agents", []):
            d = a.get("decision") or {}
            if a.get("action") == "walk" and "gait_f" in d:
                lines.append(f"gait: {a['rating_id']}: f = {d['f_des']:g} -> {d['gait']} (f = {d['gait_f']:.3f}, "
                             f"|delta f| = {d['delta_f']:.3f}, {d.get('gait_source', '?')})")
    return lines


@click.group()
def stimuli() -> None:
    """Render a study's stimuli in batch: resumable, sharded, on one machine or a Dask cluster."""


@stimuli.command()
@click.argument("set_file", type=click.Path(dir_okay=False), metavar="SET.toml")
@executor_options
@click.option("--quality", type=click.Choice(("preview", "final")), default=None,
              help="preview (the set's default: Workbench 640x480) or final (Cycles).")
@click.option("--duration", type=FiniteFloat(0.1, 600.0, unit="seconds"), default=None, metavar="S",
              help="Override every stimulus's duration (seconds).")
@click.option("--library", "library", type=click.Path(dir_okay=False, exists=True), default=None, metavar="GAITS.toml",
              help="Gait library to pick gaits from instead of the set's [set] library, e.g. the one "
                   "`fva model fit` wrote from your gait study: each walk gets the gait with the nearest f.")
def render(set_file, out, jobs_n, dask_local, scheduler, shard, chunk, max_frames, quality, duration, library) -> None:
    """Render every stimulus of SET.toml into DIR (see docs/scenes.md for the format).

    \b
    Each stimulus becomes DIR/<id>.mp4, <id>.sheet.png and <id>.json; the run writes
    DIR/manifest.json + manifest.csv and DIR/confounds.csv + confounds.png. A rerun renders only
    what is missing or changed (sha256-checked), so an interrupted run is resumed by running the
    same command again; results are byte-identical whatever the executor.
    \b
    Examples:
      fva stimuli render scenes/validation.toml -o renders/validation
      fva stimuli render scenes/validation.toml -o renders/validation --jobs 2
      fva stimuli render scenes/validation.toml -o /shared/val --quality final --scheduler tcp://head:8786
      fva stimuli render scenes/validation.toml -o renders/validation --library fitted.toml
    """
    from dataclasses import replace

    from fva_blender.stimuli.expand import expand_set, sha256_file
    from fva_blender.stimuli.scenes import load_set

    s = load_set(set_file)
    if library is not None:
        s = replace(s, library=Path(library).resolve())
    jobs = expand_set(s, out, quality=quality, max_frames=max_frames, duration_s=duration)
    info = {"name": s.name, "file": _shown(set_file), "sha256": sha256_file(set_file)}
    _run(jobs, info, out, jobs_n, dask_local, scheduler, shard, chunk)


def _shown(path) -> str:
    p = Path(path).resolve()
    try:
        return str(p.relative_to(Path.cwd()))
    except ValueError:
        return str(p)


@stimuli.command()
@click.argument("bvh_dir", type=click.Path(file_okay=False), metavar="DIR_OF_BVH")
@executor_options
@click.option("--style", type=click.Choice(("skeleton", "points")), default="skeleton", show_default=True,
              help="skeleton = capsule bones (the paper's look); points = point-light display.")
@click.option("--engine", type=click.Choice(("fast", "workbench")), default="fast", show_default=True,
              help="fast = OpenCV drawing (~10x Workbench); workbench = Blender's OpenGL renderer.")
@click.option("--duration", type=FiniteFloat(0.5, 120.0, unit="seconds"), default=4.0, show_default=True, metavar="S",
              help="Every video's length: longer walks are trimmed, shorter ones looped stride by stride.")
@click.option("--across", is_flag=True, help="Walk across the frame (fixed camera) instead of in place.")
@click.option("--rig", default="default", show_default=True, help="Figure whose proportions the skeleton has.")
@click.option("--fps", type=FPS, default=30.0, show_default=True)
@click.option("--seed", type=WholeNumber(0, 2**31 - 1), default=0, show_default=True,
              help="Seed of the set; each video's seed (a point-light control's randomness) derives from it and its id.")
@pointlight_options
def skeletons(bvh_dir, out, jobs_n, dask_local, scheduler, shard, chunk, max_frames, style, engine, duration,
              across, rig, fps, seed, control, dots, lifetime_frames) -> None:
    """One skeleton-only video per gait in DIR_OF_BVH (paper Section 4.1), same camera for all.

    \b
    rating_id = the BVH's stem, so `fva model fit RATINGS.csv --gaits DIR_OF_BVH` reads the study.
    Point-light displays with the controls of biological-motion research: --style points
    --control none|inverted|scrambled|limited-lifetime (--dots 13|15). confounds.csv has each
    video's motion energy (mean absolute frame difference) to match conditions on.
    Examples:
      fva stimuli skeletons ~/cmu_walks -o renders/gait_study
      fva stimuli skeletons ~/cmu_walks -o renders/pld_scrambled --style points --control scrambled --seed 1
    """
    from fva_blender.stimuli.skeletons import skeleton_jobs
    from fva_blender.synth.pointlight import PointLight

    spec = PointLight(control=control, dots=int(dots), lifetime_frames=lifetime_frames)
    jobs, info = skeleton_jobs(bvh_dir, out, style=style, engine=engine, duration_s=duration, in_place=not across,
                               rig=rig, fps=fps, seed=seed, max_frames=max_frames, pointlight=spec)
    _run(jobs, info, out, jobs_n, dask_local, scheduler, shard, chunk)
