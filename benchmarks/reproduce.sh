#!/usr/bin/env bash
# Every file in results/, in the order it was made on the 2-core CPU machine.
# About 2.5 hours in all; each step can be run on its own.
set -euo pipefail
cd "$(dirname "$0")/.."
Q=.venv/bin/qantara
P=.venv/bin/python
mkdir -p data results

# datasets (Two-Room: the rate file, the training set, a held-out set for evaluation starts)
$Q collect tworoom --episodes 200 --out data/tworoom-200.h5 --seed 0 --results results/collect-tworoom.json
$Q collect tworoom --episodes 1000 --out data/tworoom-cpu.h5 --seed 1

# the cpu-preset Two-Room run (5000 steps of batch 64, about 50 minutes) and its curves
$Q train --data data/tworoom-cpu.h5 --preset cpu --steps 5000 --out runs/tworoom-cpu-s11 --seed 11
$P -c "from qantara.eval.plots import plot_losses; plot_losses('runs/tworoom-cpu-s11/metrics.csv', 'results/tworoom-cpu-losses.png', 'Qantara cpu preset, Two-Room, seed 11')"

# benchmarks
$P benchmarks/planning.py --presets cpu paper --repeats 3
$P benchmarks/train_throughput.py --repeats 3

# evaluation: 50 episodes x 3 eval seeds, starts and goals from the held-out set
$Q eval --checkpoint runs/tworoom-cpu-s11 --data data/tworoom-200.h5 --paradigm all \
  --episodes 50 --seed 0 --eval-seeds 3 --out results/tworoom-cpu.json --gif results/tworoom-cpu.gif
# one seed, full recompute (before) vs cached context (after)
$Q eval --checkpoint runs/tworoom-cpu-s11 --data data/tworoom-200.h5 --paradigm all \
  --episodes 50 --seed 0 --full-recompute --out results/tworoom-cpu-eval-full-recompute.json
$Q eval --checkpoint runs/tworoom-cpu-s11 --data data/tworoom-200.h5 --paradigm all \
  --episodes 50 --seed 0 --out results/tworoom-cpu-eval-cached.json

# collection rates and data statistics of the other environments
$P benchmarks/collect.py pusht --episodes 100
$P benchmarks/collect.py reacher --episodes 40
$P benchmarks/cube_render.py --episodes 2

# make demo, timed end to end (copied into results/)
$Q demo --out runs/demo
cp runs/demo/eval.json results/demo-eval.json; cp runs/demo/eval.md results/demo-eval.md
cp runs/demo/success.png results/demo-success.png

# the test suite's time (results/test-suite.json was written from this run's output)
/usr/bin/time -v bash .ci/run
