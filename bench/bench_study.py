"""Benchmark: `fva study validate` and `fva study analyze` on 100,000 response rows (target <= 2 s each).

Both sides run interleaved in one process, on the same files, and the median of ``--repeats`` runs
is reported:

- validate: ours (``ratings_in.read_ratings_fast``: column-wise numpy checks of a plain file, then
  ``validation.validate``, bincount per stimulus) against the project's row-by-row path: the
  canonical reader ``friendliness.ratings.read_ratings``, ``friendliness.stats.analyse`` (f per
  stimulus, alpha, gender t-tests, unnaturalness: the same figures) and a per-response loop for
  the t-intervals. End-to-end from the file, and the statistics stage alone.
- analyze: ``read_responses`` + ``analysis.analyze`` (numpy parsing checks, coded columns,
  bincount, rankdata along an axis) against a pandas-free per-row baseline (``csv.DictReader``,
  dicts per measure/condition/block, Python ranking per block). End-to-end from the file.
- analyze, wide (issue 19): ``--rows`` rows over 1,000 conditions, every row its own measure (the
  layout of ../shared/fuzz_repro/study/make_responses_wide.py, where time grew as measures x
  conditions), file -> ``--json`` text, against the per-row dict baseline (means per measure and
  condition); ``--before REV`` also runs the analysis module of git revision REV (e.g. the commit
  before issue 19) on the same parsed responses, side by side.

The two sides' results are compared first (they must agree), so the speed-up is for the same answer.
``--cli`` also times the commands themselves (``fva study validate`` / ``analyze`` as fresh
processes, imports included) next to a process that only imports ``scipy.stats``, the fixed cost
``validate`` pays for the gender t-test (``analyze`` needs no scipy).

    .venv/bin/python bench/bench_study.py [--rows 100000] [--repeats 5] [--cli] [--before REV]
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import stats as sps

from fva_blender.friendliness.ratings import read_ratings
from fva_blender.friendliness.stats import analyse
from fva_blender.friendliness.synthetic import synthetic_ratings_csv
from fva_blender.study.analysis import analyze
from fva_blender.io.manifest import Agent, Stimulus, StimulusSet
from fva_blender.study.ratings_in import read_ratings_fast
from fva_blender.study.responses import read_responses
from fva_blender.study.validation import validate

TARGET_S = 2.0
MEASURES = ("friendliness", "awareness", "influence", "social_presence", "spatial_presence", "social_richness",
            "engagement")


def make_files(folder: Path, rows: int) -> tuple[Path, Path, StimulusSet]:
    """A ratings CSV (49 gaits, 8 rows per response) and an AR responses CSV, each ~``rows`` rows."""
    gaits = {f"gait_{i:02d}": i / 48 for i in range(49)}
    ratings = folder / "ratings.csv"
    ratings.write_text(synthetic_ratings_csv(gaits, n_participants=math.ceil(rows / 80), per_participant=10, seed=1))
    stims = tuple(Stimulus(id=g, group=g, file=f"{g}.mp4", agents=(Agent(g, "center", (f, f)),))
                  for g, f in gaits.items())
    rng = np.random.default_rng(0)
    n_p = math.ceil(rows / (2 * 2 * len(MEASURES)))
    lines = ["participant,model,condition,measure,value"]
    for p in range(n_p):
        for model in ("John", "Ryan"):
            for m in MEASURES:
                base = rng.uniform(2, 6)
                lines.append(f"p{p:05d},{model},Default,{m},{base:.4f}")
                lines.append(f"p{p:05d},{model},FVA,{m},{min(7.0, max(1.0, base + rng.normal(0.3, 0.5))):.4f}")
    responses = folder / "responses.csv"
    responses.write_text("\n".join(lines) + "\n")
    return ratings, responses, StimulusSet(path=folder / "manifest.json", folder=folder, name="bench", stimuli=stims)


# ---------------------------------------------------------------- naive per-row baselines
def naive_validation_stats(ratings) -> dict[str, tuple[float, float, float]]:
    """{stimulus: (f, ci_lo, ci_hi)} by a per-response loop and dicts."""
    acc: dict[str, list[float]] = {}
    for r in ratings.responses:
        score = sum(int(v) for v in r.items) / 7.0
        acc.setdefault(r.stimulus, []).append(score)
    out = {}
    for s, scores in acc.items():
        n = len(scores)
        mean = sum(scores) / n
        sd = math.sqrt(sum((x - mean) ** 2 for x in scores) / (n - 1))
        half = sps.t.ppf(0.975, n - 1) * sd / math.sqrt(n)
        out[s] = ((mean - 1) / 6, (mean - half - 1) / 6, (mean + half - 1) / 6)
    return out


def _rank_row(values: list[float]) -> list[float]:
    order = sorted(range(len(values)), key=lambda i: values[i])
    ranks = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        for t in range(i, j + 1):
            ranks[order[t]] = (i + j) / 2 + 1
        i = j + 1
    return ranks


def naive_analyze(path: Path) -> dict[str, tuple[float, float, float, float]]:
    """{measure: (mean A, mean B, chi2, p)} from csv.DictReader rows and dicts."""
    by_measure: dict[str, dict] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            v = float(row["value"])
            if not 1 <= v <= 7:
                raise ValueError(row)
            m = by_measure.setdefault(row["measure"], {"cond": {}, "blocks": {}})
            m["cond"].setdefault(row["condition"], []).append(v)
            m["blocks"].setdefault((row["participant"], row["model"]), {})[row["condition"]] = v
    out = {}
    for name, m in by_measure.items():
        conds = list(m["cond"])
        k = len(conds)
        blocks = [b for b in m["blocks"].values() if len(b) == k]
        rank_sums, ties = [0.0] * k, 0.0
        for b in blocks:
            ranks = _rank_row([b[c] for c in conds])
            for j in range(k):
                rank_sums[j] += ranks[j]
            ties += (k ** 3 - k) - 12 * sum((r - (k + 1) / 2) ** 2 for r in ranks)
        n = len(blocks)
        c = 1 - ties / (n * (k ** 3 - k))
        chi2 = (12 / (n * k * (k + 1)) * sum(r * r for r in rank_sums) - 3 * n * (k + 1)) / c if c > 0 else float("nan")
        means = [sum(v) / len(v) for v in m["cond"].values()]
        out[name] = (means[0], means[1], chi2, float(sps.chi2.sf(chi2, k - 1)))
    return out


def make_wide(folder: Path, rows: int, conditions: int = 1000) -> Path:
    """make_responses_wide.py's layout: row i is participant p<i>, measure m<i>, condition C<i % k>."""
    path = folder / "wide.csv"
    lines = ["participant,model,condition,measure,value"]
    lines += [f"p{i},M,C{i % conditions},m{i},{1 + i % 7}" for i in range(rows)]
    path.write_text("\n".join(lines) + "\n")
    return path


def naive_means(path: Path) -> dict[str, dict[str, float]]:
    """{measure: {condition: mean}} from csv.DictReader rows and dicts (the per-row baseline)."""
    acc: dict[str, dict[str, list[float]]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            v = float(row["value"])
            if not 1 <= v <= 7:
                raise ValueError(row)
            acc.setdefault(row["measure"], {}).setdefault(row["condition"], []).append(v)
    return {m: {c: sum(v) / len(v) for c, v in conds.items()} for m, conds in acc.items()}


def ours_analyze_json(path: Path) -> str:
    """What `fva study analyze --json` does after its imports: read, analyze, write the JSON text."""
    from fva_blender.study.report import analysis_json

    return analysis_json(str(path), (1.0, 7.0), "participant,model", analyze(read_responses(path)))


def load_before(rev: str):
    """The analysis module of git revision ``rev`` (imported from its text; same package around it)."""
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    text = subprocess.run(["git", "-C", str(root), "show", f"{rev}:fva_blender/study/analysis.py"], check=True,
                          capture_output=True, text=True).stdout
    folder = Path(tempfile.mkdtemp())
    (folder / "analysis_before.py").write_text(text)
    spec = importlib.util.spec_from_file_location("analysis_before", folder / "analysis_before.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["analysis_before"] = module          # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def bench_wide(folder: Path, rows: int, repeats: int, before: str | None) -> dict[str, float]:
    path = make_wide(folder, rows)
    ours = {m["measure"]: m["mean"] for m in json.loads(ours_analyze_json(path))["measures"]}
    assert ours == naive_means(path)                                  # the same answer first
    old = load_before(before) if before else None
    parsed = read_responses(path)
    if old is not None:
        assert [m.mean for m in old.analyze(parsed)[:2000]] == [m.mean for m in analyze(parsed)[:2000]]
    runs: dict[str, list[float]] = {"wide": [], "wide_naive": [], "wide_analyze": [], "wide_analyze_before": []}
    for _ in range(repeats):
        runs["wide"].append(_timed(ours_analyze_json, path))
        runs["wide_naive"].append(_timed(naive_means, path))
        runs["wide_analyze"].append(_timed(analyze, parsed))
        if old is not None:
            runs["wide_analyze_before"].append(_timed(old.analyze, parsed))
    return {k: statistics.median(v) for k, v in runs.items() if v}


# ---------------------------------------------------------------- the timed sides
def ours_validate(ratings_path: Path, stimuli: StimulusSet):
    return validate(read_ratings_fast(ratings_path), stimuli)


def naive_stats(ratings):
    return analyse(ratings), naive_validation_stats(ratings)


def naive_validate(ratings_path: Path):
    return naive_stats(read_ratings(ratings_path))


def ours_analyze(path: Path):
    return analyze(read_responses(path))


def _timed(fn, *args) -> float:
    t = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t


def check_agreement(ratings_path: Path, responses_path: Path, stimuli: StimulusSet) -> None:
    ours = {r.rating_id: r for r in ours_validate(ratings_path, stimuli).rows}
    for s, (f, lo, hi) in naive_validate(ratings_path)[1].items():
        assert abs(ours[s].f_obtained - f) < 1e-9 and abs(ours[s].ci95[0] - lo) < 1e-9, s
    mine = {m.measure: m for m in ours_analyze(responses_path)}
    for name, (a, b, chi2, p) in naive_analyze(responses_path).items():
        m = mine[name]
        assert abs(m.mean["Default"] - a) < 1e-9 and abs(m.mean["FVA"] - b) < 1e-9 and abs(m.chi2 - chi2) < 1e-6, name


def write_bench_manifest(stimuli: StimulusSet) -> Path:
    """A manifest.json for ``stimuli`` beside a tiny real MP4 that every stimulus points to."""
    import av

    video = stimuli.folder / "clip.mp4"
    with av.open(str(video), "w") as out:
        stream = out.add_stream("libx264", rate=30)
        stream.width, stream.height, stream.pix_fmt = 64, 48, "yuv420p"
        for i in range(4):
            frame = np.full((48, 64, 3), 40 * i, np.uint8)
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    doc = {"format": "fva-stimuli-manifest/1", "set": {"name": "bench"}, "stimuli": [
        {"id": s.id, "group": s.group, "file": video.name,
         "agents": [{"rating_id": a.rating_id, "side": a.side, "f_pred": a.f_pred[0]} for a in s.agents]}
        for s in stimuli.stimuli]}
    path = stimuli.folder / "manifest.json"
    path.write_text(json.dumps(doc))
    return path


def _wall(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def time_cli(ratings_path: Path, responses_path: Path, stimuli: StimulusSet, repeats: int) -> dict[str, float]:
    """Median wall time of the two commands and of a bare ``import scipy.stats``, interleaved."""
    manifest = write_bench_manifest(stimuli)
    fva = [sys.executable, "-m", "fva_blender.cli", "study"]
    runs = {"validate_cli": [], "analyze_cli": [], "import_scipy_stats": []}
    for _ in range(repeats):
        runs["validate_cli"].append(_wall(fva + ["validate", str(ratings_path), "--manifest", str(manifest)]))
        runs["analyze_cli"].append(_wall(fva + ["analyze", str(responses_path)]))
        runs["import_scipy_stats"].append(_wall([sys.executable, "-c", "import scipy.stats"]))
    return {k: statistics.median(v) for k, v in runs.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="Print the medians as JSON too.")
    ap.add_argument("--cli", action="store_true", help="Also time the commands as fresh processes.")
    ap.add_argument("--before", metavar="REV", help="Also time the analysis module of git revision REV on the "
                    "wide file (e.g. the commit before issue 19: minutes at 100,000 rows, so use --repeats 1).")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        ratings_path, responses_path, stimuli = make_files(Path(tmp), args.rows)
        n_rat = sum(1 for _ in open(ratings_path)) - 1
        n_res = sum(1 for _ in open(responses_path)) - 1
        check_agreement(ratings_path, responses_path, stimuli)
        ratings = read_ratings(ratings_path)
        times: dict[str, list[float]] = {k: [] for k in ("validate", "validate_naive", "stats", "stats_naive",
                                                         "analyze", "analyze_naive")}
        for _ in range(args.repeats):                # interleaved: both sides see the same machine load
            times["validate"].append(_timed(ours_validate, ratings_path, stimuli))
            times["validate_naive"].append(_timed(naive_validate, ratings_path))
            times["stats"].append(_timed(validate, ratings, stimuli))
            times["stats_naive"].append(_timed(naive_stats, ratings))
            times["analyze"].append(_timed(ours_analyze, responses_path))
            times["analyze_naive"].append(_timed(naive_analyze, responses_path))
        cli = time_cli(ratings_path, responses_path, stimuli, args.repeats) if args.cli else {}
        wide = bench_wide(Path(tmp), args.rows, args.repeats, args.before)
        if args.cli:
            runs = [_wall([sys.executable, "-m", "fva_blender.cli", "study", "analyze", str(Path(tmp) / "wide.csv"),
                           "--json"]) for _ in range(args.repeats)]
            wide["wide_cli"] = statistics.median(runs)
    med = {k: statistics.median(v) for k, v in times.items()}
    med.update(wide)
    print(f"validate: {n_rat} rating rows; analyze: {n_res} response rows; median of {args.repeats}, interleaved")
    for label, ours, base in (("validate (file -> table)", "validate", "validate_naive"),
                              ("  statistics stage only", "stats", "stats_naive"),
                              ("analyze (file -> table)", "analyze", "analyze_naive")):
        print(f"{label:<26} ours {med[ours]:7.3f} s   row-by-row {med[base]:7.3f} s   "
              f"speed-up x{med[base] / med[ours]:5.1f}")
    print(f"analyze, wide: {args.rows} rows, 1000 conditions, {args.rows} measures (file -> --json text)")
    print(f"  {'file -> JSON':<24} ours {med['wide']:7.3f} s   per-row dicts (means only) {med['wide_naive']:7.3f} s"
          f"   ratio x{med['wide_naive'] / med['wide']:5.2f}")
    line = f"  {'analysis stage only':<24} ours {med['wide_analyze']:7.3f} s"
    if "wide_analyze_before" in med:
        line += (f"   {args.before} {med['wide_analyze_before']:8.3f} s   speed-up "
                 f"x{med['wide_analyze_before'] / med['wide_analyze']:6.1f}")
    print(line)
    if "wide_cli" in med:
        print(f"  command (fresh process): fva study analyze wide.csv --json {med['wide_cli']:.3f} s")
    if cli:
        print(f"commands (fresh process, imports included): validate {cli['validate_cli']:.3f} s, "
              f"analyze {cli['analyze_cli']:.3f} s; a process importing only scipy.stats "
              f"{cli['import_scipy_stats']:.3f} s")
        med.update(cli)
    # The wide target is on the command (issue 19: "`study analyze` on 100,000 rows ... <= 2 s"). In
    # this process the same work runs beside the bench's own large heap, whose garbage collections
    # cost it 0.3-0.8 s more than a fresh `fva` process pays; without --cli that figure stands in.
    wide = med.get("wide_cli", med["wide"])
    ok = med["validate"] <= TARGET_S and med["analyze"] <= TARGET_S and wide <= TARGET_S
    print(f"target <= {TARGET_S:g} s each (validate, analyze, analyze wide {'command' if 'wide_cli' in med else 'in this process'}"
          f" {wide:.3f} s): {'met' if ok else 'NOT met'}")
    if args.json:
        print(json.dumps(med))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
