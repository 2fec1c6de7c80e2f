"""The live server: aiohttp serving the page and the character, one WebSocket per page.

Routes: ``/`` the page (``web/live/index.html``; ``?role=operator`` shows only the operator panel,
``?xr=emulate`` loads the iwer WebXR emulator for tests and headset-less trials), ``/live/*`` its
scripts, ``/vendor/three/*`` and ``/vendor/iwer/*`` the pinned npm packages from
``web/node_modules``, ``/character.glb``, ``/status`` (JSON), ``/ws`` the stream.

The tick task steps the session at the scenario's rate (30 Hz for ``ar_lab``) against the
monotonic clock and sends each frame to every page as one binary message (``Frame.encode``),
events (state, caption, command, pause) as JSON. A page sends ``head`` (the viewer's eye in room
coordinates, every display frame), ``command`` ("next task"), ``pause``; a malformed message is
ignored. Nothing lives only in a page: a page that reloads gets the whole session back in its ``hello``.
An exception in a step stops the session: an ``error:`` line and the traceback on stderr, an ``error``
line in the log, an ``error`` message to every page (which shows it), then the server stops (exit 1).
"""
from __future__ import annotations

import asyncio
import collections
import json
import sys
import time
import traceback
from pathlib import Path

from aiohttp import WSCloseCode, WSMsgType, web

from fva_blender.live.session import LiveSession

WEB = Path(__file__).resolve().parents[2] / "web"
MAX_BEHIND_S = 0.25           # further behind real time than this: resynchronise rather than burst
QUEUE_FRAMES = 30             # a page that lags further behind loses its oldest frames, not the others' pace
FAREWELL_S = 1.0              # after a failure: how long the pages' outboxes get to send the error
TICKER = web.AppKey("ticker", asyncio.Task)


class Outbox:
    """One page's messages, sent by its own task: a stalled page (a headset taking its time,
    a slow network) never holds up the tick or the other pages. Frames beyond ``QUEUE_FRAMES``
    are dropped oldest first; events are kept (a page that reconnects gets the state anyway)."""

    def __init__(self, ws: web.WebSocketResponse):
        self.ws, self.items, self.ready = ws, collections.deque(), asyncio.Event()
        self.frames = 0
        self.task = asyncio.create_task(self._run())

    def put(self, item) -> None:
        if isinstance(item, bytes):
            self.frames += 1
            if self.frames > QUEUE_FRAMES:
                for i, old in enumerate(self.items):
                    if isinstance(old, bytes):
                        del self.items[i]
                        self.frames -= 1
                        break
        self.items.append(item)
        self.ready.set()

    async def _run(self) -> None:
        try:
            while not self.ws.closed:
                await self.ready.wait()
                self.ready.clear()
                while self.items and not self.ws.closed:
                    item = self.items.popleft()
                    if isinstance(item, bytes):
                        self.frames -= 1
                        await self.ws.send_bytes(item)
                    else:
                        await self.ws.send_str(item)
        except (ConnectionError, RuntimeError):
            pass                      # the page went away; its handler cleans up


class Hub:
    """The session, its pages and the pacing statistics."""

    def __init__(self, session: LiveSession, character: Path, character_facts: dict, echo=None):
        self.session, self.character, self.character_facts = session, character, character_facts
        self.pages: dict[web.WebSocketResponse, dict] = {}
        self.outboxes: dict[web.WebSocketResponse, Outbox] = {}
        self.echo = echo or (lambda *_: None)
        self.sent = 0
        self.head_to_send_s = collections.deque(maxlen=900)   # head pose received -> first frame using it sent
        self._head_at: float | None = None
        self._ids = 0
        self.started = asyncio.Event()           # the clock starts when the first page connects
        self.wake = asyncio.Event()              # an operator command: step now, not at the next tick
        self.failed: str | None = None           # why the tick loop stopped, once it has
        self.on_failure = lambda: None           # then called (serve: stop the server)

    def broadcast_json(self, msg: dict) -> None:
        text = json.dumps(msg)
        for box in self.outboxes.values():
            box.put(text)

    async def tick_forever(self) -> None:
        """Step the session in real time; an exception stops it loudly (:meth:`_fail`), never silently."""
        try:
            await self._tick_loop()
        except Exception as exc:          # noqa: BLE001 -- a bug; said everywhere it can be seen, then stop
            await self._fail(exc)

    async def _fail(self, exc: Exception) -> None:
        """Say why the session stopped (stderr with the traceback, the log, every page), close the pages."""
        s = self.session
        self.failed = f"the session stopped at step {s.sim.k} ({s.t_s:.2f} s): {type(exc).__name__}: {exc}"
        print(f"error: {self.failed}", file=sys.stderr)
        traceback.print_exception(exc, file=sys.stderr)
        sys.stderr.flush()
        s.log.write("error", s.t_s, k=s.sim.k, error=f"{type(exc).__name__}: {exc}")
        self.broadcast_json({"type": "error", "text": self.failed, "t_s": s.t_s})
        end = time.monotonic() + FAREWELL_S
        while any(box.items for box in self.outboxes.values()) and time.monotonic() < end:
            await asyncio.sleep(0.01)
        for ws in list(self.outboxes):
            await ws.close(code=WSCloseCode.INTERNAL_ERROR, message=b"the session stopped")
        self.on_failure()

    async def _tick_loop(self) -> None:
        s = self.session
        dt = 1.0 / s.fps
        loop = asyncio.get_running_loop()
        await self.started.wait()
        next_t = loop.time()
        while True:
            now = loop.time()
            if now < next_t and not self.wake.is_set():
                try:
                    await asyncio.wait_for(self.wake.wait(), next_t - now)
                except asyncio.TimeoutError:
                    pass
                continue
            self.wake.clear()
            if s.paused:
                next_t = loop.time() + dt
                await asyncio.sleep(dt)
                continue
            frame = s.tick()
            data = frame.encode()
            for box in self.outboxes.values():
                box.put(data)
            if self._head_at is not None:
                self.head_to_send_s.append(time.perf_counter() - self._head_at)
                self._head_at = None
            for ev in frame.events:
                self.broadcast_json({**ev, "k": frame.k, "t_s": frame.t_s})
            await asyncio.sleep(0)            # let the outboxes send before the next step
            self.sent += 1
            next_t += dt
            if loop.time() - next_t > MAX_BEHIND_S:
                next_t = loop.time()

    async def handle(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=1 << 16)
        await ws.prepare(request)
        if self.failed:                   # the session is over: say why rather than show it frozen
            await ws.send_json({"type": "error", "text": self.failed})
            await ws.close(code=WSCloseCode.INTERNAL_ERROR, message=b"the session stopped")
            return ws
        self._ids += 1
        page = {"id": f"page{self._ids}", "role": request.query.get("role", "viewer"),
                "peer": request.remote}
        self.pages[ws] = page
        s = self.session
        s.log.write("client", s.t_s, event="connect", id=page["id"], role=page["role"], peer=page["peer"])
        if not self.started.is_set():
            self.echo(f"{page['id']} ({page['role']}) connected from {page['peer']}: the session starts")
            self.started.set()
        box = self.outboxes[ws] = Outbox(ws)
        box.put(json.dumps({**s.hello(), "page": page["id"]}))
        if s.last_frame is not None:
            box.put(s.last_frame.encode())
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    self._message(page, msg.data)
        finally:
            self.pages.pop(ws, None)
            self.outboxes.pop(ws, None)
            box.ready.set()
            box.task.cancel()
            s.log.write("client", s.t_s, event="disconnect", id=page["id"], role=page["role"])
        return ws

    def _message(self, page: dict, text: str) -> None:
        s = self.session
        try:
            msg = json.loads(text)
        except (ValueError, RecursionError):      # not JSON; or 64 KB of '[' nested past Python's limit
            return
        if not isinstance(msg, dict):
            return
        kind = msg.get("type")
        if kind == "head" and page["role"] != "operator":
            if s.set_head(msg.get("p"), msg.get("q"), msg.get("seq")):
                self._head_at = time.perf_counter()
        elif kind == "command":
            rec = s.command(page["id"])
            if rec is not None:
                self.wake.set()           # its step runs at once (the clock then stays a step ahead)
            self.broadcast_json({"type": "command", **rec} if rec else
                                {"type": "notice", "text": "every task's command has been given"})
        elif kind == "pause":
            s.set_paused(bool(msg.get("paused")), page["id"])
            self.broadcast_json({"type": "pause", "paused": s.paused, "t_s": s.t_s})

    def status(self) -> dict:
        import statistics as st

        s = self.session
        ticks, h = list(s.tick_s), list(self.head_to_send_s)
        return {"t_s": s.t_s, "k": s.sim.k, "paused": s.paused, "finished": s.finished, "pages": len(self.pages),
                "state": None if s.state is None else s.scenario.bfsm.names[s.state],
                "tick_cpu_ms_median": round(1000 * st.median(ticks), 3) if ticks else None,
                "head_to_send_ms_median": round(1000 * st.median(h), 3) if h else None,
                "character": self.character_facts.get("character"), "export_s": self.character_facts.get("export_s")}


def make_app(hub: Hub) -> web.Application:
    app = web.Application()
    page = WEB / "live" / "index.html"

    async def index(_):
        return web.FileResponse(page, headers={"Cache-Control": "no-store"})

    async def character(_):
        return web.FileResponse(hub.character, headers={"Content-Type": "model/gltf-binary"})

    async def status(_):
        return web.json_response(hub.status())

    app.router.add_get("/", index)
    app.router.add_get("/ws", hub.handle)
    app.router.add_get("/character.glb", character)
    app.router.add_get("/status", status)
    app.router.add_static("/live/", WEB / "live")
    for prefix, folder in (("/vendor/three/", WEB / "node_modules" / "three"),
                           ("/vendor/iwer/", WEB / "node_modules" / "iwer" / "build")):
        if folder.is_dir():             # run_live checks they are there (check_web); tests may lack them
            app.router.add_static(prefix, folder)

    async def start(app_):
        app_[TICKER] = asyncio.create_task(hub.tick_forever())

    async def stop(app_):
        app_[TICKER].cancel()
        hub.session.close()

    app.on_startup.append(start)
    app.on_cleanup.append(stop)
    return app


def check_web() -> None:
    """The page's npm packages must be installed (``npm ci`` in ``web/``)."""
    from fva_blender.errors import FVAError

    for need in (WEB / "node_modules" / "three" / "build" / "three.module.js",
                 WEB / "node_modules" / "iwer" / "build" / "iwer.module.js"):
        if not need.is_file():
            raise FVAError(f"{need} is missing: run `npm ci --ignore-scripts` in {WEB} (install.sh does)")


def serve(hub: Hub, host: str, port: int, ssl_context=None, echo=print) -> None:
    """Run until interrupted (Ctrl-C), or until the session fails (then exit status 1)."""
    scheme = "https" if ssl_context else "http"
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
    echo(f"live: {scheme}://{shown}:{port}/  (operator panel only: {scheme}://{shown}:{port}/?role=operator)")
    from fva_blender.errors import FVAError

    def stop_app():                   # what Ctrl-C does: run_app catches GracefulExit and cleans up
        raise web.GracefulExit

    hub.on_failure = lambda: asyncio.get_running_loop().call_soon(stop_app)
    try:
        web.run_app(make_app(hub), host=host, port=port, ssl_context=ssl_context, print=None,
                    handle_signals=True, shutdown_timeout=2.0)
    except OSError as exc:            # the port is taken, or the address is not this machine's
        raise FVAError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    if hub.failed:
        raise SystemExit(1)           # a bug, already said on stderr with its traceback (Hub._fail)
