"""``fva doctor``: is this machine able to run fva_blender?

Each Blender check runs in a child process (``fva_blender/blender/probes.py``) because a failure
could abort the interpreter: a Workbench render without an EGL driver dies with SIGABRT instead of
raising.
"""
from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass

import click


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    fix: str = ""


def _child(probe: str, timeout_s: float = 180.0) -> tuple[int, str, str]:
    """Run ``fva_blender.blender.probes <probe>`` in a fresh interpreter."""
    try:
        p = subprocess.run([sys.executable, "-m", "fva_blender.blender.probes", probe], capture_output=True,
                           text=True, timeout=timeout_s)
        return p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired:
        return -1, "", f"timed out after {timeout_s:.0f} s"


def _last_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else ""


def check_python() -> Check:
    v = sys.version_info
    ok = (v.major, v.minor) == (3, 11)
    return Check("python", ok, sys.version.split()[0], "" if ok else "bpy 5.0.1 needs Python 3.11: make the venv "
                 "with python3.11")


def check_numpy() -> Check:
    try:
        import numpy
    except ImportError:
        return Check("numpy", False, "not installed", "pip install -e . (pins numpy==1.26.4)")
    ok = numpy.__version__.startswith("1.")
    return Check("numpy", ok, numpy.__version__, "" if ok else "bpy 5.0.1 is built for numpy 1.x: "
                 "pip install 'numpy==1.26.4' 'opencv-contrib-python-headless<4.12'")


def check_bpy() -> Check:
    rc, out, err = _child("version")
    if rc == 0:
        return Check("bpy", True, _last_line(out))
    return Check("bpy", False, _last_line(err) or f"exit {rc}", "pip install -e . (pins bpy==5.0.1, Python 3.11)")


def check_egl() -> Check:
    rc, out, err = _child("egl")
    if rc == 0:
        return Check("OpenGL/EGL (Workbench, EEVEE)", True, _last_line(out))
    why = "aborted (SIGABRT): no EGL/GL driver" if rc in (-6, 134) else (_last_line(err) or f"exit {rc}")
    return Check("OpenGL/EGL (Workbench, EEVEE)", False, why,
                 "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri (or render with --engine cycles)")


def check_mp4() -> Check:
    rc, out, err = _child("mp4")
    if rc == 0 and _last_line(out).split()[:1] == ["h264"]:
        return Check("H.264 MP4 writing", True, _last_line(out))
    return Check("H.264 MP4 writing", False, _last_line(err) or _last_line(out) or f"exit {rc}",
                 "reinstall bpy==5.0.1 (its bundled FFmpeg writes H.264) and av==18.1.1")


@click.command()
@click.option("--quick", is_flag=True, help="Skip the render probes (EGL, MP4), which take a few seconds.")
def doctor(quick: bool) -> None:
    """Check Python, bpy, numpy, OpenGL/EGL and H.264 MP4 output; print a fix for each problem."""
    checks = [check_python(), check_numpy(), check_bpy()]
    if not quick:
        checks += [check_egl(), check_mp4()]
    for c in checks:
        mark = "ok     " if c.ok else "PROBLEM"
        click.echo(f"{mark} {c.name}: {c.detail}")
        if not c.ok and c.fix:
            click.echo(f"        fix: {c.fix}")
    if not all(c.ok for c in checks):
        raise SystemExit(1)
