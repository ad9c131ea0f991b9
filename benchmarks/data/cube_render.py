"""OGBench Cube: rendering cost of both looks, how different they look, collection rates.

In one process: ms per env step with a 64 px frame rendered, for the `fast` look
(simplified meshes, 1024 shadow map, no multisampling) and the `original` one;
the mean absolute pixel difference between the looks over the same states;
then collection with 2 workers for each look (every frame rendered) and for the
fast look rendering 1 frame in 5. Writes results/data/cube-render.json.

    python benchmarks/data/cube_render.py [--episodes 2] [--steps 20]
"""

from __future__ import annotations

import argparse
import shlex
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara.data.collect import collect  # noqa: E402
from qantara.data.stats import started_solved  # noqa: E402
from qantara.envs.cube import CubeEnv  # noqa: E402


def step_ms(env: CubeEnv, steps: int, rng) -> float:
    env.reset(seed=0)
    for _ in range(3):  # warm-up (GL context, first frames)
        env.step(rng.uniform(-1, 1, 5))
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        env.step(rng.uniform(-1, 1, 5))
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--out", default="results/data/cube-render.json")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    fast, orig = CubeEnv(look="fast"), CubeEnv(look="original")
    physics = CubeEnv(look="fast", render_pixels=False)
    doc = {
        "command": "python benchmarks/data/cube_render.py " + shlex.join(sys.argv[1:]),
        "ms_per_step_64px": {
            "fast": step_ms(fast, args.steps, rng),
            "original": step_ms(orig, args.steps, rng),
            "physics_only": step_ms(physics, args.steps, rng),
        },
    }
    diffs = []
    for _ in range(args.steps):  # the same states under both looks
        fast.step(rng.uniform(-1, 1, 5))
        orig.set_state(fast.get_state())
        diffs.append(np.abs(fast.render().astype(float) - orig.render()).mean())
    doc["mean_abs_pixel_difference_0_255"] = float(np.mean(diffs))
    doc["collection_2_workers"] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, env_kw, kw in (
            ("fast", {"look": "fast"}, {}),
            ("original", {"look": "original"}, {}),
            ("fast_render_every_5", {"look": "fast"}, {"render_every": 5}),
        ):
            path = Path(tmp) / f"{name}.h5"
            r = collect(
                "cube",
                args.episodes,
                path,
                seed=0,
                workers=2,
                image_size=64,
                max_steps=200,
                collector_kwargs=kw,
                env_kwargs=env_kw,
                progress=False,
            )
            doc["collection_2_workers"][name] = {
                k: r[k] for k in ("episodes", "env_steps", "seconds", "env_steps_per_s")
            }
            if name == "fast_render_every_5":
                doc["started_solved"] = started_solved("cube", path)
    write_result(args.out, doc)


if __name__ == "__main__":
    main()
