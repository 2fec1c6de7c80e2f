"""Live runtime speed: the server's per-agent cost, the page's frame rate, and the two latencies.

1. **Server cost per agent** (in-process, no page): ``LiveSession.tick`` (one simulation step,
   the synthesis of one frame with gaze and eyes towards a moving head, the log line) against the
   bare ``Simulator.step`` of the same scenario in the same run, CPU time per step (median of
   ``--steps`` steps, repeated ``--repeats`` times, interleaved). Target: <= 10 % of one core at
   30 Hz, i.e. <= 3.33 ms per step.
2. **The page** (``fva scenario live`` in a child process, the real page in headless Chromium,
   WebGL by SwiftShader) at 640x480: frames per second (``requestAnimationFrame`` count over 1 s,
   sampled for ``--seconds``). Target >= 30 fps.
3. **Operator command -> first motion on screen**: click "Next task" in the page -> the first
   frame drawn from the step the command arrived at (it carries the acceptance caption); one per
   fresh session (``--sessions``). Target <= 100 ms.
4. **Head moved -> gaze update sent**: the server's time from a head pose arriving to the first
   frame aimed with it being sent; and, from the page, a head pose sent -> that frame received.
   Target <= 50 ms.

    PYTHONPATH=. .venv/bin/python bench/bench_live.py             # all four
    PYTHONPATH=. .venv/bin/python bench/bench_live.py --no-page   # 1 only

The machine is shared (2 cores, about six engineers): every figure is printed with the load
average before and after.

Measured 2026-12-19 on the shared 2-core machine, five full runs (load average 6-10 for the
first four, 4-5 for the fifth; the code improved between them: the room one unlit mesh from run 2,
commands stepped at once from run 3, per-page outboxes from run 4, two gaze passes in run 5):
server per step 3.25 / 2.96 / 4.88 / 4.24 / 2.42 ms CPU = 9.8 / 8.9 / 14.6 / 12.7 / 7.3 % of a
core at 30 Hz (bare simulation step 0.45 / 0.41 / 0.62 / 0.56 / 0.36 ms; ratio 7.2-7.8, 6.7 with
two gaze passes: the machine's own speed moved 1.7x). Page 640x480 (SwiftShader) during the walk:
23.0 / 22.5 / 27.0 / 25.0 / 32.5 fps median; seated preview 21.5 / 23.5 / 28.5 / 28.0 / 30.0,
without the room 36 / 28.5 / 30 / 31 / 35.5, emulated AR (iwer) 18 / 21 / 12 / 22 / 26. Command
-> on screen, median of 5 sessions: 92 / 142 / 93 / 97 / 90 ms. Head pose received -> frame sent:
24.8 / 23.0 / 21.0 / 21.7 / 17.9 ms median; page sent -> frame received 31.6 / 29.7 / 29.9 / 30.0
/ 23.9 ms.
"""
from __future__ import annotations

import argparse
import os
import statistics as st
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
AR_LAB = REPO / "scenes" / "ar_lab.toml"


def load() -> str:
    return "load average %.2f %.2f %.2f" % os.getloadavg()


def server_cost(steps: int, repeats: int) -> dict:
    from fva_blender.live.session import LiveSession
    from fva_blender.sim.pipeline import prepare, rig_skeleton
    from fva_blender.sim.simulate import Simulator

    sk, rm = rig_skeleton("default")
    tick_ms, bare_ms = [], []
    for _ in range(repeats):
        s = LiveSession(AR_LAB, "fva", skeleton=sk, rig_map=rm, n_tasks=1)
        prep = prepare(AR_LAB, "fva", skeleton=sk, rig_map=rm, n_tasks=1)
        bare = Simulator(prep.scenario, prep.cues, commands="live")
        per_tick, per_bare = [], []
        for k in range(steps):
            if k == 150:                         # the walk out starts 4 s after the command
                s.command()
                bare.command()
            s.set_head([0.6 * np.sin(k / 40.0), -1.3, 1.2 - 0.2 * np.cos(k / 50.0)])
            c0 = time.process_time()
            s.tick()
            c1 = time.process_time()
            bare.step()
            c2 = time.process_time()
            per_tick.append(c1 - c0)
            per_bare.append(c2 - c1)
        s.close()
        tick_ms.append(1000 * st.median(per_tick))
        bare_ms.append(1000 * st.median(per_bare))
    tick = st.median(tick_ms)
    return {"tick_cpu_ms": round(tick, 3), "bare_sim_cpu_ms": round(st.median(bare_ms), 3),
            "ratio": round(tick / st.median(bare_ms), 1), "core_share_at_30hz": round(tick / (1000 / 30), 3),
            "repeats_ms": [round(x, 3) for x in tick_ms]}


def _fps(driver, seconds: float) -> list[int]:
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(1.0)
        out.append(driver.execute_script("return window.fvaLive.metrics.fps"))
    return out


def page_modes(seconds: float) -> dict:
    """Frame rate of the seated preview with the room drawn, without it, and in an emulated
    immersive-ar session (iwer; the room is not drawn there: the real one is)."""
    from live_driver import LiveServer, make_driver, wait_for

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, query in (("preview", ""), ("preview, room off", "?room=0"), ("emulated AR", "?xr=emulate")):
            server = LiveServer(AR_LAB, "fva", tmp / "m.jsonl", tmp / "cache")
            driver = make_driver(tmp / "profile", 640, 480)
            try:
                driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride",
                                       {"width": 640, "height": 480, "deviceScaleFactor": 1, "mobile": False})
                driver.get(server.url + query)
                wait_for(driver, "window.fvaLive && window.fvaLive.probe && window.fvaLive.probe()", 90, "character")
                if "xr" in query:
                    wait_for(driver, "!document.getElementById('enter-ar').hidden", 20, "Enter AR")
                    driver.find_element("id", "enter-ar").click()
                    wait_for(driver, "window.fvaLive.xr && window.fvaLive.calibrated", 20, "the AR session")
                time.sleep(2.0)
                f = _fps(driver, seconds)
                out[name] = {"median": st.median(f), "min": min(f), "n": len(f), "load": load()}
            finally:
                driver.quit()
                server.stop()
    return out


def page_figures(seconds: float, sessions: int) -> dict:
    from live_driver import LiveServer, make_driver, wait_for

    fps, cmd_ms, head_rt, head_send = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cache = tmp / "cache"
        for i in range(sessions):
            server = LiveServer(AR_LAB, "fva", tmp / f"s{i}.jsonl", cache)
            driver = make_driver(tmp / f"profile{i}", 640, 480)
            try:
                driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride",
                                       {"width": 640, "height": 480, "deviceScaleFactor": 1, "mobile": False})
                driver.get(server.url)
                wait_for(driver, "window.fvaLive && window.fvaLive.probe && window.fvaLive.probe()", 90, "character")
                inner = driver.execute_script("return [innerWidth, innerHeight]")
                wait_for(driver, "window.fvaLive.hello.state === 'await_command'", 30, "await_command")
                driver.execute_script("window.fvaLive.next()")
                lat = wait_for(driver, "window.fvaLive.metrics.commandLatencyMs.length && "
                                       "window.fvaLive.metrics.commandLatencyMs", 10, "the command on screen")
                cmd_ms.append(lat[0])
                if i == 0:                       # the frame rate over the walk out and back
                    fps += _fps(driver, seconds)
                head_rt += driver.execute_script("return window.fvaLive.metrics.headRoundTripMs")
                status = server.status()
                if status["head_to_send_ms_median"] is not None:
                    head_send.append(status["head_to_send_ms_median"])
            finally:
                driver.quit()
                server.stop()
    return {"viewport": inner, "fps_median": st.median(fps), "fps_min": min(fps), "fps_samples": len(fps),
            "command_to_screen_ms_median": round(st.median(cmd_ms), 1), "command_ms": [round(x, 1) for x in cmd_ms],
            "head_to_send_ms_median": round(st.median(head_send), 2) if head_send else None,
            "head_page_round_trip_ms_median": round(st.median(head_rt), 1) if head_rt else None,
            "head_samples": len(head_rt)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=20.0, help="how long to sample the page's frame rate")
    ap.add_argument("--sessions", type=int, default=5, help="fresh sessions for the command latency")
    ap.add_argument("--no-page", action="store_true")
    args = ap.parse_args()
    print("before:", load())
    cost = server_cost(args.steps, args.repeats)
    print(f"server, per step (CPU, median of {args.steps} x {args.repeats}): {cost['tick_cpu_ms']} ms "
          f"= {100 * cost['core_share_at_30hz']:.1f} % of a core at 30 Hz; bare simulation step "
          f"{cost['bare_sim_cpu_ms']} ms (x{cost['ratio']}); repeats {cost['repeats_ms']}")
    print("after server:", load())
    if not args.no_page:
        page = page_figures(args.seconds, args.sessions)
        print(f"page {page['viewport'][0]}x{page['viewport'][1]}: {page['fps_median']} fps median "
              f"(min {page['fps_min']}, {page['fps_samples']} one-second samples)")
        print(f"command -> on screen: median {page['command_to_screen_ms_median']} ms over "
              f"{len(page['command_ms'])} sessions {page['command_ms']}")
        print(f"head pose received -> frame sent (server): median {page['head_to_send_ms_median']} ms; "
              f"page sent -> frame received: median {page['head_page_round_trip_ms_median']} ms "
              f"({page['head_samples']} poses)")
        print("after page:", load())
        for name, m in page_modes(args.seconds / 2).items():
            print(f"{name}: {m['median']} fps median (min {m['min']}, {m['n']} samples; {m['load']})")


if __name__ == "__main__":
    main()
