"""benchmarks/speed/matmul_ceiling.py: every shape timed in both precisions, flops counted right."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
SCRIPT = ROOT / "benchmarks" / "speed" / "matmul_ceiling.py"


def test_every_shape_is_timed_in_fp32_and_bf16_with_its_flops(tmp_path):
    out = tmp_path / "ceiling.json"
    args = ["--out", str(out), "--scale", "0.02", "--repeats", "1", "--threads", "1"]
    args += ["--predictor-repeats", "0", "--bf16"]  # the paper predictor is too large here
    subprocess.run([sys.executable, str(SCRIPT), *args], check=True, capture_output=True)
    doc = json.loads(out.read_text())
    assert doc["torch_threads"] == 1 and "provenance" in doc
    known = {"avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile"}
    assert set(doc["cpu_flags"]) <= known
    assert len(doc["shapes"]) == 5 and "paper_predictor" not in doc
    for row in doc["shapes"].values():
        for precision in ("fp32", "bf16"):
            t = row[precision]
            assert t["gflop"] == 2 * row["m"] * row["k"] * row["n"] / 1e9
            assert t["ms"] > 0 and t["gflop_per_s"] == pytest.approx(t["gflop"] / (t["ms"] / 1e3))


def test_without_bf16_units_a_small_probe_says_why(tmp_path):
    out = tmp_path / "c.json"
    args = ["--out", str(out), "--scale", "0.02", "--repeats", "1", "--threads", "1"]
    args += ["--predictor-repeats", "0"]
    subprocess.run([sys.executable, str(SCRIPT), *args], check=True, capture_output=True)
    doc = json.loads(out.read_text())
    if "bf16" in doc["precisions"]:
        assert "bf16_probe_512" not in doc
    else:
        assert set(doc["bf16_probe_512"]) == {"fp32", "bf16"}
        assert all("bf16" not in row for row in doc["shapes"].values())


def test_a_bad_scale_is_refused_naming_it(tmp_path):
    r = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(tmp_path / "x.json"), "--scale", "2"],
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0 and "--scale must be in (0, 1]" in r.stderr
    assert not (tmp_path / "x.json").exists()
