#!/usr/bin/env bash
# Fresh machine -> a full simulated study with a report:
#   1. set up .venv with phri-study,
#   2. run the HRI 2018 study with 12 simulated participants on the MuJoCo Panda
#      (recorded to sessions/sim-seed0, one MCAP per trial),
#   3. analyse it (measures, ANOVA, Tukey HSD, Cronbach's alpha, figures) and write the
#      report to reports/sim-seed0/index.html.
# Recorded data is never overwritten: if sessions/sim-seed0 already holds a finished study,
# it is analysed again as it is. Pass another seed as the first argument for a new study.
set -euo pipefail
cd "$(dirname "$0")/.."
export OPENBLAS_NUM_THREADS=1 MPLBACKEND=Agg
seed="${1:-0}"
sessions="sessions/sim-seed${seed}"
report="reports/sim-seed${seed}"
bash scripts/setup.sh
if [ -e "$sessions/participants.tsv" ]; then
  echo "$sessions already holds a recorded study; analysing it as it is"
else
  .venv/bin/phri simulate --protocol protocol/hri2018.toml --participants 12 \
    --out "$sessions" --seed "$seed" --jobs 2
fi
.venv/bin/phri report "$sessions" --out "$report" --protocol protocol/hri2018.toml
