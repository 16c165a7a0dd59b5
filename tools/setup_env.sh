#!/usr/bin/env bash
# Idempotent bootstrap of .venv/ with the verified mm stack (CPU build of torch).
#   - torch 2.13.0 (CPU wheel; see README for the CUDA route)
#   - mmcv 2.1.0 built from source with its compiled ops (MMCV_WITH_OPS=1) into a
#     wheel cache outside the repository ($MONO3D_WHEEL_CACHE), reused afterwards
#   - mmdet 3.3.0, mmdet3d 1.4.0, then this package in editable mode with [test]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${MONO3D_VENV:-$ROOT/.venv}"
WHEELS="${MONO3D_WHEEL_CACHE:-$HOME/.cache/mono3d_plugins/wheels}"
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
STAMP="$VENV/.mono3d_setup_stamp"
say() { printf '[setup %s] %s\n' "$(date +%H:%M:%S)" "$*"; }

# The stamp records the inputs of a finished setup; an unchanged repo skips everything.
want="$(cat "$ROOT/pyproject.toml" "$ROOT/tools/setup_env.sh" | sha256sum | cut -d' ' -f1)"
if [[ -f "$STAMP" && "$(cat "$STAMP")" == "$want" ]]; then
  say "environment $VENV is up to date (delete $STAMP to force a reinstall)"
  exit 0
fi

if [[ ! -x "$VENV/bin/python" ]]; then
  say "creating virtual environment $VENV with $PYTHON"
  "$PYTHON" -m venv "$VENV"
fi
PY="$VENV/bin/python"
PIP=("$PY" -m pip --disable-pip-version-check)
"${PIP[@]}" install -q --upgrade "pip<25" >/dev/null

if ! "$PY" -c 'import torch' 2>/dev/null; then
  say "installing torch==2.13.0 (CPU build)"
  "${PIP[@]}" install -q "torch==2.13.0"
fi

mkdir -p "$WHEELS"
TORCH_TAG="$("$PY" -c 'import torch; print(torch.__version__.replace("+", "_"))')"
MMCV_DIR="$WHEELS/torch-$TORCH_TAG"
if ! ls "$MMCV_DIR"/mmcv-2.1.0-*.whl >/dev/null 2>&1; then
  say "building mmcv 2.1.0 with compiled ops from source into $MMCV_DIR"
  say "this takes about 13 minutes on 2 cores and happens once per machine; compiler progress follows"
  mkdir -p "$MMCV_DIR"
  # Build tools of mmcv 2.1.0's setup.py (it imports pkg_resources, gone in setuptools 70+
  # for that use); the final install step below moves setuptools to 80.x.
  "${PIP[@]}" install -q "setuptools<70" wheel ninja psutil "numpy==1.26.4"
  tmp="$(mktemp -d)"
  MMCV_WITH_OPS=1 MAX_JOBS="${MAX_JOBS:-$(nproc)}" "${PIP[@]}" wheel --no-build-isolation \
    --no-deps -w "$tmp" "mmcv==2.1.0" -v 2>&1 | grep --line-buffered -E '^\[[0-9]+/[0-9]+\]|error|Error|Successfully' || true
  ls "$tmp"/mmcv-2.1.0-*.whl >/dev/null 2>&1 || { say "mmcv build failed"; exit 1; }
  mv "$tmp"/mmcv-2.1.0-*.whl "$MMCV_DIR"/
  rm -rf "$tmp"
fi
if ! "$PY" -c 'import mmcv, mmcv.ops; assert mmcv.__version__ == "2.1.0"' 2>/dev/null; then
  say "installing mmcv 2.1.0 from the wheel cache"
  "${PIP[@]}" install -q "$MMCV_DIR"/mmcv-2.1.0-*.whl
fi

say "installing mmdet 3.3.0, mmdet3d 1.4.0 and mono3d_plugins[test] (editable)"
# setuptools 80.x: torch 2.13 wants >= 77.0.3, mmengine's `pkg::` config lookup needs
# pkg_resources, removed in setuptools 81.
"${PIP[@]}" install -q "mmengine==0.10.7" "mmdet==3.3.0" "mmdet3d==1.4.0" -e "$ROOT[test]" \
  "numpy==1.26.4" "setuptools==80.9.0"

# mim (`mim train mmdet3d CFG`): openmim pulls openxlab, which pins setuptools~=60.2.0 and so
# downgrades it below torch 2.13's >= 77.0.3 and this package's needs; mim itself works with
# setuptools 80.9.0, so it is re-pinned right after. `pip check` may then only report
# openxlab's own pin (openxlab serves mim's dataset downloads, not train / test).
say "installing openmim 0.3.9 and re-pinning setuptools 80.9.0 (openxlab pins ~=60.2.0)"
"${PIP[@]}" install -q "openmim==0.3.9"
"${PIP[@]}" install -q "setuptools==80.9.0"
conflicts="$("${PIP[@]}" check 2>&1 | grep -v '^openxlab ' | grep -v 'No broken requirements' || true)"
if [[ -n "$conflicts" ]]; then
  say "pip check reports conflicts beyond openxlab's setuptools pin:"
  echo "$conflicts"
  exit 1
fi
"$PY" -c 'import mono3d_plugins, mmdet3d; print("mono3d_plugins", mono3d_plugins.__version__, "on mmdet3d", mmdet3d.__version__)'
echo "$want" > "$STAMP"
say "done"
