#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# no arguments: the whole suite (setup.cfg testpaths); e.g. `bash scripts/test.sh test/unit` for one layer
exec .venv/bin/python -m pytest -q -p no:cacheprovider "$@"
