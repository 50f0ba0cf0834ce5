#!/usr/bin/env bash
# Main job on an embedded default: set up .venv, record a synthetic matches bag (handheld-like
# trajectory, sigma 0.5 px, 100 matches per pair, ground truth), replay it through the real relpose
# node (in-process, real DDS) and print the per-pair table and the summary; writes out/report.json
# and out/replay.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-77}
mkdir -p out
rm -rf out/synth_bag
.venv/bin/relpose_synth_bag out/synth_bag "$@"
.venv/bin/relpose_replay out/synth_bag --report out/report.json --plot out/replay.png --force  # out/ is this script's own
