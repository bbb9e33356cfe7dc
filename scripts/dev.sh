#!/usr/bin/env bash
# Set-up and entry points: creates .venv from the lock file if it is missing, then runs a job.
#   bash scripts/dev.sh demo   — the quick rover-rewards reproduction (progress bar, report)
#   bash scripts/dev.sh test   — ruff, mypy and the whole test suite
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
PY=${PYTHON:-python3}
VENV="$ROOT/.venv"
STAMP="$VENV/.spacemarl-installed"

# JAX's persistent compilation cache: later runs and CI reuse compiled programs.
export JAX_COMPILATION_CACHE_DIR="${JAX_COMPILATION_CACHE_DIR:-$HOME/.cache/spacemarl/jax}"
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="${JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS:-0.5}"
export MPLBACKEND=Agg

setup() {
  if ! "$PY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)'; then
    echo "spacemarl needs Python >= 3.11 (found $("$PY" --version 2>&1))" >&2
    exit 1
  fi
  if [ ! -x "$VENV/bin/python" ]; then
    "$PY" -m venv "$VENV"
  fi
  local want
  want=$(cat requirements.lock pyproject.toml | sha256sum | cut -d' ' -f1)
  if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$want" ]; then
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
    "$VENV/bin/python" -m pip install --quiet -r requirements.lock
    "$VENV/bin/python" -m pip install --quiet --no-deps --no-build-isolation -e .
    echo "$want" > "$STAMP"
  fi
}

case "${1:-}" in
  demo)
    setup
    shift
    exec "$VENV/bin/spacemarl" reproduce rover-rewards --quick "$@"
    ;;
  test)
    setup
    shift
    "$VENV/bin/ruff" check src tests benchmarks
    "$VENV/bin/ruff" format --check src tests benchmarks
    "$VENV/bin/mypy"
    exec "$VENV/bin/pytest" -n 2 "$@"
    ;;
  setup)
    setup
    ;;
  *)
    echo "usage: bash scripts/dev.sh demo|test|setup" >&2
    exit 2
    ;;
esac
