"""The ``fva`` command line: a click group whose subcommands live in sibling modules.

Entry points stay thin: parse options, call one library function, report. Any ``FVAError`` becomes
one readable line on stderr and exit code 2; ``--debug`` shows the traceback instead. Click's own
usage errors (unknown option, bad value, a folder where a file is expected) take the same form.
"""
from __future__ import annotations

import errno
import sys

import click

from fva_blender import __version__
from fva_blender.errors import FVAError, printable


_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


def _usage_error(exc: click.ClickException) -> None:
    """A click usage error (bad option, folder for a file...) in the same one-line form, exit 2."""
    if isinstance(exc, _NO_ARGS_IS_HELP):       # bare `fva` or `fva mocap`: the help, as click shows it
        exc.show()
        sys.exit(exc.exit_code)
    ctx = getattr(exc, "ctx", None)
    hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
    click.echo(f"error: {printable(exc.format_message())}{hint}", err=True)
    sys.exit(2)


def _warn_skipped_maps() -> None:
    """Name every broken map under rigs/ that was skipped while the command ran (stderr)."""
    maps = sys.modules.get("fva_blender.retarget.maps")   # never imported: nothing was scanned
    for why in (maps.skipped_maps().values() if maps else ()):
        click.echo(f"warning: skipped a broken rig map: {printable(why)}", err=True)


class _FVAGroup(click.Group):
    def parse_args(self, ctx, args):
        try:
            return super().parse_args(ctx, args)
        except click.ClickException as exc:
            _usage_error(exc)

    def invoke(self, ctx):
        try:
            result = super().invoke(ctx)
        except FVAError as exc:
            if ctx.obj and ctx.obj.get("debug"):
                raise
            _warn_skipped_maps()
            click.echo(f"error: {exc}", err=True)
            sys.exit(2)
        except click.ClickException as exc:
            _usage_error(exc)
        except OSError as exc:
            # The operating system refused a path the user gave (a name too long, no permission,
            # a full disk) somewhere a reader did not check first: still one line, naming it.
            if exc.errno == errno.EPIPE or (ctx.obj and ctx.obj.get("debug")):
                raise
            where = f"{printable(exc.filename, 160)}: " if exc.filename else ""
            click.echo(f"error: {where}{printable(exc.strerror or exc)}", err=True)
            sys.exit(2)
        _warn_skipped_maps()
        return result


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
    from fva_blender.cli.study import study
    main.add_command(study)
    from fva_blender.cli.scenario import scenario
    main.add_command(scenario)
    from fva_blender.cli.stimuli import stimuli
    main.add_command(stimuli)


_register()
