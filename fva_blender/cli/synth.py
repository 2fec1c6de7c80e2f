"""``fva mocap synth``: write procedural walks (the project's own motion data) as BVH."""
from __future__ import annotations

from pathlib import Path

import click

from fva_blender.cli.params import FPS, SECONDS, WholeNumber
from fva_blender.io.checks import INT64_MAX


@click.command()
@click.option("--count", type=WholeNumber(1, 100000), default=1, show_default=True, help="How many gaits to write.")
@click.option("--seed", type=WholeNumber(0, INT64_MAX), required=True, help="Batch seed; gait i uses SeedSequence([seed, i]).")
@click.option("--out-dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the BVH files and synth_manifest.json.")
@click.option("--duration-s", type=SECONDS, default=5.0, show_default=True, help="Length of each gait.")
@click.option("--style", "styles", multiple=True,
              help="Named style (repeatable; cycled over --count). Without it each gait gets a random "
                   "style between the named ones. Names: neutral slumped tired relaxed confident brisk "
                   "bouncy stiff.")
@click.option("--library", is_flag=True,
              help="Write the default library instead: default_walk.bvh (6 s) and one 5 s file per style.")
@click.option("--fps", type=FPS, default=120.0, show_default=True, help="Frame rate of the files.")
def synth(count: int, seed: int, out_dir: Path, duration_s: float, styles: tuple[str, ...], library: bool,
          fps: float) -> None:
    """Write procedural walking BVH files in the CMU MotionBuilder-friendly layout.

    Feet are planted on footprints and the legs solved by IK, so stance feet do not skate; each
    file's measured foot slide goes into synth_manifest.json.
    """
    from fva_blender.synth.library import batch_jobs, library_jobs, write_jobs

    jobs = library_jobs() if library else batch_jobs(count, seed, duration_s=duration_s, styles=styles)
    records = write_jobs(jobs, seed, out_dir, fps=fps)
    for r in records:
        s = r["foot_slide"]
        click.echo(f"{out_dir / r['file']}  {r['style_name']:<10} {r['duration_s']:.1f} s  "
                   f"foot slide mean {s['mean_slide_m'] * 100:.1f} cm, max {s['max_slide_m'] * 100:.1f} cm "
                   f"per stance ({s['n_stances']} stances)")
