#!/usr/bin/env bash
# Every file in results/, in the order it was made on the 2-core CPU machine.
# About 1.5 hours in all; each step can be run on its own.
set -euo pipefail
cd "$(dirname "$0")/.."
Q=.venv/bin/qantara
P=.venv/bin/python
mkdir -p data results

# datasets (Two-Room: the training set, a held-out set for evaluation starts)
$Q collect tworoom --episodes 1000 --out data/tworoom-cpu.h5 --seed 1
$Q collect tworoom --episodes 300 --out data/tworoom-eval.h5 --seed 777

# the cpu-preset TwoRoom-v1 run (3000 steps of batch 64, about 25 minutes), its curves and
# the shipped weights (checkpoints/tworoom-cpu-s11: model.safetensors + config.json)
$Q train --data data/tworoom-cpu.h5 --preset cpu --steps 3000 --out runs/tworoom-cpu-s11 --seed 11
$P -c "from qantara.eval.plots import plot_losses; plot_losses('runs/tworoom-cpu-s11/metrics.csv', 'results/tworoom-cpu-losses.png', 'Qantara cpu preset, TwoRoom-v1, seed 11')"
cp runs/tworoom-cpu-s11/metrics.csv results/tworoom-cpu-metrics.csv
mkdir -p checkpoints/tworoom-cpu-s11
cp runs/tworoom-cpu-s11/step_0003000/{model.safetensors,config.json} checkpoints/tworoom-cpu-s11/

# evaluation: 50 episodes x 3 eval seeds, starts and goals from the held-out set
$Q eval --checkpoint checkpoints/tworoom-cpu-s11 --data data/tworoom-eval.h5 --paradigm all \
  --episodes 50 --seed 0 --eval-seeds 3 --out results/tworoom-cpu.json --gif results/tworoom-cpu.gif
# one seed: the reference path (full recompute, fp32) vs the default (cached, precision auto)
$Q eval --checkpoint checkpoints/tworoom-cpu-s11 --data data/tworoom-eval.h5 --paradigm all \
  --episodes 50 --seed 0 --full-recompute --plan.precision fp32 --out results/tworoom-cpu-eval-before.json
$Q eval --checkpoint checkpoints/tworoom-cpu-s11 --data data/tworoom-eval.h5 --paradigm all \
  --episodes 50 --seed 0 --out results/tworoom-cpu-eval-after.json

# benchmarks
$P benchmarks/planning.py --presets cpu paper --episodes 1 --repeats 5 --out results/planning.json
$P benchmarks/planning.py --presets cpu --episodes 10 --repeats 3 --out results/planning-lockstep.json
$P benchmarks/rows_per_call.py --rows 3000 15000 --repeats 2
$P benchmarks/compile_cpu.py --preset cpu --repeats 3
$P benchmarks/train_throughput.py --repeats 3

# the core install (no simulators): Two-Room end to end in a fresh venv
bash benchmarks/core_install.sh

# reliability: 10 SIGKILLs and resumes against an uninterrupted run; fuzzed inputs
$P benchmarks/kill_resume.py --kills 10 --steps 150 --ckpt-every 10
$P benchmarks/fuzz.py --cases 800

# collection rates and data statistics of the four environments
$P benchmarks/collect.py tworoom --episodes 200
$P benchmarks/collect.py pusht --episodes 50
$P benchmarks/collect.py pusht --episodes 100 --policy mixed
$P benchmarks/collect.py reacher --episodes 40
$P benchmarks/collect.py reacher --episodes 40 --policy random
$P benchmarks/collect.py cube --episodes 4 --render-every 5
$P benchmarks/cube_render.py --episodes 2

# make demo, timed end to end (copied into results/)
$Q demo --out runs/demo
cp runs/demo/eval.json results/demo-eval.json; cp runs/demo/eval.md results/demo-eval.md
cp runs/demo/success.png results/demo-success.png

# the test suite's time
$P benchmarks/test_suite.py
