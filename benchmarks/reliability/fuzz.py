"""Fuzz every file the project reads, and count how each malformed input ends.

Four families, each case malformed by construction (hypothesis draws which fault and
where): HDF5 datasets (read for training and for evaluation), their stats JSON,
checkpoints (model.safetensors, config.json, `latest`) and config overrides. A case
passes when it ends in the project's own error (`qantara.errors.QantaraError`) whose
message names the file (or the override); it fails as a traceback (any other exception),
an acceptance (no error at all), a hang (over 10 s) or an allocation over the file's
size plus a bound (Python and numpy allocations, via tracemalloc).

    python benchmarks/reliability/fuzz.py [--cases 800] [--seed 0] \
        [--out results/reliability/fuzz.json]
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import signal
import sys
import tempfile
import time
import traceback
import tracemalloc
from pathlib import Path

import hdf5plugin  # noqa: F401  (the blosc filter of the base dataset's pixels)
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing

from qantara.errors import QantaraError  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the families beside it
from fuzz_checkpoints import CheckpointCases  # noqa: E402
from fuzz_datasets import DatasetCases, read_columns  # noqa: E402
from fuzz_overrides import OverrideCases  # noqa: E402

TIME_LIMIT_S = 10.0
MEMORY_BOUND = 64 * 2**20  # bytes allowed beyond the size of the files a case reads
SHARES = {"dataset": 0.45, "stats": 0.12, "checkpoint": 0.3, "override": 0.13}


class Hang(Exception):
    pass


# ------------------------------------------------------------------------- the harness


class Harness(DatasetCases, CheckpointCases, OverrideCases):
    def __init__(self, work: Path, seed: int):
        from qantara import checkpoint
        from qantara.config import preset
        from qantara.data.clips import ClipDataset
        from qantara.data.collect import collect
        from qantara.model.world_model import WorldModel
        from qantara.normaliser import Normaliser

        self.work, self.seed, self.n = work, seed, 0
        self.base = work / "base.h5"
        collect("tworoom", 6, self.base, seed=4, workers=1, max_steps=45, image_size=16)
        self.base_bytes = self.base.read_bytes()
        self.cols, self.attrs = read_columns(self.base)
        assert max(self.cols["ep_len"]) > 26, "base dataset needs an episode with a goal"
        ds = ClipDataset(self.base)  # the base is valid, so each fault below is the cause
        self.stats_doc = json.loads((work / "base.h5.stats.json").read_text())
        self.widths = {k: len(v) for k, v in self.stats_doc["mean"].items()}
        cfg = preset("cpu")
        cfg.encoder.cnn_channels, cfg.encoder.projector_hidden = (8, 8), 16
        cfg.encoder.latent_dim = cfg.predictor.latent_dim = 8
        cfg.predictor.width, cfg.predictor.depth, cfg.predictor.heads = 16, 1, 2
        cfg.predictor.head_dim, cfg.predictor.mlp_dim, cfg.predictor.head_hidden = 8, 16, 16
        cfg = cfg.with_action_dim(ds.action_dim).validate()
        self.ckpt_run = work / "base-run"
        checkpoint.save(self.ckpt_run, WorldModel(cfg), cfg, ds.normaliser, 5, meta={})
        checkpoint.load(self.ckpt_run)
        self.ckpt_dir = self.ckpt_run / "step_0000005"
        self.ckpt_doc = json.loads((self.ckpt_dir / "config.json").read_text())
        self.Normaliser = Normaliser
        self.results: list[dict] = []

    def fresh(self, name: str) -> Path:
        self.n += 1
        d = self.work / f"case{self.n:05d}"
        d.mkdir()
        return d / name

    def run(self, family: str, label: str, fn, named: str, size: int) -> None:
        """Run one case under the time limit and the memory count; record how it ended."""
        tracemalloc.reset_peak()
        before = tracemalloc.get_traced_memory()[0]
        signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT_S)
        t0 = time.perf_counter()
        outcome, message = "accepted", ""
        try:
            fn()
        except Hang:
            outcome = "hang"
        except QantaraError as e:
            message = str(e)
            outcome = "clear_error" if named in message and "\n" not in message else "unnamed"
        except Exception as e:  # noqa: BLE001  (the point: any other exception is a bug)
            outcome, message = "traceback", "".join(traceback.format_exception_only(e)).strip()
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] - before
        if outcome == "clear_error" and peak > size + MEMORY_BOUND:
            outcome = "over_memory"
        self.results.append(
            {
                "family": family,
                "case": label,
                "outcome": outcome,
                "seconds": round(seconds, 4),
                "peak_bytes": int(peak),
                "file_bytes": int(size),
                "message": message[:400],
            }
        )

    # each family: one hypothesis property, drawing a case and running it on its targets


def fuzz(harness: Harness, family: str, n: int, seed: int) -> None:
    prop = getattr(harness, f"{family}_case")

    @hypothesis_seed(seed)
    @settings(
        max_examples=n,
        database=None,
        deadline=None,
        phases=[Phase.generate],  # count cases; never shrink (no case raises)
        suppress_health_check=list(HealthCheck),
    )
    @given(st.data())
    def cases(data):
        prop(data)

    cases()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=800, help="hypothesis examples in all")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="results/reliability/fuzz.json")
    args = p.parse_args()
    from _timing import write_result

    def on_alarm(signum, frame):
        raise Hang()

    signal.signal(signal.SIGALRM, on_alarm)
    t0 = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="fuzz-"))
    try:
        harness = Harness(work, args.seed)
        tracemalloc.start()
        for family, share in SHARES.items():
            fuzz(harness, family, max(1, round(args.cases * share)), args.seed)
        tracemalloc.stop()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    res = harness.results
    count = {o: sum(r["outcome"] == o for r in res) for o in OUTCOMES}
    failures = [r for r in res if r["outcome"] != "clear_error"]
    doc = {
        "command": "python benchmarks/reliability/fuzz.py " + shlex.join(sys.argv[1:]),
        "cases": len(res),
        "clear_errors": count["clear_error"],
        "tracebacks": count["traceback"],
        "hangs": count["hang"],
        "accepted": count["accepted"],
        "unnamed_errors": count["unnamed"],
        "over_memory": count["over_memory"],
        "per_family": {
            f: {o: sum(r["outcome"] == o for r in res if r["family"] == f) for o in OUTCOMES}
            for f in SHARES
        },
        "max_case_seconds": max(r["seconds"] for r in res),
        "max_case_peak_bytes_over_file": max(r["peak_bytes"] - r["file_bytes"] for r in res),
        "time_limit_s": TIME_LIMIT_S,
        "memory_bound_bytes": MEMORY_BOUND,
        "failures": failures[:20],
        "examples": [
            {k: r[k] for k in ("family", "case", "message")}
            for r in _one_per_case_kind([r for r in res if r["outcome"] == "clear_error"])
        ],
        "seconds": round(time.perf_counter() - t0, 1),
    }
    write_result(args.out, doc)


OUTCOMES = ("clear_error", "traceback", "hang", "accepted", "unnamed", "over_memory")


def _one_per_case_kind(res: list[dict], limit: int = 80) -> list[dict]:
    seen, out = set(), []
    for r in res:
        key = (r["family"], " ".join(r["case"].split(" ")[:3]))
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out[:limit]


if __name__ == "__main__":
    main()
