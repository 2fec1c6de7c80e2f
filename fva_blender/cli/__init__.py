"""The ``fva`` command line: a click group whose subcommands live in sibling modules.

Entry points stay thin: parse options, call one library function, report. Any ``FVAError`` becomes
one readable line on stderr and exit code 2; ``--debug`` shows the traceback instead.
"""
from __future__ import annotations

import sys

import click

from fva_blender import __version__
from fva_blender.errors import FVAError


class _FVAGroup(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except FVAError as exc:
            if ctx.obj and ctx.obj.get("debug"):
                raise
            click.echo(f"error: {exc}", err=True)
            sys.exit(2)


@click.group(cls=_FVAGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="fva")
@click.option("--debug", is_flag=True, help="Show Python tracebacks instead of one-line errors.")
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """fva_blender: motion, friendliness model and Blender renders for friendly virtual agents.

    \b
    Typical use:
      fva doctor                          check Python, bpy, EGL and H.264 output
      fva mocap info walk.bvh             joints, frames, convention, T-pose frame
      fva mocap retarget walk.bvh --rig mixamo --fps 30 -o walk_mixamo.bvh
      fva mocap synth --count 5 --seed 1 --out-dir mocap/
      fva render gait mocap/default_walk.bvh -o renders/walk.mp4
      fva model pick 0.8
    """
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


def _register() -> None:
    # Each subcommand module exposes one click command or group; registering here keeps the
    # modules independent of each other.
    from fva_blender.cli.doctor import doctor
    from fva_blender.cli.mocap import mocap
    from fva_blender.cli.model import model
    from fva_blender.cli.render import render

    main.add_command(doctor)
    main.add_command(mocap)
    from fva_blender.cli.synth import synth
    mocap.add_command(synth)
    main.add_command(model)
    main.add_command(render)
    from fva_blender.cli.gesture import gesture
    render.add_command(gesture)
    from fva_blender.cli.group import group
    render.add_command(group)
    from fva_blender.cli.export import export
    main.add_command(export)
    from fva_blender.cli.stimuli import stimuli
    main.add_command(stimuli)


_register()
