"""``fva render``: turn motions into videos with real Blender.

Thin on purpose: parse options, call ``fva_blender.blender.jobs``, print the output paths. bpy is
imported inside the command, so ``fva --help`` stays fast.
"""
from __future__ import annotations

import re
from pathlib import Path

import click

from fva_blender.cli.params import FPS, WholeNumber, pointlight_options, rig_file
from fva_blender.errors import RenderError
from fva_blender.io.checks import INT64_MAX, check_outputs, quote

STYLES = ("character", "skeleton", "points")
ENGINES = ("workbench", "cycles", "eevee", "fast")
QUALITIES = ("preview", "final")
CAMERAS = ("side", "front", "three-quarter")
FEET_MODES = ("off", "floor", "lock")    # retarget.footskate.MODES, kept here so --help stays fast
FEET_HELP = ("Footskate cleanup: off = the retargeted joints exactly; floor = soles on the floor in "
             "every detected stance; lock = also pin each planted foot (position and yaw) where it landed "
             "(legs re-solved by IK, hips lowered where a leg cannot reach). Stances go in the sidecar.")


def parse_resolution(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)``; RenderError for anything else or an odd side."""
    m = re.fullmatch(r"\s*([0-9]{1,6})\s*[xX]\s*([0-9]{1,6})\s*", text, re.ASCII)
    if not m:
        raise RenderError(f"--resolution must look like 640x480, got {quote(text)}")
    w, h = int(m.group(1)), int(m.group(2))
    if w % 2 or h % 2:
        raise RenderError(f"--resolution {w}x{h} has an odd side; H.264 (yuv420p) needs even width and height")
    return w, h


def render_outputs(out: str, blend: str | None) -> list[Path | None]:
    """Every file a render job writes (video, sidecar, contact sheet, scene), for refuse_overwrite."""
    mp4 = Path(out)
    return [mp4, mp4.with_suffix(".json"), mp4.with_suffix(".sheet.png"), None if blend is None else Path(blend)]


def preflight(engine: str) -> tuple[str, ...]:
    """Warnings a user should see before a long render starts (printed now, to stderr)."""
    if engine != "eevee":
        return ()
    from fva_blender.blender.render import EEVEE_WARNING

    click.echo(f"warning: {EEVEE_WARNING}", err=True)
    return (EEVEE_WARNING,)


def report(result, already_shown: tuple[str, ...] = ()) -> None:
    """Print what a job wrote, one path per line (warnings not yet shown go to stderr)."""
    for w in result.warnings:
        if w not in already_shown:
            click.echo(f"warning: {w}", err=True)
    click.echo(f"video: {result.mp4}  ({result.n_frames} frames, {result.fps:g} fps, "
               f"{result.resolution[0]}x{result.resolution[1]})")
    click.echo(f"contact sheet: {result.contact_sheet}")
    click.echo(f"sidecar: {result.sidecar}")
    if result.blend:
        click.echo(f"blend: {result.blend}")
    if result.png_dir:
        click.echo(f"png frames: {result.png_dir}")


def render_options(f):
    """The options every ``fva render`` job shares (gait, gesture, ...), as one decorator."""
    for deco in reversed([
        click.option("--rig", default="default", show_default=True, metavar="default|default-b|PATH",
                     help="Built-in character A or B, or a Mixamo-rigged .glb/.gltf/.fbx file."),
        click.option("--style", type=click.Choice(STYLES), default="character", show_default=True,
                     help="character = skinned mesh; skeleton = capsule bones (the paper's study look); "
                          "points = 15 white dots on black (point-light display)."),
        click.option("--engine", type=click.Choice(ENGINES), default="workbench", show_default=True,
                     help="workbench = OpenGL preview; cycles = CPU path tracer; eevee = slow without a GPU; "
                          "fast = OpenCV drawing of the skeleton/points styles (~10x Workbench, unlit)."),
        click.option("--quality", type=click.Choice(QUALITIES), default="preview", show_default=True,
                     help="preview: FXAA / 16 samples; final: 8x AA / 48 samples."),
        click.option("--resolution", default="640x480", show_default=True, metavar="WxH",
                     help="Video size in pixels; both sides even."),
        click.option("--fps", type=FPS, default=30.0, show_default=True,
                     help="Output frame rate (the motion is resampled)."),
        click.option("--camera", type=click.Choice(CAMERAS), default="side", show_default=True,
                     help="Viewpoint relative to the walking direction."),
        click.option("--fixed-camera", is_flag=True,
                     help="Keep the camera still, framing the whole path (default: follow)."),
        click.option("-o", "--out", "out", required=True, type=click.Path(dir_okay=False), metavar="OUT.mp4",
                     help="Output video; a .json sidecar and a .sheet.png contact sheet are written beside it."),
        click.option("--blend", type=click.Path(dir_okay=False), metavar="OUT.blend", help="Also save the scene."),
        click.option("--png-dir", type=click.Path(file_okay=False), metavar="DIR",
                     help="Also write frame_0001.png ... (a second render pass)."),
        click.option("--frames", type=WholeNumber(1, 1_000_000), default=None, metavar="N", help="Render only the first N frames."),
        click.option("--seed", type=WholeNumber(0, INT64_MAX), default=0, show_default=True,
                     help="Cycles sampling seed (recorded in the sidecar)."),
        click.option("--verbose", is_flag=True, help="Show Blender's own log output."),
    ]):
        f = deco(f)
    return f


@click.group()
def render() -> None:
    """Render motions with Blender (headless) to MP4."""


@render.command()
@click.argument("src", type=click.Path(dir_okay=False), metavar="SRC.bvh")
@render_options
@click.option("--in-place", is_flag=True, help="Remove the walk's horizontal travel (treadmill).")
@click.option("--feet", type=click.Choice(FEET_MODES), default="lock", show_default=True,
              help=FEET_HELP + " The detected stances go in the sidecar.")
@pointlight_options
def gait(src, rig, style, engine, quality, resolution, fps, camera, fixed_camera, out, blend, png_dir, frames,
         seed, verbose, in_place, feet, control, dots, lifetime_frames) -> None:
    """Render the walk in SRC.bvh on a character.

    \b
    The BVH (CMU/cgspeed, Daz or Mixamo naming) is retargeted onto the character, filmed on a
    neutral studio stage and written as H.264 MP4 (yuv420p, constant frame rate) to OUT.mp4,
    with a contact sheet (OUT.sheet.png) and a JSON sidecar (OUT.json: inputs and their sha256,
    rig, engine, resolution, frames, seed, versions). Nothing is left under OUT.mp4 if it fails.

    \b
    Examples:
      fva render gait walk.bvh -o renders/walk.mp4
      fva render gait walk.bvh --style skeleton --camera front -o renders/walk_skel.mp4
      fva render gait walk.bvh --rig Xbot.glb --engine cycles --quality final -o renders/xbot.mp4
      fva render gait walk.bvh --style points --engine fast --control scrambled --seed 3 -o scrambled.mp4
    """
    check_outputs(render_outputs(out, blend), [src, rig_file(rig)])     # before bpy is even imported
    from fva_blender.blender.jobs import render_gait

    shown = preflight(engine)
    result = render_gait(src, rig=rig, style=style, engine=engine, quality=quality,
                         resolution=parse_resolution(resolution), fps=fps, camera=camera, out_mp4=out,
                         blend=blend, png_dir=png_dir, seed=seed, in_place=in_place, verbose=verbose,
                         follow=not fixed_camera, max_frames=frames, feet=feet, control=control, dots=int(dots),
                         lifetime_frames=lifetime_frames)
    report(result, shown)
