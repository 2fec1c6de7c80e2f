"""``fva export``: a BVH walk on a character, written as an animated ``.glb`` or ``.fbx``.

Thin on purpose: parse options, call ``fva_blender.blender.export.export_bvh``, print the path.
bpy is imported inside the command, so ``fva --help`` stays fast.
"""
from __future__ import annotations

from pathlib import Path

import click

from fva_blender.cli.render import FEET_HELP, FEET_MODES
from fva_blender.cli.params import FPS, rig_file
from fva_blender.io.checks import check_outputs


@click.command()
@click.argument("src", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--rig", default="default", show_default=True, metavar="default|default-b|PATH",
              help="Built-in character A or B, or a Mixamo-rigged .glb/.gltf/.fbx file.")
@click.option("-o", "--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              metavar="agent.glb|agent.fbx", help="Output file; the extension picks the format.")
@click.option("--fps", type=FPS, default=30.0, show_default=True, help="Frame rate of the exported clip.")
@click.option("--in-place", is_flag=True, help="Remove the root's horizontal travel (walk on the spot).")
@click.option("--feet", type=click.Choice(FEET_MODES), default="lock", show_default=True, help=FEET_HELP)
@click.option("--verbose", is_flag=True, help="Show Blender's own log output.")
def export(src: Path, rig: str, out: Path, fps: float, in_place: bool, feet: str, verbose: bool) -> None:
    """Retarget the BVH motion SRC onto a character and export it for Unity/Unreal/AR runtimes.

    The file holds the armature (Mixamo bone names), the skinned mesh and one clip baked at
    one key per frame.
    """
    check_outputs([out], [src, rig_file(rig)])     # before bpy is even imported
    from fva_blender.blender.export import export_bvh

    result = export_bvh(src, rig, out, fps=fps, in_place=in_place, verbose=verbose, feet=feet)
    click.echo(f"exported: {result.path}  ({result.character}, {result.n_bones} bones, "
               f"{result.n_frames} frames at {result.fps:g} fps)")
    click.echo(f"sidecar: {result.sidecar}")
    for w in result.warnings:       # failed quality checks, at the end of the job
        click.echo(f"warning: {w}", err=True)
