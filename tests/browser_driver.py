"""Driving a study bundle in Debian's headless Chromium with selenium, as a participant would.

Used by tests/test_study_browser.py (the `browser` tier) and for screenshots. Real time, no
virtual time: under --virtual-time-budget a video's currentTime stays 0.
"""
from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--autoplay-policy=no-user-gesture-required",
         "--allow-file-access-from-files", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run", "--window-size=1000,900")


def browser_missing() -> str | None:
    """Why the browser tier cannot run here, or None."""
    for p in (CHROMIUM, CHROMEDRIVER):
        if not p.exists() and shutil.which(p.name) is None:
            return f"{p} not found (apt-get install chromium chromium-driver, as root)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[dev]')"
    return None


def make_driver(download_dir: Path, profile_dir: Path):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for flag in FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={profile_dir}")
    opts.add_experimental_option("prefs", {"download.default_directory": str(download_dir),
                                           "download.prompt_for_download": False,
                                           "download.directory_upgrade": True})
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
    driver.execute_cdp_cmd("Browser.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(download_dir)})
    return driver


@dataclass
class VideoCheck:
    stimulus_id: str
    video_width: int
    first_time: float
    later_time: float
    ready_state: int
    plays_inline: bool
    poster: str
    source: str          # currentSrc: file:... from disk, blob:... when preloaded


@dataclass
class Session:
    """What the simulated participant saw and did."""

    videos: list[VideoCheck] = field(default_factory=list)
    rated: list[tuple[str, str, int]] = field(default_factory=list)   # (stimulus id, rating_id, position)
    # per pair rating page: (side rated, mean grey of the poster's left half, of its right half)
    pair_poster: list[tuple[str, float, float]] = field(default_factory=list)
    screenshots: dict[str, Path] = field(default_factory=dict)


def _wait(driver, cond, timeout: float = 20.0, what: str = "condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = cond()
        if value:
            return value
        time.sleep(0.05)
    raise TimeoutError(f"timed out waiting for {what}; page: {driver.page_source[:800]}")


def _by_css(driver, css: str):
    from selenium.webdriver.common.by import By

    found = driver.find_elements(By.CSS_SELECTOR, css)
    return found[0] if found else None


def _shot(driver, session: Session, name: str, shots: Path | None) -> None:
    if shots is not None and name not in session.screenshots:
        path = shots / f"{name}.png"
        driver.save_screenshot(str(path))
        session.screenshots[name] = path


JS_VIDEO = """const v = document.getElementById('jspsych-video-button-response-stimulus');
return v ? [v.currentTime, v.videoWidth, v.readyState, v.playsInline, v.poster, v.currentSrc, v.ended] : null;"""


def _watch(driver, session: Session, stimulus_id: str) -> VideoCheck:
    """Check that the video decodes and plays: videoWidth > 0 and currentTime advancing in real time."""
    first = _wait(driver, lambda: (s := driver.execute_script(JS_VIDEO)) and s[0] > 0 and s, 20,
                  f"video {stimulus_id} to start playing")
    later, end = first, time.monotonic() + 3.0
    while time.monotonic() < end:                 # sample while it plays, until it ends
        time.sleep(0.1)
        now = driver.execute_script(JS_VIDEO)
        if not now:
            break
        later = now if now[0] > later[0] else later
        if now[6]:
            break
    check = VideoCheck(stimulus_id, int(first[1]), float(first[0]), float(later[0]), int(later[2]), bool(later[3]),
                       str(later[4]), str(later[5]))
    session.videos.append(check)
    return check


def _poster_halves(driver) -> tuple[float, float]:
    """Mean grey level of the left and right half of the rating page's poster, as displayed."""
    import cv2
    import numpy as np

    png = _by_css(driver, ".fva-poster-wrap").screenshot_as_png
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE).astype(float)
    half = img.shape[1] // 2
    return float(img[:, :half].mean()), float(img[:, half:].mean())


def _rate(driver, answers: dict) -> None:
    """Tick the answer (1..7) of every statement on a rating page: ``answers`` = {names, values}."""
    driver.execute_script("""const answers = arguments[0];
        document.querySelectorAll('.fva-item').forEach((row) => {
          const i = answers.names.indexOf(row.dataset.name);
          row.querySelector(`input[value="${answers.values[i]}"]`).click(); });""", answers)


JS_TRIAL = """if (document.getElementById('fva-download')) return [-1, {fva_role: 'final'}];
const js = window.fvaStudy && window.fvaStudy.jsPsych; const t = js && js.getCurrentTrial();
return t && t.data ? [js.getProgress().current_trial_global, t.data] : null;"""


def _next_trial(driver, last: int) -> tuple[int, dict]:
    """Wait for a trial other than the one numbered ``last`` (jsPsych's global trial counter)."""
    return _wait(driver, lambda: (r := driver.execute_script(JS_TRIAL)) and r[0] != last and
                 r[1].get("fva_role") not in ("preload", "save") and r, what="the next page")


def _demographics(driver, session: Session, shots: Path | None) -> None:
    from selenium.webdriver.support.ui import Select

    form = _wait(driver, lambda: _by_css(driver, "#jspsych-survey-html-form select"), what="demographics")
    form = _by_css(driver, "#jspsych-survey-html-form")
    Select(form.find_element("name", "gender")).select_by_value("female")
    form.find_element("name", "age").send_keys("34")
    _shot(driver, session, "demographics", shots)
    _by_css(driver, "#jspsych-survey-html-form-next").click()


def _video_page(driver, session: Session, data: dict, again: bool, shots: Path | None) -> None:
    _watch(driver, session, data["stimulus_id"])
    _shot(driver, session, "video", shots)
    buttons = _wait(driver, lambda: (bs := driver.find_elements(
        "css selector", "#jspsych-video-button-response-btngroup button")) and all(b.is_enabled() for b in bs)
        and bs, 30, f"video {data['stimulus_id']} to end")
    buttons[0 if again else 1].click()


def leave_warning(driver) -> bool:
    """True if leaving the page now would ask first: a ``beforeunload`` handler cancels the event.
    (The dialog itself cannot be seen here: chromedriver accepts beforeunload prompts by itself.)"""
    return driver.execute_script("const e = new Event('beforeunload', {cancelable: true}); "
                                 "window.dispatchEvent(e); return e.defaultPrevented;")


def reload_page(driver) -> None:
    """Reload as the participant would (the browser's reload), and wait for the page."""
    driver.refresh()
    _wait(driver, lambda: driver.execute_script("return document.readyState") == "complete", what="the reload")


def run_participant(driver, url: str | None, answers: dict[str, list[int]], item_names: list[str], *,
                    replay: frozenset[str] = frozenset(), shots: Path | None = None,
                    reload_after: int | None = None) -> Session:
    """Take part in the study at ``url`` (None: go on from the page the driver is on): consent,
    instructions, demographics, every video (watching those in ``replay`` twice), every rating
    page answered with ``answers[rating_id]`` (values 1..7 in ``item_names`` order) and its
    attention statement as asked; returns at the final page. ``reload_after`` : return on the
    rating page after that many were answered, leaving it unanswered (to test a reload)."""
    session = Session()
    if url is not None:
        driver.get(url)
    last, replayed = -2, set()
    while True:
        last, data = _next_trial(driver, last)
        role = data["fva_role"]
        if role == "final":
            _shot(driver, session, "final", shots)
            return session
        if role == "consent":
            consent = _wait(driver, lambda: _by_css(driver, "#jspsych-html-button-response-btngroup button"),
                            what="consent")
            _shot(driver, session, "consent", shots)
            consent.click()                          # a real click: the gesture that allows autoplay
        elif role == "resume":
            _shot(driver, session, "resume", shots)
            _wait(driver, lambda: _by_css(driver, "#jspsych-html-button-response-btngroup button"), what="resume").click()
        elif role == "instructions":
            _wait(driver, lambda: _by_css(driver, "#jspsych-instructions-next"), what="instructions").click()
        elif role == "demographics":
            _demographics(driver, session, shots)
        elif role == "video":
            again = data["stimulus_id"] in replay and data["stimulus_id"] not in replayed
            replayed.add(data["stimulus_id"])
            _video_page(driver, session, data, again, shots)
        elif role == "rating":
            _wait(driver, lambda: _by_css(driver, ".fva-item"), what="rating page")
            if reload_after is not None and len(session.rated) >= reload_after:
                return session                       # on this rating page, not answered
            names = driver.execute_script("return [...document.querySelectorAll('.fva-item')].map(r => r.dataset.name)")
            wanted = driver.execute_script("return window.FVA_STUDY.attention_answer")
            values = dict(zip(item_names, answers[data["rating_id"]]), attention=wanted)
            _rate(driver, {"names": names, "values": [values[n] for n in names]})
            session.rated.append((data["stimulus_id"], data["rating_id"], int(data["rating_position"])))
            if data["side"] != "center":
                session.pair_poster.append((data["side"], *_poster_halves(driver)))
            _shot(driver, session, "rating_attention" if "attention" in names else
                  ("rating_pair" if data["side"] != "center" else "rating"), shots)
            _by_css(driver, "#jspsych-survey-html-form-next").click()


def wait_download(folder: Path, timeout: float = 15.0) -> Path:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        done = [p for p in folder.glob("*.csv")]
        if done and not list(folder.glob("*.crdownload")):
            return done[0]
        time.sleep(0.1)
    raise TimeoutError(f"no CSV downloaded into {folder}: {list(folder.iterdir())}")
