"""``fva mocap``: inspect, retarget (and, registered from cli/synth.py, synthesise) BVH motion."""
from __future__ import annotations

import json
from pathlib import Path

import click

from fva_blender.cli.params import FPS, rig_file
from fva_blender.io.checks import check_outputs


@click.group()
def mocap() -> None:
    """Motion-capture files: inspect, retarget onto Mixamo-style rigs, synthesise walks."""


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
        height = f"{r['figure_height_m']:.2f} m" if r["figure_height_m"] is not None else "unknown units"
        tpose = f"detected, dropped ({r['lead_in_frames_dropped']} lead-in frames)" if r["tpose_frame_dropped"] else ("detected, kept" if r["tpose_frame_detected"]
                                                                     else "none")
        click.echo(f"{r['file']}\n  convention  {r['convention']} ({r['convention_note']})\n"
                   f"  joints      {r['joints']} ({r['channels']} channels)\n"
                   f"  frames      {r['frames']} at {r['fps']:g} fps = {r['duration_s']:.2f} s\n"
                   f"  figure      {r['figure_height_units']:.2f} units tall = {height}\n"
                   f"  T-pose frame 0: {tpose}")


@mocap.command()
@click.argument("src", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--rig", default="mixamo", show_default=True,
              help="Target skeleton: a rig name under rigs/ with [[bones]] (mixamo, model_a, model_b) "
                   "or a rig TOML path.")
@click.option("--fps", type=FPS, default=None, help="Resample to this frame rate (CMU is 120; studies use 30).")
@click.option("--in-place", is_flag=True, help="Remove the root's horizontal travel (walk on the spot).")
@click.option("--keep-tpose", is_flag=True, help="Keep a detected calibration frame 0.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output BVH (rig joint names, metres, Y-up).")
def retarget(src: Path, rig: str, fps: float | None, in_place: bool, keep_tpose: bool, output: Path) -> None:
    """Retarget the BVH SRC onto a Mixamo-style skeleton and write it as BVH.

    Every mapped limb keeps the source's world direction; the root travel is scaled by the
    leg-length ratio and the lowest foot of the clip touches the floor.
    """
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.export_bvh import write_retargeted_bvh
    from fva_blender.retarget.solve import load_rig_skeleton, retarget as solve

    check_outputs([output], [src, rig_file(rig)])
    source = read_bvh(src, keep_tpose=keep_tpose)
    target, target_map = load_rig_skeleton(rig)
    out = solve(source, target, target_map=target_map, fps=fps, in_place=in_place)
    write_retargeted_bvh(out, output)
    lead = source.meta.get("lead_in_frames_dropped", 0)
    note = f" (calibration T-pose: {lead} lead-in frame{'s' if lead > 1 else ''} dropped)" if lead else ""
    click.echo(f"wrote {output}: {out.n_frames} frames at {out.fps:g} fps on rig '{rig}' "
               f"from {src.name}{note}")
