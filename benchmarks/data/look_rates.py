"""Collection speed of each environment's looks: results/data/collect-looks.json.

A look other than the benchmark's stays only where it buys collection speed, so
both are timed here the same way: env steps per second with a frame drawn every
step at the training size (64 px), one process, a warm-up step, the median of
repeats. Run on an otherwise idle machine.

    python benchmarks/data/look_rates.py [--steps 30] [--repeats 3]
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import median_seconds, write_result  # noqa: E402

from qantara import envs

LOOKS = {
    "tworoom": [None],
    "pusht": [None],
    "reacher": ["original", "fast"],
    "cube": ["original", "fast"],
}


def rate(name: str, look: str | None, steps: int, repeats: int, size: int) -> float:
    kw = {"look": look} if look else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = envs.make(name, image_size=size, **kw)
        env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, env.action_space.shape[0])).astype(np.float32)

    def run():
        env.reset(seed=0)
        for a in actions:
            env.step(a)  # each step draws its frame

    return steps / median_seconds(run, repeats=repeats, warmup=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--out", default="results/data/collect-looks.json")
    args = ap.parse_args()
    out = {}
    for name, looks in LOOKS.items():
        out[name] = {}
        for look in looks:
            r = rate(name, look, args.steps, args.repeats, args.image_size)
            out[name][look or "benchmark (the only look)"] = {"steps_per_second": r}
            print(name, look, f"{r:.1f} steps/s", flush=True)
        if len(looks) == 2:
            out[name]["fast_over_original"] = (
                out[name]["fast"]["steps_per_second"] / out[name]["original"]["steps_per_second"]
            )
    doc = {
        "what": "env steps per second with a frame drawn every step, by look",
        "command": "python benchmarks/data/look_rates.py " + " ".join(sys.argv[1:]),
        "image_size": args.image_size,
        "steps": args.steps,
        "repeats": args.repeats,
        "default_look": "original (the benchmark's) in every env",
        "envs": out,
    }
    write_result(args.out, doc)


if __name__ == "__main__":
    main()
