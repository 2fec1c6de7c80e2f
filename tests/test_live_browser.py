"""``fva scenario live`` end to end: the real server (a child process), real headless Chromium, three.js
and iwer from npm. The agent introduces itself, an operator command sends it out through the door
and back with the task's captions as ``scenario simulate`` says; eye contact follows the viewer's
head (desktop preview and an emulated WebXR headset), measured on the bones three.js renders; the
session log replays offline to the same timeline.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from live_driver import LiveServer, browser_missing, make_driver, wait_for, web_missing

pytestmark = pytest.mark.browser

REPO = Path(__file__).resolve().parents[1]
AR_LAB = REPO / "scenes" / "ar_lab.toml"
SEAT_EYE = np.array([0.0, -1.3, 1.2])
MOVED = SEAT_EYE + [1.0, 0.0, -0.3]          # 1 m sideways and 0.3 m down


@pytest.fixture(scope="module", autouse=True)
def _needs_browser():
    why = browser_missing() or web_missing()
    if why:
        pytest.skip(why)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("live_cache")


def _session(tmp_path, cache, variant, query=""):
    log = tmp_path / f"{variant}.jsonl"
    server = LiveServer(AR_LAB, variant, log, cache)
    driver = make_driver(tmp_path / "profile", 900, 640)
    driver.get(server.url + query)
    wait_for(driver, "window.fvaLive && window.fvaLive.probe && window.fvaLive.probe()", 90, "the character")
    return server, driver, log


def _close(server, driver):
    try:
        driver.quit()
    finally:
        server.stop()


def head_error_deg(p: dict, viewer=None) -> float:
    """Angle between the rendered head's forward axis and the direction from its eyes to the viewer,
    from the world matrices three.js rendered (column-major 4x4), in room coordinates."""
    room = np.array(p["room"]).reshape(4, 4).T
    inv = np.linalg.inv(room)
    head = inv @ np.array(p["head"]).reshape(4, 4).T
    x, y, z, w = p["headRestRoom"]
    rest = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    forward = head[:3, :3] @ rest.T @ np.array([0.0, -1.0, 0.0])      # the rig faces -Y at rest
    eyes = np.mean([(inv @ np.r_[e, 1.0])[:3] for e in p["eyes"]], axis=0)
    to_viewer = np.asarray(viewer if viewer is not None else p["viewer"]) - eyes
    c = forward @ to_viewer / np.linalg.norm(forward) / np.linalg.norm(to_viewer)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def one_second_later(driver) -> dict:
    """Wait until the page shows a frame 1 s of simulation after now (30 steps; a loaded machine
    may run the clock late, a fixed sleep would then measure less), and probe it."""
    k0 = driver.execute_script("return window.fvaLive.metrics.displayedK")
    wait_for(driver, f"window.fvaLive.metrics.displayedK >= {k0 + 30}", 20, "1 s of simulation")
    return driver.execute_script("return window.fvaLive.probe()")


def _log(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_fva_session_intro_task_eye_contact_and_replay(tmp_path, cache):
    server, driver, log = _session(tmp_path, cache, "fva")
    try:
        intro = wait_for(driver, "window.fvaLive.caption", 20, "the introduction")
        assert intro.startswith("Hello! I am your lab assistant")
        driver.save_screenshot(str(tmp_path / "intro.png"))
        wait_for(driver, "window.fvaLive.hello.state === 'await_command'", 20, "waiting for a command")
        # eye contact follows the head: moved 1 m sideways and 0.3 m down, measured 1 s later
        seated = head_error_deg(driver.execute_script("return window.fvaLive.probe()"))
        driver.execute_script("window.fvaLive.setHead(arguments[0])", MOVED.tolist())
        p = one_second_later(driver)
        assert np.allclose(p["viewer"], MOVED, atol=1e-6)
        moved = head_error_deg(p)
        driver.save_screenshot(str(tmp_path / "moved.png"))
        assert seated < 2.0 and moved < 2.0, (seated, moved)
        # the operator's command: acceptance, out through the door, 5 s facing away, back, completion
        driver.execute_script("window.fvaLive.next()")
        accept = wait_for(driver, "window.fvaLive.caption && window.fvaLive.caption.startsWith('Okay') "
                                  "&& window.fvaLive.caption", 5, "the acceptance")
        assert accept == "Okay! I am checking if anyone is in the adjacent room right now."
        wait_for(driver, "window.fvaLive.hello.state === 'perform'", 40, "the agent in the adjacent room")
        driver.save_screenshot(str(tmp_path / "away.png"))
        done = wait_for(driver, "window.fvaLive.hello.state === 'complete' && window.fvaLive.caption", 40,
                        "the completion")
        assert done == "There are a few people in the adjacent room."
        lat = driver.execute_script("return window.fvaLive.metrics.commandLatencyMs")
        assert len(lat) == 1
        wait_for(driver, "window.fvaLive.hello.finished", 20, "the end of the one-task session")
        time.sleep(0.5)
    finally:
        _close(server, driver)
    _replay_matches(log)


def _replay_matches(log: Path) -> None:
    """The live log replayed offline (``simulate --commands``) gives the same states, times, positions."""
    from fva_blender.sim.commands import read_commands
    from fva_blender.sim.pipeline import run_scenario

    lines = _log(log)
    steps = [x for x in lines if x["type"] == "step"]
    assert [x["type"] for x in lines[:1]] == ["session"]
    assert [c["task"] for c in lines if c["type"] == "command"] == ["A1"]
    tl = run_scenario(AR_LAB, "fva", n_tasks=1, commands=read_commands(log))
    names = tl.scenario.bfsm.names
    col = tl.columns[0]
    n = min(len(steps), tl.n_steps)
    assert n > 0.9 * tl.n_steps
    ks = np.array([s["k"] for s in steps[:n]])
    assert np.array_equal(ks, np.arange(n))
    assert [s["state"] for s in steps[:n]] == [names[i] for i in col["state"][:n]]
    xy = np.array([s["xy"] for s in steps[:n]])
    assert np.abs(xy - col["xy"][:n]).max() < 0.01
    visited = tl.summary["states_visited"]
    live_states = [x["state"] for x in lines if x["type"] == "state"]
    assert live_states == visited[:len(live_states)] and "walk_out" in live_states and "walk_back" in live_states
    rooms = tl.summary["tasks"][0]["rooms"]
    assert "adjacent_room" in rooms and tl.summary["tasks"][0]["returned"]
    said = [x["text"] for x in lines if x["type"] == "caption" and x["text"]]
    offline = [c for i, c in enumerate(col["caption"]) if c and (i == 0 or col["caption"][i - 1] != c)]
    assert said == offline[:len(said)] and len(said) >= 3
    errs = [s["gaze_error_deg"] for s in steps if s["eye_contact"] and s["gaze_error_deg"] is not None]
    assert errs and float(np.median(errs)) < 2.0


def test_default_variant_makes_no_eye_contact(tmp_path, cache):
    server, driver, log = _session(tmp_path, cache, "default")
    try:
        wait_for(driver, "window.fvaLive.caption", 20, "the introduction")
        driver.execute_script("window.fvaLive.setHead(arguments[0])", MOVED.tolist())
        err = head_error_deg(one_second_later(driver))
        assert err > 15.0, err                  # the head stays straight ahead, ~37 degrees off
    finally:
        _close(server, driver)
    steps = [x for x in _log(log) if x["type"] == "step"]
    assert steps and not any(s["eye_contact"] for s in steps)


def test_operator_page_shows_the_state_and_captions(tmp_path, cache):
    """``?role=operator`` loads no character; its state, captions, clock and the "finished" badge
    used to wait for a pose that never came (the events piled up unshown)."""
    server = LiveServer(AR_LAB, "fva", tmp_path / "operator.jsonl", cache)
    driver = make_driver(tmp_path / "profile", 900, 640)
    text = "return document.getElementById(arguments[0]).textContent"
    try:
        driver.get(server.url + "?role=operator")
        intro = wait_for(driver, "window.fvaLive && window.fvaLive.caption", 30, "the introduction")
        assert intro.startswith("Hello! I am your lab assistant")
        wait_for(driver, "document.getElementById('said-other').textContent.includes('agent: Hello! I am')", 5,
                 "the introduction in the panel")
        wait_for(driver, "document.getElementById('state').textContent === 'await_command'", 20,
                 "waiting for a command")
        assert float(driver.execute_script(text, "clock").split()[0]) > 1.0       # the clock runs
        driver.execute_script("window.fvaLive.next()")
        accept = wait_for(driver, "window.fvaLive.caption && window.fvaLive.caption.startsWith('Okay') "
                                  "&& window.fvaLive.caption", 5, "the acceptance")
        assert accept == "Okay! I am checking if anyone is in the adjacent room right now."
        wait_for(driver, "document.querySelector('#tasks li[data-task=A1]').textContent.includes('agent: Okay!')",
                 5, "the acceptance under its task")
        assert driver.execute_script(text, "state") != "await_command"
        assert driver.execute_script("return window.fvaLive.probe()") is None      # no character here
    finally:
        _close(server, driver)


def test_webxr_emulated_headset_eye_contact(tmp_path, cache):
    server, driver, log = _session(tmp_path, cache, "fva", "?xr=emulate")
    try:
        wait_for(driver, "!document.getElementById('enter-ar').hidden", 20, "the Enter AR button")
        driver.find_element("id", "enter-ar").click()            # a real click: the user gesture WebXR wants
        wait_for(driver, "window.fvaLive.xr && window.fvaLive.calibrated", 20, "the immersive-ar session")
        mode = driver.execute_script("return window.fvaLive.xrMode")
        assert mode["mode"] == "immersive-ar" and mode["blend"] in ("alpha-blend", "additive"), mode
        start = np.array(wait_for(driver, "window.fvaLive.viewer()", 10, "a viewer pose"))
        assert np.allclose(start[:2], SEAT_EYE[:2], atol=1e-6)           # calibrated: the chair under the headset
        assert head_error_deg(one_second_later(driver)) < 2.0
        driver.execute_script("const d = window.fvaLive.xrDevice.position; d.set(d.x + 1.0, d.y - 0.3, d.z)")
        p = one_second_later(driver)
        assert np.allclose(p["viewer"], start + [1.0, 0.0, -0.3], atol=1e-4) and p["xr"]
        assert head_error_deg(p) < 2.0
        driver.save_screenshot(str(tmp_path / "xr.png"))
    finally:
        _close(server, driver)
    heads = [s["head"] for s in _log(log) if s["type"] == "step"]
    assert np.allclose(heads[-1], start + [1.0, 0.0, -0.3], atol=1e-3)   # the server aimed at the moved headset


def test_webxr_caption_card_follows_entering_and_leaving_ar(tmp_path, cache):
    """The 3-D caption card (what a headset shows instead of the DOM caption) is shown in AR only; its
    visibility used to be set only when the caption changed, so entering or leaving AR mid-caption
    left it stale. The session is paused on the acceptance so the caption stays put meanwhile."""
    server, driver, _ = _session(tmp_path, cache, "fva", "?xr=emulate")
    card = "return window.fvaLive.probe()"
    try:
        wait_for(driver, "!document.getElementById('enter-ar').hidden", 20, "the Enter AR button")
        wait_for(driver, "window.fvaLive.hello.state === 'await_command'", 30, "waiting for a command")
        driver.execute_script("window.fvaLive.next()")
        wait_for(driver, "window.fvaLive.caption && window.fvaLive.caption.startsWith('Okay')", 5, "the acceptance")
        driver.execute_script("document.getElementById('pause').click()")
        wait_for(driver, "window.fvaLive.hello.paused", 5, "the pause")
        p = driver.execute_script(card)
        assert p["caption"].startswith("Okay") and not p["caption3d"] and not p["xr"]
        driver.find_element("id", "enter-ar").click()
        wait_for(driver, "window.fvaLive.xr", 20, "the immersive-ar session")
        p = driver.execute_script(card)
        assert p["caption"].startswith("Okay") and p["caption3d"], p        # entered mid-caption: shown
        driver.execute_script("window.fvaLive.xr.end()")
        wait_for(driver, "!window.fvaLive.xr", 10, "the end of the AR session")
        p = driver.execute_script(card)
        assert p["caption"].startswith("Okay") and not p["caption3d"], p    # left mid-caption: hidden
    finally:
        _close(server, driver)


# Before the page's scripts: keep its WebSockets (to drop one, as a network would) and hold the
# character's download until the test releases it (a reconnect's hello then comes mid-load).
HOLD_CHARACTER = """
window.__sockets = [];
const NativeSocket = window.WebSocket;
window.WebSocket = class extends NativeSocket {
  constructor(...args) { super(...args); window.__sockets.push(this); }
};
let release;
const held = new Promise((resolve) => { release = resolve; });
window.__releaseCharacter = release;
window.__characterAsked = 0;
const nativeFetch = window.fetch;
window.fetch = async (input, init) => {
  if (String(input.url || input).includes('character.glb')) { window.__characterAsked++; await held; }
  return nativeFetch(input, init);
};
"""


def test_a_reconnect_builds_one_room_and_one_character(tmp_path, cache):
    """A second hello (the socket dropped and reconnected) while the character loads used to load a
    second model; and every hello left the previous room's geometry undisposed."""
    server = LiveServer(AR_LAB, "fva", tmp_path / "reconnect.jsonl", cache)
    driver = make_driver(tmp_path / "profile", 900, 640)
    try:
        driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": HOLD_CHARACTER})
        driver.get(server.url)
        wait_for(driver, "window.fvaLive && window.fvaLive.hello && window.__characterAsked === 1", 30,
                 "the hello, the character asked for")
        driver.execute_script("window.__sockets[0].close()")
        wait_for(driver, "window.__sockets.length === 2 && window.fvaLive.connected", 10, "the second hello")
        driver.execute_script("window.__releaseCharacter()")
        p = wait_for(driver, "window.fvaLive.probe()", 90, "the character")
        assert p["models"] == 1 and driver.execute_script("return window.__characterAsked") == 1
        one_second_later(driver)
        before = driver.execute_script("return window.fvaLive.probe().geometries")
        driver.execute_script("window.__sockets[1].close()")
        wait_for(driver, "window.__sockets.length === 3 && window.fvaLive.connected", 10, "the third hello")
        p = one_second_later(driver)                   # drawn since: the new room is uploaded
        assert p["models"] == 1 and p["geometries"] == before, (before, p["geometries"])
    finally:
        _close(server, driver)
