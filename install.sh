#!/usr/bin/env bash
# One-command setup: system GL libraries (if missing and we can), a Python 3.11 venv in .venv,
# and the project with its pinned dependencies (pyproject.toml). Safe to run again.
set -euo pipefail
cd "$(dirname "$0")"

# Workbench/EEVEE render through EGL (Mesa's llvmpipe on a machine without a GPU); bpy also
# links a few X/GL client libraries even headless. Debian/Ubuntu package names.
SYSTEM_PACKAGES="libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libglx-mesa0 libxrender1 libxxf86vm1 libxfixes3 libxi6 libxkbcommon0 libsm6 libice6"
# The web-study tier plays the jsPsych bundle in Debian's headless Chromium (driven by selenium).
SYSTEM_PACKAGES="$SYSTEM_PACKAGES chromium chromium-driver"
if command -v dpkg-query >/dev/null 2>&1; then
  missing=""
  for p in $SYSTEM_PACKAGES; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
  done
  if [ -n "$missing" ]; then
    if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
      echo "installing system libraries:$missing"
      apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing >/dev/null
    else
      echo "warning: missing system packages:$missing (install them with apt-get as root;" \
           "without EGL only --engine cycles renders; without chromium the browser tests skip)" >&2
    fi
  fi
fi

PY="${PYTHON:-}"
if [ -z "$PY" ]; then
  for cand in python3.11 python3 python; do
    if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      PY="$cand"; break
    fi
  done
fi
if [ -z "$PY" ]; then
  echo "error: Python 3.11 is required (bpy 5.0.1 is built for it); set PYTHON=/path/to/python3.11" >&2
  exit 1
fi

[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e ".[dev]"
.venv/bin/python -m pip check

# jsPsych for `fva study bundle`, pinned by web/package-lock.json (no network at run time).
if command -v npm >/dev/null 2>&1; then
  (cd web && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error >/dev/null)
else
  echo "warning: npm not found: \`fva study bundle\` needs it once (apt-get install npm), then ./install.sh" >&2
fi
echo "installed: $(.venv/bin/fva --version)  (activate with: source .venv/bin/activate)"
