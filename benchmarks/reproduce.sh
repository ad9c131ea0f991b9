#!/usr/bin/env bash
# Every file under results/ outside results/archive/, by the benchmark group that makes it
# (results/README.md says what each shows). Each step can be run on its own and overwrites
# only its own outputs (atomically). Comparisons against a recorded commit run that commit's
# code for both sides (--after), so they remake what the file recorded. Files made on
# another kind of host (the *-xeon.json files, bf16 training) are remade only on such a host.
#
#   bash benchmarks/reproduce.sh                      # the recorded results
#   QUICK=1 RESULTS=/tmp/r DATA=/tmp/d RUNS=/tmp/runs CHECKPOINTS=/tmp/c \
#     bash benchmarks/reproduce.sh                    # every step at toy size: checks the
#                                                     # script, not the numbers
#
# Each line "# makes: PATTERN" names what the step below it writes (tests/test_results.py
# checks that every results file the README and docs cite is made here).
set -euo pipefail
cd "$(dirname "$0")/.."
Q=.venv/bin/qantara
P=.venv/bin/python
R=${RESULTS:-results}
D=${DATA:-data}
RUNS=${RUNS:-runs}
C=${CHECKPOINTS:-checkpoints}
if [ "${QUICK:-0}" = 1 ]; then
  TRAIN_EPISODES=60 EVAL_EPISODES=40 STEPS=10 EPISODES=2 SEEDS=1 REPEATS=1
  KILLS="--kills 2 --tiny --steps 30 --ckpt-every 5" CASES=50 COLLECT=(4 3 2 2 1 1)
  README_TABLE=()  # toy numbers stay out of the README
  export ALLOW_DIRTY=1  # a toy run records nothing that is kept
else
  TRAIN_EPISODES=1000 EVAL_EPISODES=300 STEPS=5000 EPISODES=50 SEEDS=3 REPEATS=5
  KILLS="--kills 10 --steps 150 --ckpt-every 10" CASES=800 COLLECT=(200 50 40 40 10 10)
  README_TABLE=(--readme README.md)
fi
REPEATS_SHORT=$((REPEATS < 3 ? REPEATS : 3))
mkdir -p "$D" "$R"/{data,speed,reliability,install,experiments,suite} "$RUNS"
export DATA="$D" RESULTS="$R" RUNS CHECKPOINTS="$C" TRAIN_EPISODES EVAL_EPISODES EPISODES SEEDS

# --- data: the environments against the benchmark's own code, collection speed and figures
# makes: results/data/conformance.json
$P benchmarks/data/conformance.py --out "$R/data/conformance.json"
# makes: results/data/collect-looks.json
$P benchmarks/data/look_rates.py --steps 20 --out "$R/data/collect-looks.json"
# makes: results/data/collect-*.json
$P benchmarks/data/collect.py tworoom --episodes "${COLLECT[0]}" --out "$R/data/collect-tworoom.json"
$P benchmarks/data/collect.py pusht --episodes "${COLLECT[1]}" --out "$R/data/collect-pusht.json"
$P benchmarks/data/collect.py reacher --episodes "${COLLECT[2]}" --out "$R/data/collect-reacher.json"
$P benchmarks/data/collect.py reacher --episodes "${COLLECT[3]}" --policy random \
  --out "$R/data/collect-reacher-random.json"
$P benchmarks/data/collect.py cube --episodes "${COLLECT[4]}" --render-every 5 \
  --out "$R/data/collect-cube.json"
$P benchmarks/data/collect.py cube --episodes "${COLLECT[5]}" --render-every 5 --policy plan \
  --out "$R/data/collect-cube-plan.json"

# --- data: LeRobot's own package opens our export (a side environment with its pinned torch)
# makes: results/data/lerobot-roundtrip.json
[ "${QUICK:-0}" = 1 ] || bash benchmarks/data/lerobot_side_env.sh

# --- experiments: SIGReg's weight at the cpu batch, chosen on validation starts (seed 778)
# makes: results/experiments/validation/*
STEPS="$STEPS" EPISODES="$EPISODES" bash benchmarks/experiments/sigreg_validation.sh pusht
# the baselines' cpu learning rates, 3 points each on the same kind of starts (Two-Room)
STEPS="$STEPS" EPISODES="$EPISODES" bash benchmarks/experiments/lr_sweep.sh lewm tworoom 5e-5 1.67e-4 5e-4
STEPS="$STEPS" EPISODES="$EPISODES" bash benchmarks/experiments/lr_sweep.sh gcbc tworoom 3e-4 1e-3 3e-3

# --- the suite: 4 environments x train seeds 11, 22, 33, each cell's data, run, shipped
# weights and evaluation (50 episodes x 3 eval seeds), Qantara's cells first, then the
# baselines' (LeWM planned by CEM, GCBC) on the same data and starts; then the table
# makes: results/suite/*
for model in qantara lewm gcbc; do
  for env in tworoom pusht cube reacher; do
    for seed in 11 22 33; do
      bash benchmarks/suite/suite_run.sh "$env" "$seed" "$STEPS" "$model"
    done
  done
done
# makes: results/suite-cpu.json results/suite-cpu.md
$P benchmarks/suite/suite_table.py --suite "$R/suite" --out "$R/suite-cpu.json" "${README_TABLE[@]}"

# --- experiments on the suite's checkpoints: goal-aware BC against CEM and BC
# makes: results/experiments/validation/precision-pusht-cpu-s11-cem*-val778.json
# CEM's predictor in bf16 against fp32 on the same validation starts, the suite's Push-T
# seed-11 weights (with eval-wall-pusht.json below: why auto stays fp32 on AVX512-BF16 CPUs);
# bf16 as today's code runs it, the state head's delta added to the fp32 anchor (the bf16
# run before that change is results/archive/former-envs/precision-pusht-cpu-s11-cembf16-val778.json)
$Q eval --checkpoint "$C/pusht-cpu-s11" --data "$D/pusht-val778.h5" --paradigm all \
  --episodes "$EPISODES" --seed 0 --eval-seeds 1 --latency-episodes 0 --plan.precision fp32 \
  --out "$R/experiments/validation/precision-pusht-cpu-s11-cemfp32-val778.json"
$Q eval --checkpoint "$C/pusht-cpu-s11" --data "$D/pusht-val778.h5" --paradigm cem \
  --episodes "$EPISODES" --seed 0 --eval-seeds 1 --latency-episodes 0 --plan.precision bf16 \
  --out "$R/experiments/validation/precision-pusht-cpu-s11-cembf16anchor-val778.json"
# makes: results/experiments/goal-aware.json results/experiments/goal-aware.png
$P benchmarks/experiments/goal_aware.py --checkpoint "$C/{env}-cpu-s{seed}" \
  --data "$D/{env}-eval.h5" --episodes "$EPISODES" --eval-seeds "$SEEDS" \
  --out "$R/experiments/goal-aware.json" --plot "$R/experiments/goal-aware.png"

# --- the learning curves of missed targets (Push-T, Cube, Reacher), at a suite run's kept checkpoints
CURVE_AT=(--at 1000 2000 3000 5000)
[ "${QUICK:-0}" = 1 ] && CURVE_AT=()  # a toy run keeps only its last step
# makes: results/experiments/curve-pusht-steps.json results/experiments/curve-pusht-steps.png
# makes: results/experiments/curve-cube-steps.json results/experiments/curve-cube-steps.png
for env in pusht cube; do
  $P benchmarks/experiments/learning_curve.py steps --run "$RUNS/$env-cpu-s11" "${CURVE_AT[@]}" \
    --data "$D/$env-eval.h5" --episodes "$EPISODES" --out "$R/experiments/curve-$env-steps.json"
done
# Reacher's target is CEM's alone (BC and video-inverse sit near the random policy, as in the paper)
# makes: results/experiments/curve-reacher-steps.json results/experiments/curve-reacher-steps.png
$P benchmarks/experiments/learning_curve.py steps --run "$RUNS/reacher-cpu-s33" "${CURVE_AT[@]}" \
  --data "$D/reacher-eval.h5" --episodes "$EPISODES" --paradigms cem \
  --out "$R/experiments/curve-reacher-steps.json"

# --- the paper's ablations: the training recipes, then the K sweeps on the suite's own
# checkpoints (benchmarks/experiments/ablations.yaml), and the tables beside the paper's
# makes: results/experiments/ablations/*
SWEEP_SIZE=()
[ "${QUICK:-0}" = 1 ] && SWEEP_SIZE=(--steps "$STEPS" --episodes "$EPISODES" --eval-seeds 1)
SUITE="$R/suite" SUITE_CHECKPOINTS="$C" CHECKPOINTS="$RUNS/ablations/checkpoints" \
  $P benchmarks/experiments/sweep.py benchmarks/experiments/ablations.yaml \
  --results "$R/experiments/ablations" "${SWEEP_SIZE[@]}"
# makes: results/ablations-cpu.json results/ablations-cpu.md
$P benchmarks/experiments/ablation_table.py --suite "$R/suite" \
  --results "$R/experiments/ablations" --out "$R/ablations-cpu.json"

# --- speed (needs data/tworoom-cpu.h5, which the suite's Two-Room cells collect)
# makes: results/speed/planning.json
$P benchmarks/speed/planning.py --presets cpu paper --episodes 1 --repeats "$REPEATS_SHORT" \
  --out "$R/speed/planning.json"
# makes: results/speed/planning-one-query.json
$P benchmarks/speed/versus.py --baseline 1a54351 --after bf33f44 --rounds 3 \
  --out "$R/speed/planning-one-query.json" \
  -- planning.py --presets cpu paper --episodes 1 --repeats "$REPEATS_SHORT"
# makes: results/speed/planning-joined-prefix.json
$P benchmarks/speed/versus.py --baseline db66834 --after 3937bc0 --rounds 5 \
  --out "$R/speed/planning-joined-prefix.json" \
  -- planning.py --presets cpu paper --episodes 1 --repeats "$REPEATS_SHORT"
# makes: results/speed/compile-cpu.json
$P benchmarks/speed/compile_cpu.py --presets cpu paper --repeats "$REPEATS" \
  --out "$R/speed/compile-cpu.json"
# makes: results/speed/train-throughput.json
$P benchmarks/speed/train_throughput.py --baseline 52caa8e --after e809bc4 --rounds 3 \
  --repeats "$REPEATS" --out "$R/speed/train-throughput.json"
# makes: results/speed/attention-kernels.json
$P benchmarks/speed/attention_kernels.py --repeats "$REPEATS" --out "$R/speed/attention-kernels.json"
# makes: results/speed/tworoom-train-wall.json results/speed/tworoom-train-wall.png
rm -rf "$RUNS/train-wall"
$P benchmarks/speed/train_wall.py --baseline 86e8a84 --after c893cb6 --data "$D/tworoom-cpu.h5" \
  --steps "$STEPS" --chunk $((STEPS / 10)) --seed 11 --runs "$RUNS/train-wall" \
  --out "$R/speed/tworoom-train-wall.json"
# makes: results/speed/step-parts.json
$P benchmarks/speed/step_parts.py --data "$D/pusht-cpu.h5" --repeats "$REPEATS" \
  --out "$R/speed/step-parts.json"
# makes: results/speed/encoder-layers.json
$P benchmarks/speed/encoder_layers.py --repeats 9 --out "$R/speed/encoder-layers.json"
if grep -q amx_bf16 /proc/cpuinfo 2>/dev/null; then  # an Intel host with AMX (bf16 units)
  # makes: results/speed/planning-xeon.json results/speed/train-throughput-xeon.json
  $P benchmarks/speed/planning.py --presets cpu paper --episodes 1 --repeats "$REPEATS_SHORT" \
    --out "$R/speed/planning-xeon.json"
  $P benchmarks/speed/train_throughput.py --baseline 86e8a84 --after fc93413 \
    --repeats "$REPEATS" --out "$R/speed/train-throughput-xeon.json"
  # makes: results/speed/bf16-training.json results/speed/bf16-training.png
  $P benchmarks/speed/bf16_training.py --data "$D/tworoom-cpu.h5" \
    --steps $((STEPS < 300 ? 30 : 300)) --out "$R/speed/bf16-training.json" \
    --plot "$R/speed/bf16-training.png"
elif grep -q avx512_bf16 /proc/cpuinfo 2>/dev/null; then  # an AMD EPYC with AVX512-BF16
  # makes: results/speed/matmul-ceiling-epyc-bf16.json results/speed/planning-epyc-bf16.json
  # (results/archive/former-envs/bf16-training-epyc-bf16.* were made before Float32GroupNorm)
  # makes: results/speed/bf16-training-epyc-bf16-gn32.json results/speed/bf16-training-epyc-bf16-gn32.png
  $P benchmarks/speed/bf16_training.py --data "$D/pusht-cpu.h5" \
    --steps $((STEPS < 300 ? 30 : 300)) --out "$R/speed/bf16-training-epyc-bf16-gn32.json" \
    --plot "$R/speed/bf16-training-epyc-bf16-gn32.png"
  # a whole Push-T cpu run at bf16 autocast against 05dc036's (the speed issue's baseline,
  # its default fp32 recipe), alternating chunks; then the bf16 run scored on the validation
  # starts as validation_run.sh scores a recipe (against sigreg-pusht-sigreg0.18-cpu-s11, fp32)
  # makes: results/speed/train-wall-pusht.json results/speed/train-wall-pusht.png
  rm -rf "$RUNS/train-wall-pusht"
  $P benchmarks/speed/train_wall.py --baseline 05dc036 --after e73ac45 \
    --after-args="--train.precision bf16 --train.keep_every 1000" --data "$D/pusht-cpu.h5" \
    --steps "$STEPS" --chunk $((STEPS / 10)) --seed 11 --runs "$RUNS/train-wall-pusht" \
    --out "$R/speed/train-wall-pusht.json"
  mkdir -p "$RUNS/experiments"
  ln -sfn "$(realpath "$RUNS/train-wall-pusht/after")" "$RUNS/experiments/pusht-bf16train-cpu-s11"
  PREFIX=precision- STEPS="$STEPS" EPISODES="$EPISODES" TRAIN_ARGS="--train.precision bf16" \
    bash benchmarks/experiments/validation_run.sh pusht bf16train
  # every run's final-window loss terms: the bf16 run against the suite's fp32 seeds
  # makes: results/experiments/loss-windows-final.json
  $P benchmarks/experiments/loss_windows.py --suite "$R/suite" "$R/experiments/validation" \
    --column loss loss_z loss_a sigreg --windows 4500:5000 \
    --out "$R/experiments/loss-windows-final.json"
  # makes: results/speed/groupnorm-autocast.json
  $P benchmarks/speed/groupnorm_autocast.py --repeats "$REPEATS_SHORT" \
    --out "$R/speed/groupnorm-autocast.json"
  $P benchmarks/speed/matmul_ceiling.py --out "$R/speed/matmul-ceiling-epyc-bf16.json"
  $P benchmarks/speed/planning.py --presets cpu paper --episodes 1 --repeats "$REPEATS_SHORT" \
    --out "$R/speed/planning-epyc-bf16.json"
  # a Push-T cell's whole evaluation before (7968ad6: auto = fp32 CEM on this CPU) and after
  # (99d2a78: auto = bf16 CEM) the precision change, on the suite's seed-11 weights
  # makes: results/speed/eval-wall-pusht.json
  $P benchmarks/speed/eval_wall.py --checkpoint "$C/pusht-cpu-s11" --data "$D/pusht-eval.h5" \
    --baseline 7968ad6 --after 99d2a78 --seeds "$SEEDS" --episodes "$EPISODES" \
    --out "$R/speed/eval-wall-pusht.json"
else  # AVX2 only: fp32
  # makes: results/speed/matmul-ceiling.json
  $P benchmarks/speed/matmul_ceiling.py --out "$R/speed/matmul-ceiling.json"
fi

# --- reliability: SIGKILLs and resumes against an uninterrupted run; fuzzed inputs
# makes: results/reliability/kill-resume.json
# shellcheck disable=SC2086
$P benchmarks/reliability/kill_resume.py $KILLS --out "$R/reliability/kill-resume.json"
# makes: results/reliability/fuzz.json
$P benchmarks/reliability/fuzz.py --cases "$CASES" --out "$R/reliability/fuzz.json"

# --- install: the core install (no simulators) end to end; the test suite's time
# makes: results/install/core-install.json
RESULTS="$R" bash benchmarks/install/core_install.sh
# makes: results/install/test-suite.json
$P benchmarks/install/test_suite.py --out "$R/install/test-suite.json"
