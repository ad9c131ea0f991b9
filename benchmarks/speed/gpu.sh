#!/usr/bin/env bash
# The prepared GPU check, for a lent machine with nothing but its own PyTorch:
#   run(command="bash benchmarks/speed/gpu.sh $OUT/gpu.json", timeout_s=540)
# then copy the returned gpu.json to results/speed/gpu.json and commit it. Under 8 minutes on
# one H100: the paper preset trained 200 steps in bf16 and in fp32 (step time, memory),
# one CEM iteration and one BC call at batch 1, eager, under torch.compile
# (mode="reduce-overhead": CUDA graphs) and with plan.compile (the library's compiled
# blocks). The JSON is rewritten after each measurement, so a run cut short still
# returns what it measured ("complete": false). Needs no package beyond torch, numpy,
# safetensors and h5py (it imports no simulator, no tyro, no hdf5plugin).
set -euo pipefail
cd "$(dirname "$0")/../.."
export PYTHONPATH="src${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv || true
timeout 480 python3 benchmarks/speed/gpu.py --compile --train-steps 200 --out "${1:-results/speed/gpu.json}"
