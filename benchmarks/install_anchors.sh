#!/usr/bin/env bash
# Create the anchor (reference-implementation) virtual environment for the
# benchmarks: PyTorch + VMAS (+ BenchMARL and its torchrl), isolated from the
# project's JAX environment.
#
#   bash benchmarks/install_anchors.sh          # VMAS and BenchMARL
#   bash benchmarks/install_anchors.sh vmas     # VMAS alone (compare_anchors.py)
#
# Idempotent: a part whose pinned versions are already installed is skipped;
# nothing is installed at run time of spacemarl. The venv lives at
# benchmarks/.anchors/venv (git-ignored). Packages come from PyPI through the
# machine's pip configuration only.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$HERE/.anchors/venv"
PY="$VENV/bin/python"

WHAT="${1:-all}"
case "$WHAT" in
  all | vmas) ;;
  *)
    echo "usage: bash benchmarks/install_anchors.sh [all|vmas] (got: $WHAT)" >&2
    exit 2
    ;;
esac

# Exactly this torch: its CPU wheel is on local disk (pip's find-links), any
# other version would pull several GB of CUDA wheels. Every later install
# repeats the pin so that no dependency can move it.
TORCH_SPEC="torch==2.13.0"
VMAS_SPEC="vmas>=1.5,<1.6"
# BenchMARL 1.5.2 asks for torchrl >=0.10,<0.12 and torchvision; these are the
# newest releases inside its pins that pip resolves with torch 2.13.0
# (torchvision 0.28 is the torch-2.13 build; av <14 is BenchMARL's own pin).
BENCHMARL_SPECS=(
  "benchmarl==1.5.2"
  "torchrl==0.11.1"
  "tensordict==0.11.0"
  "torchvision==0.28.0"
  "av==13.1.0"
  "hydra-core==1.3.8"
)

report() {
  "$PY" - <<'PY'
import importlib.metadata as md
import sys

import torch

print(f"anchor venv: {sys.prefix}")
print(f"  torch {torch.__version__} (cuda: {torch.version.cuda})")
for name in ("vmas", "benchmarl", "torchrl", "tensordict", "torchvision"):
    try:
        print(f"  {name:<11} {md.version(name)}")
    except md.PackageNotFoundError:
        print(f"  {name:<11} (not installed)")
PY
}

# $1: "vmas" or "benchmarl"; exit 0 when that part's pinned versions are there.
has() {
  [ -x "$PY" ] || return 1
  "$PY" - "$1" <<'PY' 2>/dev/null
import importlib.metadata as md
import sys

want = {
    "vmas": {"torch": "2.13.0", "vmas": "1.5."},
    "benchmarl": {
        "torch": "2.13.0",
        "benchmarl": "1.5.2",
        "torchrl": "0.11.1",
        "tensordict": "0.11.0",
        "torchvision": "0.28.0",
    },
}[sys.argv[1]]
ok = all(md.version(name).split("+")[0].startswith(v) for name, v in want.items())
sys.exit(0 if ok else 1)
PY
}

need_vmas=1
need_benchmarl=0
has vmas && need_vmas=0
if [ "$WHAT" = all ] && ! has benchmarl; then
  need_benchmarl=1
fi

if [ "$need_vmas" = 0 ] && [ "$need_benchmarl" = 0 ]; then
  echo "anchor venv already set up ($WHAT), nothing to do."
  report
  exit 0
fi

if [ ! -x "$PY" ]; then
  echo "creating venv at $VENV"
  mkdir -p "$(dirname "$VENV")"
  python3 -m venv "$VENV"
  "$PY" -m pip install --upgrade --quiet pip
fi

if [ "$need_vmas" = 1 ]; then
  "$PY" -m pip install "$TORCH_SPEC"
  # Keep torch pinned while resolving vmas's dependencies.
  "$PY" -m pip install "$VMAS_SPEC" "$TORCH_SPEC"
fi

if [ "$need_benchmarl" = 1 ]; then
  "$PY" -m pip install "${BENCHMARL_SPECS[@]}" "$VMAS_SPEC" "$TORCH_SPEC"
  # The check that BenchMARL imports with this torch (torchrl's C++ extension
  # is built for another torch; its pure-Python parts are what MAPPO uses).
  "$PY" -c "import benchmarl.algorithms, benchmarl.environments, benchmarl.experiment"
fi

report
