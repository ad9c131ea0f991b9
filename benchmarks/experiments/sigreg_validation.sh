#!/usr/bin/env bash
# SIGReg's weight at the cpu batch: the statistic is N x a weighted sum, so its pull on the
# encoder grows with the batch; the paper's 0.09 is calibrated at batch 128 and the cpu preset
# trains at 64. For each ENV, trains w_sigreg 0.09 and 0.18 at w_state 3 (one training seed,
# SEED, default 11) on the suite's training set and scores every paradigm on starts of a
# third collector seed (778), never the evaluation's (777):
#
#   bash benchmarks/experiments/sigreg_validation.sh pusht reacher
#
# The 0.09 arm is the suite's own Push-T recipe (w_state 3 and w_sigreg 0.09 are the preset's
# values), trained with the suite's flags. Runs and exports stay under runs/experiments; the
# scores, summaries and metrics go to results/experiments/validation/sigreg-*. Safe to re-run: training
# resumes, finished scores are skipped.
set -euo pipefail
cd "$(dirname "$0")/../.."
Q=${QANTARA:-.venv/bin/qantara}
D=${DATA:-data}
R=${RESULTS:-results}
X=${RUNS:-runs}/experiments
SEED=${SEED:-11}
STEPS=${STEPS:-5000}
EPISODES=${EPISODES:-50}
mkdir -p "$D" "$X" "$R/experiments/validation" "$R/suite"
for ENV in "${@:-pusht}"; do
  RENDER=()
  [ "$ENV" = cube ] && RENDER=(--render-every 5)
  VAL_POLICY=()
  [ "$ENV" = reacher ] && VAL_POLICY=(--policy random)  # evaluated on random-policy data
  # the suite's training set, made by suite_run.sh's command
  [ -f "$D/$ENV-cpu.h5" ] || $Q collect "$ENV" --episodes 1000 --out "$D/$ENV-cpu.h5" --seed 1 \
    "${RENDER[@]}" --results "$R/suite/$ENV-collect-train.json"
  VAL=$D/$ENV-val778.h5
  [ -f "$VAL" ] || $Q collect "$ENV" --episodes 100 --out "$VAL" --seed 778 "${VAL_POLICY[@]}" \
    "${RENDER[@]}" --results "$R/experiments/validation/$ENV-collect-val778.json"
  for W in 0.09 0.18; do
    NAME=$ENV-sigreg$W-cpu-s$SEED
    RUN=$X/$NAME
    OUT=$R/experiments/validation/sigreg-$NAME-val778.json
    [ ! -f "$OUT" ] || continue  # scored already (its run need not be here any more)
    $Q train --data "$D/$ENV-cpu.h5" --preset cpu --steps "$STEPS" --seed "$SEED" --out "$RUN" \
      --objective.w_state 3 --objective.w_sigreg "$W" --train.keep_every 1000 --resume \
      > "$RUN.summary.json"
    cp "$RUN.summary.json" "$R/experiments/validation/sigreg-$NAME-train.json"
    cp "$RUN/metrics.csv" "$R/experiments/validation/sigreg-$NAME-metrics.csv"
    CKPT=$X/checkpoints/$NAME
    [ -d "$CKPT" ] || $Q export "$RUN/$(printf 'step_%07d' "$STEPS")" --out "$CKPT" \
      --float16 predictor decoder   # as the suite ships
    $Q eval --checkpoint "$CKPT" --data "$VAL" --paradigm all \
      --episodes "$EPISODES" --seed 0 --eval-seeds 1 --latency-episodes 0 --out "$OUT"
  done
done
