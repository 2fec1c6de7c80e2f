"""Where tasks run: one after the other, ``N`` at a time on this machine, or on a Dask cluster.

A task (a few jobs) always runs in a *fresh* interpreter, ``python -m fva_blender.stimuli.worker``,
whichever executor hands it out, so Blender is never forked after a render and one crash costs one
task. Executors only decide where that child is started; they return each task's per-job results.
On this machine a thread per slot starts and waits for the child (the child does the work; a pool
of processes in between would only cost their start). This module imports neither bpy nor Dask
at import time, so Dask workers unpickle ``run_task`` cheaply.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, wait

from fva_blender.errors import FVAError
from fva_blender.io.machine import usable_cores

_ONE_RENDER_AT_A_TIME = threading.Lock()     # per process: a Dask worker with several threads renders one task at a time
_CHILDREN: set[subprocess.Popen] = set()     # the worker children this process runs now (stopped on Ctrl-C)


WORKER_MEMORY_BYTES = 1 << 30             # a worker rendering a pair with Workbench peaks at ~0.65 GB (measured)


class ExecutorError(FVAError):
    """An executor that cannot start (no Dask scheduler at that address, ...)."""


def default_workers() -> int:
    """Workers to run at once on this machine by default: the cores this process may use
    (``io.machine.usable_cores``: a taskset, cgroup cpuset or SLURM allocation, not the whole
    machine), no more than the available memory holds at ``WORKER_MEMORY_BYTES`` each."""
    return max(1, min(usable_cores(), _available_memory() // WORKER_MEMORY_BYTES))


def _available_memory() -> int:
    """MemAvailable from /proc/meminfo (bytes); a large number where it cannot be read."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 1 << 50


def run_task(jobs: list[dict]) -> list[dict]:
    """Run ``jobs`` (job dicts) in a fresh ``python -m fva_blender.stimuli.worker``, one such child
    per process at a time (a Dask worker with several threads); per-job results."""
    with _ONE_RENDER_AT_A_TIME:
        return run_child(jobs)


def run_child(jobs: list[dict]) -> list[dict]:
    """``run_task`` without the per-process lock (for this machine's executors, one thread a slot)."""
    payload = json.dumps({"jobs": jobs})
    env = dict(os.environ, FVA_NO_PROGRESS="1")
    proc = subprocess.Popen([sys.executable, "-m", "fva_blender.stimuli.worker", "-"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    _CHILDREN.add(proc)
    try:
        stdout, stderr = proc.communicate(payload)
    finally:
        _CHILDREN.discard(proc)
    done = {}
    for line in stdout.splitlines():
        if line.startswith("{"):
            try:
                r = json.loads(line)
                done[r["id"]] = r
            except (json.JSONDecodeError, KeyError):
                continue
    tail = (stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
    return [done.get(j["id"], {"id": j["id"], "ok": False, "error": f"worker died ({proc.returncode}): {tail}"})
            for j in jobs]


Poll = Callable[[], None]


def _drain(futures: list[Future], poll: Poll, interval_s: float = 0.5) -> list[dict]:
    """Wait for every future, calling ``poll`` between waits (the progress bar); flat results."""
    pending, results = set(futures), []
    while pending:
        done, pending = wait(pending, timeout=interval_s, return_when=FIRST_COMPLETED)
        for f in done:
            results.extend(f.result())
        poll()
    return results


def run_serial(tasks: Iterable[list[dict]], poll: Poll) -> list[dict]:
    """One task after the other, each in its own child interpreter (``--jobs 1``)."""
    return run_pool(tasks, 1, poll)


def run_pool(tasks: Iterable[list[dict]], n: int, poll: Poll) -> list[dict]:
    """``n`` tasks at a time, each in its own child interpreter (``--jobs N``): a thread per slot
    starts the child and waits for it, so this process keeps the progress bar moving."""
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="fva-slot")
    try:
        return _drain([pool.submit(run_child, t) for t in tasks], poll)
    except BaseException:           # Ctrl-C or a bug here: start no new child, stop the running ones
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in list(_CHILDREN):
            proc.terminate()
        raise
    finally:
        pool.shutdown(wait=True)


def run_dask(tasks: list[list[dict]], poll: Poll, *, scheduler: str | None = None, local_workers: int = 0) -> list[dict]:
    """Submit every task to Dask: a running scheduler (``tcp://HOST:PORT``) or a new LocalCluster."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ExecutorError("Dask is not installed: pip install 'dask[distributed]'") from None
    cluster = None
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise ExecutorError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        else:
            cluster = LocalCluster(n_workers=local_workers, processes=True, threads_per_worker=1,
                                   dashboard_address=None, silence_logs=50)
            client = Client(cluster)
        with client:
            futures = [client.submit(run_task, t, pure=False, key=f"fva-task-{i}-{t[0]['id']}")
                       for i, t in enumerate(tasks)]
            pending, results = set(futures), []
            while pending:
                done = [f for f in pending if f.done()]
                for f in done:
                    results.extend(f.result())
                    pending.discard(f)
                poll()
                if pending:
                    threading.Event().wait(0.5)
            return results
    finally:
        if cluster is not None:
            cluster.close()
