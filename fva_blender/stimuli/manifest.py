"""The stimulus-set manifest (``manifest.json`` + ``manifest.csv``), per ``/work/coord/MANIFEST.md``.

Written by ``fva stimuli render|skeletons``, read by the study tools. Paths inside are relative to
the manifest's folder. Both files are written atomically (temporary name in the folder, then a
rename), and hold nothing that changes between two runs of the same set (no dates, no timings),
so reruns give byte-identical manifests. The format is documented in ``docs/stimuli.md``.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from fva_blender.errors import FVAError
from fva_blender.io.atomic import write_text_atomic

FORMAT = "fva-stimuli-manifest/1"
CSV_HEADER = ("id,group,file,sha256,frames,fps,width,height,duration_s,seed,rating_id,side,f_pred_lo,"
              "f_pred_hi,gait,hand,head,xi,rig,description").split(",")
SIDES = ("left", "right", "center")


class ManifestError(FVAError):
    """A manifest that does not follow the format (the message names the file and the key)."""


def f_pred_bounds(f_pred) -> tuple[float | str, float | str]:
    """(lo, hi) of a number or a [lo, hi] range; ("", "") when absent (skeleton studies)."""
    if f_pred is None:
        return "", ""
    if isinstance(f_pred, (list, tuple)):
        return float(f_pred[0]), float(f_pred[1])
    return float(f_pred), float(f_pred)


def csv_rows(doc: dict) -> list[list]:
    """One row per (stimulus, agent), in ``CSV_HEADER`` order."""
    rows = []
    for st in doc["stimuli"]:
        for ag in st["agents"]:
            lo, hi = f_pred_bounds(ag.get("f_pred"))
            cues = ag.get("cues") or {}
            rows.append([st["id"], st["group"], st["file"], st["sha256"], st["frames"], st["fps"],
                         st["resolution"][0], st["resolution"][1], st["duration_s"], st["seed"],
                         ag["rating_id"], ag["side"], lo, hi, cues.get("gait", ""), cues.get("hand", ""),
                         cues.get("head", ""), cues.get("xi", ""), ag.get("rig", ""), ag.get("description", "")])
    return rows


def format_csv(doc: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_HEADER)
    w.writerows(csv_rows(doc))
    return buf.getvalue()


def write_manifest(folder: str | Path, doc: dict) -> tuple[Path, Path]:
    """Check ``doc`` and write ``folder/manifest.json`` and ``folder/manifest.csv`` atomically."""
    folder = Path(folder)
    check_manifest(doc, folder / "manifest.json")
    doc = dict(doc, stimuli=sorted(doc["stimuli"], key=lambda s: s["id"]))
    js = write_text_atomic(folder / "manifest.json", json.dumps(doc, indent=2, sort_keys=False) + "\n")
    cs = write_text_atomic(folder / "manifest.csv", format_csv(doc))
    return js, cs


def read_manifest(path: str | Path) -> dict:
    """Read and check a ``manifest.json`` (or the folder holding one); ManifestError naming the key."""
    p = Path(path)
    if p.is_dir():
        p = p / "manifest.json"
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ManifestError("no manifest here", path=p) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ManifestError(f"not valid JSON: {exc}", path=p) from None
    check_manifest(doc, p)
    return doc


def _need(d: dict, key: str, kind, where: str, path: Path):
    if key not in d:
        raise ManifestError(f"key '{where}{key}' is missing", path=path)
    v = d[key]
    if not isinstance(v, kind) or (isinstance(v, bool) and kind is not bool):
        raise ManifestError(f"key '{where}{key}': expected {getattr(kind, '__name__', kind)}, got {v!r}", path=path)
    return v


def _check_f_pred(v, where: str, path: Path) -> None:
    ok = v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v <= 1)
    ok = ok or (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)
                and 0 <= v[0] <= v[1] <= 1)
    if not ok:
        raise ManifestError(f"key '{where}f_pred': expected a number in [0, 1] or [lo, hi], got {v!r}", path=path)


def check_manifest(doc: dict, path: Path) -> None:
    """ManifestError unless ``doc`` follows the format (ids unique, rating ids unique per group)."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else doc
        raise ManifestError(f"key 'format': expected {FORMAT!r}, got {got!r}", path=path)
    _need(doc, "set", dict, "", path)
    _need(doc, "versions", dict, "", path)
    stimuli = _need(doc, "stimuli", list, "", path)
    ids, owner = set(), {}
    for i, st in enumerate(stimuli):
        w = f"stimuli[{i}]."
        if not isinstance(st, dict):
            raise ManifestError(f"key 'stimuli[{i}]': expected an object", path=path)
        sid = _need(st, "id", str, w, path)
        if sid in ids:
            raise ManifestError(f"key '{w}id': '{sid}' appears twice", path=path)
        ids.add(sid)
        group = _need(st, "group", str, w, path)
        for key in ("file", "sha256", "sidecar", "contact_sheet", "description"):
            _need(st, key, str, w, path)
        for key, kind in (("frames", int), ("seed", int)):
            _need(st, key, kind, w, path)
        for key in ("fps", "duration_s"):
            v = _need(st, key, (int, float), w, path)
            if not math.isfinite(v) or v <= 0:
                raise ManifestError(f"key '{w}{key}': expected a positive number, got {v!r}", path=path)
        res = _need(st, "resolution", list, w, path)
        if len(res) != 2 or not all(isinstance(x, int) and x > 0 for x in res):
            raise ManifestError(f"key '{w}resolution': expected [width, height], got {res!r}", path=path)
        agents = _need(st, "agents", list, w, path)
        if not agents:
            raise ManifestError(f"key '{w}agents': expected at least one agent", path=path)
        for j, ag in enumerate(agents):
            wa = f"{w}agents[{j}]."
            rid = _need(ag, "rating_id", str, wa, path)
            if owner.setdefault(rid, group) != group:
                raise ManifestError(f"key '{wa}rating_id': '{rid}' is also rated in group '{owner[rid]}'",
                                    path=path)
            if _need(ag, "side", str, wa, path) not in SIDES:
                raise ManifestError(f"key '{wa}side': expected one of {', '.join(SIDES)}, got {ag['side']!r}",
                                    path=path)
            _check_f_pred(ag.get("f_pred"), wa, path)
