#!/usr/bin/env bash
# fem-grains launcher: creates the virtual environment on first use, then
#   bash run.sh            runs the main job on the embedded default (fem-grains run default)
#   bash run.sh test       runs the whole test suite (serial, then 2 MPI ranks)
#   bash run.sh fem-grains ARGS...   runs the command line inside the environment
set -euo pipefail
cd "$(dirname "$0")"
VENV=.venv

find_python() {
  # Python >= 3.12 is required by the dolfinx-solver-real wheel.
  local c
  for c in "${PYTHON:-}" python3.12 python3.13 python3 /root/.pyenv/versions/3.12*/bin/python3.12 \
           /usr/local/bin/python3.12 /usr/bin/python3.12; do
    [ -n "$c" ] || continue
    if "$c" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1; then
      echo "$c"; return 0
    fi
  done
  return 1
}

ensure_env() {
  local stamp="$VENV/.fem-grains-installed"
  if [ -x "$VENV/bin/python" ] && [ -f "$stamp" ] && [ "$stamp" -nt pyproject.toml ]; then
    return 0
  fi
  if [ ! -x "$VENV/bin/python" ]; then
    local py
    if ! py=$(find_python); then
      echo "run.sh: no Python >= 3.12 found (tried python3.12, python3.13, python3, pyenv's 3.12)." >&2
      echo "run.sh: install Python 3.12 (e.g. 'pyenv install 3.12') or set PYTHON=/path/to/python3.12." >&2
      exit 1
    fi
    echo "run.sh: creating $VENV with $py" >&2
    "$py" -m venv "$VENV"
  fi
  echo "run.sh: installing fem-grains and its dependencies into $VENV" >&2
  "$VENV/bin/python" -m pip install --quiet --upgrade pip >&2
  "$VENV/bin/python" -m pip install --quiet -e ".[test]" >&2
  touch "$stamp"
}

ensure_env
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$PWD/.numba_cache}"
cmd="${1:-main}"
case "$cmd" in
  main)
    # The main job on the embedded default: the image-to-stress pipeline of the shipped scene
    # `default` (synthetic sand image -> segmentation -> meshes -> oedometer -> stresses in every
    # grain). Each run gets its own folder, so earlier results are never overwritten.
    out="out/default-$(date +%Y%m%d-%H%M%S)"
    mkdir -p out
    echo "run.sh: fem-grains run default --out $out" >&2
    exec "$VENV/bin/fem-grains" run default --out "$out"
    ;;
  test)
    shift || true
    "$VENV/bin/python" -m pytest -q --ignore=tests/mpi "$@"
    # 2-rank tests: every rank runs pytest; rank 0 prints to the terminal, the others to a log
    # (bounded in time: a rank that fails alone would leave the other waiting in a collective)
    timeout 1200 "$VENV/bin/mpirun" -n 2 bash -c '
      if [ "${PMI_RANK:-0}" = 0 ]; then exec "$0" -m pytest -q -p no:cacheprovider tests/mpi
      else exec "$0" -m pytest -q -p no:cacheprovider tests/mpi > "${TMPDIR:-/tmp}/fem-grains-mpi-rank$PMI_RANK.log" 2>&1
      fi' "$VENV/bin/python"
    ;;
  fem-grains)
    shift
    exec "$VENV/bin/fem-grains" "$@"
    ;;
  *)
    echo "usage: bash run.sh [main|test|fem-grains ARGS...]" >&2
    exit 2
    ;;
esac
