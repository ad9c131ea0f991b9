"""Shared benchmark helpers: timing (warm-up, then the median of repeats: machines are
noisy), which precisions this CPU is worth timing in, and writing a result file."""

from __future__ import annotations

import contextlib
import json
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from qantara import atomic
from qantara.provenance import CPU_FLAGS, cpu_flags, provenance  # noqa: F401 (the benchmarks')


def precisions(flags: list[str], force_bf16: bool = False) -> list[str]:
    """fp32 always; bf16 only on a CPU with bf16 units, where it is a real option: without
    them (an AVX2-only host) a bf16 matmul runs two orders of magnitude slower than fp32
    (`bf16_probe_512` in results/speed/matmul-ceiling.json), so timing it at the paper's sizes
    takes many minutes and says only that."""
    has_units = force_bf16 or any(f in flags for f in ("avx512_bf16", "amx_bf16"))
    return ["fp32", "bf16"] if has_units else ["fp32"]


def median_seconds(fn, repeats: int = 5, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def interleaved(steps: dict, repeats: int) -> dict:
    """Seconds per call of each callable, median over repeats, alternating."""
    times = {k: [] for k in steps}
    for fn in steps.values():  # warm-up
        fn()
    for r in range(repeats):
        order = list(steps) if r % 2 == 0 else list(steps)[::-1]
        for k in order:
            t0 = time.perf_counter()
            steps[k]()
            times[k].append(time.perf_counter() - t0)
    return {k: {"median_s": statistics.median(v), "runs_s": v} for k, v in times.items()}


CONFIG_FLAGS: list[str] = []  # --section.key VALUE flags given to the benchmark


def parse_args(ap) -> object:
    """The benchmark's own options; every other argument is a config flag
    (`--section.key VALUE`, as for `qantara train`) applied to each preset it builds."""
    args, flags = ap.parse_known_args()
    CONFIG_FLAGS[:] = flags
    from qantara.errors import ConfigError

    try:
        configured("cpu")  # a bad flag fails now, as one line naming it
    except ConfigError as e:
        ap.error(str(e))
    return args


def configured(name: str):
    """The preset `name` with the benchmark's config flags applied."""
    from qantara.config import preset
    from qantara.config.flags import parse_flags

    return parse_flags(preset(name), CONFIG_FLAGS, f"benchmark --preset {name}")


def write_result(path, doc: dict) -> None:
    """Write `doc` as JSON (atomically: a killed run leaves the old file) and print it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {**doc, "provenance": provenance(doc.get("command"))}
    atomic.write_json(path, doc)
    print(json.dumps(doc, indent=2))


def rev_sha(rev: str) -> str:
    """The full sha of a revision of this repository."""
    git = ["git", "-C", str(Path(__file__).resolve().parents[1]), "rev-parse", rev]
    return subprocess.run(git, capture_output=True, text=True, check=True).stdout.strip()


@contextlib.contextmanager
def worktree(rev: str):
    """Commit `rev` of this repository checked out in a temporary git worktree (removed
    afterwards): yields (full sha, the tree's path); its parent is scratch space."""
    root = Path(__file__).resolve().parents[1]
    git = ["git", "-C", str(root)]
    sha = rev_sha(rev)
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(
            [*git, "worktree", "add", "--detach", str(tree), sha], check=True, capture_output=True
        )
        try:
            yield sha, tree
        finally:
            subprocess.run([*git, "worktree", "remove", "--force", str(tree)], check=False)
