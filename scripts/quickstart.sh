#!/usr/bin/env bash
# Set up the environment, run a short evolution with the default (paper) settings, and write its
# results, a report with plots, and a video of the best creature into runs/quickstart/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
OUT=${1:-runs/quickstart}
.venv/bin/rem2d-mj evolve --encoding direct --population 40 --generations 25 --seed 0 \
  --overwrite -o "$OUT/run" --video "$OUT/best.mp4"
.venv/bin/rem2d-mj report "$OUT/run" -o "$OUT/report"
echo "results: $OUT/run   plots: $OUT/report/index.html   video: $OUT/best.mp4"
