"""The paper's four variants (Default/FVA x two characters) as a resumable batch with a manifest.

A job is plain JSON-serialisable data (:func:`variant_jobs`): inputs by absolute path and sha256,
options, output name, seed. :func:`run_job` runs one (in this process, with Blender) and returns
its manifest entry; any executor can call it. A job is skipped when its record in
``DIR/.jobs/<id>.json`` has the same job hash and the video's sha256 still matches. The manifest
(``manifest.json`` / ``manifest.csv``, format ``fva-stimuli-manifest/1``, docs/stimuli.md)
is rewritten after every job, atomically.
"""
from __future__ import annotations

import hashlib
import json
import platform
from pathlib import Path

from fva_blender import __version__
from fva_blender.io import manifest
from fva_blender.io.atomic import write_text_atomic
from fva_blender.io.digest import sha256_file as sha256_of
from fva_blender.io.manifest import FORMAT
from fva_blender.retarget.maps import BUILTIN_NAMES

BUILTIN_RIGS = BUILTIN_NAMES


def job_hash(job: dict) -> str:
    return hashlib.sha256(json.dumps(job, sort_keys=True).encode()).hexdigest()


def variant_jobs(scene: str | Path, *, rig: str | Path = "default", library: str | Path | None = None,
                 n_tasks: int | None = None, resolution=(640, 480), fps: float = 30.0, engine: str = "workbench",
                 quality: str = "preview", max_frames: int | None = None) -> list[dict]:
    """One job per (variant, character): both built-ins, plus ``rig`` when it is a file."""
    from fva_blender.sim.pipeline import DEFAULT_LIBRARY
    from fva_blender.sim.load import load_scenario

    sc = load_scenario(scene)
    lib = Path(library or DEFAULT_LIBRARY).resolve()
    rigs = list(BUILTIN_RIGS) + ([str(Path(rig).resolve())] if str(rig) not in BUILTIN_RIGS else [])
    jobs = []
    for v in sc.variants:
        for r in rigs:
            rig_id = r if r in BUILTIN_RIGS else Path(r).stem
            job = {"kind": "scenario-render", "id": f"{sc.name}_{v.name}_{rig_id}".replace("-", "_"),
                   "scene": {"path": str(Path(scene).resolve()), "sha256": sha256_of(scene)},
                   "library": {"path": str(lib), "sha256": sha256_of(lib)},
                   "variant": v.name, "rig": r, "seed": sc.simulation.seed,
                   "options": {"resolution": list(resolution), "fps": float(fps), "engine": engine,
                               "quality": quality, "n_tasks": n_tasks, "max_frames": max_frames}}
            if r not in BUILTIN_RIGS:
                job["rig_sha256"] = sha256_of(r)
            jobs.append(job)
    return jobs


def run_job(job: dict, out_dir: str | Path) -> dict:
    """Render one job into ``out_dir``; returns its manifest entry (also saved as the job record)."""
    from fva_blender.blender.scenario_job import render_scenario

    out_dir = Path(out_dir)
    o = job["options"]
    result, facts = render_scenario(job["scene"]["path"], variant=job["variant"], rig=job["rig"],
                                    out_mp4=out_dir / f"{job['id']}.mp4", resolution=tuple(o["resolution"]),
                                    fps=o["fps"], engine=o["engine"], quality=o["quality"], n_tasks=o["n_tasks"],
                                    max_frames=o["max_frames"], library=job["library"]["path"])
    entry = _entry(job, result, facts)
    record = {"job": job, "job_sha256": job_hash(job), "entry": entry}
    write_text_atomic(out_dir / ".jobs" / f"{job['id']}.json", json.dumps(record, indent=1))
    return entry


def _cues(variant_gestures: bool, variant_gaze: bool, decision: dict) -> dict:
    return {"f": decision["f_des"], "gait": decision["gait"],
            "hand": decision["m_hand"] if variant_gestures else "absent",
            "head": decision["m_head"] if variant_gestures else "absent",
            "xi": int(bool(decision["xi_f"]) and variant_gaze)}


def _entry(job: dict, result, facts: dict) -> dict:
    timeline = json.loads((result.mp4.parent / facts["timeline"]).read_text())
    var = timeline["variant"]
    decision = next(s["decision"] for s in timeline["cues"]["states"].values() if s["decision"])
    cues = _cues(var["gestures"], var["gaze"], decision)
    return {"id": job["id"], "group": f"{facts['scenario']}_{job['rig'] if job['rig'] in BUILTIN_RIGS else 'rig'}",
            "file": result.mp4.name, "sha256": sha256_of(result.mp4), "sidecar": result.sidecar.name,
            "contact_sheet": result.contact_sheet.name, "frames": result.n_frames, "fps": result.fps,
            "resolution": list(result.resolution), "duration_s": round(result.n_frames / result.fps, 4),
            "description": var["description"], "seed": job["seed"],
            "agents": [{"rating_id": job["id"], "side": "center", "f_pred": var["f"], "cues": cues,
                        "rig": job["rig"], "description": var["description"]}],
            "inputs": {"scenario": job["scene"], "library": job["library"]},
            "timeline": facts["timeline"], "trajectory_plot": facts["trajectory_plot"]}


def is_done(job: dict, out_dir: str | Path) -> dict | None:
    """The job's manifest entry if a record with the same job hash exists and the video is intact."""
    rec_path = Path(out_dir) / ".jobs" / f"{job['id']}.json"
    if not rec_path.is_file():
        return None
    try:
        rec = json.loads(rec_path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    video = Path(out_dir) / rec["entry"]["file"]
    if rec.get("job_sha256") != job_hash(job) or not video.is_file() or sha256_of(video) != rec["entry"]["sha256"]:
        return None
    return rec["entry"]


def write_manifest(out_dir: str | Path, scene: str | Path, entries: list[dict]) -> Path:
    """``manifest.json`` and ``manifest.csv`` in ``out_dir`` (``io.manifest``: atomic, checked),
    entries sorted by id."""
    out_dir = Path(out_dir)
    entries = sorted(entries, key=lambda e: e["id"])
    blender = None
    if entries:     # the version that rendered them, from a sidecar (this module never imports bpy)
        blender = json.loads((out_dir / entries[0]["sidecar"]).read_text()).get("blender_version")
    doc = {"format": FORMAT,
           "set": {"name": Path(scene).stem, "file": str(scene), "sha256": sha256_of(scene)},
           "versions": {"fva_blender": __version__, "blender": blender, "python": platform.python_version()},
           "stimuli": entries}
    return manifest.write_manifest(out_dir, doc)[0]


def run_all_variants(scene: str | Path, out_dir: str | Path, *, echo=print, **options) -> list[dict]:
    """Every variant job, skipping complete ones; the manifest after each job."""
    from tqdm import tqdm

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = variant_jobs(scene, **options)
    entries = []
    for job in tqdm(jobs, desc="variants", unit="job", disable=None):
        done = is_done(job, out_dir)
        if done is not None:
            echo(f"skip {job['id']} (already rendered, sha256 matches)")
            entries.append(done)
        else:
            entries.append(run_job(job, out_dir))
            echo(f"rendered {job['id']}: {entries[-1]['file']}")
        write_manifest(out_dir, scene, entries)
    echo(f"manifest: {out_dir / 'manifest.json'} ({len(entries)} stimuli)")
    return entries
