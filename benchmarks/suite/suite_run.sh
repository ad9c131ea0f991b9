#!/usr/bin/env bash
# One cell of the cpu-scale suite: ENV's datasets when missing (training set: collector
# seed 1; evaluation starts and goals: seed 777, Reacher's from the random-action collector
# as LeWM evaluates it), one training run with SEED, the evaluation of all three paradigms
# (50 episodes x 3 eval seeds) and the shipped weights checkpoints/ENV-cpu-sSEED.
#
#   bash benchmarks/suite/suite_run.sh ENV SEED [STEPS] [MODEL]   # ENV: tworoom pusht cube reacher
#                                                           # MODEL: qantara (default) lewm gcbc
#   TRAIN_POLICY=mixed bash benchmarks/suite/suite_run.sh reacher 11  # another training collector
#
# Every env trains on its default collector (`qantara collect --help`); Reacher's is the
# expert with action noise 0.2, as the benchmark's. Reacher's recipe also weighs the state
# loss 1, not 3 (config.ENV_CPU_OVERRIDES, which `qantara train` picks from the data's env).
#
# Safe to run again: collection is skipped when the file exists (a killed one resumes from
# its finished shards), training resumes from the run's last checkpoint, export and
# evaluation replace their outputs atomically.
set -euo pipefail
cd "$(dirname "$0")/../.."
ENV=$1
SEED=$2
STEPS=${3:-5000}
MODEL=${4:-qantara}
SUITE_POLICY=""   # the env's default collector
# TRAIN_POLICY names another training collector (an experiment, e.g. reacher `mixed`, the
# former recipe): its data and run are named ENV-POLICY, and the suite table leaves them out
TRAIN_POLICY=${TRAIN_POLICY:-$SUITE_POLICY}
TRAIN=$ENV-cpu    # the training file
TAG=$ENV          # what names the run and the checkpoint
if [ "$TRAIN_POLICY" != "$SUITE_POLICY" ]; then TRAIN=$ENV-$TRAIN_POLICY; TAG=$ENV-$TRAIN_POLICY; fi
# VARIANT names a change to the recipe made by TRAIN_ARGS (extra `qantara train` flags), as
# the Reacher cells made at w_state 3 before its recipe changed were:
#   VARIANT=wstate3 TRAIN_ARGS="--objective.w_state 3" bash benchmarks/suite/suite_run.sh reacher 11
# named ENV-VARIANT, and left out of the suite table (a changed recipe never takes a suite
# cell's name; a cell named by its TRAIN_POLICY needs no VARIANT)
VARIANT=${VARIANT:-}
read -r -a EXTRA <<< "${TRAIN_ARGS:-}"
[ -z "$VARIANT" ] || TAG=$TAG-$VARIANT
if [ ${#EXTRA[@]} -gt 0 ] && [ "$TAG" = "$ENV" ]; then
  echo "suite_run.sh: TRAIN_ARGS changes the recipe; name the change with VARIANT=..." >&2
  exit 2
fi
[ "$MODEL" = qantara ] || TAG=$TAG-$MODEL
NAME=$TAG-cpu-s$SEED
Q=${QANTARA:-.venv/bin/qantara}  # the tests put a recorder here
D=${DATA:-data}
R=${RESULTS:-results}
# RESULT_PATH_ONLY=1: print the cell's evaluation JSON and stop (suite_queue.sh's skip test,
# so that the cell's name is made in this one place)
if [ -n "${RESULT_PATH_ONLY:-}" ]; then echo "$R/suite/$NAME.json"; exit 0; fi
# a cell records the code that made it: refused from uncommitted code (src, benchmarks, the
# build files) unless ALLOW_DIRTY=1, and then marked dirty in the tables
${PYTHON:-.venv/bin/python} -m qantara.provenance --require-clean
RUNS=${RUNS:-runs}
C=${CHECKPOINTS:-checkpoints}
TRAIN_EPISODES=${TRAIN_EPISODES:-1000}
EVAL_EPISODES=${EVAL_EPISODES:-300}
EPISODES=${EPISODES:-50}
SEEDS=${SEEDS:-3}
EVAL_POLICY=()
[ "$ENV" = reacher ] && EVAL_POLICY=(--policy random)
# Cube's cost is rendering (ENVS.md): draw only the rows clips with frameskip 5 read
RENDER=()
[ "$ENV" = cube ] && RENDER=(--render-every 5)
mkdir -p "$D" "$R/suite" "$RUNS"
POLICY=()
[ -z "$TRAIN_POLICY" ] || POLICY=(--policy "$TRAIN_POLICY")
[ -f "$D/$TRAIN.h5" ] || $Q collect "$ENV" --episodes "$TRAIN_EPISODES" --out "$D/$TRAIN.h5" \
  --seed 1 "${RENDER[@]}" "${POLICY[@]}" --results "$R/suite/${TRAIN%-cpu}-collect-train.json"
[ -f "$D/$ENV-eval.h5" ] || $Q collect "$ENV" --episodes "$EVAL_EPISODES" --out "$D/$ENV-eval.h5" \
  --seed 777 "${EVAL_POLICY[@]}" "${RENDER[@]}" --results "$R/suite/$ENV-collect-eval.json"

RUN=$RUNS/$NAME
CKPT=$C/$NAME
$Q train --data "$D/$TRAIN.h5" --preset cpu --model "$MODEL" --steps "$STEPS" --seed "$SEED" --out "$RUN" \
  --train.keep_every 1000 --resume "${EXTRA[@]}" > "$RUN.summary.json"
cp "$RUN.summary.json" "$R/suite/$NAME-train.json"  # its wall time, for the suite table
# the shipped weights, evaluated as shipped: predictor (and decoder) stored in float16, the
# encoder in float32 (results/archive/former-envs/export-precision.json: float16 rounding moves the encoder's
# latents far more than the predictor's outputs). FLOAT16="" ships all float32, as the
# first cells were.
FLOAT16=${FLOAT16-predictor decoder}
[ "$MODEL" = gcbc ] && FLOAT16=${FLOAT16/ decoder/}  # GCBC has no decoder
HALF=()
[ -z "$FLOAT16" ] || HALF=(--float16 $FLOAT16)
$Q export "$RUN/$(printf 'step_%07d' "$STEPS")" --out "$CKPT" "${HALF[@]}"
cp "$RUN/metrics.csv" "$R/suite/$NAME-metrics.csv"
# PLAN_PRECISION names the predictor's inference precision (default: the checkpoint's `auto`:
# bf16 CEM on CUDA and AMX CPUs, fp32 elsewhere). PLAN_PRECISION=bf16 runs CEM 1.7x faster on
# an AVX512-BF16 EPYC, not shown level with fp32 there (docs/speed.md, Planning): a cell so
# made names its precision and compares only with cells of the same precision
PRECISION=()
[ -z "${PLAN_PRECISION:-}" ] || PRECISION=(--plan.precision "$PLAN_PRECISION")
$Q eval --checkpoint "$CKPT" --data "$D/$ENV-eval.h5" --paradigm all --episodes "$EPISODES" \
  --seed 0 --eval-seeds "$SEEDS" --latency-episodes 5 --out "$R/suite/$NAME.json" \
  --gif "$R/suite/$NAME.gif" "${PRECISION[@]}"
# the shipped checkpoint's model card lists what its evaluation measured
$Q card "$CKPT" --metrics "$R/suite/$NAME.json"
