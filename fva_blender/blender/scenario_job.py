"""Scenario jobs in Blender: the preview video from the participant's seat, and the glTF export.

``render_scenario``: build the character, simulate the scenario for it (its leg length sets the
walking speed), synthesise the whole motion from the timeline (``sim.stream``), then film it
with the shared render job (``jobs.render_motion``) from the viewer camera at the participant's
seated eye, with the room's walls, door and furniture, the walking people and the agent's
responses as captions. Beside the video: the timeline JSON and the top-down trajectory plot.

``export_scenario``: the same motion on the character, exported as an animated ``.glb``/``.fbx``
(``export.export_character``) plus the timeline JSON beside it.
"""
from __future__ import annotations

from fva_blender.blender import session  # first: the one module that imports bpy itself

from dataclasses import replace
from pathlib import Path

import bpy

from fva_blender.blender import captions as cap
from fva_blender.blender import room
from fva_blender.blender import scene as stage
from fva_blender.blender.character import build_character
from fva_blender.blender.export import export_character
from fva_blender.blender.jobs import Outputs, RenderOptions, RenderResult, check_job, render_motion
from fva_blender.errors import SceneError
from fva_blender.io.atomic import write_text_atomic
from fva_blender.sim import stream, synthesis
from fva_blender.sim.pipeline import run_scenario
from fva_blender.sim.load import load_scenario
from fva_blender.sim.timeline import to_json

# A wide lens: the agent stands ~1.3 m from the seated viewer and should be seen whole.
VIEWER_LENS_MM = 18.0


def side_paths(out: Path) -> dict[str, Path]:
    """Where a scenario video's companions go: ``OUT.timeline.json`` and ``OUT.trajectory.png``."""
    out = Path(out)
    return {"timeline": out.with_suffix(".timeline.json"), "plot": out.with_suffix(".trajectory.png")}


def _simulate_for(character, scene_path, variant, rig, library, n_tasks):
    scenario = load_scenario(scene_path)
    tl = run_scenario(scenario, variant, rig=rig, library=library, skeleton=character.skeleton,
                      rig_map=character.rig_map, n_tasks=n_tasks)
    return scenario, tl


def render_scenario(scene_path: str | Path, *, variant: str, rig: str | Path = "default", out_mp4: str | Path,
                    resolution=(640, 480), fps: float = 30.0, engine: str = "workbench", quality: str = "preview",
                    n_tasks: int | None = None, max_frames: int | None = None, library: str | Path | None = None,
                    blend: str | Path | None = None, verbose: bool = False) -> tuple[RenderResult, dict]:
    """Render one variant of the scenario; returns the render result and the job's facts."""
    scenario = load_scenario(scene_path)
    if scenario.participant is None:
        raise SceneError("a scenario render needs a [participant] (the viewer)", path=scenario.path)
    options = RenderOptions(style="character", engine=engine, quality=quality, resolution=tuple(resolution),
                            fps=float(fps), camera="viewer", follow=True, eye_m=scenario.participant.eye_m,
                            max_frames=max_frames, verbose=verbose, lens_mm=VIEWER_LENS_MM)
    outputs = check_job(options, Outputs(mp4=Path(out_mp4), blend=blend))
    session.reset()
    character = build_character(rig)
    scenario, tl = _simulate_for(character, scene_path, variant, rig, library, n_tasks)
    motion, facts = stream.agent_motion(tl, character.skeleton, character.rig_map, fps=options.fps)
    facts["foot_slide"] = synthesis.foot_slide_report(motion, character.rig_map)
    if max_frames is not None:
        motion = motion.slice(0, max_frames)
    texts = _resampled_captions(tl.columns[0]["caption"], tl.fps, options.fps, motion.n_frames)
    people = _resampled_people(tl, options.fps, motion.n_frames)

    job_facts = {"job": "scenario", "scenario": scenario.name, "variant": variant, "rig": str(rig),
                 "n_tasks": n_tasks, "summary": tl.summary, "motion": facts}

    def animate(ch) -> None:
        scene = bpy.context.scene
        room.add_room(scene, scenario)
        room.add_people(scene, scenario, people)
        job_facts["captions"] = _add_captions(scene, options, motion, ch, texts)

    sides = side_paths(outputs.mp4)
    job_facts.update(timeline=sides["timeline"].name, trajectory_plot=sides["plot"].name)
    result = render_motion(character, motion, options, outputs,
                           inputs={"scenario": Path(scene_path), "library": Path(tl.meta["library"])},
                           facts=job_facts, animate=animate)
    # The companions only once the video exists (a failed render leaves nothing behind).
    from fva_blender.sim.plot import trajectory_plot

    write_text_atomic(sides["timeline"], to_json(tl))
    trajectory_plot([tl], sides["plot"], title=f"{scenario.name}: {variant} on {rig}")
    return result, job_facts


def _add_captions(scene, options: RenderOptions, motion, character, texts: list) -> list[dict]:
    """Captions under an empty keyed exactly as the viewer camera will be (``scene.camera_path``
    with the stage spec ``render_motion`` builds), so they stay at the bottom of the picture."""
    spec = stage.StageSpec(resolution=options.resolution, fps=options.fps, camera=options.camera,
                           follow=options.follow, eye_m=options.eye_m, lens_mm=options.lens_mm)
    eye, target = stage.camera_path(spec, motion.fk()[0], character.height_m)
    rig = bpy.data.objects.new("CaptionRig", None)
    scene.collection.objects.link(rig)
    rig.rotation_mode = "QUATERNION"
    stage.key_object(rig, "location", eye, scene.frame_start)
    stage.key_object(rig, "rotation_quaternion", stage.look_at_quaternions(eye, target), scene.frame_start)
    spans = cap.caption_spans(texts, scene.frame_start)
    cap.add_captions(scene, rig, spans, stage.tan_half_fov(spec))
    return [{"text": c.text, "first_frame": c.first_frame, "last_frame": c.last_frame} for c in spans]


def _resampled_captions(texts: list, src_fps: float, fps: float, n: int) -> list:
    idx = [min(len(texts) - 1, int(round(k * src_fps / fps))) for k in range(n)]
    return [texts[i] for i in idx]


def _resampled_people(tl, fps: float, n: int):
    import numpy as np

    idx = np.minimum(np.round(np.arange(n) * tl.fps / fps).astype(int), tl.n_steps - 1)
    return tl.record.people_xy[:, idx]


def clip_ranges(tl, fps: float) -> list[dict]:
    """The timeline's state visits as named frame ranges of the exported animation (0-based,
    inclusive), e.g. ``A1.walk_out``, so a runtime can split the one baked clip into clips."""
    out = []
    col = tl.columns[0]
    tasks = tl.scenario.script.tasks if tl.scenario.script else ()
    for v in tl.summary["visits"]:
        k = int(round(v["start_s"] * tl.fps))
        task = int(col["task"][min(k, tl.n_steps - 1)])
        name = (f"{tasks[task].id}." if task >= 0 and v["state"] not in ("introduction", "bye", "end") else "") + v["state"]
        first = int(round(v["start_s"] * fps))
        out.append({"name": name, "start_frame": first,
                    "end_frame": max(first, int(round((v["start_s"] + v["duration_s"]) * fps)) - 1),
                    "start_s": v["start_s"], "duration_s": v["duration_s"]})
    return out


def export_scenario(scene_path: str | Path, *, variant: str, rig: str | Path = "default", out: str | Path,
                    fps: float = 30.0, n_tasks: int | None = None, library: str | Path | None = None,
                    verbose: bool = False) -> dict:
    """The scenario's whole motion on ``rig`` as an animated ``.glb``/``.fbx`` plus ``OUT.timeline.json``."""
    from fva_blender.blender.animation import apply_motion
    from fva_blender.blender.export import EXPORT_EXTENSIONS
    from fva_blender.errors import FVAError
    from fva_blender.io.atomic import check_writable_dir
    from fva_blender.sim.timeline import to_dict

    out = Path(out)
    if out.suffix.lower() not in EXPORT_EXTENSIONS:
        raise FVAError(f"unsupported export format '{out.suffix}'; expected .glb or .fbx", path=out)
    check_writable_dir(out)
    load_scenario(scene_path)                      # a bad file fails before Blender does any work
    session.reset()
    character = build_character(rig, verbose=verbose)
    scenario, tl = _simulate_for(character, scene_path, variant, rig, library, n_tasks)
    motion, facts = stream.agent_motion(tl, character.skeleton, character.rig_map, fps=fps)
    apply_motion(character, motion)
    path = export_character(character, out, fps, verbose=verbose)
    doc = to_dict(tl)
    doc["export"] = {"file": path.name, "fps": float(fps), "frames": motion.n_frames, "clip": "gait",
                     "clips": clip_ranges(tl, fps), "character": character.name,
                     "bones": len(character.skeleton.names)}
    import json

    timeline = out.with_suffix(".timeline.json")
    write_text_atomic(timeline, json.dumps(doc, indent=1))
    return {"path": path, "timeline": timeline.resolve(), "frames": motion.n_frames, "fps": float(fps),
            "character": character.name, "clips": len(doc["export"]["clips"])}
