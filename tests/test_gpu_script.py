"""benchmarks/speed/gpu.py, the prepared GPU check, runs here at toy size on the CPU, with the
packages a bare GPU machine lacks (simulators, tyro, hdf5plugin, gymnasium) blocked."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]
BLOCKED = ("hdf5plugin", "gymnasium", "tyro", "pymunk", "mujoco", "dm_control", "ogbench")


def test_the_gpu_script_runs_at_toy_size_without_the_optional_packages(tmp_path):
    out = tmp_path / "gpu.json"
    code = f"""
import importlib.abc, runpy, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in {BLOCKED!r}:
            raise ImportError("not on the GPU machine: " + name)
sys.meta_path.insert(0, Block())
sys.argv = ["gpu.py", "--toy", "--train-steps", "4", "--repeats", "1", "--out", {str(out)!r},
            "--compile", "--budget-s", "0"]  # past its budget: the compiled variants skipped
runpy.run_path({str(ROOT / "benchmarks" / "speed" / "gpu.py")!r}, run_name="__main__")
"""
    env = {"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "2"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=300)
    doc = json.loads(out.read_text())
    assert [t["precision"] for t in doc["training"]] == ["bf16", "fp32"]
    assert all(t["finite"] and t["step_ms_median"] > 0 for t in doc["training"])
    plan = doc["planning_batch_1"]
    assert plan["cem_iteration_eager_ms"] > 0 and plan["bc_call_eager_ms"] > 0
    assert plan["skipped_past_budget"] == ["compiled", "plan_compile"] and doc["complete"]
    assert doc["provenance"]["device"] == "cpu"
