"""What storing a module's weights in float16 changes, per shipped checkpoint.

    python benchmarks/experiments/export_precision.py [--checkpoints checkpoints/*] \
        [--out results/experiments/export-precision.json]

Checkpoints shipped after the first seed-11 ones store the predictor and decoder in float16
(`qantara export --float16 predictor decoder`: 5.5 MB instead of 9), which keeps the
twelve Qantara cells and the baselines' under 150 MB; the encoder stays float32.
This measures, on every checkpoint given (float32 ones: what a float16 copy would change),
with each module rounded to float16 alone:
  - latent_rel_err: ||E16(x) - E(x)|| / ||E(x)|| over 32 env reset frames;
  - per paradigm the checkpoint serves, with the same seed and starts (16 resets, the goal
    another reset's frame): the first action's largest change as a share of the action
    range, median and max over the starts (CEM at its configured budget; its argsort
    over candidates can turn a tiny cost change into another elite set);
  - reseed: the same float32 weights under another policy seed, the noise floor that a
    change of weights is to be read against.
It times nothing.
"""

from __future__ import annotations

import argparse
import copy
import shlex
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara import checkpoint, envs  # noqa: E402
from qantara.infer.policy import Policy  # noqa: E402
from qantara.model.world_model import MODEL_PARADIGMS  # noqa: E402


def rounded(model, module: str):
    """A copy of `model` whose `module` weights went through float16 and back."""
    m = copy.deepcopy(model)
    with torch.no_grad():
        for k, v in m.state_dict().items():
            if k.split(".", 1)[0] == module and v.is_floating_point():
                v.copy_(v.half().float())
    return m


def first_actions(model, cfg, norm, paradigm, env, starts, goals, seed=0) -> np.ndarray:
    pol = Policy(model, cfg, norm, paradigm, env.action_space.low, env.action_space.high)
    pol.reset(len(starts), seed=seed)
    return pol.act(starts, goals)


def change(a, ref, span) -> dict:
    d = (np.abs(a - ref) / span).max(1)
    return {"action_change_median": float(np.median(d)), "action_change_max": float(d.max())}


def measure(folder: Path, paradigms: list[str] | None, starts_n: int = 16) -> dict:
    model, cfg, norm, doc = checkpoint.load(folder)
    stored = doc.get("export", {}).get("float16", [])
    env_name = doc["meta"]["dataset_attrs"]["env"]
    env = envs.make(env_name, image_size=cfg.encoder.image_size)
    frames = np.stack([env.reset(seed=s)[0]["pixels"] for s in range(2 * starts_n)])
    starts, goals = frames[:starts_n], frames[starts_n:]
    span = env.action_space.high - env.action_space.low
    with torch.no_grad():
        z = model.encode(torch.from_numpy(frames))
    served = [p for p in MODEL_PARADIGMS[cfg.model] if paradigms is None or p in paradigms]
    ref = {p: first_actions(model, cfg, norm, p, env, starts, goals) for p in served}
    out = {"env": env_name, "model": cfg.model, "stored_float16": stored, "modules": {}}
    # the noise floor: the same weights, another policy seed (CEM's sampling, BC's noise)
    out["reseed"] = {
        p: change(first_actions(model, cfg, norm, p, env, starts, goals, seed=1), a, span)
        for p, a in ref.items()
    }
    for module in ("encoder", "predictor", "decoder"):
        if getattr(model, module, None) is None:
            continue
        m16 = rounded(model, module)
        row = {}
        with torch.no_grad():
            row["latent_rel_err"] = float(
                (m16.encode(torch.from_numpy(frames)) - z).norm() / z.norm()
            )
        for p, a32 in ref.items():
            d = (np.abs(first_actions(m16, cfg, norm, p, env, starts, goals) - a32) / span).max(1)
            row[p] = {
                "action_change_median": float(np.median(d)),
                "action_change_max": float(d.max()),
            }
        out["modules"][module] = row
        print(folder.name, module, row, flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    root = Path(__file__).parents[2]
    ap.add_argument(
        "--checkpoints", nargs="+", default=sorted(map(str, (root / "checkpoints").iterdir()))
    )
    ap.add_argument("--out", default="results/experiments/export-precision.json")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument(
        "--paradigms", nargs="+", help="only these (CEM at full budget takes minutes a module)"
    )
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    doc = {
        "command": "python benchmarks/experiments/export_precision.py "
        + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        "note": "each module rounded to float16 alone, the others float32; action changes are a "
        "share of the action range (max over action dims), median / max over 16 starts",
        "checkpoints": {},
    }
    for c in args.checkpoints:  # the file grows a checkpoint at a time: a cut-off run keeps it
        doc["checkpoints"][Path(c).name] = measure(Path(c), args.paradigms)
        write_result(args.out, doc)


if __name__ == "__main__":
    main()
