"""``fva render group``: several agents in one video (``blender.group.render_group``).

Thin: each ``--agent`` is a comma-separated list of ``AgentSpec`` fields, checked by
``AgentSpec.from_dict`` (errors name the agent and the key), then one call renders them.
"""
from __future__ import annotations

from pathlib import Path

import click

from fva_blender.cli.params import SECONDS
from fva_blender.cli.render import parse_resolution, preflight, render_options, report
from fva_blender.errors import SceneError

_SHORT = {"x": 0, "y": 1}                     # x=, y= set position_m's parts
_VECTORS = ("position_m", "look_at_m")        # given as a:b[:c]


def _value(key: str, text: str):
    if key in _VECTORS:
        return [float(v) for v in text.split(":")]
    if key in ("contact", "in_place"):
        if text.lower() not in ("true", "false", "yes", "no", "1", "0"):
            raise ValueError("expected true or false")
        return text.lower() in ("true", "yes", "1")
    if key == "repeats":
        return int(text)
    if key in ("heading_deg", "start_s"):
        return float(text)
    return text


def parse_agent(text: str, k: int, default_rig: str):
    """One ``--agent`` value -> AgentSpec; ``SceneError`` naming ``--agent #k`` and the key."""
    from fva_blender.behavior.agents import AgentSpec

    data: dict = {"rig": default_rig}
    where = f"--agent #{k + 1}"
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, raw = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep:
            raise SceneError(f"{where}: expected KEY=VALUE, got {item!r}")
        try:
            if key in _SHORT:
                pos = list(data.get("position_m", [0.0, 0.0]))
                pos[_SHORT[key]] = float(raw)
                data["position_m"] = pos
            else:
                data[key] = _value(key, raw.strip())
        except ValueError as exc:
            raise SceneError(f"{where}.{key}: cannot read {raw!r} ({exc})") from None
    return AgentSpec.from_dict(data, where=where)


@click.command(context_settings={"default_map": {"camera": "front"}})
@render_options
@click.option("--agent", "agents", multiple=True, required=True, metavar="KEY=VALUE,...",
              help="One agent (repeat the option for each): action=walk|idle|wave|nod|shake|folded-arms|gaze, "
                   "x=, y= (metres), heading_deg=, rig=, bvh=, openness=, repeats=, start_s=, contact=true|false, "
                   "look_at_m=X:Y:Z, in_place=, label=.")
@click.option("--framing", type=click.Choice(("auto", "full", "upper")), default="auto", show_default=True,
              help="full = whole body; upper = mid-thigh up (head >= 1/6 of the frame); auto = upper for "
                   "standing head gestures and gaze.")
@click.option("--duration", type=SECONDS, default=None, metavar="SECONDS",
              help="Clip length (default: the longest action's own length, or 4 s).")
def group(agents, framing, duration, rig, style, engine, quality, resolution, fps, camera, fixed_camera, out,
          blend, png_dir, frames, seed, verbose) -> None:
    """Several agents side by side in one video, framed together.

    \b
    --rig is the character of agents that name none. --camera is relative to the agents' mean
    facing; the camera stays still. The sidecar records, per agent, its screen side (left,
    right, center), its head height in pixels and what its action did.
    Examples:
      fva render group --agent action=nod,x=-0.4,label=left --agent action=idle,x=0.4,rig=default-b \\
          -o renders/nodding.mp4
      fva render group --agent action=gaze,x=-0.4 \\
          --agent action=gaze,x=0.4,contact=false,look_at_m=0.4:-1.5:0 -o renders/gazing.mp4
    """
    specs = [parse_agent(text, k, rig) for k, text in enumerate(agents)]     # bad input fails before bpy loads
    from fva_blender.blender.group import render_group
    from fva_blender.blender.jobs import Outputs, RenderOptions

    shown = preflight(engine)
    options = RenderOptions(style=style, engine=engine, quality=quality, resolution=parse_resolution(resolution),
                            fps=float(fps), camera=camera, follow=False, seed=seed, max_frames=frames,
                            verbose=verbose)
    result = render_group(specs, options, Outputs(mp4=Path(out), blend=blend, png_dir=png_dir), framing=framing,
                          duration_s=duration)
    report(result, shown)
