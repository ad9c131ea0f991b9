#!/usr/bin/env bash
# Issue 14: is Qantara's seed spread on Reacher (72.7 / 27.3 / 28.0 CEM at the cpu preset's
# lr 1e-3, where LeWM at lr 1.7e-4 gets 72.0 / 76.7 / 77.3 on the same data) a matter of the
# learning rate? Trains the suite's Reacher cell at another peak lr and scores it, and the
# shipped checkpoint of the same seed, with CEM on starts of a third collector seed (778):
# the choice is made there, never on the evaluation starts (collector seed 777).
#
#   LR=3e-4 bash benchmarks/reacher_lr.sh 22 33      # train seeds; default 22
#
# Runs and exports stay under runs/experiments (not shipped); the scores and the training
# metrics go to results/validation/. Safe to re-run: training resumes, finished scores skip.
set -euo pipefail
cd "$(dirname "$0")/.."
Q=.venv/bin/qantara
D=${DATA:-data}
R=${RESULTS:-results}
X=${RUNS:-runs}/experiments
C=${CHECKPOINTS:-checkpoints}
LR=${LR:-3e-4}
STEPS=${STEPS:-5000}
EPISODES=${EPISODES:-50}
VAL=$D/reacher-val778.h5
mkdir -p "$D" "$X" "$R/validation"
# the suite's training set (suite_run.sh's command; its collection record is not rewritten)
[ -f "$D/reacher-cpu.h5" ] || $Q collect reacher --episodes 1000 --out "$D/reacher-cpu.h5" \
  --seed 1 --policy mixed --results "$X/reacher-collect-train.json"
[ -f "$VAL" ] || $Q collect reacher --episodes 100 --out "$VAL" --seed 778 --policy random \
  --results "$X/reacher-collect-val778.json"

score() {  # CHECKPOINT NAME: CEM on the validation starts, one eval seed
  local out=$R/validation/$2-val778.json
  [ -f "$out" ] || $Q eval --checkpoint "$1" --data "$VAL" --paradigm cem --episodes "$EPISODES" \
    --seed 0 --eval-seeds 1 --latency-episodes 0 --out "$out"
}

for SEED in "${@:-22}"; do
  score "$C/reacher-cpu-s$SEED" "reacher-cpu-s$SEED"   # the suite's lr, as shipped
  NAME=reacher-lr$LR-cpu-s$SEED
  RUN=$X/$NAME
  $Q train --data "$D/reacher-cpu.h5" --preset cpu --steps "$STEPS" --seed "$SEED" \
    --train.lr "$LR" --out "$RUN" --train.keep_every 1000 --resume > "$RUN.summary.json"
  cp "$RUN.summary.json" "$R/validation/$NAME-train.json"
  cp "$RUN/metrics.csv" "$R/validation/$NAME-metrics.csv"
  # exported as the suite ships (predictor and decoder in float16), so the two compare alike
  $Q export "$RUN/$(printf 'step_%07d' "$STEPS")" --out "$X/checkpoints/$NAME" \
    --float16 predictor decoder
  score "$X/checkpoints/$NAME" "$NAME"
done
