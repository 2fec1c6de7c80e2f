"""``fva render gesture``: the paper's gesture and gaze validation videos (Section 4.5) with Blender.

Thin: each command builds the standing motion with ``fva_blender.behavior.stimulus`` (pure numpy)
on the character's own skeleton and hands it to the render job shared with ``fva render gait``
(``blender.jobs.render_motion``), so options, outputs and the sidecar are the same.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import click

from fva_blender.cli.params import DEGREES, METRES, SECONDS, FiniteFloat, WholeNumber, rig_file
from fva_blender.cli.render import parse_resolution, render_options, render_outputs, report
from fva_blender.retarget.maps import IMPORT_EXTENSIONS
from fva_blender.errors import RenderError
from fva_blender.io.checks import check_outputs

FRONT = {"default_map": {"camera": "front"}}     # gestures read best from the front


def _run(build, *, rig, style, engine, quality, resolution, fps, camera, fixed_camera, out, blend, png_dir,
         frames, seed, verbose, eye_m=None, gait=None):
    """Build the character, then the motion on it (``build(skeleton, rig_map, fps)``), then render."""
    check_outputs(render_outputs(out, blend), [rig_file(rig), gait])   # before bpy is even imported
    from fva_blender.blender.jobs import Outputs, RenderOptions, render_motion
    from fva_blender.blender import session
    from fva_blender.blender.character import build_character

    options = RenderOptions(style=style, engine=engine, quality=quality, resolution=parse_resolution(resolution),
                            fps=float(fps), camera=camera, follow=not fixed_camera, eye_m=eye_m, seed=seed,
                            max_frames=frames, verbose=verbose)
    options.check()
    outputs = Outputs(mp4=Path(out), blend=blend, png_dir=png_dir).check()
    session.reset()
    character = build_character(rig)
    motion, facts = build(character.skeleton, character.rig_map, options.fps)
    if options.camera == "viewer":      # the motion decided where the viewer stands
        options = replace(options, eye_m=tuple(facts["user_eye_m"]))
    if frames is not None:
        motion = motion.slice(0, frames)
    facts["rig"] = str(rig)
    inputs = {"rig": Path(rig)} if Path(str(rig)).suffix.lower() in IMPORT_EXTENSIONS else {}
    report(render_motion(character, motion, options, outputs, inputs=inputs, facts=facts))


@click.group()
def gesture() -> None:
    """Render an agent (standing, or over a walk with --gait) gesturing or seeking eye contact."""


def _load_gait(path: str | None, fps: float):
    """The walk in ``path`` on the canonical humanoid at ``fps``, or None for the standing idle."""
    if path is None:
        return None
    from fva_blender.core.motion import resample
    from fva_blender.io.bvh import read_bvh
    from fva_blender.retarget.solve import to_canonical

    if Path(path).suffix.lower() != ".bvh":
        raise RenderError(f"--gait expects a .bvh file, got '{path}'")
    return to_canonical(resample(read_bvh(path), fps))


def _gesture_command(kind: str, doc: str, with_openness: bool = False):
    def command(openness="open", repeats=None, gait=None, in_place=False, **kw):
        from fva_blender.behavior.stimulus import gesture_motion

        def build(sk, rig_map, fps):
            return gesture_motion(kind, sk, rig_map, openness=openness, repeats=repeats, fps=fps,
                                  gait=_load_gait(gait, fps), in_place=in_place)

        _run(build, gait=gait, **kw)

    command.__doc__ = doc
    command = render_options(command)
    command = click.option("--gait", type=click.Path(dir_okay=False), metavar="SRC.bvh",
                           help="Layer the gesture over this walk (legs keep walking) instead of standing.")(command)
    command = click.option("--in-place", is_flag=True, help="With --gait: remove the walk's travel.")(command)
    if kind != "folded-arms":
        command = click.option("--repeats", type=WholeNumber(1, 100), default=None,
                               help="Number of strokes (default: 3 waves, 2 nods/shakes).")(command)
    if with_openness:
        command = click.option("--openness", type=click.Choice(("closed", "slight", "open")), default="open",
                               show_default=True, help="The paper's three wave levels.")(command)
    return gesture.command(kind, context_settings=FRONT)(command)


_gesture_command("wave", """Wave with the right hand at an openness level.

    \b
    closed: elbow tucked, hand low in front of the chest, small wrist wave
    slight: hand raised beside the head; open: arm high and out, large wave
    Examples:
      fva render gesture wave --openness closed -o renders/wave_closed.mp4
      fva render gesture wave --gait walk.bvh --camera three-quarter -o renders/walk_wave.mp4
    """, with_openness=True)
_gesture_command("nod", "Head nod (agreeing): pitch strokes of 15 degrees, 0.5 s each.")
_gesture_command("shake", "Head shake (disagreeing): yaw strokes of 18 degrees, 0.5 s each.")
_gesture_command("folded-arms", "Arms folded across the chest (a closed posture), held 3 s.")


@gesture.command()
@render_options
@click.option("--eye", "eye", type=METRES, nargs=3, default=None, metavar="X Y Z",
              help="The viewer's eye = the camera, world metres. Default: 4.5 m in front of the standing "
                   "agent at the origin, or (with --gait) 4.5 m beyond the walk's end and 1.5 m to its left.")
@click.option("--heading", type=DEGREES, default=-35.0, show_default=True,
              help="Standing only: where the body faces, degrees about +Z from -Y (negative: turned to its right).")
@click.option("--contact-from", type=FiniteFloat(0.0, 3600.0), default=1.0, show_default=True,
              help="Seconds into the clip when eye contact starts (the head turns to the camera).")
@click.option("--no-contact", is_flag=True, help="The paper's low-friendliness agent: no eye contact (xi = 0).")
@click.option("--duration", type=SECONDS, default=4.0, show_default=True, help="Standing only: clip length in seconds.")
@click.option("--gait", type=click.Path(dir_okay=False), metavar="SRC.bvh",
              help="Walk this gait (it travels) while keeping eye contact with the viewer.")
def gaze(eye, heading, contact_from, no_contact, duration, gait, camera, **kw):
    """Eye contact (Eq 6-7): the head turns to the viewer's eye and holds it.

    \b
    Filmed from the viewer's eye (--eye); --camera does not apply.
    Examples:
      fva render gesture gaze --heading -40 -o renders/gaze.mp4
      fva render gesture gaze --gait walk.bvh --contact-from 0 -o renders/walk_gaze.mp4
    """
    from fva_blender.behavior.stimulus import gaze_motion

    if click.get_current_context().get_parameter_source("camera") == click.core.ParameterSource.COMMANDLINE:
        raise RenderError("gaze is filmed from the viewer's eye (--eye X Y Z); --camera does not apply")

    def build(sk, rig_map, fps):
        return gaze_motion(sk, rig_map, eye, contact=not no_contact, heading_deg=heading,
                           contact_from_s=contact_from, duration_s=duration, fps=fps, gait=_load_gait(gait, fps))

    _run(build, camera="viewer", eye_m=(0.0, 0.0, 0.0) if eye is None else tuple(eye), gait=gait, **kw)
