#!/usr/bin/env bash
# Sets up vdm-mitsuba on a fresh Debian/Ubuntu machine; safe to run again (it only adds what is missing).
#  - libLLVM 16+ for Dr.Jit's llvm backend (Debian 12's default LLVM 15 aborts Dr.Jit 1.5)
#  - Mesa's EGL and software GL for VTK's off-screen previews on a machine without a display
#  - Chromium for the studio's browser tests (Playwright drives Debian's)
#  - .venv at the repository root with the package, all its extras (text guidance, studio, Ray) and its test tools
#  - .venv-blender with real Blender as the bpy module (scripts/setup_blender.sh), for
#    blender-library, the studio's Blender download, the Blender extension and their tests
set -euo pipefail
cd "$(dirname "$0")/.."

have_llvm() { ls /usr/lib/*-linux-gnu/libLLVM*.so* /usr/lib/llvm-*/lib/libLLVM*.so* 2>/dev/null \
  | grep -Eq 'libLLVM(-(1[6-9]|[2-9][0-9])|\.so\.(1[6-9]|[2-9][0-9]))'; }

if [ "$(uname -s)" = Linux ] && ! have_llvm; then
  echo "setup: installing libllvm19 (Dr.Jit needs libLLVM 16 or newer)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq libllvm19 >/dev/null
fi

# VTK renders previews off-screen through EGL with Mesa's software rasteriser when there is no display
have_egl() { ls /usr/lib/*-linux-gnu/libEGL.so.1 /usr/lib/*-linux-gnu/libEGL_mesa.so.0 \
  /usr/lib/*-linux-gnu/dri/swrast_dri.so >/dev/null 2>&1; }

if [ "$(uname -s)" = Linux ] && ! have_egl; then
  echo "setup: installing libegl1, libegl-mesa0 and libgl1-mesa-dri (off-screen rendering for previews)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri >/dev/null
fi

# PyMeshLab's wheel (the tests' oracle for the mesh self-intersection figure) links the system's libGL and libOpenGL
have_gl() { ls /usr/lib/*-linux-gnu/libGL.so.1 /usr/lib/*-linux-gnu/libOpenGL.so.0 >/dev/null 2>&1; }

if [ "$(uname -s)" = Linux ] && ! have_gl; then
  echo "setup: installing libgl1 and libopengl0 (PyMeshLab)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq libgl1 libopengl0 >/dev/null
fi

# The studio's browser tests drive a real Chromium through Playwright, which cannot download its own here
if [ "$(uname -s)" = Linux ] && ! command -v chromium >/dev/null; then
  echo "setup: installing chromium (browser tests of vdm-mitsuba studio)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq chromium >/dev/null
fi

PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null || PYTHON=python3
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv with $("$PYTHON" --version)"
  "$PYTHON" -m venv .venv
fi
if ! .venv/bin/python -c "import vdm_mitsuba, pytest, cholespy, ray, diffusers, gradio" 2>/dev/null \
   || [ pyproject.toml -nt .venv/.installed ]; then
  echo "setup: installing vdm-mitsuba and its dependencies into .venv"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e ".[all,test]"
  touch .venv/.installed
fi
bash scripts/setup_blender.sh
echo "setup: ready (.venv/bin/vdm-mitsuba)"
