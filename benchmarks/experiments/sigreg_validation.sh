#!/usr/bin/env bash
# SIGReg's weight at the cpu batch: the statistic is N x a weighted sum, so its pull on the
# encoder grows with the batch; the paper's 0.09 is calibrated at batch 128 and the cpu preset
# trains at 64. For each ENV, trains w_sigreg 0.09 and 0.18 at w_state 3 (one training seed,
# SEED, default 11) on the suite's training set and scores every paradigm on starts of a
# third collector seed (778), never the evaluation's (777), through validation_run.sh:
#
#   bash benchmarks/experiments/sigreg_validation.sh pusht reacher
#
# The 0.18 arm is the cpu preset's Push-T recipe (the weight this comparison chose). Runs and
# exports stay under runs/experiments; the scores, summaries and metrics go to
# results/experiments/validation/sigreg-ENV-sigregW-cpu-sSEED-*. Safe to re-run.
set -euo pipefail
HERE=$(dirname "$0")
for ENV in "${@:-pusht}"; do
  for W in 0.09 0.18; do
    PREFIX=sigreg- TRAIN_ARGS="--objective.w_state 3 --objective.w_sigreg $W" \
      bash "$HERE/validation_run.sh" "$ENV" "sigreg$W"
  done
done
