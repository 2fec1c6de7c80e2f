"""Running a set of jobs: skip what is done, hand the rest to an executor, merge the manifest.

Resuming: a job is done when its record exists, was written for the same job (``job_key``) and the
three files it lists still have the recorded sha256; everything else is (re)rendered. Merging reads
the records of *every* job of the set (not only this run's or this shard's), under a file lock,
and writes ``manifest.json``/``manifest.csv`` and ``confounds.csv``/``.png`` atomically; while
jobs are missing the manifest says ``"complete": false`` and lists them.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from fva_blender import __version__
from fva_blender.io.atomic import write_text_atomic
from fva_blender.stimuli import confounds, executors
from fva_blender.io.digest import sha256_file
from fva_blender.stimuli.job import Job
from fva_blender.io.manifest import FORMAT, write_manifest
from fva_blender.stimuli.run import STATE_DIR, file_names, record_path

TASKS_PER_WORKER = 2
FAST_TASKS_PER_WORKER = 1      # fast-path jobs are short and alike: one child per worker balances well enough
EXECUTORS = ("inline", "serial", "pool", "dask")   # inline: in this process (library use, debugging)


@dataclass
class BatchSummary:
    """What a run did: counts, failures (id -> message), where the files are, wall seconds."""

    out_dir: Path
    total: int
    skipped: int
    rendered: int
    failed: dict = field(default_factory=dict)
    wall_s: float = 0.0
    manifest: Path | None = None
    complete: bool = False
    missing: list = field(default_factory=list)


def read_record(out_dir: Path, job: Job) -> dict | None:
    """The job's record if it belongs to this job and its files are intact, else None."""
    p = record_path(out_dir, job.id)
    try:
        rec = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    if rec.get("job_key") != job.key:
        return None
    e = rec.get("entry", {})
    for name_key, hash_key in (("file", "sha256"), ("contact_sheet", "contact_sheet_sha256"),
                               ("sidecar", "sidecar_sha256")):
        f = out_dir / e.get(name_key, "")
        if not f.is_file() or sha256_file(f) != e.get(hash_key):
            return None
    return rec


def plan(jobs: list[Job], out_dir: Path) -> tuple[list[Job], list[Job]]:
    """(to do, done). Stale records of the jobs to do are removed, so a record always means done."""
    todo, done = [], []
    for job in jobs:
        if read_record(out_dir, job) is not None:
            done.append(job)
        else:
            record_path(out_dir, job.id).unlink(missing_ok=True)
            todo.append(job)
    return todo, done


def _pid_alive(pid: int) -> bool:
    """True if ``pid`` runs on this host; a zombie (killed, not yet reaped) counts as gone."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat[stat.rindex(")") + 2] != "Z"
    except (OSError, ValueError, IndexError):
        return True


def clean_staging(out_dir: Path) -> int:
    """Remove staging folders left by killed workers of this host; returns how many."""
    import shutil

    n = 0
    host = socket.gethostname()
    for d in (out_dir / STATE_DIR / "staging").glob("*"):
        parts = d.name.rsplit(".", 2)
        if len(parts) == 3 and parts[1] == host and parts[2].isdigit() and not _pid_alive(int(parts[2])):
            shutil.rmtree(d, ignore_errors=True)
            n += 1
    return n


def make_tasks(jobs: list[Job], workers: int, chunk: int | None) -> list[list[dict]]:
    """Jobs grouped into tasks (one child interpreter each), longest first for load balance.

    chunk : jobs per task; None picks ``TASKS_PER_WORKER`` tasks per worker, so the interpreter
    start (import bpy, the first character: ~2-3 s) is paid twice per worker while the second
    round of tasks still balances the load. A set of fast-path jobs only (skeleton studies: many
    short, equal clips) gets ``FAST_TASKS_PER_WORKER`` tasks per worker, as the start is a larger
    share of their time (a child runs its jobs one after the other and never forks, so a longer
    task is as safe as a short one).
    """
    if not jobs:
        return []
    per_worker = FAST_TASKS_PER_WORKER if all(j.render.engine == "fast" for j in jobs) else TASKS_PER_WORKER
    size = chunk or max(1, math.ceil(len(jobs) / (per_worker * max(1, workers))))
    cost = sorted(jobs, key=lambda j: (-(j.render.duration_s or 0.0) * len(j.agents), j.id))
    n_tasks = math.ceil(len(jobs) / size)
    tasks = [[] for _ in range(n_tasks)]
    for i, job in enumerate(cost):                # deal round robin so every task mixes long and short
        tasks[i % n_tasks].append(job.to_dict())
    return tasks


class _Progress:
    """tqdm over the whole set; counts records appearing in the (shared) output folder."""

    def __init__(self, out_dir: Path, todo: list[Job], done: int, total: int):
        from tqdm import tqdm

        self.paths = [record_path(out_dir, j.id) for j in todo]
        self.seen = 0
        self.bar = tqdm(total=total, initial=done, unit="video", desc="stimuli", dynamic_ncols=True,
                        disable=os.environ.get("FVA_NO_PROGRESS") == "1", file=sys.stderr)

    def __call__(self) -> None:
        now = sum(1 for p in self.paths if p.is_file())
        if now > self.seen:
            self.bar.update(now - self.seen)
            self.seen = now

    def close(self) -> None:
        self()
        self.bar.close()


def execute(todo: list[Job], out_dir: Path, *, executor: str = "serial", workers: int = 1,
            scheduler: str | None = None, chunk: int | None = None, progress=None) -> list[dict]:
    """Run ``todo`` on the chosen executor; per-job results ``{"id", "ok", "error"}``."""
    tasks = make_tasks(todo, workers, chunk)
    poll = progress or (lambda: None)
    if not tasks:
        return []
    if executor == "inline":            # imports bpy here: never fork this process afterwards
        from fva_blender.stimuli.worker import run_task

        return [r for t in tasks for r in run_task(t)]
    if executor == "serial":
        return executors.run_serial(tasks, poll)
    if executor == "pool":
        return executors.run_pool(tasks, workers, poll)
    if executor == "dask":
        return executors.run_dask(tasks, poll, scheduler=scheduler, local_workers=workers)
    raise ValueError(f"unknown executor {executor!r}; expected one of {EXECUTORS}")


def run_batch(jobs: list[Job], all_jobs: list[Job], out_dir: str | Path, set_info: dict, *,
              executor: str = "serial", workers: int = 1, scheduler: str | None = None,
              chunk: int | None = None, shard_label: str | None = None) -> BatchSummary:
    """Render ``jobs`` (this run's share of ``all_jobs``) into ``out_dir`` and merge the manifest."""
    t0 = time.perf_counter()
    out = Path(out_dir).resolve()
    (out / STATE_DIR / "jobs").mkdir(parents=True, exist_ok=True)
    clean_staging(out)
    todo, done = plan(jobs, out)
    bar = _Progress(out, todo, len(done), len(jobs))
    if todo:
        confounds.preload_chart()
    try:
        results = execute(todo, out, executor=executor, workers=workers, scheduler=scheduler, chunk=chunk,
                          progress=bar)
    finally:
        bar.close()
        clean_staging(out)          # also after Ctrl-C: the stopped children's staging folders
    failed = {r["id"]: r["error"] for r in results if not r["ok"]}
    if shard_label:
        write_partial(out, jobs, set_info, shard_label)
    manifest, missing = merge(out, all_jobs, set_info)
    return BatchSummary(out_dir=out, total=len(jobs), skipped=len(done), rendered=len(todo) - len(failed),
                        failed=failed, wall_s=time.perf_counter() - t0, manifest=manifest,
                        complete=not missing, missing=missing)


def _document(out: Path, jobs: list[Job], set_info: dict) -> tuple[dict, list[str]]:
    import platform

    records, missing = [], []
    for job in sorted(jobs, key=lambda j: j.id):
        rec = read_record(out, job)
        (records.append(rec) if rec else missing.append(job.id))
    entries = [r["entry"] for r in records]
    blender = sorted({r.get("blender", "") for r in records}) or [""]
    doc = {"format": FORMAT, "set": set_info,
           "versions": {"fva_blender": __version__, "blender": ", ".join(blender),
                        "python": platform.python_version()},
           "complete": not missing, "n_expected": len(jobs), "missing": missing, "stimuli": entries}
    return doc, missing


@contextlib.contextmanager
def merge_lock(out: Path):
    lock = out / STATE_DIR / "merge.lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def merge(out_dir: str | Path, all_jobs: list[Job], set_info: dict, *, chart: bool = True) -> tuple[Path, list[str]]:
    """Write the set's manifest and confounds (+ chart) from every job record (atomic, under a lock)."""
    out = Path(out_dir).resolve()
    with merge_lock(out):
        for stray in list(out.glob(".manifest.*")) + list(out.glob(".confounds.*")):
            stray.unlink(missing_ok=True)            # temporaries of a merge that was killed
        doc, missing = _document(out, all_jobs, set_info)
        js, _ = write_manifest(out, doc)
        if doc["stimuli"]:
            confounds.write_confounds(out, doc["stimuli"], chart=chart)
    return js, missing


def write_partial(out: Path, jobs: list[Job], set_info: dict, label: str) -> Path:
    """This shard's own manifest (``.fva/shards/shard-I-of-N.json``): its jobs only."""
    doc, _ = _document(out, jobs, set_info)
    return write_text_atomic(out / STATE_DIR / "shards" / f"shard-{label}.json", json.dumps(doc, indent=2) + "\n")
