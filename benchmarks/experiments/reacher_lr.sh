#!/usr/bin/env bash
# Issue 14: is Qantara's seed spread on Reacher (72.7 / 27.3 / 28.0 CEM at the cpu preset's
# lr 1e-3, where LeWM at lr 1.7e-4 gets 72.0 / 76.7 / 77.3 on the same data) a matter of the
# learning rate? The Reacher variant at another peak lr, scored on collector-seed-778 starts
# (benchmarks/experiments/reacher_variant.sh says how).
#
# Measured at Reacher's recipe of the time (objective.w_state 3), so it keeps that weight and
# compares with those cells (kept under runs/experiments/checkpoints, not shipped).
#
#   LR=3e-4 bash benchmarks/experiments/reacher_lr.sh 22 33      # train seeds; default 22
set -euo pipefail
LR=${LR:-3e-4}
export BASE=${BASE:-${RUNS:-runs}/experiments/checkpoints/reacher-wstate3-cpu}
VARIANT=lr$LR TRAIN_ARGS="--train.lr $LR --objective.w_state 3" \
  exec bash "$(dirname "$0")/reacher_variant.sh" "$@"
