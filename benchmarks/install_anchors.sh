#!/usr/bin/env bash
# Create the anchor (reference-implementation) virtual environment for the
# benchmarks: PyTorch + VMAS, isolated from the project's JAX environment.
#
#   bash benchmarks/install_anchors.sh
#
# Idempotent: if the venv already has the pinned torch and a vmas 1.5.x, it
# does nothing. The venv lives at benchmarks/.anchors/venv (git-ignored).
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$HERE/.anchors/venv"
PY="$VENV/bin/python"

# Exactly this torch: its CPU wheel is on local disk (pip's find-links), any
# other version would pull several GB of CUDA wheels.
TORCH_SPEC="torch==2.13.0"
VMAS_SPEC="vmas>=1.5,<1.6"

report() {
  "$PY" - <<'PY'
import importlib.metadata as md
import torch
print(f"anchor venv: {__import__('sys').prefix}")
print(f"  torch {torch.__version__} (cuda: {torch.version.cuda})")
print(f"  vmas  {md.version('vmas')}")
PY
}

already_installed() {
  [ -x "$PY" ] || return 1
  "$PY" - <<'PY' 2>/dev/null
import importlib.metadata as md, sys
t = md.version("torch").split("+")[0]
v = md.version("vmas")
sys.exit(0 if (t == "2.13.0" and v.startswith("1.5.")) else 1)
PY
}

if already_installed; then
  echo "anchor venv already set up, nothing to do."
  report
  exit 0
fi

if [ ! -x "$PY" ]; then
  echo "creating venv at $VENV"
  mkdir -p "$(dirname "$VENV")"
  python3 -m venv "$VENV"
fi

"$PY" -m pip install --upgrade --quiet pip
"$PY" -m pip install "$TORCH_SPEC"
# Keep torch pinned while resolving vmas's dependencies.
"$PY" -m pip install "$VMAS_SPEC" "$TORCH_SPEC"

report
