"""The live session and server without a browser: the stepper, the log, the WebSocket protocol.

The server is the real aiohttp application on a real socket (aiohttp's TestServer), the session
the real stepper; the browser tier (test_live_browser.py) adds Chromium, three.js and iwer.
"""
from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest

from fva_blender.live.session import LiveSession
from fva_blender.sim.commands import LOG_FORMAT, read_commands
from fva_blender.sim.pipeline import rig_skeleton, run_scenario

REPO = Path(__file__).resolve().parents[1]
AR_LAB = REPO / "scenes" / "ar_lab.toml"


def _session(tmp_path, variant="fva", **kw) -> LiveSession:
    sk, rm = rig_skeleton("default")
    return LiveSession(AR_LAB, variant, rig="default", skeleton=sk, rig_map=rm, n_tasks=1,
                       log=tmp_path / "session.jsonl", **kw)


def _served(s: LiveSession, tmp_path):
    """The hub and a client of the real app on a real socket (aiohttp's TestServer)."""
    from aiohttp.test_utils import TestClient, TestServer

    from fva_blender.live.server import Hub, make_app

    glb = tmp_path / "character.glb"
    glb.write_bytes(b"glTF")                          # only its bytes are served here
    hub = Hub(s, glb, {"character": "model_a"})
    return hub, TestClient(TestServer(make_app(hub)))


def test_session_steps_logs_and_replays(tmp_path):
    s = _session(tmp_path)
    frames = [s.tick() for _ in range(200)]
    assert [f.k for f in frames] == list(range(200))
    assert frames[0].events[0] == {"type": "state", "state": "introduction", "task": None}
    assert frames[0].events[1]["text"].startswith("Hello! I am your lab assistant")
    cmd = s.command("page1")
    assert cmd["task"] == "A1" and cmd["k"] == 200 and cmd["t_s"] == pytest.approx(200 / 30)
    assert s.command() is None                          # one task in this session
    frames += [s.tick() for _ in range(10)]
    assert {"type": "state", "state": "accept", "task": "A1"} in frames[200].events
    assert frames[200].events[-1]["text"].startswith("Okay! I am checking")
    data = frames[-1].encode()
    assert len(data) == 8 * (3 + 3 + 4 * s.skeleton.n_joints)
    assert np.frombuffer(data, "<f8")[0] == frames[-1].k
    hello = s.hello()
    assert [t["issued"] for t in hello["tasks"]] == [True] and hello["state"] == "accept"
    assert [(h["kind"], h.get("task")) for h in hello["history"]] == [("said", None), ("command", "A1"), ("said", "A1")]
    assert len(hello["skeleton"]["names"]) == s.skeleton.n_joints
    s.close()
    lines = [json.loads(x) for x in (tmp_path / "session.jsonl").read_text().splitlines()]
    assert lines[0]["type"] == "session" and lines[0]["format"] == LOG_FORMAT
    steps = [x for x in lines if x["type"] == "step"]
    assert len(steps) == 210 and steps[0]["eye_contact"] in (True, False)
    assert read_commands(tmp_path / "session.jsonl") == [cmd["t_s"]]
    tl = run_scenario(AR_LAB, "fva", n_tasks=1, commands=[cmd["t_s"]])
    assert [x["state"] for x in steps] == [tl.scenario.bfsm.names[i] for i in tl.columns[0]["state"][:210]]
    assert np.abs(np.array([x["xy"] for x in steps]) - tl.columns[0]["xy"][:210]).max() < 1e-4


def test_head_pose_is_checked_and_aimed_at(tmp_path):
    s = _session(tmp_path)
    assert not s.set_head([0.0, float("nan"), 1.2]) and not s.set_head([0, 0, 500.0]) and not s.set_head("x")
    for _ in range(60):
        s.tick()
    assert s.set_head([1.0, -1.3, 0.9], seq=7)
    for _ in range(30):
        f = s.tick()
    assert f.head_seq == 7
    s.close()
    last = [json.loads(x) for x in (tmp_path / "session.jsonl").read_text().splitlines()][-1]
    assert last["head"] == [1.0, -1.3, 0.9] and last["eye_contact"] and last["gaze_error_deg"] < 2.0


def test_server_protocol(tmp_path):
    from aiohttp import WSMsgType

    s = _session(tmp_path)

    async def run():
        _, client = _served(s, tmp_path)
        async with client:
            page = await client.get("/")
            assert page.status == 200 and "Enter AR" in await page.text()
            assert (await (await client.get("/character.glb")).read()) == b"glTF"
            ws = await client.ws_connect("/ws?role=viewer")
            hello = await ws.receive_json()
            assert hello["type"] == "hello" and hello["tasks"][0]["id"] == "A1"
            await ws.send_json({"type": "head", "seq": 3, "p": [0.5, -1.3, 1.1]})
            got_frame = got_cmd = False
            await ws.send_json({"type": "command"})
            for _ in range(200):
                msg = await ws.receive(timeout=5)
                if msg.type == WSMsgType.BINARY:
                    a = np.frombuffer(msg.data, "<f8")
                    got_frame = got_frame or a[2] == 3          # a frame aimed with our head pose
                elif json.loads(msg.data)["type"] == "command":
                    got_cmd = True
                if got_frame and got_cmd:
                    break
            assert got_frame and got_cmd
            status = await (await client.get("/status")).json()
            assert status["pages"] == 1 and status["k"] > 0
            await ws.close()

    asyncio.run(run())
    assert np.allclose(s.head, [0.5, -1.3, 1.1])


def test_malformed_messages_are_ignored_and_the_connection_stays(tmp_path):
    """A bad head pose (quaternion of the wrong size or type, a seq or coordinate beyond float) or a
    message nested past Python's recursion limit is ignored: nothing of it is applied, the page stays
    connected and its next good message counts."""
    from aiohttp import WSMsgType

    s = _session(tmp_path)
    seat = s.head.copy()
    huge = int("1" + "0" * 400)                      # valid JSON, no float holds it
    for q, seq in (([1, 2], None), ("abcd", None), ({}, None), ([1.0, 0.0, 0.0, float("nan")], None),
                   (None, huge)):
        assert not s.set_head([1.0, -1.3, 0.9], q, seq), (q, seq)
    assert not s.set_head([huge, 0, 0])
    assert np.array_equal(s.head, seat) and s.head_seq == 0          # nothing half-applied
    bad = [json.dumps({"type": "head", "p": [1.0, -1.3, 0.9], "q": q}) for q in ([1, 2], "abcd", {})]
    bad += [json.dumps({"type": "head", "p": [1.0, -1.3, 0.9], "seq": huge}),
            json.dumps({"type": "head", "p": [huge, 0, 0]}), "[" * 60000, "not JSON", "[1, 2]"]

    async def run():
        _, client = _served(s, tmp_path)
        async with client:
            ws = await client.ws_connect("/ws?role=viewer")
            assert (await ws.receive_json())["type"] == "hello"
            for text in bad:
                await ws.send_str(text)
            await ws.send_json({"type": "head", "seq": 9, "p": [0.5, -1.3, 1.1], "q": [1.0, 0.0, 0.0, 0.0]})
            for _ in range(300):
                msg = await ws.receive(timeout=5)
                assert msg.type in (WSMsgType.BINARY, WSMsgType.TEXT), msg       # not closed
                if msg.type == WSMsgType.BINARY and np.frombuffer(msg.data, "<f8")[2] == 9:
                    break
            else:
                pytest.fail("no frame aimed with the good head pose after the bad messages")
            assert not ws.closed
            await ws.close()

    asyncio.run(run())
    assert np.allclose(s.head, [0.5, -1.3, 1.1])
    s.close()


def test_a_failing_step_stops_the_session_and_says_so(tmp_path, monkeypatch, capsys):
    """An exception in a step used to freeze the session silently (the task's exception went
    uncollected, the pages stayed "connected"): now stderr, the log and every page say why, the pages
    are closed and the server is told to stop; a page connecting afterwards is told too."""
    from aiohttp import WSMsgType

    s = _session(tmp_path)
    real = LiveSession.tick

    def tick(self):
        if self.sim.k == 5:
            raise RuntimeError("boom in a step")
        return real(self)

    monkeypatch.setattr(LiveSession, "tick", tick)
    stopped = []

    async def run():
        hub, client = _served(s, tmp_path)
        hub.on_failure = lambda: stopped.append(hub.failed)
        async with client:
            ws = await client.ws_connect("/ws?role=viewer")
            assert (await ws.receive_json())["type"] == "hello"
            said, frames = [], 0
            for _ in range(100):
                msg = await ws.receive(timeout=5)
                if msg.type == WSMsgType.BINARY:
                    frames += 1
                elif msg.type == WSMsgType.TEXT:
                    said.append(json.loads(msg.data))
                else:
                    break
            assert msg.type == WSMsgType.CLOSE and ws.close_code == 1011, msg
            assert frames == 5
            errors = [m["text"] for m in said if m["type"] == "error"]
            assert errors == ["the session stopped at step 5 (0.17 s): RuntimeError: boom in a step"]
            assert stopped == errors
            late = await client.ws_connect("/ws?role=operator")
            assert (await late.receive_json()) == {"type": "error", "text": errors[0]}
            assert (await late.receive(timeout=5)).type == WSMsgType.CLOSE

    asyncio.run(run())
    err = capsys.readouterr().err
    assert "error: the session stopped at step 5 (0.17 s): RuntimeError: boom in a step\n" in err
    assert "Traceback (most recent call last)" in err and "in tick" in err
    lines = [json.loads(x) for x in (tmp_path / "session.jsonl").read_text().splitlines()]
    kinds = [x["type"] for x in lines]
    assert kinds.count("error") == 1 and kinds.count("step") == 5
    error = lines[kinds.index("error")]
    assert error["k"] == 5 and error["error"] == "RuntimeError: boom in a step"
    assert set(kinds[kinds.index("error") + 1:]) <= {"client"}      # then only the pages leaving


SERVE_FAILING = """
import sys
from pathlib import Path
from fva_blender.live.server import Hub, serve
from fva_blender.live.session import LiveSession
from fva_blender.sim.pipeline import rig_skeleton

real = LiveSession.tick
def tick(self):
    if self.sim.k == 5:
        raise RuntimeError("boom in a step")
    return real(self)
LiveSession.tick = tick
sk, rm = rig_skeleton("default")
out = Path(sys.argv[2])
s = LiveSession(sys.argv[3], "fva", rig="default", skeleton=sk, rig_map=rm, n_tasks=1, log=out / "session.jsonl")
(out / "character.glb").write_bytes(b"glTF")
serve(Hub(s, out / "character.glb", {}), "127.0.0.1", int(sys.argv[1]))
"""


def test_serve_stops_with_status_1_when_the_session_fails(tmp_path):
    """``serve`` (what ``fva scenario live`` runs): after a failing step the server stops by itself,
    as for Ctrl-C (the log closed), with exit status 1 and the error on stderr."""
    import os
    import subprocess
    import sys

    import aiohttp

    from live_driver import free_port

    port = free_port()
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", SERVE_FAILING, str(port), str(tmp_path), str(AR_LAB)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    async def page():
        async with aiohttp.ClientSession() as http:
            for _ in range(300):
                try:
                    ws = await http.ws_connect(f"http://127.0.0.1:{port}/ws")
                    break
                except aiohttp.ClientConnectionError:
                    await asyncio.sleep(0.05)
            said = [json.loads(m.data)["type"] async for m in ws if m.type == aiohttp.WSMsgType.TEXT]
            return said, ws.close_code

    try:
        said, code = asyncio.run(asyncio.wait_for(page(), 60))
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert said[0] == "hello" and said[-1] == "error" and code == 1011
    assert proc.returncode == 1, err
    assert err.startswith("error: the session stopped at step 5 (0.17 s): RuntimeError: boom in a step\n"), err
    assert err.rstrip().endswith("RuntimeError: boom in a step")
    assert [json.loads(x)["type"] for x in (tmp_path / "session.jsonl").read_text().splitlines()][-2:] == \
        ["error", "client"]


def test_replay_takes_the_logs_variant_rig_and_tasks_and_refuses_others(tmp_path):
    """`fva scenario simulate --commands LOG` replays the session the log records: the command times
    alone on another variant, rig or task list would not give the same steps, so it takes the log's
    and refuses a different one typed on the command line."""
    from click.testing import CliRunner

    from fva_blender.cli import main

    s = _session(tmp_path, variant="default")
    steps = [s.tick() for _ in range(150)]
    s.command("page1")
    steps += [s.tick() for _ in range(60)]
    s.close()
    log = tmp_path / "session.jsonl"
    runner = CliRunner()
    res = runner.invoke(main, ["scenario", "simulate", str(AR_LAB), "--commands", str(log), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    assert doc["variant"]["name"] == "default" and doc["rig"] == "default"
    assert [t["id"] for t in doc["summary"]["tasks"]] == ["A1"]
    logged = [x for x in map(json.loads, log.read_text().splitlines()) if x["type"] == "step"]
    assert [x["state"] for x in logged] == [st["state"] for st in doc["agents"][0]["steps"][:210]]
    for typed, message in ((["--variant", "fva"], "the session ran --variant 'default', this replay asks for 'fva'"),
                           (["--tasks", "2"], "the session ran --tasks 1, this replay asks for 2"),
                           (["--rig", "default-b"], "the session ran --rig 'default', this replay asks for 'default-b'")):
        res = runner.invoke(main, ["scenario", "simulate", str(AR_LAB), "--commands", str(log), *typed])
        assert res.exit_code == 2 and res.output.count("\n") == 1, res.output
        assert f"{log}: line 1: {message}" in res.output
    same = runner.invoke(main, ["scenario", "simulate", str(AR_LAB), "--commands", str(log), "--variant", "default"])
    assert same.exit_code == 0, same.output
    lines = log.read_text().splitlines()
    head = json.loads(lines[0])
    for key, value, message in (("scenario", "other_lab", "the session ran scenario 'other_lab'"),
                                ("fps", 60, "the session ran at 60 steps/s"),
                                ("n_tasks", 99, "'n_tasks' must be a whole number in 0..")):
        (tmp_path / "edited.jsonl").write_text("\n".join([json.dumps({**head, key: value}), *lines[1:]]) + "\n")
        res = runner.invoke(main, ["scenario", "simulate", str(AR_LAB), "--commands", str(tmp_path / "edited.jsonl")])
        assert res.exit_code == 2 and message in res.output, res.output
