"""Starting ``fva scenario live`` and driving its page in Debian's headless Chromium (WebGL by SwiftShader).

Used by tests/test_live_browser.py (the ``browser`` tier) and bench/bench_live.py. The server is a
real child process (the CLI, with its own log and character cache); the page is the real one,
three.js and iwer from ``web/node_modules``.
"""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from browser_driver import CHROMEDRIVER, CHROMIUM, browser_missing  # noqa: F401  (re-exported)

REPO = Path(__file__).resolve().parents[1]
# WebGL in headless Chromium needs the software GL (SwiftShader) allowed explicitly.
GL_FLAGS = ("--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
            "--ignore-gpu-blocklist", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run", "--disable-background-timer-throttling",
            "--disable-renderer-backgrounding", "--disable-backgrounding-occluded-windows")


def web_missing() -> str | None:
    for need in ("three/build/three.module.js", "iwer/build/iwer.module.js"):
        if not (REPO / "web" / "node_modules" / need).is_file():
            return f"web/node_modules/{need} missing (npm ci --ignore-scripts in web/)"
    return None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    """``fva scenario live`` in a child process; ``url``, ``status()``, ``stop()``."""

    def __init__(self, scene: Path, variant: str, log: Path, cache: Path, *, n_tasks: int | None = 1,
                 extra: tuple = ()):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}/"
        args = [sys.executable, "-m", "fva_blender.cli", "scenario", "live", str(scene), "--variant", variant,
                "--port", str(self.port), "--log", str(log), "--cache", str(cache), *extra]
        if n_tasks is not None:
            args += ["--tasks", str(n_tasks)]
        env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        self.out = open(log.with_suffix(".server.txt"), "w")
        self.proc = subprocess.Popen(args, cwd=REPO, env=env, stdout=self.out, stderr=subprocess.STDOUT)
        end = time.monotonic() + 120
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"live server exited: {log.with_suffix('.server.txt').read_text()[-2000:]}")
            try:
                self.status()
                return
            except OSError:
                time.sleep(0.2)
        self.stop()
        raise TimeoutError("live server did not start in 120 s")

    def status(self) -> dict:
        with urllib.request.urlopen(self.url + "status", timeout=2) as r:
            return json.loads(r.read())

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.out.close()


def make_driver(profile_dir: Path, width: int = 1000, height: int = 700):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for flag in GL_FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--window-size={width},{height}")
    opts.add_argument(f"--user-data-dir={profile_dir}")
    return webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)


def wait_for(driver, js: str, timeout: float = 30.0, what: str = "condition", args=()):
    """Poll ``return <js>`` until truthy; returns the value."""
    end = time.monotonic() + timeout
    last = None
    while time.monotonic() < end:
        last = driver.execute_script("return " + js, *args)
        if last:
            return last
        time.sleep(0.05)
    logs = driver.execute_script("return document.getElementById('status').textContent")
    raise TimeoutError(f"timed out waiting for {what} (last {last!r}; status: {logs})")
