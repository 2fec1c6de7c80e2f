"""The bundle's files for other setups and for people: poster frames, PsychoPy conditions,
jsPsych ``timeline_variables``, and ``README.txt`` for whoever hosts the study."""
from __future__ import annotations

import csv
import io
from pathlib import Path

from fva_blender.errors import StudyError

POSTER_AT = 0.5        # poster frame: the middle of the clip, where a walk or gesture is under way


def write_poster(video: Path, out: Path, at: float = POSTER_AT) -> None:
    """Write the frame at fraction ``at`` of ``video`` as a PNG (OpenCV decode, seek by frame)."""
    import cv2

    cap = cv2.VideoCapture(str(video))
    try:
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cap.set(cv2.CAP_PROP_POS_FRAMES, max(0, int(n * at)))
        ok, bgr = cap.read()
        if not ok:                                  # seeking can fail on odd files: use the first frame
            cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, bgr = cap.read()
    finally:
        cap.release()
    if not ok:
        raise StudyError("video has no decodable frame for a poster", path=video)
    ok, png = cv2.imencode(".png", bgr)
    out.write_bytes(png.tobytes())


def timeline_variables(pages: dict) -> list[dict]:
    """One jsPsych timeline variable per video: ``stimulus`` is an array, as the video plugins want."""
    return [{"stimulus_id": p["id"], "stimulus": [p["video"]], "poster": p["poster"], "group": p["group"],
             "pair": p["pair"], "agents": p["agents"], "description": p["description"]} for p in pages.values()]


def psychopy_conditions(pages: dict) -> str:
    """A PsychoPy loop conditions file: one row per video, the rated agents in columns."""
    n_max = max(len(p["agents"]) for p in pages.values())
    head = ["stimulus_id", "video", "poster", "group", "n_agents"]
    for i in range(1, n_max + 1):
        head += [f"rating_id_{i}", f"side_{i}"]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(head + ["description"])
    for p in pages.values():
        row = [p["id"], p["video"], p["poster"], p["group"], len(p["agents"])]
        for i in range(n_max):
            a = p["agents"][i] if i < len(p["agents"]) else {"rating_id": "", "side": ""}
            row += [a["rating_id"], a["side"]]
        w.writerow(row + [p["description"]])
    return out.getvalue()


README = """FVA web study: {name}
{rule}
Written by `fva study bundle` (fva_blender {version}) from {manifest}.
{videos} videos; each participant sees {k} of them in a random order, and the {named} listed
participant slots give every video at least {m} responses. jsPsych {jspsych} and its plugins are in
lib/ (licences in lib/LICENSES.txt); nothing is loaded from the internet.

RUNNING IT
- In a lab: open index.html in Chrome, Firefox, Edge or Safari (double-click works; file:// is fine).
  Video preloading is skipped on file:// because browsers refuse it there; videos are small.
- Online: upload this whole folder to any static web space (a university web space, GitHub Pages,
  Netlify, JATOS as a plain study, Pavlovia, Cognition.run) and send participants the URL of
  index.html. For JATOS, rebuild with --jatos so the page loads jatos.js and submits its results there.
- The page shows "Video 3 of {k}" and keeps every answer in the browser (localStorage) the moment it
  is given: after a reload, a crash or a closed tab, the same link continues where the participant
  was, with nothing lost or counted twice. Leaving mid-study asks first.
- Attention checks: {attention}.

WHICH VIDEOS A PARTICIPANT SEES (assignment.json, from `fva study assign`, seed {seed})
- index.html?pid=p001 ... uses that participant's list. Listed pids: {pids}
- Prolific/MTurk ids work too (?PROLIFIC_PID=... or ?workerId=...). An id that is not listed gets a
  spare list chosen by a hash of the id (the same list again if the page is reloaded); no id at all
  gets a random spare list and a generated id "anon-...". A static page cannot count visitors, so
  only listed pids guarantee the exact balance; give each participant their own link if that matters.
- index.html?slot=N uses list N directly (0-based).

WHERE THE ANSWERS GO
- Download: {download}. The file is fva-ratings-<pid>-<time>.csv in the project's ratings format
  (participant,gender,stimulus,item,rating,...; stimulus = the rated agent's rating_id), read by
  `fva model fit` and `fva study validate` unchanged. Merge the files of all participants with
  `fva study collect FILES... -o ratings.csv` (or concatenate them, keeping one header).
- POST endpoint: {endpoint}. When the page is served over http(s) and an endpoint is set (rebuild with
  --endpoint URL, or edit "endpoint" in study/config.js), the page POSTs a JSON body
  {{"format": "fva-study-result/1", "participant", "slot", "ratings_csv", "jspsych_data"}} with
  Content-Type text/plain (no CORS preflight). The server must answer 2xx and, for another origin,
  send Access-Control-Allow-Origin. If the POST fails (no 2xx, no answer in 15 s), the page says so,
  offers "Try again" and the file, and shows no completion code and does not redirect until the
  answers are sent (so a Prolific submission never completes without data).
- Hosted without an endpoint, the answers stay in each participant's Downloads folder and the last
  page asks them to send the file to you.

AT THE END
- Completion code: {code}. ?cc=CODE overrides it (Prolific style).
- Redirect: {redirect}. ?redirect=https://... overrides it; "{{cc}}" and "{{pid}}" in the URL are
  replaced, e.g. https://app.prolific.com/submissions/complete?cc={{cc}}.

OTHER FILES
- psychopy_conditions.csv: one row per video (video, poster, rated agents) for a PsychoPy loop.
- timeline_variables.json: the same as jsPsych timeline variables (stimulus is an array of sources).
- posters/: one PNG per video (the middle frame). bundle.json: provenance (manifest sha256, versions).
- Texts (consent, items, buttons) are in study/config.js; rebuild with --consent/--texts to change them.
"""


def readme_text(stimuli, assignment, opts, versions: dict[str, str]) -> str:
    import fva_blender

    pids = [s.pid for s in assignment.slots[:assignment.named]]
    shown = ", ".join(pids[:6]) + (f", ... ({len(pids)} in all)" if len(pids) > 6 else "")
    name = f"{stimuli.name}"
    return README.format(
        name=name, rule="=" * (len(name) + 16), version=fva_blender.__version__, manifest=stimuli.path,
        videos=len(stimuli.stimuli), k=assignment.per_participant, named=assignment.named,
        m=assignment.min_responses, jspsych=versions.get("jspsych", "?"), seed=assignment.seed, pids=shown,
        download={"always": "always, when the participant finishes",
                  "fallback": "only when the POST did not succeed",
                  "never": "off (the participant can still press 'Save my answers')"}[opts.download],
        endpoint=opts.endpoint or "none set", code=opts.completion_code or "none set (shown only if ?cc= is given)",
        redirect=opts.redirect_url or "none set",
        attention=("none (--attention-checks 0)" if opts.attention_checks == 0 else
                   f"{opts.attention_checks} rating page(s) per participant hold an instructed statement "
                   "(\"please choose Somewhat disagree here\"); the CSV's attention column says passed or failed, "
                   "and `fva study collect --exclude-failed-attention` leaves those participants out"))
