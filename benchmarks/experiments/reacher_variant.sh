#!/usr/bin/env bash
# Issue 14: what would lift Qantara's Reacher seeds 22 and 33 (CEM 27.3 / 28.0 at w_state 3
# where seed 11 reached 72.7 and LeWM 75.3 on the same data)? Trains the suite's Reacher cell
# with one change, VARIANT (a name) made by TRAIN_ARGS (extra `qantara train` flags), STEPS or
# TRAIN_EPISODES, and scores it, and the recipe it is compared with (BASE-sSEED, by default
# the shipped checkpoint of the same seed), with CEM on starts of a third collector seed
# (778): the choice is made there, never on the evaluation starts (collector seed 777).
# The w_state 1 variant, which became Reacher's recipe, was compared with the w_state 3 cells:
#
#   BASE=runs/experiments/checkpoints/reacher-wstate3-cpu VARIANT=wstate1 \
#     TRAIN_ARGS="--objective.w_state 1" bash benchmarks/experiments/reacher_variant.sh 22 33
#   VARIANT=steps10k STEPS=10000 bash benchmarks/experiments/reacher_variant.sh 22 33
#   VARIANT=ep2000 TRAIN_EPISODES=2000 bash benchmarks/experiments/reacher_variant.sh 22 33
#
# Runs and exports stay under runs/experiments (not shipped); the scores and the training
# metrics go to results/experiments/validation/. Safe to re-run: training resumes, finished scores skip.
set -euo pipefail
cd "$(dirname "$0")/../.."
Q=${QANTARA:-.venv/bin/qantara}  # the tests put a recorder here
D=${DATA:-data}
R=${RESULTS:-results}
X=${RUNS:-runs}/experiments
C=${CHECKPOINTS:-checkpoints}
BASE=${BASE:-$C/reacher-cpu}   # BASE-sSEED is scored as $(basename BASE)-sSEED
VARIANT=${VARIANT:?name the variant, e.g. VARIANT=wstate1}
read -r -a EXTRA <<< "${TRAIN_ARGS:-}"
STEPS=${STEPS:-5000}
TRAIN_EPISODES=${TRAIN_EPISODES:-1000}
EPISODES=${EPISODES:-50}
VAL=$D/reacher-val778.h5
TRAIN=$D/reacher-cpu.h5   # the suite's training set (suite_run.sh's command)
[ "$TRAIN_EPISODES" = 1000 ] || TRAIN=$D/reacher-cpu-ep$TRAIN_EPISODES.h5
mkdir -p "$D" "$X" "$R/experiments/validation"
# collection records of these files go beside the runs: the suite's own are not rewritten
[ -f "$TRAIN" ] || $Q collect reacher --episodes "$TRAIN_EPISODES" --out "$TRAIN" --seed 1 \
  --policy mixed --results "$X/$(basename "$TRAIN" .h5)-collect.json"
[ -f "$VAL" ] || $Q collect reacher --episodes 100 --out "$VAL" --seed 778 --policy random \
  --results "$X/reacher-collect-val778.json"

score() {  # CHECKPOINT NAME: CEM on the validation starts, one eval seed
  local out=$R/experiments/validation/$2-val778.json
  [ -f "$out" ] || $Q eval --checkpoint "$1" --data "$VAL" --paradigm cem --episodes "$EPISODES" \
    --seed 0 --eval-seeds 1 --latency-episodes 0 --out "$out"
}

for SEED in "${@:-22}"; do
  score "$BASE-s$SEED" "$(basename "$BASE")-s$SEED"   # the recipe compared with
  NAME=reacher-$VARIANT-cpu-s$SEED
  RUN=$X/$NAME
  $Q train --data "$TRAIN" --preset cpu --steps "$STEPS" --seed "$SEED" "${EXTRA[@]}" \
    --out "$RUN" --train.keep_every 1000 --resume > "$RUN.summary.json"
  cp "$RUN.summary.json" "$R/experiments/validation/$NAME-train.json"
  cp "$RUN/metrics.csv" "$R/experiments/validation/$NAME-metrics.csv"
  # exported as the suite ships (predictor and decoder in float16), so the two compare alike
  $Q export "$RUN/$(printf 'step_%07d' "$STEPS")" --out "$X/checkpoints/$NAME" \
    --float16 predictor decoder
  score "$X/checkpoints/$NAME" "$NAME"
done
