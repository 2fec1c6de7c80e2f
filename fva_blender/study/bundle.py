"""``fva study bundle``: a self-contained jsPsych 8 study folder from a stimulus set.

The folder holds the pinned jsPsych runtime (copied from ``web/node_modules``, installed by
``npm ci`` against ``web/package-lock.json``) with its licences, the study script
(``web/src/fva-study.js``), ``study/config.js`` (stimuli, assignment, texts), the videos and a poster
frame per video, plus tools for other setups (a PsychoPy conditions CSV, a jsPsych
``timeline_variables`` JSON) and ``README.txt`` for whoever hosts it. Nothing loads from the
network: plain ``<script>`` tags (no ES modules), so ``index.html`` works from ``file://`` and from
any static host.

The bundle is built in a temporary folder beside ``DIR`` and moved into place when complete; a
failed build leaves ``DIR`` as it was.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import fva_blender
from fva_blender.errors import StudyError
from fva_blender.io.digest import copy_sha256, sha256_file
from fva_blender.io.machine import usable_cores
from fva_blender.study.assign import Assignment
from fva_blender.study.exports import (psychopy_conditions, readme_text, timeline_variables, write_poster)
from fva_blender.io.manifest import StimulusSet
from fva_blender.study.webconfig import BundleOptions, study_config

DEFAULT_WEB = Path(fva_blender.__file__).resolve().parents[1] / "web"
MARKER = "bundle.json"
# (npm package, its built browser file, the global it defines); jspsych first, then the plugins.
RUNTIME = (
    ("jspsych", "dist/index.browser.min.js", "initJsPsych"),
    ("@jspsych/plugin-html-button-response", "dist/index.browser.min.js", "jsPsychHtmlButtonResponse"),
    ("@jspsych/plugin-instructions", "dist/index.browser.min.js", "jsPsychInstructions"),
    ("@jspsych/plugin-survey-html-form", "dist/index.browser.min.js", "jsPsychSurveyHtmlForm"),
    ("@jspsych/plugin-preload", "dist/index.browser.min.js", "jsPsychPreload"),
    ("@jspsych/plugin-video-button-response", "dist/index.browser.min.js", "jsPsychVideoButtonResponse"),
    ("@jspsych/plugin-call-function", "dist/index.browser.min.js", "jsPsychCallFunction"),
)
# Packages compiled into jspsych's browser file, whose licences travel with it.
EMBEDDED = ("auto-bind", "random-words", "seedrandom")
# Copyright lines of MIT packages whose npm package ships no licence file: jsPsych's own (its
# repository's license.txt covers the core and the plugins), seedrandom's (its README).
JSPSYCH_COPYRIGHT = "Copyright (c) 2014-2018 Joshua R. de Leeuw"
COPYRIGHT = {"jspsych": JSPSYCH_COPYRIGHT, "@jspsych/": JSPSYCH_COPYRIGHT, "seedrandom": "Copyright 2019 David Bau"}
# jspsych.css embeds the Open Sans fonts (@fontsource/open-sans) under the SIL Open Font Licence.
FONT_LICENCE = "licenses/OFL-1.1-open-sans.txt"
MIT_TEXT = """Permission is hereby granted, free of charge, to any person obtaining a copy of this software and
associated documentation files (the "Software"), to deal in the Software without restriction, including
without limitation the rights to use, copy, modify, merge, publish, distribute, sublicense, and/or sell
copies of the Software, and to permit persons to whom the Software is furnished to do so, subject to the
following conditions:

The above copyright notice and this permission notice shall be included in all copies or substantial
portions of the Software.

THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND, EXPRESS OR IMPLIED, INCLUDING BUT NOT
LIMITED TO THE WARRANTIES OF MERCHANTABILITY, FITNESS FOR A PARTICULAR PURPOSE AND NONINFRINGEMENT. IN NO
EVENT SHALL THE AUTHORS OR COPYRIGHT HOLDERS BE LIABLE FOR ANY CLAIM, DAMAGES OR OTHER LIABILITY, WHETHER
IN AN ACTION OF CONTRACT, TORT OR OTHERWISE, ARISING FROM, OUT OF OR IN CONNECTION WITH THE SOFTWARE OR THE
USE OR OTHER DEALINGS IN THE SOFTWARE.
"""


@dataclass(frozen=True)
class BundleResult:
    folder: Path
    index: Path
    n_videos: int
    n_slots: int
    runtime: dict[str, str]          # npm package -> version copied


def find_runtime(web_dir: str | Path | None = None) -> Path:
    """``web/node_modules`` with every package the bundle copies; ``StudyError`` saying what to install."""
    web = Path(web_dir) if web_dir else DEFAULT_WEB
    modules = web / "node_modules"
    missing = [pkg for pkg, dist, _ in RUNTIME if not (modules / pkg / dist).is_file()]
    if missing:
        raise StudyError(f"jsPsych is not installed in {modules} (missing {', '.join(missing)}): run "
                         f"`cd {web} && npm ci` (needs Node.js and npm, e.g. `apt-get install npm`) "
                         f"or ./install.sh, which does it")
    return modules


def _package(modules: Path, pkg: str) -> dict:
    return json.loads((modules / pkg / "package.json").read_text(encoding="utf-8"))


def _licence_text(modules: Path, pkg: str) -> str:
    meta = _package(modules, pkg)
    head = f"==== {pkg} {meta.get('version', '?')} ({meta.get('license', 'license not stated')})"
    for f in sorted((modules / pkg).iterdir()):
        if f.is_file() and f.name.lower().startswith(("license", "licence", "copying")):
            return f"{head}\n{f.read_text(encoding='utf-8', errors='replace').strip()}\n"
    repo = meta.get("repository")
    repo = repo.get("url") if isinstance(repo, dict) else repo
    copyright_line = next((line for key, line in COPYRIGHT.items() if pkg == key or (key.endswith("/") and
                           pkg.startswith(key))), None)
    if meta.get("license") != "MIT" or copyright_line is None:
        raise StudyError(f"no licence notice known for the npm package {pkg} ({meta.get('license')!r}): add it to "
                         f"COPYRIGHT in {__name__} before shipping it in a bundle")
    return (f"{head}\n(source {repo}; the npm package ships no licence file)\n\nThe MIT License (MIT)\n\n"
            f"{copyright_line}\n\n{MIT_TEXT}")


def copy_runtime(modules: Path, lib: Path) -> tuple[list[str], dict[str, str]]:
    """Copy the built browser files and jspsych.css into ``lib`` with every licence notice they
    need (``LICENSES.txt``); returns the script paths and package versions."""
    lib.mkdir(parents=True)
    scripts, versions, licences = [], {}, []
    for pkg, dist, _ in RUNTIME:
        name = "jspsych.js" if pkg == "jspsych" else pkg.split("/")[-1] + ".js"
        shutil.copyfile(modules / pkg / dist, lib / name)
        scripts.append(f"lib/{name}")
        versions[pkg] = _package(modules, pkg)["version"]
        licences.append(_licence_text(modules, pkg))
    css = modules / "jspsych" / "css" / "jspsych.css"
    shutil.copyfile(css, lib / "jspsych.css")
    for pkg in EMBEDDED:
        if (modules / pkg / "package.json").is_file():
            licences.append(_licence_text(modules, pkg) + "(compiled into lib/jspsych.js)\n")
    if "@fontsource/open-sans" in css.read_text(encoding="utf-8", errors="replace"):
        font = (modules.parent / FONT_LICENCE).read_text(encoding="utf-8")
        licences.append(f"==== Open Sans fonts (OFL-1.1), embedded in lib/jspsych.css\n{font}")
    (lib / "LICENSES.txt").write_text("Third-party code and fonts in this folder, with their licences.\n\n"
                                      + "\n".join(licences), encoding="utf-8")
    return scripts, versions


def _index_html(title: str, scripts: list[str], jatos: bool) -> str:
    import html

    tags = "\n".join(f'<script src="{s}"></script>' for s in
                     (["jatos.js"] if jatos else []) + scripts + ["study/config.js", "study/fva-study.js"])
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<title>{html.escape(title)}</title>\n"
            f'<link rel="stylesheet" href="lib/jspsych.css">\n<link rel="stylesheet" href="study/fva-study.css">\n'
            f"{tags}\n</head>\n<body>\n<div id=\"fva-study\"></div>\n"
            f"<noscript>This study needs JavaScript.</noscript>\n</body>\n</html>\n")


def _copy_one(stimuli: StimulusSet, s, root: Path) -> dict:
    """One video into videos/ (its sha256 checked as it is copied) and its poster PNG into posters/."""
    src = stimuli.video(s)
    video = f"videos/{s.id}{src.suffix.lower()}"
    if not s.sha256:
        shutil.copyfile(src, root / video)
    elif copy_sha256(src, root / video) != s.sha256:       # the half-built bundle is removed
        raise StudyError(f"video {src.name} does not match the sha256 in the manifest (was it re-rendered "
                         f"after the manifest was written?)", path=stimuli.path)
    poster = f"posters/{s.id}.png"
    write_poster(src, root / poster)
    return {"id": s.id, "group": s.group, "video": video, "poster": poster, "pair": s.is_pair,
            "description": s.description, "agents": [{"rating_id": a.rating_id, "side": a.side} for a in s.agents]}


def _copy_media(stimuli: StimulusSet, root: Path) -> dict:
    """Videos into videos/, a poster PNG per video into posters/; what the page needs per stimulus.

    A thread per usable core: a poster decodes from the keyframe to the middle of the clip
    (~50 ms a 4 s video), and OpenCV and hashlib release the GIL while they work.
    """
    from concurrent.futures import ThreadPoolExecutor

    (root / "videos").mkdir()
    (root / "posters").mkdir()
    with ThreadPoolExecutor(max_workers=min(8, usable_cores())) as pool:
        pages = list(pool.map(lambda s: _copy_one(stimuli, s, root), stimuli.stimuli))
    return {p["id"]: p for p in pages}


def _check_assignment(stimuli: StimulusSet, assignment: Assignment) -> None:
    ids = {s.id for s in stimuli.stimuli}
    for slot in assignment.slots:
        for t in slot.trials:
            if t.stimulus not in ids:
                raise StudyError(f"the assignment's slot {slot.pid!r} shows {t.stimulus!r}, which is not in the "
                                 f"manifest {stimuli.path}: run `fva study assign` on this manifest again")


def _place(tmp: Path, out: Path) -> None:
    """Move the finished ``tmp`` folder to ``out``, replacing an earlier bundle there."""
    if out.exists():
        if not out.is_dir() or (any(out.iterdir()) and not (out / MARKER).is_file()):
            raise StudyError("output exists and is not a study bundle (no bundle.json); choose another -o",
                             path=out)
        old = out.with_name(f".{out.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(out)


def storage_key(manifest_sha: str, assignment: Assignment) -> str:
    """The prefix of the page's ``localStorage`` keys (16 hex digits): the same for a rebuild of one
    study (a reload resumes), another for another manifest or assignment (another ``--seed``,
    ``--per-participant``, ``--min-responses`` or pid list), whose answers must not mix."""
    text = json.dumps(assignment.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(f"{manifest_sha}:{assignment.seed}:{len(assignment.slots)}:{text}".encode()).hexdigest()[:16]


def build_bundle(stimuli: StimulusSet, out_dir: str | Path, assignment: Assignment, opts: BundleOptions,
                 web_dir: str | Path | None = None) -> BundleResult:
    """Write the study folder ``out_dir`` (see the module docstring)."""
    modules = find_runtime(web_dir)
    web = modules.parent
    _check_assignment(stimuli, assignment)
    out = Path(out_dir).expanduser().resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        scripts, versions = copy_runtime(modules, tmp / "lib")
        pages = _copy_media(stimuli, tmp)
        (tmp / "study").mkdir()
        for name in ("fva-study.js", "fva-study.css"):
            shutil.copyfile(web / "src" / name, tmp / "study" / name)
        minutes = max(2, round(assignment.per_participant * 1.5 + 3))
        manifest_sha = sha256_file(stimuli.path)
        config = study_config(pages, assignment.to_dict(), opts, minutes, kind=stimuli.kind,
                              has_pairs=stimuli.has_pairs, storage_key=storage_key(manifest_sha, assignment))
        (tmp / "study" / "config.js").write_text(
            "// Written by `fva study bundle`; edit texts or the endpoint here, or rebuild.\n"
            f"window.FVA_STUDY = {json.dumps(config, indent=1)};\n", encoding="utf-8")
        (tmp / "index.html").write_text(_index_html(config["title"], scripts, opts.jatos), encoding="utf-8")
        (tmp / "assignment.json").write_text(json.dumps(assignment.to_dict(), indent=1), encoding="utf-8")
        (tmp / "timeline_variables.json").write_text(json.dumps(timeline_variables(pages), indent=1),
                                                     encoding="utf-8")
        (tmp / "psychopy_conditions.csv").write_text(psychopy_conditions(pages), encoding="utf-8")
        (tmp / "README.txt").write_text(readme_text(stimuli, assignment, opts, versions), encoding="utf-8")
        meta = {"format": "fva-study-bundle/1", "fva_blender": fva_blender.__version__,
                "manifest": str(stimuli.path), "manifest_sha256": manifest_sha, "set": stimuli.name,
                "runtime": versions, "videos": len(pages), "slots": len(assignment.slots),
                "named_slots": assignment.named, "seed": assignment.seed}
        (tmp / MARKER).write_text(json.dumps(meta, indent=1), encoding="utf-8")
        tmp.chmod(0o755)
        _place(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return BundleResult(folder=out, index=out / "index.html", n_videos=len(pages), n_slots=len(assignment.slots),
                        runtime=versions)
