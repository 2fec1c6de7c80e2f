"""``fva mocap``: inspect, retarget, check on characters (and, registered from cli/synth.py, synthesise) BVH motion."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from fva_blender.cli.render import FEET_HELP, FEET_MODES
from fva_blender.cli.params import FPS, WholeNumber, rig_file
from fva_blender.io.checks import check_outputs


@click.group()
def mocap() -> None:
    """Motion-capture files: inspect, retarget onto Mixamo-style rigs, check on characters, synthesise walks."""


@mocap.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="One JSON object per file (a list).")
@click.option("--keep-tpose", is_flag=True, help="Count a detected calibration frame 0 as motion.")
def info(files: tuple[Path, ...], as_json: bool, keep_tpose: bool) -> None:
    """Joints, frames, fps, duration, convention, figure height and T-pose frame of BVH FILES."""
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.inspect import motion_info

    rows = [motion_info(read_bvh(f, keep_tpose=keep_tpose)) for f in files]
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    for r in rows:
        height = f"{r['figure_height_m']:.2f} m (unit {r['unit']}; {r['figure_height_method']})"
        tpose = f"detected, dropped ({r['lead_in_frames_dropped']} lead-in frames)" if r["tpose_frame_dropped"] else ("detected, kept" if r["tpose_frame_detected"]
                                                                     else "none")
        click.echo(f"{r['file']}\n  convention  {r['convention']} ({r['convention_note']})\n"
                   f"  joints      {r['joints']} ({r['channels']} channels)\n"
                   f"  frames      {r['frames']} at {r['fps']:g} fps = {r['duration_s']:.2f} s\n"
                   f"  figure      {r['figure_height_units']:.2f} units tall = {height}\n"
                   f"  rest pose   {r['rest_pose']}\n"
                   f"  T-pose frame 0: {tpose}")


@mocap.command()
@click.argument("src", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--rig", default="mixamo", show_default=True,
              help="Target skeleton: a rig name under rigs/ with [[bones]] (mixamo, model_a, model_b) "
                   "or a rig TOML path.")
@click.option("--fps", type=FPS, default=None, help="Resample to this frame rate (CMU is 120; studies use 30).")
@click.option("--in-place", is_flag=True, help="Remove the root's horizontal travel (walk on the spot).")
@click.option("--keep-tpose", is_flag=True, help="Keep a detected calibration frame 0.")
@click.option("--feet", type=click.Choice(FEET_MODES), default="lock", show_default=True,
              help=FEET_HELP + " A rig without a mesh stands on the floor under its joints.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output BVH (rig joint names, metres, Y-up).")
def retarget(src: Path, rig: str, fps: float | None, in_place: bool, keep_tpose: bool, feet: str,
             output: Path) -> None:
    """Retarget the BVH SRC onto a Mixamo-style skeleton and write it as BVH.

    Every mapped limb keeps the source's world direction; the root travel is scaled by the
    leg-length ratio and the lowest foot of the clip touches the floor. With --feet lock (the
    default) the legs are then re-solved so planted feet stand still on the floor.
    """
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.export_bvh import write_retargeted_bvh
    from fva_blender.retarget.solve import load_rig_skeleton, retarget as solve

    check_outputs([output], [src, rig_file(rig)])
    source = read_bvh(src, keep_tpose=keep_tpose)
    target, target_map = load_rig_skeleton(rig)
    out = solve(source, target, target_map=target_map, fps=fps, in_place=in_place, feet=feet)
    write_retargeted_bvh(out, output)
    lead = source.meta.get("lead_in_frames_dropped", 0)
    note = f" (calibration T-pose: {lead} lead-in frame{'s' if lead > 1 else ''} dropped)" if lead else ""
    click.echo(f"wrote {output}: {out.n_frames} frames at {out.fps:g} fps on rig '{rig}' "
               f"from {src.name}{note}")


@mocap.command("map")
@click.argument("src", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the map here (e.g. rigs/NAME.toml) instead of printing it.")
@click.option("--name", default=None, help="The map's [rig] name (default: the output file's stem).")
def map_(src: Path, output: Path | None, name: str | None) -> None:
    """Infer the rig map of the BVH SRC from its skeleton and print or write it as a rig TOML.

    Roles come from the topology (legs down, spine up to the head, arms from the upper spine),
    the names (left/right tokens; twist, roll, RIGMESH, face and finger helpers left unmapped)
    and the rest pose (up, facing, left). A file whose zero pose is not a standing figure
    (Bandai-Namco, Reallusion CC3) is read from its posed frames instead, and the map says so
    (rest_pose = "posed"). Edit the file where it guessed, put it under rigs/, and every file of
    that convention uses it.
    """
    from fva_blender.io.atomic import write_text_atomic
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.automap import rig_toml
    from fva_blender.retarget.detect import source_map
    from fva_blender.retarget.posed import infer_motion

    motion = read_bvh(src)
    inference, _ = infer_motion(motion, where=str(src))
    _, known = source_map(motion, where=str(src))
    if known is not inference.rig_map:
        click.echo(f"note: the map '{known.name}' ({known.path}) already fits this skeleton and is used "
                   "for it; the inferred one follows", err=True)
    text = rig_toml(inference, name or (output.stem if output else "inferred"), source=src.name)
    if output is None:
        click.echo(text, nl=False)
        return
    write_text_atomic(output, text)
    guesses = f", {len(inference.guesses)} guesses (see the file's comments)" if inference.guesses else ""
    click.echo(f"wrote {output}: {len(inference.roles)} roles{guesses}; figure {inference.height_m:.2f} m")


CHECK_HELP = """Check every MOTION (BVH) on every character (--rig) before a study.

\b
Each motion is retargeted onto each character with --feet lock (and
--feet off, for comparison), written as the character's animation and
evaluated in Blender on the rendered, skinned figure over the first
--frames frames. A pair passes when:
  retargeted       the motion maps onto the character (else: why not)
  left stays left  the left shoulder, hip and elbow stay on the body's left
  facing           the figure is upright (hips->head within 60 deg of vertical:
                   not lying, not upside down) and faces the way it walks
                   (within 60 deg, for clips that travel 0.5 m or more)
  height           the character is 1.0-2.5 m tall at rest and the rendered
                   figure keeps at least 80 % of it (no kneeling, no lying)
  floor            the lowest body point is within 1.5 cm of the floor in
                   95 % of the frames and never 2 cm below it
  posture          foot locking keeps the top of the body within 5 cm (median)
                   and 10 cm (any frame) of the --feet off figure on the same
                   levelled floor
  head level       the character's head is level at a standing idle (1 deg)

\b
Writes into OUT_DIR (each file complete or not at all):
  check.png   a grid: a row per motion, a column per character, a few frames
              of each pair above a green (passed) or red (what failed) strip
  check.csv   one row per pair with the numbers behind each verdict
  check.json  the same with the options and every check's details
and prints the table. Exit status 0 when every pair passes, 1 when any
fails (so it can gate a batch), 2 on bad input.

\b
Example:
  fva mocap check mocap/*.bvh --rig default --rig ~/chars/hero.fbx -o check/
"""


@mocap.command("check", help=CHECK_HELP)
@click.argument("motions", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--rig", "rigs", multiple=True, required=True,
              help="A character: default (model A), default-b (model B), a character .toml, or a Mixamo-rigged "
                   ".glb/.gltf/.fbx file. Repeat for several.")
@click.option("-o", "--out-dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for check.png, check.csv and check.json (created if needed).")
@click.option("--frames", type=WholeNumber(2, 100_000), default=90, show_default=True,
              help="Check (and sample the sheet from) the first N frames of each clip, at --fps.")
@click.option("--fps", type=FPS, default=30.0, show_default=True, help="Frame rate the clips are resampled to.")
@click.option("--resolution", default="160x120", show_default=True, help="Size of each rendered frame on the sheet.")
@click.option("--sheet-frames", type=WholeNumber(1, 6), default=3, show_default=True,
              help="Frames of each pair shown side by side on the sheet.")
@click.option("--jobs", type=WholeNumber(1, 64), default=1, show_default=True,
              help="Blender processes working at once (each builds its characters once); 2 on a 2-core machine.")
def check(motions: tuple[Path, ...], rigs: tuple[str, ...], out_dir: Path, frames: int, fps: float,
          resolution: str, sheet_frames: int, jobs: int) -> None:
    from fva_blender.blender.check_matrix import run_check, table
    from fva_blender.cli.render import parse_resolution
    from fva_blender.retarget.pair_checks import CheckOptions

    options = CheckOptions(fps=fps, frames=frames, resolution=parse_resolution(resolution), sheet_frames=sheet_frames)
    report = run_check(list(motions), list(rigs), out_dir, options, jobs=jobs)
    click.echo(table(report))
    failed = sum(not r["ok"] for r in report.results)
    click.echo(f"\n{len(report.results) - failed} of {len(report.results)} pairs passed; wrote {report.sheet}, "
               f"{report.csv.name}, {report.json.name}")
    if failed:
        sys.exit(1)
