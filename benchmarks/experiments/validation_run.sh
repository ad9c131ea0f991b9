#!/usr/bin/env bash
# One recipe on validation starts: trains ENV's suite training set with TRAIN_ARGS (extra
# `qantara train` flags) for one training SEED (default 11), exports it as the suite ships
# (predictor and decoder in float16) and scores every paradigm the checkpoint serves on 50
# starts of a third collector seed (778), never the evaluation's (777):
#
#   MODEL=lewm TRAIN_ARGS="--train.lr 1e-4" bash benchmarks/experiments/validation_run.sh pusht lewm-lr1e-4
#
# The run is runs/experiments/ENV-TAG-cpu-sSEED; its summary, metrics and scores are
# results/experiments/validation/${PREFIX}ENV-TAG-cpu-sSEED-{train.json,metrics.csv,val778.json}.
# Safe to re-run: training resumes; a scored run is skipped (its run need not be here).
set -euo pipefail
cd "$(dirname "$0")/../.."
ENV=$1
TAG=$2
Q=${QANTARA:-.venv/bin/qantara}  # the tests put a recorder here
D=${DATA:-data}
R=${RESULTS:-results}/experiments/validation
X=${RUNS:-runs}/experiments
SEED=${SEED:-11}
STEPS=${STEPS:-5000}
EPISODES=${EPISODES:-50}
MODEL=${MODEL:-qantara}
read -r -a EXTRA <<< "${TRAIN_ARGS:-}"
NAME=$ENV-$TAG-cpu-s$SEED
OUT=$R/${PREFIX:-}$NAME-val778.json
[ ! -f "$OUT" ] || exit 0
RENDER=()
[ "$ENV" = cube ] && RENDER=(--render-every 5)
VAL_POLICY=()
[ "$ENV" = reacher ] && VAL_POLICY=(--policy random)  # evaluated on random-policy data
mkdir -p "$D" "$X" "$R" "${RESULTS:-results}/suite"
# the suite's training set, made by suite_run.sh's command
[ -f "$D/$ENV-cpu.h5" ] || $Q collect "$ENV" --episodes 1000 --out "$D/$ENV-cpu.h5" --seed 1 \
  "${RENDER[@]}" --results "${RESULTS:-results}/suite/$ENV-collect-train.json"
VAL=$D/$ENV-val778.h5
[ -f "$VAL" ] || $Q collect "$ENV" --episodes 100 --out "$VAL" --seed 778 "${VAL_POLICY[@]}" \
  "${RENDER[@]}" --results "$R/$ENV-collect-val778.json"
RUN=$X/$NAME
$Q train --data "$D/$ENV-cpu.h5" --preset cpu --model "$MODEL" --steps "$STEPS" --seed "$SEED" \
  --out "$RUN" --train.keep_every 1000 --resume "${EXTRA[@]}" > "$RUN.summary.json"
cp "$RUN.summary.json" "$R/${PREFIX:-}$NAME-train.json"
cp "$RUN/metrics.csv" "$R/${PREFIX:-}$NAME-metrics.csv"
CKPT=$X/checkpoints/$NAME
HALF=(--float16 predictor decoder)
[ "$MODEL" = gcbc ] && HALF=(--float16 predictor)  # GCBC has no decoder
[ -d "$CKPT" ] || $Q export "$RUN/$(printf 'step_%07d' "$STEPS")" --out "$CKPT" "${HALF[@]}"
$Q eval --checkpoint "$CKPT" --data "$VAL" --paradigm all \
  --episodes "$EPISODES" --seed 0 --eval-seeds 1 --latency-episodes 0 --out "$OUT"
