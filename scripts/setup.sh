#!/usr/bin/env bash
# Create/refresh the repo-local virtual environment (.venv) with the pinned stack and this package.
# Idempotent: re-installs only when requirements.txt or setup.py changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.relpose_stamp
want=$(cat requirements.txt requirements-bench.txt setup.py setup.cfg | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r requirements.txt
  # benchmark peer (tests exercise its adapter); optional for users of the package itself
  .venv/bin/python -m pip install -q -r requirements-bench.txt
  .venv/bin/python -m pip install -q -e . 2>/dev/null
  echo "$want" > "$stamp"
fi
