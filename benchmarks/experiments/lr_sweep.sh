#!/usr/bin/env bash
# A baseline's cpu learning rate by a sweep on validation starts (collector seed 778, never
# the evaluation's 777), at Qantara's step budget (5000) and training seed 11, through
# validation_run.sh; every paradigm the checkpoint serves is scored (LeWM: cem; GCBC: gcbc):
#
#   bash benchmarks/experiments/lr_sweep.sh lewm pusht 5e-5 1.67e-4 5e-4
#   bash benchmarks/experiments/lr_sweep.sh gcbc pusht 3e-4 1e-3 3e-3
#
# results/experiments/validation/lr-ENV-MODEL-lrLR-cpu-s11-{train.json,metrics.csv,val778.json}.
set -euo pipefail
MODEL=$1
ENV=$2
shift 2
for LR in "$@"; do
  MODEL=$MODEL PREFIX=lr- TRAIN_ARGS="--train.lr $LR" \
    bash "$(dirname "$0")/validation_run.sh" "$ENV" "$MODEL-lr$LR"
done
