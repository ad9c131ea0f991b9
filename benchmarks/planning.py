"""Planning cost: ms per CEM iteration and per BC / video-inverse call, cached vs full recompute.

Both paths run in the same process on the same random weights and inputs; the
ratio is the speed-up of the cached-context rollout. One episode, 300 candidates,
horizon 5, the preset's K.

    python benchmarks/planning.py [--presets cpu paper] [--out results/planning.json]
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from _timing import median_seconds  # noqa: E402

from qantara.config import preset  # noqa: E402
from qantara.infer.policy import PARADIGMS  # noqa: E402
from qantara.model.world_model import WorldModel  # noqa: E402


def random_model(name: str) -> WorldModel:
    torch.manual_seed(0)
    model = WorldModel(preset(name).with_action_dim(2)).eval()
    with torch.no_grad():  # zero-initialised layers would make the predictor trivial
        for p in model.parameters():
            if p.abs().sum() == 0:
                p.normal_(0, 0.02)
    return model


def bench_preset(name: str, repeats: int, episodes: int) -> dict:
    model = random_model(name)
    cfg = model.cfg
    plan = cfg.plan
    plan.iterations = 1  # time one CEM iteration
    D, A = cfg.predictor.latent_dim, cfg.predictor.action_dim
    z1 = torch.randn(episodes, 1, D)
    a1 = torch.zeros(episodes, 0, A)
    z2 = torch.randn(episodes, 2, D)
    a2 = torch.randn(episodes, 1, A)
    goal = torch.randn(episodes, D)
    out = {
        "preset": name,
        "episodes": episodes,
        "candidates": plan.candidates,
        "horizon": plan.horizon,
        "state_steps": plan.state_steps,
        "action_steps": plan.action_steps,
    }
    for paradigm, (z, a) in (("cem", (z1, a1)), ("bc", (z2, a2)), ("video_inverse", (z2, a2))):
        row = {}
        for cached in (True, False):
            p = PARADIGMS[paradigm](model, plan, cached)
            g = torch.Generator().manual_seed(0)

            def call(p=p, g=g, z=z, a=a):
                with torch.inference_mode():
                    p.tokens(z, a, goal, g)

            reps = (
                repeats if (paradigm != "cem" or cached or name == "cpu") else max(2, repeats // 2)
            )
            row["cached_ms" if cached else "full_ms"] = 1000 * median_seconds(call, reps)
        row["speedup"] = row["full_ms"] / row["cached_ms"]
        key = "cem_iteration" if paradigm == "cem" else f"{paradigm}_call"
        out[key] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--presets", nargs="+", default=["cpu", "paper"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--out", default="results/planning.json")
    args = ap.parse_args()
    doc = {
        "command": "python benchmarks/planning.py " + shlex.join(sys.argv[1:]),
        "torch_threads": torch.get_num_threads(),
        "device": "cpu",
        "results": [bench_preset(n, args.repeats, args.episodes) for n in args.presets],
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(doc, indent=2))
    print(json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
