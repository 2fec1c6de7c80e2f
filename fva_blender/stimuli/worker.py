"""``python -m fva_blender.stimuli.worker [TASK.json | -]``: run a task's jobs in this fresh interpreter.

A task is ``{"jobs": [job, ...]}`` (JSON; from a file or stdin). Each job runs through
:func:`fva_blender.stimuli.run.run_job`, one after the other; a job that fails leaves an error
note (``.fva/jobs/<id>.error.txt``) and the next one still runs. Prints one JSON line per job
(``{"id", "ok", "error"}``) and exits 1 if any job failed. Executors start this module rather than
rendering in their own process: Blender must never be forked after it has rendered, and a crash
inside Blender then costs one task, not the run.
"""
from __future__ import annotations

import json
import os
import sys
import traceback
from pathlib import Path


def run_task(jobs: list[dict]) -> list[dict]:
    from fva_blender.errors import FVAError
    from fva_blender.io.atomic import write_text_atomic
    from fva_blender.stimuli.job import job_from_dict
    from fva_blender.stimuli.run import record_path, run_job

    results = []
    for d in jobs:
        job = job_from_dict(d)
        note = record_path(job.out_dir, job.id).with_suffix(".error.txt")
        try:
            run_job(job)
            note.unlink(missing_ok=True)
            results.append({"id": job.id, "ok": True, "error": None})
        except FVAError as exc:
            write_text_atomic(note, f"{exc}\n")
            results.append({"id": job.id, "ok": False, "error": str(exc)})
        except Exception as exc:        # a bug: keep the traceback for the report, run the next job
            write_text_atomic(note, traceback.format_exc())
            results.append({"id": job.id, "ok": False, "error": f"{type(exc).__name__}: {exc}"})
        print(json.dumps(results[-1]), flush=True)
    return results


def main(argv: list[str]) -> int:
    os.environ.setdefault("FVA_NO_PROGRESS", "1")      # the batch shows one bar for the whole set
    src = argv[1] if len(argv) > 1 else "-"
    text = sys.stdin.read() if src == "-" else Path(src).read_text(encoding="utf-8")
    results = run_task(json.loads(text)["jobs"])
    return 0 if all(r["ok"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
