#!/usr/bin/env bash
# One entry point for a fresh machine:
#   ./run.sh demo [segment-lift demo options]   set up, run the loaded lift, record, analyse
#   ./run.sh test [pytest options]              set up, run the whole test suite
#   ./run.sh fast                               set up, run the fast tests only (no slow runs)
#   ./run.sh setup                              only create .venv and install
# Everything goes into .venv beside this file (Python 3.11: the ROS 2 Jazzy wheels need it).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"
venv="$here/.venv"

find_python() {
  for candidate in python3.11 python3; do
    if command -v "$candidate" >/dev/null 2>&1 &&
       "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      command -v "$candidate"; return 0
    fi
  done
  # pyenv keeps 3.11 outside PATH's default shims on some machines
  for candidate in "$HOME"/.pyenv/versions/3.11*/bin/python3.11; do
    [ -x "$candidate" ] && { echo "$candidate"; return 0; }
  done
  echo "Python 3.11 is required (the ROS 2 Jazzy wheels are built for it)" >&2
  return 1
}

setup() {
  if [ ! -x "$venv/bin/python" ] || [ requirements.txt -nt "$venv/.installed" ] || [ constraints.txt -nt "$venv/.installed" ] || [ setup.py -nt "$venv/.installed" ]; then
    py="$(find_python)"
    [ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
    "$venv/bin/python" -m pip install -q --upgrade pip
    "$venv/bin/python" -m pip install -q -r requirements.txt -c constraints.txt
    "$venv/bin/python" -m pip install -q --no-deps -e .
    touch "$venv/.installed"
  fi
  export PATH="$venv/bin:$PATH"
  export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:-$venv}"
  export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
  export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 90) + 5 ))}"
  export MPLBACKEND=Agg
}

command="${1:-demo}"
[ $# -gt 0 ] && shift
case "$command" in
  setup) setup ;;
  demo) setup; exec "$venv/bin/segment-lift" demo "$@" ;;
  test) setup; exec "$venv/bin/python" -m pytest -ra "$@" ;;
  fast) setup; exec "$venv/bin/python" -m pytest -ra -m "not slow" "$@" ;;
  *) echo "usage: ./run.sh demo|test|fast|setup [args]" >&2; exit 2 ;;
esac
