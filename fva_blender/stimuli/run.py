"""``run_job(job) -> manifest entry``: the one function that turns a stimulus job into files.

Every executor (in-process, spawned pool, Dask) ends up here, inside a fresh interpreter
(:mod:`fva_blender.stimuli.worker`). The job renders into a private staging folder inside the
output folder; only when the MP4, contact sheet and sidecar are complete are they renamed to their
final names, and then the job's *record* (``.fva/jobs/<id>.json``: job key, entry, hashes,
timings) is written atomically. The record is what "done" means: a ``kill -9`` at any moment
leaves at worst a staging folder (removed by the next run) and finished files without a record
(rendered again, byte-identically). The sidecar keeps no timings, so it is reproducible too.
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import time
from pathlib import Path

from fva_blender.errors import RenderError
from fva_blender.io.atomic import write_text_atomic
from fva_blender.io import video
from fva_blender.io.digest import sha256_file
from fva_blender.stimuli import confounds
from fva_blender.stimuli.job import Job

STATE_DIR = ".fva"


def record_path(out_dir: str | Path, job_id: str) -> Path:
    return Path(out_dir) / STATE_DIR / "jobs" / f"{job_id}.json"


def staging_dir(out_dir: str | Path, job_id: str) -> Path:
    return Path(out_dir) / STATE_DIR / "staging" / f"{job_id}.{socket.gethostname()}.{os.getpid()}"


def file_names(job_id: str) -> dict[str, str]:
    return {"file": f"{job_id}.mp4", "contact_sheet": f"{job_id}.sheet.png", "sidecar": f"{job_id}.json"}


def run_job(job: Job) -> dict:
    """Render ``job`` into ``job.out_dir`` and return its manifest entry (also saved in its record)."""
    t0 = time.perf_counter()
    out = Path(job.out_dir)
    stage = staging_dir(out, job.id)
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir(parents=True)
    try:
        names = file_names(job.id)
        result = _render(job, stage / names["file"])
        t1 = time.perf_counter()
        facts = _clean_sidecar(result.sidecar, job)
        entry = _entry(job, result, stage, facts)
        hashes = {k: sha256_file(stage / names[k]) for k in ("contact_sheet", "sidecar")}
        entry.update(sha256=sha256_file(stage / names["file"]), contact_sheet_sha256=hashes["contact_sheet"],
                     sidecar_sha256=hashes["sidecar"])
        for k in ("contact_sheet", "sidecar", "file"):             # the video last: it is what readers look for
            os.replace(stage / names[k], out / names[k])
        timings = {k: round(v, 3) for k, v in result.timings_s.items()}
        timings.update(job_s=round(time.perf_counter() - t0, 3), after_render_s=round(time.perf_counter() - t1, 3))
        from fva_blender.blender.session import BLENDER_VERSION

        record = {"job_key": job.key, "entry": entry, "timings_s": timings, "blender": BLENDER_VERSION,
                  "host": socket.gethostname(), "pid": os.getpid()}
        write_text_atomic(record_path(out, job.id), json.dumps(record, indent=1) + "\n")
        return entry
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _clean_sidecar(sidecar: Path, job: Job) -> dict:
    """Drop what differs between two runs (timings) and add the job's own description."""
    doc = json.loads(sidecar.read_text(encoding="utf-8"))
    doc.pop("timings_s", None)
    doc["stimulus"] = {k: v for k, v in job.to_dict().items() if k not in ("out_dir", "format")}
    write_text_atomic(sidecar, json.dumps(doc, indent=2, default=str) + "\n")
    return doc


def _walking_speed(job: Job, facts: dict) -> float:
    """Mean gait speed of the walking agents (the single-agent path measured it already)."""
    walkers = [a.spec.bvh for a in job.agents if a.spec.action == "walk"]
    if not walkers:
        return 0.0
    if "walking_speed_m_s" in facts:
        return float(facts["walking_speed_m_s"])
    return round(sum(confounds.walking_speed_m_s(b) for b in walkers) / len(walkers), 4)


def check_sides(job: Job, facts: dict) -> None:
    """The side each agent was *seen* on (measured in the rendered scene by the group driver)
    must be the side the manifest will state; RenderError otherwise."""
    seen = {a.get("label"): a.get("side") for a in facts.get("agents", []) if isinstance(a, dict)}
    for a in job.agents:
        if a.rating_id in seen and seen[a.rating_id] != a.side:
            raise RenderError(f"stimulus '{job.id}': agent '{a.rating_id}' should stand {a.side} but was "
                              f"rendered {seen[a.rating_id]}")


def _entry(job: Job, result, stage: Path, facts: dict) -> dict:
    """The manifest entry of a rendered job (MANIFEST.md), confounds included."""
    check_sides(job, facts)
    names = file_names(job.id)
    n, fps = int(result.n_frames), float(result.fps)
    seen = confounds.sheet_confounds(stage / names["contact_sheet"], tuple(job.render.resolution), n,
                                     image=result.sheet_image)
    energy = result.motion_energy
    if energy is None:                  # a Blender engine: measured on the decoded video
        energy = video.motion_energy(stage / names["file"])
    conf = {"walking_speed_m_s": _walking_speed(job, facts), **seen, "motion_energy": energy}
    agents = [{"rating_id": a.rating_id, "side": a.side,
               "f_pred": None if a.f_pred is None else (a.f_pred[0] if a.f_pred[0] == a.f_pred[1] else list(a.f_pred)),
               "cues": dict(a.cues), "rig": a.spec.rig, "description": a.description, "action": a.spec.action,
               **({"openness": a.spec.openness} if a.spec.action == "wave" else {}),
               **({"contact": a.spec.contact} if a.spec.action == "gaze" else {}),
               "position_m": list(a.spec.position_m), "decision": a.decision, "provenance": a.provenance,
               **({"override": True} if a.override else {})} for a in job.agents]
    r = job.render
    return {"id": job.id, "group": job.group, "kind": job.kind, **names, "frames": n, "fps": fps,
            "resolution": list(r.resolution), "duration_s": round(n / fps, 4), "description": job.description,
            "seed": job.seed, "agents": agents, "inputs": job.inputs,
            "render": {"style": r.style, "engine": r.engine, "quality": r.quality, "camera": r.camera,
                       "framing": r.framing, **_pointlight_entry(r)},
            "confounds": confounds.finite_or_null({"duration_s": round(n / fps, 4), **conf})}


def _pointlight_entry(r) -> dict:
    """A point-light display's control and dots, for the manifest's ``render`` block."""
    if r.style != "points":
        return {}
    out = {"control": r.control, "dots": r.dots}
    if r.control == "limited-lifetime":
        out["lifetime_frames"] = r.lifetime_frames
    return out


def _render(job: Job, mp4: Path):
    """Dispatch: one agent on the single-character path, several on the group driver."""
    if len(job.agents) > 1 or job.render.framing != "full":
        return _render_group(job, mp4)
    from fva_blender.stimuli import single

    return single.render_single(job, mp4)


def _render_group(job: Job, mp4: Path):
    try:
        from fva_blender.blender import group
    except ImportError:
        raise RenderError(f"stimulus '{job.id}' shows {len(job.agents)} agents (framing '{job.render.framing}'): "
                          f"that needs the group driver (fva_blender.blender.group), not installed here") from None
    from fva_blender.stimuli import single

    return single.render_with_group(group, job, mp4)
