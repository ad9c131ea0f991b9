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
$P benchmarks/planning.py --presets cpu paper --episodes 1 --repeats 5 --out results/planning.json
$P benchmarks/planning.py --presets cpu --episodes 10 --repeats 3 --out results/planning-lockstep.json
$P benchmarks/rows_per_call.py --rows 3000 15000 --repeats 2
$P benchmarks/compile_cpu.py --preset cpu --repeats 3
$P benchmarks/train_throughput.py --repeats 3

# evaluation: 50 episodes x 3 eval seeds, starts and goals from the held-out set
$Q eval --checkpoint runs/tworoom-cpu-s11 --data data/tworoom-200.h5 --paradigm all \
  --episodes 50 --seed 0 --eval-seeds 3 --out results/tworoom-cpu.json --gif results/tworoom-cpu.gif
# one seed: the reference path (full recompute, fp32) vs the default (cached, precision auto)
$Q eval --checkpoint runs/tworoom-cpu-s11 --data data/tworoom-200.h5 --paradigm all \
  --episodes 50 --seed 0 --full-recompute --precision fp32 --out results/tworoom-cpu-eval-before.json
$Q eval --checkpoint runs/tworoom-cpu-s11 --data data/tworoom-200.h5 --paradigm all \
  --episodes 50 --seed 0 --out results/tworoom-cpu-eval-after.json
# the same with the code of commit 154bf5d (results/tworoom-cpu-eval-session-start.json: its
# JSON plus the command, written by hand from /tmp/old154-eval.json)
git worktree add /tmp/old154 154bf5d
PYTHONPATH=/tmp/old154/src $P -m qantara.cli eval --checkpoint runs/tworoom-cpu-s11 \
  --data data/tworoom-200.h5 --paradigm all --episodes 50 --seed 0 --out /tmp/old154-eval.json

# collection rates and data statistics of the other environments
$P benchmarks/collect.py pusht --episodes 100
$P benchmarks/collect.py reacher --episodes 40
$P benchmarks/cube_render.py --episodes 2

# make demo, timed end to end (copied into results/)
$Q demo --out runs/demo
cp runs/demo/eval.json results/demo-eval.json; cp runs/demo/eval.md results/demo-eval.md
cp runs/demo/success.png results/demo-success.png

# the test suite's time
$P benchmarks/test_suite.py
