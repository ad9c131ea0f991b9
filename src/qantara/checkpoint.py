"""Checkpoints: safetensors tensors + a JSON config, never pickles.

A run directory holds `step_XXXXXXX/` folders (model.safetensors, optim.safetensors,
config.json) and a `latest` file naming the newest complete one. A folder is
written under a temporary name and renamed, then `latest` is replaced
atomically, so a kill at any moment leaves the previous checkpoint usable.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from . import atomic
from .config import Config
from .data.clips import Normaliser


class CheckpointError(ValueError):
    pass


def resolve(path: str | os.PathLike) -> Path:
    """A run directory (via its `latest` file) or a step folder -> the step folder."""
    p = Path(path)
    if (p / "latest").exists():
        p = p / (p / "latest").read_text().strip()
    if not (p / "model.safetensors").exists() or not (p / "config.json").exists():
        raise CheckpointError(
            f"{path}: no checkpoint here (need model.safetensors + config.json "
            f"or a run directory with a 'latest' file)"
        )
    return p


def _optim_tensors(opt: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    out = {}
    for i, st in opt.state_dict()["state"].items():
        for k, v in st.items():
            out[f"{i}.{k}"] = v if torch.is_tensor(v) else torch.tensor(v)
    return out


def _load_optim(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor]) -> None:
    sd = opt.state_dict()
    state: dict[int, dict] = {}
    for key, v in tensors.items():
        i, k = key.split(".", 1)
        state.setdefault(int(i), {})[k] = v
    sd["state"] = state
    opt.load_state_dict(sd)


def save(
    run_dir: str | os.PathLike,
    model: torch.nn.Module,
    cfg: Config,
    normaliser: Normaliser,
    step: int,
    optimizer: torch.optim.Optimizer | None = None,
    meta: dict | None = None,
    keep: int = 2,
) -> Path:
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic.remove_stale(run_dir)  # what a writer killed earlier left behind
    name = f"step_{step:07d}"
    tmp = run_dir / f".{name}.tmp"
    tmp.mkdir()
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    save_file(state, tmp / "model.safetensors")
    if optimizer is not None:
        save_file(
            {k: v.cpu().contiguous() for k, v in _optim_tensors(optimizer).items()},
            tmp / "optim.safetensors",
        )
    doc = {
        "config": cfg.to_json(),
        "normaliser": normaliser.to_json(),
        "step": step,
        "meta": meta or {},
    }
    (tmp / "config.json").write_text(json.dumps(doc, indent=1))
    final = run_dir / name
    shutil.rmtree(final, ignore_errors=True)
    atomic.commit(tmp, final)
    atomic.write_text(run_dir / "latest", name)
    old = sorted(p for p in run_dir.glob("step_*") if p.is_dir() and p.name != name)
    for p in old[: -(keep - 1)] if keep > 1 else old:
        shutil.rmtree(p, ignore_errors=True)
    return final


def read_doc(path: str | os.PathLike) -> dict:
    """The checkpoint's config.json (config as saved, unresolved), with its folder added."""
    folder = resolve(path)
    try:
        doc = json.loads((folder / "config.json").read_text())
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{folder / 'config.json'}: malformed ({e})") from None
    missing = [
        k for k in ("config", "normaliser", "step") if not isinstance(doc, dict) or k not in doc
    ]
    if missing:
        raise CheckpointError(f"{folder / 'config.json'}: malformed (no {', '.join(missing)})")
    doc["folder"] = str(folder)
    return doc


def load_weights(path: str | os.PathLike, model: torch.nn.Module, map_location="cpu") -> None:
    """Load model.safetensors into `model`; every tensor must match by name."""
    folder = resolve(path)
    state = load_file(folder / "model.safetensors", device=map_location)
    missing, unexpected = model.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise CheckpointError(
            f"{folder}: weights do not match the config (missing {missing[:3]}, "
            f"unexpected {unexpected[:3]})"
        )


def load(path: str | os.PathLike, map_location: str = "cpu"):
    """-> (WorldModel in eval mode, Config, Normaliser, doc dict).

    Plan values left unset (None) take the defaults of the env the model was trained on.
    """
    from .model.world_model import WorldModel

    doc = read_doc(path)
    try:
        cfg = Config.from_json(doc["config"])
        norm = Normaliser.from_json(doc["normaliser"])
    except (KeyError, TypeError) as e:
        raise CheckpointError(f"{doc['folder']}/config.json: malformed ({e})") from None
    env = doc.get("meta", {}).get("dataset_attrs", {}).get("env")
    cfg.plan = cfg.plan.resolved(env)  # per-env inference defaults (config.ENV_PLAN_DEFAULTS)
    model = WorldModel(cfg)
    load_weights(doc["folder"], model, map_location)
    model.eval()
    return model, cfg, norm, doc


def load_optimizer(path: str | os.PathLike, optimizer: torch.optim.Optimizer) -> None:
    f = resolve(path) / "optim.safetensors"
    if f.exists():
        _load_optim(optimizer, load_file(f))
