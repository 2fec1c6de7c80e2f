"""`fva doctor` on this machine, and with the EGL driver hidden (a Workbench render then aborts)."""
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.blender


def doctor(env_extra=None, *args):
    env = dict(os.environ, **(env_extra or {}))
    return subprocess.run([sys.executable, "-m", "fva_blender.cli", "doctor", *args], capture_output=True,
                          text=True, env=env, timeout=600)


def test_doctor_all_ok_here():
    p = doctor()
    assert p.returncode == 0, p.stdout + p.stderr
    lines = p.stdout.strip().splitlines()
    assert len(lines) == 5 and all(ln.startswith("ok") for ln in lines)
    assert "bpy: 5.0.1" in p.stdout and "h264 yuv420p 3" in p.stdout


def test_doctor_reports_missing_egl_without_crashing():
    p = doctor({"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent.json"})
    assert p.returncode == 1
    assert "PROBLEM OpenGL/EGL" in p.stdout and "fix: apt-get install libegl1" in p.stdout
    assert "ok      H.264 MP4 writing" in p.stdout       # Cycles needs no EGL
