"""The study bundle in a real browser (headless Debian chromium via selenium): the `browser` tier.

Real renders (`fva render gait --engine fast`, skeleton style) of five gaits become a stimulus set
with three single videos and one pair in both L/R orders. Two participants take part from file://
(consent, demographics, every video played and checked to decode and advance in real time, every
item answered); their downloaded CSVs go through `fva model fit` and `fva study validate`, whose f
must equal what the answers give. A third run over http checks preloading, the POST endpoint, the
completion code and the redirect.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO
from browser_driver import browser_missing, leave_warning, make_driver, reload_page, run_participant, wait_download
from study_helpers import agent, side_by_side, stimulus, write_manifest

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(browser_missing() is not None, reason=browser_missing() or "")]
if not (REPO / "web" / "node_modules" / "jspsych").is_dir():
    pytestmark.append(pytest.mark.skip(reason="web/node_modules not installed (cd web && npm ci)"))

FVA = [sys.executable, "-m", "fva_blender.cli"]
GAITS = {"neutral": 0.5, "brisk": 0.9, "tired": 0.2, "relaxed": [0.5, 1.0], "stiff": [0.0, 0.5]}
ITEMS = ["pleasant", "sensitive", "friendly", "helpful", "likable", "approachable", "sociable", "unnatural"]
# What each participant answers per rated agent (7 items, then "unnatural").
ANSWERS = {
    "p001": {"neutral": [4, 4, 4, 4, 4, 4, 4, 3], "brisk": [7, 6, 7, 6, 7, 6, 7, 2],
             "tired": [2, 1, 2, 2, 1, 2, 2, 5], "relaxed": [6, 6, 5, 6, 6, 5, 6, 3], "stiff": [3, 2, 3, 2, 3, 2, 3, 6]},
    "p002": {"neutral": [5, 4, 4, 5, 4, 4, 5, 4], "brisk": [6, 6, 6, 7, 6, 6, 6, 1],
             "tired": [1, 2, 1, 1, 2, 1, 1, 6], "relaxed": [7, 6, 6, 6, 7, 6, 6, 2], "stiff": [2, 2, 3, 3, 2, 2, 2, 7]},
}


def _fva(*args: str, cwd: Path | None = None) -> str:
    res = subprocess.run(FVA + list(args), capture_output=True, text=True, cwd=cwd)
    assert res.returncode == 0, res.stderr + res.stdout
    return res.stdout


@pytest.fixture(scope="session")
def rendered_set(tmp_path_factory) -> Path:
    """Five real skeleton renders (45 frames, 320x240), three singles and a pair in both orders."""
    d = tmp_path_factory.mktemp("stimuli")
    for gait in GAITS:
        _fva("render", "gait", str(REPO / "mocap" / f"{gait}.bvh"), "--style", "skeleton", "--engine", "fast",
             "--frames", "45", "--resolution", "320x240", "-o", str(d / f"{gait}.mp4"))
    side_by_side(d / "relaxed.mp4", d / "stiff.mp4", d / "pair_lr.mp4")
    side_by_side(d / "stiff.mp4", d / "relaxed.mp4", d / "pair_rl.mp4")
    stims = [stimulus(d, g, g, f"{g}.mp4", [agent(g, "center", GAITS[g], f"walks {g}")])
             for g in ("neutral", "brisk", "tired")]
    stims.append(stimulus(d, "pair_lr", "pair", "pair_lr.mp4",
                          [agent("relaxed", "left", GAITS["relaxed"]), agent("stiff", "right", GAITS["stiff"])]))
    stims.append(stimulus(d, "pair_rl", "pair", "pair_rl.mp4",
                          [agent("stiff", "left", GAITS["stiff"]), agent("relaxed", "right", GAITS["relaxed"])]))
    return write_manifest(d, stims, name="browser-test")


@pytest.fixture(scope="session")
def bundle(rendered_set, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bundle") / "study"
    _fva("study", "bundle", str(rendered_set), "-o", str(out), "--per-participant", "4", "--min-responses", "1",
         "--participants", "2", "--seed", "3")
    return out


def _driver(tmp_path: Path, name: str):
    dl, prof = tmp_path / f"{name}-downloads", tmp_path / f"{name}-profile"
    dl.mkdir()
    prof.mkdir()
    return make_driver(dl, prof), dl


def _video_data(driver) -> list[dict]:
    return driver.execute_script("return window.fvaStudy.jsPsych.data.get().filter({fva_role: 'video'}).values()")


def test_two_participants_from_file_then_fit(bundle, rendered_set, tmp_path):
    config = json.loads((bundle / "study" / "config.js").read_text().split("=", 1)[1].strip().rstrip(";"))
    slots = {s["pid"]: s for s in config["assignment"]["slots"]}
    csvs = []
    for pid in ("p001", "p002"):
        driver, dl = _driver(tmp_path, pid)
        try:
            shots = tmp_path / f"{pid}-shots"
            shots.mkdir()
            session = run_participant(driver, (bundle / "index.html").as_uri() + f"?pid={pid}", ANSWERS[pid], ITEMS,
                                      replay=frozenset({"neutral"}), shots=shots)
            videos = _video_data(driver)
            assert driver.execute_script("return window.fvaStudy.who.how") == "listed pid"
            csvs.append(wait_download(dl))
        finally:
            driver.quit()
        trials = slots[pid]["trials"]
        # every video of the slot was shown in the assigned order, and played for real
        shown = list(dict.fromkeys(v.stimulus_id for v in session.videos))
        assert shown == [t["stimulus"] for t in trials]
        for v in session.videos:
            width = 640 if v.stimulus_id.startswith("pair") else 320
            assert v.video_width == width and v.ready_state >= 2 and v.later_time > v.first_time + 0.2, v
            assert v.plays_inline and v.poster.endswith(f"posters/{v.stimulus_id}.png")       # iOS; poster frame
            assert v.source.startswith("file://") and v.source.endswith(f"videos/{v.stimulus_id}.mp4")
        for d in videos:
            assert d["ended"] and d["frames_decoded"] > 0 and d["max_time"] > 1.0, d
        assert [d["play"] for d in videos if d["stimulus_id"] == "neutral"] == [1, 2]       # watched again once
        # a pair is rated agent by agent, the assigned side first
        pair = next(t for t in trials if t["group"] == "pair")
        sides = {a["rating_id"]: a["side"] for a in config["stimuli"][pair["stimulus"]]["agents"]}
        order = [rid for sid, rid, _ in session.rated if sid == pair["stimulus"]]
        assert len(order) == 2 and sides[order[0]] == pair["first_side"]
        # ... and the agent not being rated is greyed out: its half of the poster is clearly lighter
        for side, left, right in session.pair_poster:
            assert (right - left if side == "left" else left - right) > 40, session.pair_poster
        for name in ("consent", "video", "rating", "rating_pair", "final"):
            assert name in session.screenshots
    # the two participants saw the pair in different L/R renderings (counterbalanced)
    assert {next(t["stimulus"] for t in slots[p]["trials"] if t["group"] == "pair") for p in ("p001", "p002")} == \
        {"pair_lr", "pair_rl"}
    merged = tmp_path / "ratings.csv"
    assert "2 participants, 80 rows" in _fva("study", "collect", *map(str, csvs), "-o", str(merged))
    gaits = tmp_path / "gaits"
    gaits.mkdir()
    for g in GAITS:
        shutil.copy(REPO / "mocap" / f"{g}.bvh", gaits / f"{g}.bvh")
    _fva("model", "fit", str(merged), "--gaits", str(gaits), "-o", str(tmp_path / "gaits.toml"))
    fitted = tomllib.loads((tmp_path / "gaits.toml").read_text())["gaits"]
    for g in GAITS:
        expected = (np.mean([np.mean(ANSWERS[p][g][:7]) for p in ANSWERS]) - 1) / 6
        entry = fitted[g]
        assert entry["f"] == pytest.approx(expected, abs=1e-9) and entry["n_raters"] == 2
    out = json.loads(_fva("study", "validate", str(merged), "--manifest", str(rendered_set), "--json"))
    got = {r["stimulus"]: r for r in out["stimuli"]}
    assert got["relaxed"]["as_predicted"] and got["stiff"]["as_predicted"]
    assert got["tired"]["f_obtained"] == pytest.approx((np.mean([np.mean(ANSWERS[p]["tired"][:7]) for p in ANSWERS]) - 1) / 6)
    assert out["unnatural_mean"] == pytest.approx(np.mean([ANSWERS[p][g][7] for p in ANSWERS for g in GAITS]))


def test_unknown_and_missing_pid_get_spare_slots(bundle, tmp_path):
    from fva_blender.study.assign import read_assignment, slot_for

    a = read_assignment(json.loads((bundle / "assignment.json").read_text()), "assignment.json")
    driver, _ = _driver(tmp_path, "spare")
    try:
        for pid in ("someone-new", "PROLIFIC-5f3a"):
            driver.get((bundle / "index.html").as_uri() + f"?PROLIFIC_PID={pid}")
            who = driver.execute_script("return window.fvaStudy.who")
            assert who["how"] == "unknown pid" and who["index"] >= a.named
            assert a.slots[who["index"]] == slot_for(a, pid)            # same hash in JS and Python
        driver.get((bundle / "index.html").as_uri() + "?cc=SECRET&redirect=http://127.0.0.1:9/done")
        who = driver.execute_script("return window.fvaStudy.who")
        assert who["pid"].startswith("anon-") and who["index"] >= a.named
        # declining consent ends the study: no completion code, no redirect, nothing saved
        driver.find_elements("css selector", "#jspsych-html-button-response-btngroup button")[1].click()
        time.sleep(4.5)                          # longer than the page's redirect delay (4 s)
        body = driver.find_element("tag name", "body").text
        assert "You did not consent" in body and "SECRET" not in body and driver.current_url.startswith("file:")
        assert not driver.find_elements("id", "fva-download")
    finally:
        driver.quit()


class _StudyServer:
    """The bundle on http://127.0.0.1:PORT/ plus a POST endpoint /collect that keeps what it receives."""

    def __init__(self):
        import http.server
        import threading

        self.received: list[bytes] = []
        self.folder: Path | None = None
        self.status = 200                      # what /collect answers (500: a failing server)
        server = self

        class Handler(http.server.SimpleHTTPRequestHandler):
            def __init__(self, *args, **kwargs):
                super().__init__(*args, directory=str(server.folder), **kwargs)

            def do_POST(self):
                body = self.rfile.read(int(self.headers["Content-Length"]))
                server.received.append(body)
                self.send_response(server.status if self.path == "/collect" else 404)
                self.end_headers()

            def log_message(self, *args):
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()


def test_hosted_preloads_posts_and_redirects(rendered_set, tmp_path):
    with _StudyServer() as server:
        server.folder = tmp_path / "hosted"
        _fva("study", "bundle", str(rendered_set), "-o", str(server.folder), "--per-participant", "1",
             "--min-responses", "1", "--seed", "1", "--endpoint", f"{server.url}/collect", "--download", "fallback",
             "--completion-code", "FVA-OK", "--redirect-url", f"{server.url}/README.txt?cc={{cc}}&who={{pid}}")
        (server.folder / "README.txt").write_text("done")
        driver, dl = _driver(tmp_path, "hosted")
        try:
            session = run_participant(driver, f"{server.url}/index.html?pid=p002", ANSWERS["p001"], ITEMS)
            assert driver.find_element("id", "fva-code").text == "FVA-OK"
            preload = driver.execute_script(
                "return window.fvaStudy.jsPsych.data.get().filter({fva_role: 'preload'}).values()[0]")
            assert preload["success"] and preload["failed_video"] == []
            _wait_for(lambda: "README.txt" in driver.current_url)
            assert driver.current_url.endswith("/README.txt?cc=FVA-OK&who=p002")
        finally:
            driver.quit()
    assert len(server.received) == 1 and not list(dl.iterdir())          # posted, so no fallback download
    doc = json.loads(server.received[0])
    assert doc["format"] == "fva-study-result/1" and doc["participant"] == "p002"
    rows = [r.split(",") for r in doc["ratings_csv"].strip().splitlines()[1:]]
    (rid,) = {r[2] for r in rows}
    assert [int(r[4]) for r in rows] == ANSWERS["p001"][rid] and len(session.videos) == 1
    v = session.videos[0]
    assert v.video_width > 0 and v.later_time > v.first_time + 0.1 and v.source.startswith("blob:")   # preloaded
    assert any(d.get("fva_role") == "demographics" for d in doc["jspsych_data"])


def _wait_for(cond, timeout: float = 15.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.1)
    raise TimeoutError("condition not met")


def _csv_answers(text: str) -> dict[tuple[str, str], int]:
    """{(rating_id, item): rating} of a ratings CSV; an answer given twice fails the test."""
    import csv
    import io

    out = {}
    for row in csv.DictReader(io.StringIO(text)):
        key = (row["stimulus"], row["item"])
        assert key not in out, f"answer doubled: {key}"
        out[key] = int(row["rating"])
    return out


def _expected(rated, answers) -> dict[tuple[str, str], int]:
    return {(rid, it): answers[rid][i] for _, rid, _ in rated for i, it in enumerate(ITEMS)}


def test_reload_mid_study_resumes_without_losing_or_doubling(bundle, tmp_path):
    driver, dl = _driver(tmp_path, "reload")
    try:
        url = (bundle / "index.html").as_uri() + "?pid=p001"
        driver.get(url)
        _wait_for(lambda: driver.find_elements("css selector", "#jspsych-html-button-response-btngroup button"))
        assert not leave_warning(driver)                         # nothing to lose yet
        first = run_participant(driver, url, ANSWERS["p001"], ITEMS, reload_after=2)
        kept = driver.execute_script("return JSON.parse(localStorage.getItem(window.fvaStudy.stateKey))")
        assert sorted(k for k in kept["done"] if k.startswith("rate:")) == sorted(
            k for k in kept["records"] if k.startswith("rate:"))
        assert leave_warning(driver)                             # leaving now asks first
        reload_page(driver)
        assert driver.execute_script("return window.fvaStudy.jsPsych.getCurrentTrial().data.fva_role") == "resume"
        rest = run_participant(driver, None, ANSWERS["p001"], ITEMS)
        csv_file = wait_download(dl)
        assert not leave_warning(driver)                         # finished: leaving asks nothing
        reload_page(driver)
        _wait_for(lambda: driver.find_elements("id", "fva-download"))          # the end again, no restart
        assert not driver.find_elements("css selector", ".fva-item, #jspsych-html-button-response-btngroup")
    finally:
        driver.quit()
    # the reloaded session started at the first page not answered: nothing shown twice, nothing skipped
    assert not set(first.rated) & set(rest.rated) and len(first.rated) == 2
    slot = json.loads((bundle / "assignment.json").read_text())["slots"][0]
    seen = [sid for sid, _, _ in first.rated + rest.rated]
    assert list(dict.fromkeys(seen)) == [t["stimulus"] for t in slot["trials"]]
    assert _csv_answers(csv_file.read_text()) == _expected(first.rated + rest.rated, ANSWERS["p001"])


def test_a_failed_post_never_redirects(rendered_set, tmp_path):
    with _StudyServer() as server:
        server.folder = tmp_path / "hosted"
        server.status = 500
        _fva("study", "bundle", str(rendered_set), "-o", str(server.folder), "--per-participant", "1",
             "--min-responses", "1", "--seed", "1", "--endpoint", f"{server.url}/collect", "--download", "fallback",
             "--completion-code", "FVA-OK", "--redirect-url", f"{server.url}/README.txt?cc={{cc}}")
        driver, dl = _driver(tmp_path, "post500")
        try:
            session = run_participant(driver, f"{server.url}/index.html?pid=p001", ANSWERS["p001"], ITEMS)
            assert len(server.received) == 1                    # tried, and the server said 500
            time.sleep(5.0)                                      # longer than the redirect delay (4 s)
            assert driver.current_url.startswith(f"{server.url}/index.html")
            assert driver.find_elements("id", "fva-unsent") and not driver.find_elements("id", "fva-code")
            assert wait_download(dl).is_file()                   # --download fallback: the file, at once
            server.status = 200                                  # the server is back: "Try again"
            driver.find_element("id", "fva-retry").click()
            _wait_for(lambda: "README.txt" in driver.current_url)
            assert driver.current_url.endswith("/README.txt?cc=FVA-OK")
        finally:
            driver.quit()
    assert len(server.received) == 2
    a, b = (json.loads(x) for x in server.received)
    assert a["ratings_csv"] == b["ratings_csv"] and len(session.videos) == 1


JS_BOXES = """const vis = (el) => { const r = el.getBoundingClientRect(); const s = getComputedStyle(el);
  return r.width > 1 && r.height > 1 && s.visibility !== 'hidden' && s.display !== 'none' ? r : null; };
const box = (el) => { const r = vis(el); return r && {x: r.left, y: r.top + scrollY, w: r.width, h: r.height,
  font: parseFloat(getComputedStyle(el).fontSize), text: el.textContent.trim().slice(0, 40)}; };
const q = (sel) => [...document.querySelectorAll(sel)].map(box).filter(Boolean);
const c = document.getElementById('fva-study');
return {labels: q('.fva-statement, .fva-opt-text, .fva-scale-head span, .fva-progress, .fva-prompt'),
        radios: q('.fva-opt input'), targets: q('.fva-opt'), button: box(document.getElementById('jspsych-survey-html-form-next')),
        width: document.documentElement.scrollWidth, inner: [innerWidth, innerHeight],
        overflow: c.scrollHeight - c.clientHeight};"""


def _overlaps(boxes: list[dict]) -> list[tuple[str, str]]:
    out = []
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            if a["x"] < b["x"] + b["w"] - 0.5 and b["x"] < a["x"] + a["w"] - 0.5 and \
               a["y"] < b["y"] + b["h"] - 0.5 and b["y"] < a["y"] + a["h"] - 0.5:
                out.append((a["text"], b["text"]))
    return out


def _rating_page_layout(driver, width: int, height: int, mobile: bool) -> dict:
    driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride",
                           {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": mobile})
    time.sleep(0.3)
    return driver.execute_script(JS_BOXES)


def test_rating_pages_fit_1280x720_and_work_at_390_px(bundle, tmp_path):
    """Element boxes from the browser: at 390 px no label overlaps another, targets are >= 24 px
    and nothing is wider than the screen; at 1280x720 a rating page needs no scrolling."""
    driver, _ = _driver(tmp_path, "layout")
    try:
        url = (bundle / "index.html").as_uri() + "?pid=p002"
        run_participant(driver, url, ANSWERS["p002"], ITEMS, reload_after=0)     # up to the first rating page
        pages = 0
        for _ in range(2):                                       # a single agent's page and the next one
            wide = _rating_page_layout(driver, 1280, 720, False)
            assert wide["button"]["y"] + wide["button"]["h"] <= 720 and wide["overflow"] <= 0, wide["button"]
            assert not _overlaps(wide["labels"]) and wide["width"] <= 1280
            phone = _rating_page_layout(driver, 390, 844, True)
            assert phone["width"] <= 390, phone["width"]                          # no sideways scrolling
            assert not _overlaps(phone["labels"]), _overlaps(phone["labels"])[:3]
            assert all(lb["font"] >= 14 for lb in phone["labels"]) and len(phone["labels"]) >= 8 * 8
            assert all(r["w"] >= 24 and r["h"] >= 24 for r in phone["radios"])
            assert all(t["h"] >= 24 and t["w"] >= 200 for t in phone["targets"])  # the whole labelled row is the target
            names = driver.execute_script("return [...document.querySelectorAll('.fva-item')].map(r => r.dataset.name)")
            values = dict(zip(ITEMS, ANSWERS["p002"]["neutral"]), attention=3)
            _rate_page(driver, [values[n] for n in names])
            pages += 1
            while driver.execute_script("return (window.fvaStudy.jsPsych.getCurrentTrial() || {data: {}}).data.fva_role") \
                    not in ("rating", "video"):
                time.sleep(0.1)
            if driver.execute_script("return window.fvaStudy.jsPsych.getCurrentTrial().data.fva_role") != "rating":
                break
        assert pages >= 1
    finally:
        driver.quit()


def _rate_page(driver, values: list[int]) -> None:
    driver.execute_script("""const v = arguments[0];
        document.querySelectorAll('.fva-item').forEach((row, i) => row.querySelector(`input[value="${v[i]}"]`).click());
        document.getElementById('jspsych-survey-html-form-next').click();""", values)
