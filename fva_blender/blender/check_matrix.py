"""``fva mocap check``: every motion on every character, one contact-sheet grid and one table.

``run_check(motions, rigs, out_dir, options, jobs)`` checks the inputs first (every motion read,
every character file present: bad input costs no Blender time and leaves no file), then runs
the pairs in Blender (``blender/check.py``): in this process for ``jobs=1``, else in ``jobs``
fresh interpreters, each with whole characters (a character is built once per process). It writes
into ``out_dir``, each file under a temporary name renamed when complete:

- ``check.png``: the grid, a row per motion and a column per character, a few frames of each
  pair with a green (passed) or red (failed: what) strip;
- ``check.csv``: one row per pair, the numbers behind every verdict; ``check.json``: the same
  with the options and each check's full dict.

This module itself does not import bpy (a parent of worker processes needs none).
"""
from __future__ import annotations

import csv
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fva_blender.errors import BVHError, FVAError, RenderError, printable
from fva_blender.io import grid
from fva_blender.io.atomic import check_writable_dir, write_text_atomic
from fva_blender.io.bvh import read_bvh
from fva_blender.io.video import write_png
from fva_blender.retarget.maps import BUILTIN, IMPORT_EXTENSIONS

MAX_SHEET_FRAMES = 6
CSV_COLUMNS = ("motion", "character", "ok", "failed", "reason", "frames", "left_stays_left", "upright_deg",
               "facing_travel_deg", "travel_m", "rest_height_m", "rendered_height_m", "floor_within_share",
               "lowest_min_m", "lowest_max_m", "top_below_off_median_m", "top_below_off_max_m",
               "top_below_uncleaned_max_m", "head_pitch_deg", "head_roll_deg", "hips_lowered_max_m",
               "pins_given_way_frames", "seconds")


@dataclass(frozen=True)
class CheckReport:
    """results : one dict per pair, motion-major; rows, cols : the motion and character labels;
    csv, json, sheet : the files written; ok : every pair passed."""

    results: list[dict]
    rows: list[str]
    cols: list[str]
    csv: Path
    json: Path
    sheet: Path

    @property
    def ok(self) -> bool:
        return all(r["ok"] for r in self.results)


def _labels(names: list[str]) -> list[str]:
    """``names``, with a counter added where two are the same (two files with one name)."""
    seen: dict[str, int] = {}
    out = []
    for n in names:
        seen[n] = seen.get(n, 0) + 1
        out.append(n if names.count(n) == 1 else f"{n} ({seen[n]})")
    return out


def check_inputs(motions, rigs, out_dir, options) -> tuple[list[Path], list[str], Path]:
    """The motions (read once, so a file that is not BVH stops here), the rigs and the output
    folder, checked before any Blender work; ``FVAError`` naming the first bad one."""
    if not motions:
        raise FVAError("no motion files given")
    if not rigs:
        raise FVAError("no characters given (--rig)")
    w, h = options.resolution
    if w % 2 or h % 2 or not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise RenderError(f"--resolution {w}x{h}: expected even sides of 16 to 4096 pixels")
    if not 1 <= options.sheet_frames <= MAX_SHEET_FRAMES:
        raise FVAError(f"--sheet-frames must be 1..{MAX_SHEET_FRAMES}, got {options.sheet_frames}")
    if options.frames < 2:
        raise FVAError(f"--frames must be at least 2, got {options.frames}")
    paths = [Path(m).expanduser().resolve() for m in motions]
    for p in paths:
        if p.suffix.lower() != ".bvh":
            raise BVHError(f"unsupported motion file type '{p.suffix}'; expected a .bvh file", path=p)
        if not p.is_file():
            raise BVHError("no such file", path=p)
        read_bvh(p)
    out = []
    for r in rigs:
        r = str(r)
        p = Path(r).expanduser()
        if r in BUILTIN or p.suffix.lower() == ".toml":
            if p.suffix and not p.is_file():
                raise FVAError("character file not found", path=p)
            out.append(str(p.resolve()) if p.suffix else r)
            continue
        if p.suffix.lower() not in IMPORT_EXTENSIONS:
            raise FVAError(f"unknown character {r!r}; expected default, default-b, a character .toml or a "
                           f"{', '.join(IMPORT_EXTENSIONS)} file")
        if not p.is_file():
            raise FVAError("character file not found", path=p)
        out.append(str(p.resolve()))
    out_dir = Path(out_dir).expanduser()
    if out_dir.exists() and not out_dir.is_dir():
        raise FVAError("the output exists and is not a folder", path=out_dir)
    check_writable_dir(out_dir / "check.csv")
    return paths, out, out_dir.resolve()


def _units(pairs: list[dict], jobs: int) -> list[list[dict]]:
    """The pairs in ``jobs`` shares of whole characters (a character's motions split only when
    there are fewer characters than shares), the largest shares first."""
    units: list[list[dict]] = []
    for p in pairs:
        if not units or units[-1][0]["rig"] != p["rig"]:
            units.append([])
        units[-1].append(p)
    while len(units) < jobs and max(len(u) for u in units) > 1:
        big = max(units, key=len)
        units.remove(big)
        units += [big[:len(big) // 2], big[len(big) // 2:]]
    shares: list[list[dict]] = [[] for _ in range(min(jobs, len(units)))]
    for u in sorted(units, key=len, reverse=True):
        min(shares, key=len).extend(u)
    return shares


def _run_children(shares: list[list[dict]], options, tile_dir: Path, on_result) -> list[dict]:
    """Each share in its own ``python -m fva_blender.blender.check``; results as they arrive."""
    results: list[dict] = []
    lock = threading.Lock()

    def run(share: list[dict]) -> None:
        err: list[str] = []
        got: set[str] = set()
        status = "no result"
        try:
            status = f"exit status {_run_child(share, err, got)}"
        except (OSError, ValueError) as exc:     # no interpreter, or it died as its input was written
            err.append(f"{type(exc).__name__}: {exc}")
        tail = next((e.strip() for e in reversed(err) if e.strip()), status)
        for p in share:
            if p["key"] not in got:
                r = {"key": p["key"], "ok": False, "failed": ["retargeted"], "frames": 0, "tiles": [],
                     "checks": {"retargeted": {"ok": False, "reason": f"the worker stopped: {tail}"}}}
                with lock:
                    results.append(r)
                    on_result(r)

    def _run_child(share: list[dict], err: list[str], got: set[str]) -> int:
        """One worker for ``share``: its stderr lines into ``err``, the keys it answered into
        ``got`` (each result passed on as it arrives); returns its exit status."""
        payload = json.dumps({"pairs": share, "options": options.as_dict(), "tiles": str(tile_dir)})
        proc = subprocess.Popen([sys.executable, "-m", "fva_blender.blender.check", "-"], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=dict(os.environ, FVA_NO_PROGRESS="1"))
        keys = {p["key"] for p in share}
        drain = threading.Thread(target=lambda: err.extend(proc.stderr), daemon=True)
        drain.start()
        try:
            proc.stdin.write(payload)
            proc.stdin.close()
        except BrokenPipeError:
            err.append("the worker closed its input")
        for line in proc.stdout:
            try:            # Blender may print on stdout too: only the worker's own lines count
                r = json.loads(line) if line.startswith('{"') else None
            except json.JSONDecodeError:
                r = None
            if isinstance(r, dict) and r.get("key") in keys:
                got.add(r["key"])
                with lock:
                    results.append(r)
                    on_result(r)
        proc.wait()
        drain.join()
        return proc.returncode

    threads = [threading.Thread(target=run, args=(s,)) for s in shares]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return results


def _progress(total: int):
    from tqdm import tqdm

    return tqdm(total=total, unit="pair", desc="mocap check", dynamic_ncols=True, file=sys.stderr,
                disable=os.environ.get("FVA_NO_PROGRESS") == "1")


def run_check(motions, rigs, out_dir, options, jobs: int = 1) -> CheckReport:
    """Check every motion on every character (see the module doc); the report of what was written."""
    motion_paths, rig_ids, out_dir = check_inputs(motions, rigs, out_dir, options)
    if jobs < 1:
        raise FVAError(f"--jobs must be at least 1, got {jobs}")
    rows = _labels([p.stem for p in motion_paths])
    cols = _labels([r if r in BUILTIN else Path(r).name for r in rig_ids])
    pairs = [{"key": f"m{i:03d}_c{j:03d}", "motion": str(m), "rig": rig}
             for j, rig in enumerate(rig_ids) for i, m in enumerate(motion_paths)]
    tile_dir = Path(tempfile.mkdtemp(prefix=".fva-check-", dir=out_dir))
    bar = _progress(len(pairs))
    try:
        if jobs == 1:
            from fva_blender.blender.check import check_pairs

            results = check_pairs(pairs, options, tile_dir, on_result=lambda r: bar.update(1))
        else:
            results = _run_children(_units(pairs, jobs), options, tile_dir, lambda r: bar.update(1))
        bar.close()
        by_key = {r["key"]: r for r in results}
        ordered = []
        for i, m in enumerate(motion_paths):
            for j, rig in enumerate(rig_ids):
                r = dict(by_key[f"m{i:03d}_c{j:03d}"], motion=rows[i], character=cols[j], motion_path=str(m), rig=rig,
                         row=i, col=j)
                ordered.append(r)
        sheet = write_png(_sheet(ordered, rows, cols, options), out_dir / "check.png")
    finally:
        bar.close()
        shutil.rmtree(tile_dir, ignore_errors=True)
    for r in ordered:
        r.pop("tiles", None)
        r.pop("key", None)
    csv_path = write_text_atomic(out_dir / "check.csv", _csv(ordered))
    doc = {"options": options.as_dict(), "motions": [str(p) for p in motion_paths], "characters": rig_ids,
           "ok": all(r["ok"] for r in ordered), "pairs": ordered}
    json_path = write_text_atomic(out_dir / "check.json", json.dumps(doc, indent=2, default=str) + "\n")
    return CheckReport(ordered, rows, cols, csv_path, json_path, sheet)


def note(r: dict) -> str:
    """The sheet strip's text for one pair."""
    if r["ok"]:
        return "OK"
    why = r["checks"].get("retargeted", {})
    if not why.get("ok", False):
        return f"not retargeted: {why.get('reason', '')}"
    return "FAIL: " + ", ".join(r["failed"])


def _sheet(results: list[dict], rows: list[str], cols: list[str], options) -> np.ndarray:
    import cv2

    cells = {}
    w, h = options.resolution
    for r in results:
        frames = []
        for path in r.get("tiles", []):
            img = cv2.imread(path)
            if img is None or img.shape[:2] != (h, w):
                continue
            frame_no = int(Path(path).stem.rsplit("_", 1)[1])
            cv2.putText(img, str(frame_no), (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 255), 1, cv2.LINE_AA)
            frames.append(img)
        cells[(r["row"], r["col"])] = grid.Cell(tuple(frames), r["ok"], note(r))
    return grid.grid_image(cells, rows, cols, (w, h), options.sheet_frames)


def flat_row(r: dict) -> dict:
    """The CSV row of one pair (numbers rounded as measured; empty where a check did not run)."""
    c = r["checks"]

    def get(check: str, key: str):
        return (c.get(check) or {}).get(key, "")

    feet = r.get("feet", {})
    return {"motion": r["motion"], "character": r["character"], "ok": r["ok"], "failed": " ".join(r["failed"]),
            "reason": get("retargeted", "reason"), "frames": r.get("frames", 0),
            "left_stays_left": get("left_stays_left", "ok"), "upright_deg": get("facing", "upright_deg"),
            "facing_travel_deg": get("facing", "facing_travel_deg"), "travel_m": get("facing", "travel_m"),
            "rest_height_m": get("height", "rest_m"), "rendered_height_m": get("height", "rendered_median_m"),
            "floor_within_share": get("floor", "within_share"), "lowest_min_m": get("floor", "lowest_min_m"),
            "lowest_max_m": get("floor", "lowest_max_m"), "top_below_off_median_m": get("posture", "below_median_m"),
            "top_below_off_max_m": get("posture", "below_max_m"),
            "top_below_uncleaned_max_m": get("posture", "below_uncleaned_max_m"),
            "head_pitch_deg": get("head_level", "pitch_deg"), "head_roll_deg": get("head_level", "roll_deg"),
            "hips_lowered_max_m": feet.get("hips_lowered_max_m", ""),
            "pins_given_way_frames": feet.get("pins_given_way_frames", ""), "seconds": r.get("seconds", "")}


def _csv(results: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in results:
        writer.writerow({k: ("" if v is None else v) for k, v in flat_row(r).items()})
    return buf.getvalue()


def _cm(x) -> str:
    return "-" if x in ("", None) else f"{float(x) * 100:+.1f}"


def table(report: CheckReport) -> str:
    """The printed table: one line per pair, the verdict and the key numbers."""
    head = ("motion", "character", "result", "left", "upright/facing deg", "height m (rest)",
            "floor in/min cm", "posture med/max cm", "head p/r deg")
    lines = []
    for r in report.results:
        f = flat_row(r)
        if not r["checks"].get("retargeted", {}).get("ok", False):
            lines.append((f["motion"], f["character"], printable(note(r), 110)))
            continue
        facing = f["facing_travel_deg"]
        lines.append((f["motion"], f["character"], "OK" if r["ok"] else "FAIL: " + ", ".join(r["failed"]),
                      "ok" if f["left_stays_left"] else "CROSSED",
                      f"{f['upright_deg']:.0f} / " + ("-" if facing in ("", None) else f"{facing:.0f}"),
                      f"{f['rendered_height_m']:.2f} ({f['rest_height_m']:.2f})",
                      f"{f['floor_within_share'] * 100:.0f}% / {_cm(f['lowest_min_m'])}",
                      f"{_cm(f['top_below_off_median_m'])} / {_cm(f['top_below_off_max_m'])}",
                      f"{f['head_pitch_deg']:+.1f} / {f['head_roll_deg']:+.1f}"))
    full = [x for x in [head, *lines] if len(x) == len(head)]
    widths = [max(len(str(x[k])) for x in full) for k in range(len(head))]
    # a pair that was not retargeted has one long note where the numbers would be
    return "\n".join("  ".join(str(v).ljust(widths[k]) for k, v in enumerate(x)).rstrip() for x in [head, *lines])
