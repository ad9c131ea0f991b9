#!/usr/bin/env bash
# Every file in results/, in the order it was made on the 2-core CPU machine.
# About 31 hours in all; each step can be run on its own. Safe to run again: every
# step overwrites its own outputs (atomically) and nothing depends on a previous run.
#
#   bash benchmarks/reproduce.sh                      # the recorded results
#   QUICK=1 RESULTS=/tmp/r DATA=/tmp/d RUNS=/tmp/runs CHECKPOINTS=/tmp/c \
#     bash benchmarks/reproduce.sh                    # every step at toy size (~12 min):
#                                                     # checks the script, not the numbers
set -euo pipefail
cd "$(dirname "$0")/.."
Q=.venv/bin/qantara
P=.venv/bin/python
R=${RESULTS:-results}
D=${DATA:-data}
RUNS=${RUNS:-runs}
C=${CHECKPOINTS:-checkpoints}
if [ "${QUICK:-0}" = 1 ]; then
  TRAIN_EPISODES=60 EVAL_EPISODES=40 STEPS=10 EPISODES=2 SEEDS=1 LATENCY=1
  REPEATS=1 LOCKSTEP=2 ROWS="300" ROW_EPISODES=5 KILLS="--kills 2 --tiny --steps 30 --ckpt-every 5"
  CASES=50 COLLECT=(4 3 3 2 2 1 1) CUBE_RENDER="--episodes 1 --steps 5"
  DEMO="--episodes 40 --steps 10 --eval-episodes 2" CURVE_AT="" CURVE_LATE="" VAL_EPISODES=10
  CURVE_SIZES="20 40"
  README_TABLE=()  # toy numbers stay out of the README
else
  TRAIN_EPISODES=1000 EVAL_EPISODES=300 STEPS=5000 EPISODES=50 SEEDS=3 LATENCY=5
  REPEATS=5 LOCKSTEP=10 ROWS="3000 15000" ROW_EPISODES=50
  KILLS="--kills 10 --steps 150 --ckpt-every 10"
  CASES=800 COLLECT=(200 50 100 40 40 10 10) CUBE_RENDER="--episodes 2" DEMO="" VAL_EPISODES=100
  README_TABLE=(--readme README.md)
  CURVE_AT="1000 3000 5000" CURVE_LATE="3000 4000 5000" CURVE_SIZES="250 500"
fi
REPEATS_SHORT=$((REPEATS < 3 ? REPEATS : 3))
CKPT=$C/tworoom-cpu-s11
mkdir -p "$D" "$R" "$RUNS"

# the environments against stable-worldmodel's own code, and the collection speed of
# each look (issue 38; the benchmark's look is every env's default)
.venv/bin/python benchmarks/data/conformance.py --out "$R/conformance.json"
.venv/bin/python benchmarks/data/look_rates.py --steps 20 --out "$R/collect-looks.json"

# the suite (issue 14): per env and seed, the datasets (training: collector seed 1;
# evaluation starts: seed 777), a cpu-preset run of $STEPS steps, all three paradigms on
# 50 episodes x 3 eval seeds, the shipped weights checkpoints/ENV-cpu-sSEED, then the table.
# Done so far: all twelve Qantara cells (4 envs x seeds 11, 22, 33; Reacher's made again at
# the end with its w_state 1 recipe) and the baselines listed in NEW_CELLS below (15-75 minutes each here: results/suite-cpu.md has every run's wall
# time). The first cells were shipped all float32 (FLOAT16=""); later ones store predictor
# and decoder in float16.
export DATA="$D" RESULTS="$R" RUNS CHECKPOINTS="$C" TRAIN_EPISODES EVAL_EPISODES \
  EPISODES SEEDS
# Reacher's cells of its first recipe (objective.w_state 3, until 2026-12-18) are kept as an
# experiment, named reacher-wstate3 (the Reacher analyses below read them); its suite cells
# are made again at the end with the recipe they led to
XR=$RUNS/experiments
XC=$XR/checkpoints
W3=(VARIANT=wstate3 "TRAIN_ARGS=--objective.w_state 3" RUNS="$XR" CHECKPOINTS="$XC")
for cell in "tworoom 11" "reacher 11" "pusht 11" "cube 11" "tworoom 22"; do
  read -r env seed <<< "$cell"
  recipe=()
  [ "$env" = reacher ] && recipe=("${W3[@]}")
  FLOAT16="" env "${recipe[@]}" bash benchmarks/suite/suite_run.sh "$env" "$seed" "$STEPS"
done
for model in lewm gcbc; do
  FLOAT16="" bash benchmarks/suite/suite_run.sh tworoom 11 "$STEPS" "$model"
done
# "ENV SEED [MODEL]": the cells shipped with float16 predictors (the baselines ship seed 11
# only: their other seeds' exports land in $C too but are not committed)
NEW_CELLS=("tworoom 33" "reacher 22 wstate3" "reacher 33 wstate3" "pusht 11 gcbc" "pusht 22" "pusht 33" "cube 22" "cube 33" "cube 11 gcbc" "reacher 11 gcbc" "reacher 11 lewm" "pusht 11 lewm" "reacher 22 lewm" "reacher 33 lewm" "pusht 22 gcbc" "reacher 22 gcbc" "reacher 33 gcbc" "tworoom 22 lewm" "tworoom 33 lewm" "tworoom 22 gcbc" "tworoom 33 gcbc" "pusht 22 lewm" "pusht 33 lewm" "pusht 33 gcbc" "cube 11 lewm" "cube 22 gcbc" "cube 22 lewm" "cube 33 lewm" "cube 33 gcbc")
for cell in "${NEW_CELLS[@]}"; do
  read -r env seed model <<< "$cell"
  if [ "$model" = wstate3 ]; then
    env "${W3[@]}" bash benchmarks/suite/suite_run.sh "$env" "$seed" "$STEPS"
  else
    bash benchmarks/suite/suite_run.sh "$env" "$seed" "$STEPS" "${model:-qantara}"
  fi
done
$P benchmarks/suite/suite_table.py --suite "$R/suite" --out "$R/suite-cpu.json" "${README_TABLE[@]}"
# what float16 storage changes, per module, on one shipped checkpoint of each env and model
# (the goal-blind paradigms only: CEM at its full budget takes minutes per module)
# (Reacher's: the w_state 3 checkpoint it was measured on, then named reacher-cpu-s11)
$P benchmarks/experiments/export_precision.py --checkpoints "$C/tworoom-cpu-s11" "$XC/reacher-wstate3-cpu-s11" \
  "$C"/{pusht,cube}-cpu-s11 \
  "$C"/tworoom-{lewm,gcbc}-cpu-s11 --paradigms bc video_inverse gcbc --threads 2 \
  --out "$R/export-precision.json"
for env in tworoom pusht cube; do  # Reacher's after its new cells, at the end
  $Q report "$RUNS/$env-cpu-s11" --eval "$R/suite/$env-cpu-s11.json" \
    --data "$D/$env-eval.h5" --out "$R/report-$env" --screenshot
  $Q rollouts --checkpoint "$C/$env-cpu-s11" --data "$D/$env-eval.h5" --out "$R/rollouts-$env.png"
done

# what limited Reacher (issue 14): SR at the suite run's kept checkpoints; model against
# planner error on the same starts for the suite's checkpoint (mixed data) and for the same
# run on expert data only (an experiment: kept out of checkpoints/ and of the suite table);
# both on starts of a third collector seed (778), where the switch to `mixed` was decided
# shellcheck disable=SC2086
$P benchmarks/experiments/learning_curve.py steps --run "$XR/reacher-wstate3-cpu-s11" --data "$D/reacher-eval.h5" \
  --at $CURVE_AT --paradigms cem --episodes $EPISODES --out "$R/curve-reacher-steps.json"
$P benchmarks/experiments/model_vs_planner.py --checkpoint "$XC/reacher-wstate3-cpu-s11" --data "$D/reacher-eval.h5" \
  --episodes $EPISODES --out "$R/model-vs-planner-reacher.json"
# seed 22, far below seed 11 with the same data and preset: the same two measurements
# shellcheck disable=SC2086
$P benchmarks/experiments/learning_curve.py steps --run "$XR/reacher-wstate3-cpu-s22" --data "$D/reacher-eval.h5" \
  --at $CURVE_LATE --paradigms cem --episodes $EPISODES --out "$R/curve-reacher-s22-steps.json"
$P benchmarks/experiments/model_vs_planner.py --checkpoint "$XC/reacher-wstate3-cpu-s22" --data "$D/reacher-eval.h5" \
  --episodes $EPISODES --out "$R/model-vs-planner-reacher-s22.json"
$P benchmarks/experiments/loss_windows.py --suite "$R/suite" --column sigreg --windows 1500:2500 4500:5000 \
  --out "$R/loss-windows.json"
for col in loss_z loss_a; do  # the weighted terms beside it (x3 state, x1 action, x0.09 SIGReg)
  $P benchmarks/experiments/loss_windows.py --suite "$R/suite" --column $col --windows 4500:5000 \
    --out "$R/loss-windows-$col.json"
done
TRAIN_POLICY=expert TRAIN_ARGS="--objective.w_state 3" RUNS="$XR" CHECKPOINTS="$XC" \
  bash benchmarks/suite/suite_run.sh reacher 11 "$STEPS"
$P benchmarks/experiments/model_vs_planner.py --checkpoint "$XC/reacher-expert-cpu-s11" \
  --data "$D/reacher-eval.h5" --episodes $EPISODES --out "$R/model-vs-planner-reacher-expert.json"
mkdir -p "$R/validation"
$Q collect reacher --episodes "$VAL_EPISODES" --out "$D/reacher-val778.h5" --seed 778 \
  --policy random --results "$R/validation/reacher-collect-val778.json"
for ck in "$XC/reacher-wstate3-cpu-s11" "$XC/reacher-expert-cpu-s11"; do
  $Q eval --checkpoint "$ck" --data "$D/reacher-val778.h5" --paradigm cem --episodes $EPISODES \
    --seed 0 --eval-seeds 1 --latency-episodes 0 --out "$R/validation/$(basename "$ck")-val778.json"
done
# SR against dataset size: seed 11 on 250 and 500 episodes of the same mixed collector
# (collector seed 1, same steps), the shipped 1000-episode seed-11 checkpoint as the last point
# shellcheck disable=SC2086
$P benchmarks/experiments/learning_curve.py data --env reacher --policy mixed --sizes $CURVE_SIZES \
  --objective.w_state 3 --steps "$STEPS" --existing "$TRAIN_EPISODES=$XC/reacher-wstate3-cpu-s11" --data "$D/reacher-eval.h5" \
  --paradigms cem --episodes $EPISODES --workdir "$RUNS/curves" --out "$R/curve-reacher-data.json"
mkdir -p "$R/curve-reacher-data"  # their logged losses, kept beside the curve
for n in $CURVE_SIZES; do
  cp "$RUNS/curves/reacher-mixed-$n-s11/metrics.csv" "$R/curve-reacher-data/reacher-mixed-$n-s11-metrics.csv"
done
$P benchmarks/experiments/loss_windows.py --suite "$R/curve-reacher-data" --column sigreg \
  --windows 1500:2500 4500:5000 --out "$R/curve-reacher-data/loss-windows.json"
# a lower cpu lr for Qantara on Reacher seed 22 (ruled out), scored on the same starts
LR=3e-4 STEPS="$STEPS" EPISODES=$EPISODES bash benchmarks/experiments/reacher_lr.sh 22
# the state-loss weight of LeWM (1 against 3) on seeds 22 and 33 against the w_state 3 cells,
# on the same starts: it became Reacher's cpu recipe (config.ENV_CPU_OVERRIDES), and the
# suite's Reacher cells are made with it at the end
BASE=$XC/reacher-wstate3-cpu VARIANT=wstate1 TRAIN_ARGS="--objective.w_state 1" STEPS="$STEPS" \
  EPISODES=$EPISODES bash benchmarks/experiments/reacher_variant.sh 22 33 11
$P benchmarks/experiments/loss_windows.py --suite "$R/validation" --column sigreg --windows 1500:2500 4500:5000 \
  --out "$R/validation/loss-windows.json"

# one seed: the reference path (full recompute, fp32) vs the default (cached, precision auto)
$Q eval --checkpoint "$CKPT" --data "$D/tworoom-eval.h5" --paradigm all \
  --episodes $EPISODES --seed 0 --latency-episodes $LATENCY --full-recompute \
  --plan.precision fp32 --out "$R/tworoom-cpu-eval-before.json"
$Q eval --checkpoint "$CKPT" --data "$D/tworoom-eval.h5" --paradigm all \
  --episodes $EPISODES --seed 0 --latency-episodes $LATENCY --out "$R/tworoom-cpu-eval-after.json"

# benchmarks
$P benchmarks/speed/planning.py --presets cpu paper --episodes 1 --repeats $REPEATS \
  --out "$R/planning.json"
# the one-query inference path against the commit before it, rounds alternating
$P benchmarks/speed/versus.py --baseline 1a54351 --rounds 3 --out "$R/planning-one-query.json" \
  -- planning.py --presets cpu paper --episodes 1 --repeats $REPEATS_SHORT
$P benchmarks/speed/versus.py --baseline db66834 --rounds 5 --out "$R/planning-joined-prefix.json" \
  -- planning.py --presets cpu paper --episodes 1 --repeats $REPEATS_SHORT
$P benchmarks/speed/planning.py --presets cpu --episodes $LOCKSTEP --repeats $REPEATS_SHORT \
  --out "$R/planning-lockstep.json"
$P benchmarks/speed/rows_per_call.py --rows $ROWS --episodes $ROW_EPISODES --repeats 2 \
  --out "$R/rows-per-call.json"
$P benchmarks/speed/compile_cpu.py --presets cpu paper --repeats $REPEATS --out "$R/compile-cpu.json"
# training speed (issue 19): the step against the commit before the fused qkv op, rounds
# alternating; the attention kernels interleaved; a whole Two-Room run against the code
# before issue 19's speed work, in alternating chunks. The *-xeon.json files are the same
# benchmarks on an Intel Xeon host with AMX (at fc93413), which this script cannot remake here
$P benchmarks/speed/train_throughput.py --baseline 52caa8e --rounds 3 --repeats $REPEATS \
  --out "$R/train-throughput.json"
$P benchmarks/speed/attention_kernels.py --repeats $REPEATS --out "$R/attention-kernels.json"
rm -rf "$RUNS/train-wall"
$P benchmarks/speed/train_wall.py --baseline 86e8a84 --data "$D/tworoom-cpu.h5" --steps "$STEPS" \
  --chunk $((STEPS / 10)) --seed 11 --runs "$RUNS/train-wall" --out "$R/tworoom-train-wall.json"
# what this CPU's fp32 matmul reaches at the paper predictor's shapes, beside that step
$P benchmarks/speed/matmul_ceiling.py --out "$R/matmul-ceiling.json"
# a trained run's step (weights, optimiser state, data) against random weights, denormals
$P benchmarks/speed/trained_step.py --run "$RUNS/experiments/reacher-lr3e-4-cpu-s22" \
  --data "$D/reacher-cpu.h5" --rounds $REPEATS_SHORT --logged "$R/suite" --out "$R/trained-step.json"
$P benchmarks/speed/bf16_training.py --data "$D/tworoom-cpu.h5" --steps $((STEPS < 300 ? 30 : 300)) \
  --out "$R/bf16-training.json" --plot "$R/bf16-training.png"

# the core install (no simulators): Two-Room end to end in a fresh venv
RESULTS="$R" bash benchmarks/install/core_install.sh

# reliability: 10 SIGKILLs and resumes against an uninterrupted run; fuzzed inputs
$P benchmarks/reliability/kill_resume.py $KILLS --out "$R/kill-resume.json"
$P benchmarks/reliability/fuzz.py --cases $CASES --out "$R/fuzz.json"

# collection rates and data statistics of the four environments
$P benchmarks/data/collect.py tworoom --episodes ${COLLECT[0]} --out "$R/collect-tworoom.json"
$P benchmarks/data/collect.py pusht --episodes ${COLLECT[1]} --out "$R/collect-pusht.json"
$P benchmarks/data/collect.py pusht --episodes ${COLLECT[2]} --policy mixed \
  --out "$R/collect-pusht-mixed.json"
$P benchmarks/data/collect.py reacher --episodes ${COLLECT[3]} --out "$R/collect-reacher.json"
$P benchmarks/data/collect.py reacher --episodes ${COLLECT[4]} --policy random \
  --out "$R/collect-reacher-random.json"
$P benchmarks/data/collect.py cube --episodes ${COLLECT[5]} --render-every 5 --out "$R/collect-cube.json"
$P benchmarks/data/collect.py cube --episodes ${COLLECT[6]} --render-every 5 --policy plan \
  --out "$R/collect-cube-plan.json"
$P benchmarks/data/cube_render.py $CUBE_RENDER --out "$R/cube-render.json"

# make demo, timed end to end (copied into results/)
$Q demo --out "$RUNS/demo" $DEMO
cp "$RUNS/demo/eval.json" "$R/demo-eval.json"; cp "$RUNS/demo/eval.md" "$R/demo-eval.md"
cp "$RUNS/demo/success.png" "$R/demo-success.png"

# the test suite's time
$P benchmarks/install/test_suite.py --out "$R/test-suite.json"

# Reacher's suite cells at its recipe since 2026-12-18 (objective.w_state 1, from its data):
# the w_state 1 variant's runs above (the same command, data, seed and steps as a suite run),
# exported and evaluated as cells; then the table and Reacher's report
for seed in 11 22 33; do
  [ -e "$RUNS/reacher-cpu-s$seed" ] || cp -r "$XR/reacher-wstate1-cpu-s$seed" "$RUNS/reacher-cpu-s$seed"
  bash benchmarks/suite/suite_run.sh reacher "$seed" "$STEPS"
done
$P benchmarks/suite/suite_table.py --suite "$R/suite" --out "$R/suite-cpu.json" "${README_TABLE[@]}"
$Q report "$RUNS/reacher-cpu-s11" --eval "$R/suite/reacher-cpu-s11.json" \
  --data "$D/reacher-eval.h5" --out "$R/report-reacher" --screenshot
$Q rollouts --checkpoint "$C/reacher-cpu-s11" --data "$D/reacher-eval.h5" --out "$R/rollouts-reacher.png"
