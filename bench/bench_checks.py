"""Benchmark: what issue 19's checks cost when loading the validation set and the AR scenario
(target: at most 5 % more than without them).

The two sides are the same loading code with and without the checks: this tree, and the tree of
git revision ``--base`` (default: df77a61, main just before issue 19's readers were merged),
exported with ``git archive`` into a temporary folder. Both run in fresh interpreters, alternated
round by round so they see the same machine load; each process warms up once, then times
``--loads`` loads of each input and reports the median. Timed, per input:

- ``set``: ``load_set(scenes/validation.toml)`` (paths, ids, limits);
- ``set+expand``: ``load_set`` + ``expand_set`` (adds the gait files' checks and the input hashes
  that both sides compute), what ``fva stimuli render`` does before any render;
- ``scenario``: ``load_scenario(scenes/ar_lab.toml)`` (parse, limits, whole-scenario validation).

The processes' timings differ by more than 5 % from one run to the next on a busy machine, so the
bench also switches the checks off and on inside one process, load by load: each check function
of the stimulus-set path (``_unchecked``: paths, content sniffing, ids, limits) is replaced by the
unchecked code it stands for (a path is resolved, a value taken as it is), and the two states
alternate 2 x ``--loads`` times per round. The scenario's checks are range comparisons inside its
reader's accessors, not separate functions: for it this tree's parser and the base tree's run side
by side in one process (the rest of loading, the whole-scenario validation, is the same code).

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
    res[name] = {"median": statistics.median(times), "min": min(times)}
print(json.dumps(res))
"""


def _unchecked() -> list[tuple[object, str, object]]:
    """(owner, name, replacement): each check as the plain code it guards (what the set reader did
    before issue 19: resolve paths, take values as they are)."""
    from pathlib import Path

    from fva_blender.stimuli import expand, scenes

    T = scenes._Table

    def resolve(value, key, *, base, error, path=None, what="file", suffixes=None):
        p = (Path(base) / value).resolve()          # the old reader: resolve, then is_file()
        p.is_file()
        return p

    return [
        (scenes, "path_text", lambda value, key, *, error, path=None: value),
        (scenes, "input_file", resolve),
        (scenes, "read_head", lambda p, n, *, key, error, path=None: b"HIERARCHY"),
        (scenes.sniff, "bvh_problem", lambda head: None),
        (scenes.sniff, "character_problem", lambda head, suffix: None),
        (scenes, "_character_toml_problem", lambda p: None),
        (scenes, "_resolution", lambda s: tuple(int(x) for x in s.data.get("resolution", [640, 480]))),
        (scenes, "_start_s", lambda t, duration_s: t.number("start_s", 0.5, lo=0.0)),
        (T, "ident", lambda self, k, what: self.get(k, str, required=True)),
        (T, "integer", lambda self, k, default=None, *, lo, hi, what="": self.get(k, int, default)),
        (expand, "_gait_file", lambda lib, gait, where, path: str(lib.resolve(lib.get(gait)))),
        (expand, "_check_start", lambda st, i, duration_s, path: None),
    ]


def checks_on_off(loads: int, rounds: int) -> dict[str, float]:
    """Median over rounds of (fastest load with checks / fastest without) for ``load_set`` and
    ``load_set`` + ``expand_set``, the two states alternating load by load in this process."""
    import time

    from fva_blender.stimuli.expand import expand_set
    from fva_blender.stimuli.scenes import load_set

    swaps = _unchecked()
    checked = [(owner, name, getattr(owner, name)) for owner, name, _ in swaps]
    validation = ROOT / "scenes" / "validation.toml"
    cases = {"set": lambda: load_set(validation),
             "set+expand": lambda: expand_set(load_set(validation), "/tmp/fva-bench-out")}
    out = {}
    for name, f in cases.items():
        ratios = []
        for _ in range(rounds):
            on, off = [], []
            for _ in range(loads):
                for state, times in ((checked, on), (swaps, off)):
                    for owner, attr, fn in state:
                        setattr(owner, attr, fn)
                    t = time.perf_counter()
                    f()
                    times.append(time.perf_counter() - t)
            for owner, attr, fn in checked:
                setattr(owner, attr, fn)
            ratios.append(min(on) / min(off))     # the fastest loads: the least disturbed by other processes
        out[name] = statistics.median(ratios)
    return out


def scenario_parse_on_off(base_tree: Path, loads: int, rounds: int) -> dict[str, float]:
    """The scenario's checks live inside its parser, so the parser is what changes: this tree's
    ``parse_scenario`` against the base tree's (``sim/scenario.py`` imports only errors and io.checks,
    so the old one loads beside the new under another name), alternated in this process on the
    parsed TOML of scenes/ar_lab.toml; and the whole ``load_scenario`` for scale."""
    import importlib.util
    import time

    from fva_blender.errors import SceneError
    from fva_blender.io.checks import load_toml
    from fva_blender.sim.load import load_scenario
    from fva_blender.sim.scenario import parse_scenario

    spec = importlib.util.spec_from_file_location("scenario_before", base_tree / "fva_blender" / "sim" / "scenario.py")
    before = importlib.util.module_from_spec(spec)
    sys.modules["scenario_before"] = before          # dataclasses look their module up
    spec.loader.exec_module(before)
    path = ROOT / "scenes" / "ar_lab.toml"
    data = load_toml(path, error=SceneError)
    sides = {"parse": lambda: parse_scenario(data, path), "parse_before": lambda: before.parse_scenario(data, path),
             "load": lambda: load_scenario(path)}
    best: dict[str, list[float]] = {k: [] for k in sides}
    for _ in range(rounds):
        times: dict[str, list[float]] = {k: [] for k in sides}
        for _ in range(loads):
            for k, f in sides.items():
                t = time.perf_counter()
                f()
                times[k].append(time.perf_counter() - t)
        for k in sides:
            best[k].append(min(times[k]))
    parse, old, load = (statistics.median(best[k]) for k in ("parse", "parse_before", "load"))
    return {"parse_s": parse, "parse_before_s": old, "load_s": load, "ratio": load / (load - (parse - old))}


BEFORE_CHECKS = "df77a61"      # main before the merge of issue 19's branch (the merge-base is HEAD once merged)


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
    ap.add_argument("--base", default=BEFORE_CHECKS,
                    help=f"git revision without the checks (default: {BEFORE_CHECKS}, main just before issue 19's "
                         "readers were merged)")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--loads", type=int, default=40)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    base = args.base
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = export_tree(base, Path(tmp))
        runs: dict[str, list[dict[str, float]]] = {"checks": [], "base": []}
        for i in range(args.rounds):             # alternate which side goes first
            order = ("checks", "base") if i % 2 == 0 else ("base", "checks")
            for side in order:
                runs[side].append(run_side(ROOT if side == "checks" else old_tree, args.loads))
        parse = scenario_parse_on_off(old_tree, args.loads, args.rounds)
    print(f"{args.rounds} rounds x {args.loads} loads; this tree vs {base[:10]} (no checks), alternated; per "
          "process the median and the fastest load, then the median over rounds of the per-round ratios")
    ok, report = True, {}
    for name in runs["checks"][0]:
        row = {}
        for stat in ("median", "min"):
            new = statistics.median(r[name][stat] for r in runs["checks"])
            old = statistics.median(r[name][stat] for r in runs["base"])
            ratio = statistics.median(c[name][stat] / b[name][stat] for c, b in zip(runs["checks"], runs["base"]))
            row[stat] = {"checks_s": new, "base_s": old, "ratio": ratio}
        ok &= row["min"]["ratio"] <= TARGET
        report[name] = row
        print(f"{name:<11} with checks {row['median']['checks_s'] * 1e3:7.2f} ms (fastest "
              f"{row['min']['checks_s'] * 1e3:6.2f})   without {row['median']['base_s'] * 1e3:7.2f} ms (fastest "
              f"{row['min']['base_s'] * 1e3:6.2f})   ratio {row['median']['ratio']:5.3f} (fastest "
              f"{row['min']['ratio']:5.3f})")
    report["scenario_parse"] = parse
    print(f"scenario, in one process: parse_scenario {parse['parse_s'] * 1e3:.3f} ms with checks, "
          f"{parse['parse_before_s'] * 1e3:.3f} ms without; of the whole load ({parse['load_s'] * 1e3:.2f} ms) "
          f"that is a ratio {parse['ratio']:.3f}")
    ok &= parse["ratio"] <= TARGET
    toggled = checks_on_off(args.loads, args.rounds)
    report["on_off"] = toggled
    print("in one process, checks on vs off, alternated load by load (fastest loads): "
          + ", ".join(f"{k} ratio {v:.3f}" for k, v in toggled.items()))
    ok &= all(v <= TARGET for v in toggled.values())
    print(f"target: at most +{(TARGET - 1) * 100:.0f} % (on the fastest loads, the least disturbed by other "
          f"processes): {'met' if ok else 'NOT met'}")
    if args.json:
        print(json.dumps(report))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
