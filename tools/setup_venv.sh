#!/usr/bin/env bash
# Make (or bring up to date) the virtual environment the course runs in, with a Python the pinned
# stack installs on. Called by `make setup`; safe to re-run.
#
#   PYTHON   the interpreter to use (default: the one that made an existing, supported .venv; else
#            the first of python3, python3.12, python3.11 that is CPython 3.11 or 3.12)
#   VENV     the environment's folder (default .venv)
#
# The pins (requirements.txt) have wheels for CPython 3.11 and 3.12 on Linux x86_64 and macOS (this
# script is bash: on Windows, make the environment by hand): mediapipe 0.10.21 has wheels up to cp312
# and none for Linux aarch64, scipy 1.17.1 none for 3.10, numpy 1.26.4 none for 3.13. Anything else
# is refused here, before pip starts.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
SUPPORTED="CPython 3.11 or 3.12"

version_of() { "$1" -c 'import sys; print("%s %d.%d" % (sys.implementation.name, *sys.version_info[:2]))' 2>/dev/null; }
supported() { case "$(version_of "$1")" in "cpython 3.11" | "cpython 3.12") return 0 ;; *) return 1 ;; esac; }

case "$(uname -s)-$(uname -m)" in
  Linux-aarch64 | Linux-arm64)
    echo "setup: Linux on $(uname -m) is not supported: mediapipe 0.10.21 (the last release with the hand" >&2
    echo "       tracker the course uses) has no wheel for it. Use a Linux x86_64, macOS or Windows x86_64 machine." >&2
    exit 1 ;;
esac

if [ -n "${PYTHON:-}" ]; then
  if ! command -v "$PYTHON" >/dev/null 2>&1; then
    echo "setup: PYTHON=$PYTHON is not an interpreter on this machine" >&2
    exit 1
  fi
  if ! supported "$PYTHON"; then
    echo "setup: PYTHON=$PYTHON is $(version_of "$PYTHON" || echo 'not a working Python'); the pinned stack needs $SUPPORTED" >&2
    exit 1
  fi
  py=$PYTHON
elif [ -x "$VENV/bin/python" ] && supported "$VENV/bin/python"; then
  py="$VENV/bin/python"  # keep the environment there is: no rebuild, no download
else
  py=
  for candidate in python3 python3.12 python3.11; do
    if command -v "$candidate" >/dev/null 2>&1 && supported "$candidate"; then
      py=$candidate
      break
    fi
  done
  if [ -z "$py" ]; then
    found=$(command -v python3 >/dev/null 2>&1 && version_of python3 || echo "no python3")
    echo "setup: no $SUPPORTED on the PATH (python3 here is: $found)." >&2
    echo "       Install one (e.g. 'apt install python3.12-venv', 'brew install python@3.12' or 'uv python install 3.12')" >&2
    echo "       and re-run, or name it: make PYTHON=/path/to/python3.12 setup" >&2
    exit 1
  fi
fi

# pyrealsense2's Linux wheel (handfold import-realsense, tests/test_realsense.py) links the system's
# libusb-1.0, which a fresh Debian or Ubuntu lacks: installed here when missing (as root, or with
# password-less sudo), else a warning saying what to install.
has_libusb() { "$py" -c "import ctypes; ctypes.CDLL('libusb-1.0.so.0')" 2>/dev/null; }
if [ "$(uname -s)" = Linux ] && ! has_libusb; then
  as_root=
  if [ "$(id -u)" != 0 ] && command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then as_root="sudo -n"; fi
  if command -v apt-get >/dev/null 2>&1 && { [ "$(id -u)" = 0 ] || [ -n "$as_root" ]; }; then
    echo "setup: installing the system's libusb-1.0 (apt-get install libusb-1.0-0), which pyrealsense2 needs"
    export DEBIAN_FRONTEND=noninteractive
    $as_root apt-get install -y -q libusb-1.0-0 >/dev/null 2>&1 ||
      { $as_root apt-get update -q >/dev/null && $as_root apt-get install -y -q libusb-1.0-0 >/dev/null; } || true
  fi
  if ! has_libusb; then
    echo "setup: warning: libusb-1.0 is missing and could not be installed here; pyrealsense2 (handfold" >&2
    echo "       import-realsense, tests/test_realsense.py) cannot load until it is: 'apt-get install libusb-1.0-0'" >&2
    echo "       (Debian, Ubuntu) or 'dnf install libusb1' (Fedora)" >&2
  fi
fi

wanted=$(version_of "$py")
key="$wanted $("$py" -c 'import hashlib; print(hashlib.sha256(open("requirements.txt", "rb").read() + open("pyproject.toml", "rb").read()).hexdigest()[:16])')"
stamp="$VENV/.handfold-installed"
if [ -x "$VENV/bin/python" ]; then
  have=$(version_of "$VENV/bin/python" || echo "a broken interpreter")
  if [ "$have" != "$wanted" ]; then
    echo "setup: $VENV was made by $have, not $wanted ($py); rebuilding it"
    rm -rf "$VENV"
  elif [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$key" ]; then
    exit 0  # up to date
  fi
elif [ -e "$VENV" ]; then
  echo "setup: $VENV exists but holds no working environment; rebuilding it"
  rm -rf "$VENV"
fi

echo "setup: installing the pinned stack into $VENV with $py ($wanted); a few minutes the first time"
[ -x "$VENV/bin/python" ] || "$py" -m venv "$VENV"
PY="$VENV/bin/python"
"$PY" -m pip install -q --upgrade pip
"$PY" -m pip install -q -r requirements.txt
"$PY" -m pip install -q --no-deps -e .
"$PY" -m ipykernel install --sys-prefix --name python3 >/dev/null
"$PY" -c "import cv2, mediapipe, torch, numba, mujoco, imageio_ffmpeg, handfold.world; print('environment ok: cv2', cv2.__version__, 'mediapipe', mediapipe.__version__, 'torch', torch.__version__)"
echo "$key" > "$stamp"
