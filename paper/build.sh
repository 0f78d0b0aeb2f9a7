#!/usr/bin/env bash
# Rebuild the paper's table and figures from the collected result files.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pgmt.paper --results ablations/results --out paper/build --manifest ablations/manifest.yaml "$@"
