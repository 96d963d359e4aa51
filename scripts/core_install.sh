#!/usr/bin/env bash
# The light core as an artist gets it: `pip install .` (no extras) into a fresh venv, then
#  - none of the extras' modules are there (diffusers, transformers, compel, accelerate, gradio, ray)
#  - fit, stamp and pick make brushes (the ear sculpt fitted, stamped on a sphere, picked back off it)
#  - generate says in one line which extra it needs (exit 2)
#  - the venv's size (today's full install: 2.5 GB)
# Usage: bash scripts/core_install.sh [VENV_DIR] (default /tmp/vdm-core; made anew). Takes a few minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${1:-/tmp/vdm-core}"
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null || PYTHON=python3
rm -rf "$VENV"
"$PYTHON" -m venv "$VENV"
start=$(date +%s)
"$VENV/bin/python" -m pip install -q .
echo "core: pip install . took $(( $(date +%s) - start )) s"
"$VENV/bin/python" - <<'PY'
import importlib.util
extras = ["diffusers", "transformers", "compel", "accelerate", "gradio", "ray"]
found = [name for name in extras if importlib.util.find_spec(name) is not None]
assert not found, f"the core install has extras' modules: {found}"
print("core: none of the extras' modules is installed:", ", ".join(extras))
PY
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"  # not the checkout: the venv's own vdm_mitsuba is the one imported
vdm="$VENV/bin/vdm-mitsuba"
"$vdm" fit "$OLDPWD/scenes/ear.ply" --out ear.exr --resolution 128 --quiet
"$vdm" stamp ear.exr --on sphere --at 0 0 1 --radius 0.4 --out stamped.ply
"$vdm" pick stamped.ply --at 0 0 1 --radius 0.4 --resolution 128 --out picked.exr --quiet
test -s ear.exr && test -s picked.exr
echo "core: fit, stamp and pick made ear.exr, stamped.ply and picked.exr"
set +e
message=$("$vdm" generate "A horn" --out horn.exr 2>&1 >/dev/null)
status=$?
set -e
echo "core: generate exits $status: $message"
test "$status" -eq 2 && test "$(printf '%s\n' "$message" | wc -l)" -eq 1 && [[ "$message" == *'vdm-mitsuba[text]'* ]]
echo "core: the venv is $(du -sh "$VENV" | cut -f1) ($(du -sm "$VENV" | cut -f1) MB)"
