"""Benchmarks time bf16 only where the CPU has bf16 units: one rule, shared by all of them.

Without the units (an AVX2-only host) bf16 is emulated two orders of magnitude slower than
fp32, so a benchmark that timed it anyway would run for hours and say only that.
"""

import json
import subprocess
import sys
from pathlib import Path

from qantara import timing
from qantara.provenance import CPU_FLAGS, cpu_flags

ROOT = Path(__file__).parents[1]


def test_bf16_is_timed_only_where_the_cpu_has_bf16_units():
    assert timing.precisions(["avx2", "fma"]) == ["fp32"]
    assert timing.precisions(["avx2", "amx_bf16"]) == ["fp32", "bf16"]
    assert timing.precisions(["avx512f", "avx512_bf16"]) == ["fp32", "bf16"]
    assert timing.precisions([], force_bf16=True) == ["fp32", "bf16"]
    # the same reading names a results cell's host (report/tables.py)
    assert timing.bf16_units(["avx512_bf16", "amx_bf16"]) == "amx"
    assert timing.bf16_units(["avx512f", "avx512_bf16"]) == "avx512_bf16"
    assert timing.bf16_units(["avx2", "fma"]) == "no bf16"
    assert set(cpu_flags()) <= set(CPU_FLAGS)


def test_a_bf16_measurement_is_refused_without_bf16_units_unless_forced():
    why = timing.bf16_refusal(["avx2", "fma"])
    assert "no bf16 matrix units (flags: avx2 fma)" in why and "--bf16" in why
    assert timing.bf16_refusal([]).startswith("this CPU has no bf16 matrix units (flags: none")
    assert timing.bf16_refusal(["avx2"], force_bf16=True) is None
    assert timing.bf16_refusal(["amx_bf16"]) is None


def test_planning_benchmark_times_the_paths_of_this_cpus_precisions(tmp_path):
    out = tmp_path / "planning.json"
    cmd = [sys.executable, "benchmarks/speed/planning.py", "--presets", "cpu", "--repeats", "1"]
    subprocess.run([*cmd, "--out", str(out)], cwd=ROOT, check=True, capture_output=True)
    doc = json.loads(out.read_text())
    labels = doc["precisions"]
    assert labels == timing.precisions(doc["cpu_flags"])
    (row,) = doc["results"]
    for key in ("cem_iteration", "bc_call", "video_inverse_call"):
        timed = {f"{p}_{x}_ms" for p in ("full", "cached") for x in labels}
        timed |= {f"speedup_cache_{x}" for x in labels}
        if "bf16" in labels:
            timed.add("speedup_bf16_cached_over_fp32_full")
        work = {"full_gflop", "cached_gflop"} | {
            f"{p}_{x}_gflop_per_s" for p in ("full", "cached") for x in labels
        }
        assert set(row[key]) == (timed | work if key == "cem_iteration" else timed)
        assert all(v > 0 for v in row[key].values())
    cem = row["cem_iteration"]
    assert cem["cached_gflop"] < cem["full_gflop"]  # the cache skips the context's tokens
    lewm = row["lewm_cem_iteration"]
    last = labels[-1]  # bf16 where it is timed: what `auto` runs on such a machine
    ratio_key = f"qantara_cached_{last}_over_lewm_{last}"
    assert set(lewm) == {f"{x}_ms" for x in labels} | {ratio_key}
    assert lewm[ratio_key] == cem[f"cached_{last}_ms"] / lewm[f"{last}_ms"]
    assert doc["provenance"]["cpu"]  # written with its provenance
