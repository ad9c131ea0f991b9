"""Kill training at random moments, resume each time, and compare with an uninterrupted run.

Three kinds of kill, drawn at random (fixed seed): SIGKILL from outside at a random time
while it steps ("between checkpoints"); SIGKILL from inside in the middle of a checkpoint
write (after the weights file, before or after the folder's rename, before `latest`);
SIGKILL from inside while a batch is being read ("during data loading"). After each kill
the run restarts with `--resume`. The final weights and every logged loss row must equal
those of one uninterrupted run of the same seed, and a kill may cost at most the steps
since the last checkpoint.

    python benchmarks/reliability/kill_resume.py [--kills 10] [--steps 150] [--ckpt-every 10]
        [--tiny] [--out results/reliability/kill-resume.json]
"""

from __future__ import annotations

import argparse
import csv
import os
import random
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing

TINY = [  # the tests' model: milliseconds per step
    *("--encoder.cnn_channels", "8", "8", "16", "16"),
    *("--encoder.projector_hidden", "32"),
    *("--encoder.latent_dim", "16", "--predictor.latent_dim", "16"),
    *("--predictor.width", "32", "--predictor.depth", "2"),
    *("--predictor.heads", "2", "--predictor.head_dim", "16"),
    *("--predictor.mlp_dim", "64", "--predictor.head_hidden", "64"),
    *("--objective.sigreg_projections", "32", "--train.batch_size", "8"),
]
LOSS_COLUMNS = ("step", "loss", "loss_z", "loss_a", "sigreg", "lr")  # not the wall clock


def child(args) -> int:
    """One training process; with --fault it SIGKILLs itself at the chosen point."""
    import torch

    torch.set_num_threads(args.threads)  # the same thread count in every run: same sums
    from qantara import checkpoint, cli
    from qantara.data.clips import ClipDataset

    kind, _, n = (args.fault or "none:0").partition(":")
    calls = {"n": 0}

    def die():
        os.kill(os.getpid(), signal.SIGKILL)

    if kind == "data":  # inside the n-th batch read of this process
        real_batch = ClipDataset.batch

        def batch(self, index):
            calls["n"] += 1
            if calls["n"] == int(n):
                self._pixel_rows(self.starts[index[:1]][:, None])  # part of the read done
                die()
            return real_batch(self, index)

        ClipDataset.batch = batch
    elif kind in ("save", "save-renamed"):  # inside the n-th checkpoint write
        real_commit = checkpoint.atomic.commit

        def commit(tmp, final):
            if Path(final).name.startswith("step_"):
                calls["n"] += 1
                if calls["n"] == int(n):
                    if kind == "save-renamed":
                        real_commit(tmp, final)  # folder complete, `latest` not yet moved
                    die()
            return real_commit(tmp, final)

        checkpoint.atomic.commit = commit
    argv = ["train", "--data", args.data, "--out", args.run, "--resume", "--seed", "11"]
    argv += ["--steps", str(args.steps)]
    return cli.main(argv + list(args.overrides))


def logged_rows(run: Path) -> list[tuple]:
    path = run / "metrics.csv"
    if not path.exists():
        return []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    # a row being written while we read is skipped
    return [tuple(r[c] for c in LOSS_COLUMNS) for r in rows if None not in r.values()]


def stepped_since(run: Path, t: float, step: int) -> bool:
    """True once a process started at `t` has logged a step after `step`."""
    path = run / "metrics.csv"
    if not path.exists() or path.stat().st_mtime < t:
        return False
    rows = logged_rows(run)
    return bool(rows) and int(rows[-1][0]) > step


def latest_step(run: Path) -> int:
    p = run / "latest"
    return int(p.read_text().strip().split("_")[1]) if p.exists() else 0


def weights(run: Path) -> dict:
    from safetensors.torch import load_file

    return load_file(run / (run / "latest").read_text().strip() / "model.safetensors")


def spawn(base: list[str], fault: str | None) -> subprocess.Popen:
    cmd = base + (["--fault", fault] if fault else [])
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kills", type=int, default=10)
    p.add_argument("--steps", type=int, default=150)
    p.add_argument("--ckpt-every", type=int, default=10)
    p.add_argument("--tiny", action="store_true", help="the tests' tiny model, not the cpu preset")
    p.add_argument("--kinds", default="time,save,save-renamed,data")
    p.add_argument("--seed", type=int, default=0, help="draws the kill moments")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--workdir", help="default: a temporary folder")
    p.add_argument("--out", default="results/reliability/kill-resume.json")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--fault", help=argparse.SUPPRESS)
    p.add_argument("--data", help=argparse.SUPPRESS)
    p.add_argument("--run", help=argparse.SUPPRESS)
    args, flags = p.parse_known_args()
    args.overrides = flags  # --section.key VALUE config flags, passed on to qantara train
    if args.child:
        sys.exit(child(args))

    from _timing import write_result

    from qantara.data.collect import collect

    t_start = time.perf_counter()
    work = Path(args.workdir or tempfile.mkdtemp(prefix="kill-resume-"))
    work.mkdir(parents=True, exist_ok=True)
    data = work / "tworoom.h5"
    if not data.exists():
        collect("tworoom", 24, data, seed=5, workers=1, max_steps=60, progress=False)
    overrides = (TINY if args.tiny else []) + [
        *("--train.ckpt_every", str(args.ckpt_every)),
        *("--train.log_every", "1"),
    ]

    def base(run: Path) -> list[str]:
        return [sys.executable, __file__, "--child", "--data", str(data), "--run", str(run)] + [
            "--steps",
            str(args.steps),
            "--threads",
            str(args.threads),
            *overrides,
        ]

    ref, hit = work / "uninterrupted", work / "killed"
    for d in (ref, hit):
        shutil.rmtree(d, ignore_errors=True)
    t0 = time.perf_counter()
    proc = spawn(base(ref), None)
    assert proc.wait() == 0, proc.stderr.read()
    ref_seconds = time.perf_counter() - t0
    with open(ref / "metrics.csv", newline="") as f:  # training time alone, no start-up
        step_seconds = float(list(csv.DictReader(f))[-1]["seconds"]) / args.steps

    rng = random.Random(args.seed)
    kinds = args.kinds.split(",")
    kills = []
    while len(kills) < args.kills:
        kind = kinds[len(kills) % len(kinds)] if len(kills) < len(kinds) else rng.choice(kinds)
        before = latest_step(hit)
        if before >= args.steps:
            break
        left = args.steps - before  # every fault is drawn to come before the run ends
        if kind.startswith("save") and left // args.ckpt_every < 1:
            kind = "data"
        if kind == "time":
            fault = None
        elif kind == "data":
            fault = f"data:{rng.randint(1, min(2 * args.ckpt_every, left))}"
        else:
            fault = f"{kind}:{rng.randint(1, min(2, left // args.ckpt_every))}"
        t_spawn = time.time()
        proc = spawn(base(hit), fault)
        if kind == "time":  # wait for this life's first step, then a random while
            while proc.poll() is None and not stepped_since(hit, t_spawn, before):
                time.sleep(0.05)
            time.sleep(rng.uniform(0.5, 2.5 * args.ckpt_every) * step_seconds)
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
        rc = proc.wait()
        if rc == 0:  # finished before the fault came: not a kill
            break
        assert rc == -signal.SIGKILL, f"child failed (rc {rc}): {proc.stderr.read()}"
        rows = logged_rows(hit)
        logged = int(rows[-1][0]) if rows else 0
        resumed = latest_step(hit)
        kills.append(
            {
                "kind": kind,
                "fault": fault or "external SIGKILL",
                "resumed_from": before,
                "last_logged_step": logged,
                "checkpoint_after": resumed,
                "lost_steps": logged - resumed,
                "temporaries_left": sorted(x.name for x in hit.iterdir() if ".tmp" in x.name),
            }
        )
        print(f"kill {len(kills)}: {kills[-1]}")
    proc = spawn(base(hit), None)  # the last life runs to the end
    assert proc.wait() == 0, proc.stderr.read()
    leftovers = sorted(x.name for x in hit.iterdir() if ".tmp" in x.name)

    a, b = weights(ref), weights(hit)
    diff = max(float((a[k] - b[k]).abs().max()) for k in a) if set(a) == set(b) else float("inf")
    rows_ref, rows_hit = logged_rows(ref), logged_rows(hit)
    doc = {
        "command": "python benchmarks/reliability/kill_resume.py " + shlex.join(sys.argv[1:]),
        "kills": len(kills),
        "identical": bool(diff == 0.0 and rows_ref == rows_hit),
        "max_abs_weight_diff": diff,
        "loss_rows_identical": rows_ref == rows_hit,
        "loss_rows": len(rows_hit),
        "lost_steps_max": max((k["lost_steps"] for k in kills), default=0),
        "ckpt_every": args.ckpt_every,
        "steps": args.steps,
        "model": "tiny (the tests')" if args.tiny else "cpu preset",
        "temporaries_left_at_end": leftovers,
        "per_kill": kills,
        "uninterrupted_seconds": round(ref_seconds, 1),
        "seconds": round(time.perf_counter() - t_start, 1),
        "threads": args.threads,
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()
