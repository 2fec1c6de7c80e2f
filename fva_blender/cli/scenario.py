"""``fva scenario``: simulate the AR task scenario (BFSM + navigation), render it, export it.

Thin: parse options, call ``fva_blender.sim.pipeline`` / ``fva_blender.blender.scenario_job``,
print paths. bpy is imported only by ``render`` and ``export``.
"""
from __future__ import annotations

import json
from pathlib import Path

import click

from fva_blender.cli.params import FPS, WholeNumber
from fva_blender.errors import SceneError

VARIANTS = ("default", "fva")


def _common(f):
    for deco in reversed([
        click.argument("scene", type=click.Path(dir_okay=False, path_type=Path), metavar="SCENE.toml"),
        click.option("--variant", default="fva", show_default=True, metavar="default|fva",
                     help="Default: gait f = 0.52, no gestures, no eye contact. FVA: gait f = 0.97, nods, "
                          "waves, eye contact where the BFSM state allows (the scenario's [variants])."),
        click.option("--rig", default="default", show_default=True, metavar="default|default-b|PATH",
                     help="Built-in character A or B, or a Mixamo-rigged .glb/.gltf/.fbx file."),
        click.option("--library", type=click.Path(dir_okay=False, path_type=Path), default=None,
                     help="Gait library TOML (default: mocap/gaits.toml in the repo)."),
        click.option("--tasks", "n_tasks", type=WholeNumber(1), default=None, metavar="N",
                     help="Keep only the first N tasks of the script (quick previews)."),
    ]):
        f = deco(f)
    return f


@click.group()
def scenario() -> None:
    """The paper's AR lab scenario (Sections 5-6): BFSM, navigation, preview video, glTF export.

    \b
    Examples:
      fva scenario simulate scenes/ar_lab.toml --variant fva --json > timeline.json
      fva scenario render scenes/ar_lab.toml --variant default --rig default-b -o renders/default_b.mp4
      fva scenario render scenes/ar_lab.toml --all-variants --out-dir renders/ar_lab
      fva scenario export scenes/ar_lab.toml --variant fva -o renders/agent.glb
    """


@scenario.command()
@_common
@click.option("--json", "as_json", is_flag=True, help="Print the timeline as JSON on standard output.")
@click.option("-o", "--out", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="FILE.json",
              help="Write the timeline JSON to FILE instead of standard output.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="FILE.png",
              help="Also write the top-down trajectory plot.")
@click.option("--commands", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="SESSION.jsonl",
              help="Replay the operator's command times of a live session's log (fva scenario live --log) "
                   "instead of the script's schedule: the same states at the same steps. The variant, rig "
                   "and --tasks are the log's; a different one typed here is refused.")
def simulate(scene, variant, rig, library, n_tasks, as_json, out, plot, commands) -> None:
    """Simulate SCENE.toml without rendering and report the timeline.

    \b
    Per step: time, BFSM state, position, heading, speed, gait, gesture, xi, Eq 6-7 gaze angles,
    caption, task, clearance. Summary: states visited in order, task durations and phases,
    minimum clearance to obstacles and people. Without --json or -o a short summary is printed.
    """
    from fva_blender.io.atomic import write_text_atomic
    from fva_blender.sim.pipeline import run_scenario
    from fva_blender.sim.timeline import to_json

    times = None
    if commands is not None:
        from fva_blender.sim.commands import read_session, replay_settings
        from fva_blender.sim.load import load_scenario

        ctx = click.get_current_context()
        given = {opt for opt, name in (("--variant", "variant"), ("--rig", "rig"), ("--tasks", "n_tasks"))
                 if ctx.get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE}
        session = read_session(commands)
        scene = load_scenario(scene)
        chosen = replay_settings(session, scene, {"--variant": variant, "--rig": rig, "--tasks": n_tasks}, given)
        variant, rig, n_tasks, times = chosen["--variant"], chosen["--rig"], chosen["--tasks"], session.times
    tl = run_scenario(scene, variant, rig=rig, library=library, n_tasks=n_tasks, commands=times)
    if plot is not None:
        from fva_blender.sim.plot import trajectory_plot

        trajectory_plot([tl], plot)
    if out is not None:
        write_text_atomic(out, to_json(tl))
        click.echo(f"timeline: {out}", err=as_json)
    if as_json and out is None:
        click.echo(to_json(tl))
    elif not as_json:
        _print_summary(tl.summary)


def _print_summary(s: dict) -> None:
    click.echo(f"{s['steps']} steps, {s['duration_s']:.1f} s, finished: {s['finished']}")
    click.echo("states: " + " > ".join(s["states_visited"][:12]) + (" ..." if len(s["states_visited"]) > 12 else ""))
    for t in s["tasks"]:
        if t.get("done"):
            click.echo(f"  {t['id']:<3} {t['duration_s']:6.2f} s  rooms {'/'.join(t['rooms'])}  "
                       f"facing away {t['facing_away_s']:.2f} s")
        else:
            click.echo(f"  {t['id']:<3} not done")
    c = s["min_clearance_m"]
    metres = (lambda v, none: none if v is None else f"{v:.3f} m")
    click.echo(f"minimum clearance: {metres(c['static'], 'none (no obstacles)')} to obstacles, "
               f"{metres(c['people'], 'none (nobody)')} to people")


@scenario.command()
@_common
@click.option("-o", "--out", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="OUT.mp4",
              help="Output video (one variant); OUT.json sidecar, OUT.sheet.png, OUT.timeline.json and "
                   "OUT.trajectory.png are written beside it.")
@click.option("--all-variants", is_flag=True,
              help="Render every variant on both built-in characters (the paper's 4) into --out-dir, "
                   "resumably, with manifest.json/.csv.")
@click.option("--out-dir", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Folder for --all-variants.")
@click.option("--resolution", default="640x480", show_default=True, metavar="WxH")
@click.option("--fps", type=FPS, default=30.0, show_default=True, help="Video frame rate.")
@click.option("--engine", type=click.Choice(("workbench", "cycles", "eevee")), default="workbench", show_default=True)
@click.option("--quality", type=click.Choice(("preview", "final")), default="preview", show_default=True)
@click.option("--frames", type=WholeNumber(1, 1_000_000), default=None, metavar="N", help="Render only the first N frames.")
@click.option("--blend", type=click.Path(dir_okay=False), default=None, metavar="OUT.blend", help="Also save the scene.")
@click.option("--verbose", is_flag=True, help="Show Blender's own log output.")
def render(scene, variant, rig, library, n_tasks, out, all_variants, out_dir, resolution, fps, engine, quality, frames,
           blend, verbose) -> None:
    """Render the scenario from the participant's seated viewpoint, with captions.

    \b
    The video shows the room (walls, door, furniture), the walking people and the agent doing
    the task script; its text responses appear as captions while it says them. With
    --all-variants: default and fva on the characters default and default-b (and --rig if it is
    a file), one job each, skipped when already complete (sha256 in the manifest).
    """
    from fva_blender.cli.render import parse_resolution

    res = parse_resolution(resolution)
    if all_variants:
        if out_dir is None:
            raise SceneError("--all-variants writes into a folder: give --out-dir DIR")
        from fva_blender.stimuli.variants import run_all_variants

        run_all_variants(scene, out_dir, rig=rig, library=library, n_tasks=n_tasks, resolution=res, fps=fps,
                         engine=engine, quality=quality, max_frames=frames, echo=click.echo)
        return
    if out is None:
        raise SceneError("give -o OUT.mp4 (or --all-variants --out-dir DIR)")
    from fva_blender.blender.scenario_job import render_scenario
    from fva_blender.cli.render import report

    result, facts = render_scenario(scene, variant=variant, rig=rig, out_mp4=out, resolution=res, fps=fps,
                                    engine=engine, quality=quality, n_tasks=n_tasks, max_frames=frames,
                                    library=library, blend=blend, verbose=verbose)
    report(result)
    fs = facts["motion"]["foot_slide"]
    click.echo(f"timeline: {Path(result.mp4).with_suffix('.timeline.json')}")
    click.echo(f"trajectory plot: {Path(result.mp4).with_suffix('.trajectory.png')}")
    click.echo(f"captions: {len(facts['captions'])}; minimum clearance {facts['summary']['min_clearance_m']}; "
               f"foot slide mean {fs['mean_slide_m']} m per stance (max {fs['max_slide_m']} m)")


@scenario.command()
@_common
@click.option("-o", "--out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              metavar="agent.glb|agent.fbx", help="Output file; the extension picks the format.")
@click.option("--fps", type=FPS, default=30.0, show_default=True, help="Frame rate of the exported animation.")
@click.option("--verbose", is_flag=True, help="Show Blender's own log output.")
def export(scene, variant, rig, library, n_tasks, out, fps, verbose) -> None:
    """Export the agent with the scenario's whole animation (.glb/.fbx) plus OUT.timeline.json.

    \b
    The file holds the armature, the skinned mesh and one clip baked at one key per frame; the
    timeline JSON lists each state visit as a named frame range (A1.walk_out, ...) so a Unity or
    HoloLens runtime can split it into clips and show the captions at the right times.
    """
    from fva_blender.blender.scenario_job import export_scenario

    r = export_scenario(scene, variant=variant, rig=rig, out=out, fps=fps, n_tasks=n_tasks, library=library,
                        verbose=verbose)
    click.echo(f"exported: {r['path']}  ({r['character']}, {r['frames']} frames at {r['fps']:g} fps)")
    click.echo(f"timeline: {r['timeline']}  ({r['clips']} named clip ranges)")


@scenario.command()
@_common
@click.option("--port", type=WholeNumber(1, 65535), default=8765, show_default=True, help="Port of the page and its WebSocket.")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on; 0.0.0.0 for a headset on the lab network (then use --cert/--key).")
@click.option("--log", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="SESSION.jsonl",
              help="Session log (JSON lines, appended and flushed as it goes): states, commands, captions, "
                   "the head pose and gaze error of every step.")
@click.option("--cache", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Where the exported character is cached (default ~/.cache/fva_blender/live).")
@click.option("--cert", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
              help="TLS certificate (PEM): serve HTTPS, which WebXR needs on any origin but localhost.")
@click.option("--key", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
              help="The certificate's private key (PEM).")
def live(scene, variant, rig, library, n_tasks, port, host, log, cache, cert, key) -> None:
    """Run the scenario live for a browser or a WebXR headset (the paper's AR study).

    \b
    The server steps the same BFSM, navigation, cues, motion and gaze as `simulate`/`render`
    in real time and streams the agent to the page at http://HOST:PORT/ (three.js): a seated
    desktop preview (drag or arrow keys/WASD/QE move the head), the operator panel (next task,
    pause, the tasks with what was said) and "Enter AR" (WebXR immersive-ar; the room's origin is
    put at the participant's chair from the headset's pose). The head pose comes back every frame,
    so eye contact follows the participant's real head. Ctrl-C stops it. docs/live.md: a study on
    a headset, HTTPS, what to check first. Replay a session offline:
    fva scenario simulate SCENE --commands SESSION.jsonl
    """
    from fva_blender.live.run import run_live

    run_live(scene, variant, rig=rig, library=library, n_tasks=n_tasks, host=host, port=port, log=log,
             cache=cache, cert=cert, key=key, echo=click.echo)
