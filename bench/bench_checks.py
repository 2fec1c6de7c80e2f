"""Benchmark: what issue 19's checks cost when loading the validation set and the AR scenario
(target: at most 5 % more than without them).

The two sides are the same loading code with and without the checks: this tree, and the tree of
git revision ``--base`` (default: the merge-base with main, i.e. the project before this branch),
exported with ``git archive`` into a temporary folder. Both run in fresh interpreters, alternated
round by round so they see the same machine load; each process warms up once, then times
``--loads`` loads of each input and reports the median. Timed, per input:

- ``set``: ``load_set(scenes/validation.toml)`` (paths, ids, limits);
- ``set+expand``: ``load_set`` + ``expand_set`` (adds the gait files' checks and the input hashes
  that both sides compute), what ``fva stimuli render`` does before any render;
- ``scenario``: ``load_scenario(scenes/ar_lab.toml)`` (parse, limits, whole-scenario validation).

    .venv/bin/python bench/bench_checks.py [--base REV] [--rounds 7] [--loads 40]
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET = 1.05

CHILD = r"""
import json, statistics, sys, time
from pathlib import Path
root, loads = Path(sys.argv[1]), int(sys.argv[2])
from fva_blender.stimuli.expand import expand_set
from fva_blender.stimuli.scenes import load_set
try:
    from fva_blender.sim.load import load_scenario
except ImportError:                              # trees before the layers refactor
    from fva_blender.sim.scenario import load_scenario
validation, ar_lab, out = root / "scenes" / "validation.toml", root / "scenes" / "ar_lab.toml", "/tmp/fva-bench-out"
cases = {"set": lambda: load_set(validation), "set+expand": lambda: expand_set(load_set(validation), out),
         "scenario": lambda: load_scenario(ar_lab)}
for f in cases.values():
    f()                                          # warm: imports, caches, the files in the page cache
res = {}
for name, f in cases.items():
    times = []
    for _ in range(loads):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    res[name] = statistics.median(times)
print(json.dumps(res))
"""


def export_tree(rev: str, folder: Path) -> Path:
    """The project at ``rev`` (its tracked files) in ``folder``."""
    archive = folder / "base.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o", str(archive), rev], check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(folder / "tree", filter="data")
    return folder / "tree"


def run_side(tree: Path, loads: int) -> dict[str, float]:
    env = {"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", CHILD, str(tree), str(loads)], check=True, capture_output=True,
                         text=True, env=env, cwd=tree, timeout=600)
    return json.loads(out.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", help="git revision without the checks (default: merge-base of HEAD and main)")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--loads", type=int, default=40)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    base = args.base or subprocess.run(["git", "-C", str(ROOT), "merge-base", "HEAD", "main"], check=True,
                                       capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = export_tree(base, Path(tmp))
        runs: dict[str, list[dict[str, float]]] = {"checks": [], "base": []}
        for i in range(args.rounds):             # alternate which side goes first
            order = ("checks", "base") if i % 2 == 0 else ("base", "checks")
            for side in order:
                runs[side].append(run_side(ROOT if side == "checks" else old_tree, args.loads))
    print(f"median of {args.rounds} rounds x {args.loads} loads; this tree vs {base[:10]} (no checks), alternated")
    ok, report = True, {}
    for name in runs["checks"][0]:
        new = statistics.median(r[name] for r in runs["checks"])
        old = statistics.median(r[name] for r in runs["base"])
        ratios = sorted(c[name] / b[name] for c, b in zip(runs["checks"], runs["base"]))
        ratio = statistics.median(ratios)
        ok &= ratio <= TARGET
        report[name] = {"checks_s": new, "base_s": old, "ratio": ratio}
        print(f"{name:<11} with checks {new * 1e3:8.2f} ms   without {old * 1e3:8.2f} ms   ratio {ratio:5.3f} "
              f"(per round {ratios[0]:.3f}..{ratios[-1]:.3f})")
    print(f"target: at most +{(TARGET - 1) * 100:.0f} %: {'met' if ok else 'NOT met'}")
    if args.json:
        print(json.dumps(report))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
