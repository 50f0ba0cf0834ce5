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
# compile the numba kernels (relpose_ros/compiled/, the robust path's too) into their on-disk cache now, so
# that no solve, test or node start pays the compilation; a no-op load (~2 s) when the cache is current
.venv/bin/python -c "from relpose_ros.core import solve_relative_pose as s; from relpose_ros.data.synthetic \
import make_instance as m; i = m(seed=0, num_points=50); [s(i.f1, i.f2, method=x) for x in ('fast', 'auto')]; \
j = m(seed=0, num_points=300, outlier_ratio=0.3); s(j.f1, j.f2, robust='ransac', focal_px=500.0)"
