"""Checkpoints: safetensors tensors + a JSON config, never pickles.

A run directory holds `step_XXXXXXX/` folders (model.safetensors, optim.safetensors,
config.json) and a `latest` file naming the newest complete one. A folder is
written under a temporary name and renamed, then `latest` is replaced
atomically, so a kill at any moment leaves the previous checkpoint usable.

`export` writes the weights-only folder that is shipped (no optimiser state), optionally
stored in float16: half the bytes, and loaded back into the fp32 model, so what is
evaluated is exactly the shipped file.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from . import atomic
from .config import Config
from .errors import CheckpointError, ConfigError
from .normaliser import Normaliser


def resolve(path: str | os.PathLike) -> Path:
    """A run directory (via its `latest` file) or a step folder -> the step folder."""
    p = Path(path)
    if (p / "latest").is_file():
        try:
            name = (p / "latest").read_text().strip()
        except UnicodeDecodeError:
            name = ""
        if not name.startswith("step_") or "/" in name or "\\" in name:
            raise CheckpointError(f"{p / 'latest'}: malformed (should name a step_* folder)")
        p = p / name
    if not (p / "model.safetensors").is_file() or not (p / "config.json").is_file():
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
    keep_every: int = 0,
) -> Path:
    """Write step `step` of a run atomically, point `latest` at it and prune older steps
    beyond the last `keep`, except those at multiples of `keep_every` (learning curves)."""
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
    old = sorted(
        p
        for p in run_dir.glob("step_*")
        if p.is_dir()
        and p.name != name
        and not (keep_every and p.name[5:].isdigit() and int(p.name[5:]) % keep_every == 0)
    )
    for p in old[: -(keep - 1)] if keep > 1 else old:
        shutil.rmtree(p, ignore_errors=True)
    return final


def read_doc(path: str | os.PathLike) -> dict:
    """The checkpoint's config.json (config as saved, unresolved), with its folder added."""
    folder = resolve(path)
    f = folder / "config.json"
    try:
        doc = json.loads(f.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{f}: malformed ({e})") from None
    if not isinstance(doc, dict):
        raise CheckpointError(f"{f}: malformed (not a JSON object)")
    missing = [k for k in ("config", "normaliser", "step") if k not in doc]
    if missing:
        raise CheckpointError(f"{f}: malformed (no {', '.join(missing)})")
    step = doc["step"]
    if not isinstance(step, int) or isinstance(step, bool) or step < 0:
        raise CheckpointError(f"{f}: step must be an integer >= 0, got {step!r}")
    if not isinstance(doc.get("meta", {}), dict) or not isinstance(doc["config"], dict):
        raise CheckpointError(f"{f}: 'config' and 'meta' must be JSON objects")
    attrs = doc.get("meta", {}).get("dataset_attrs", {})
    if not isinstance(attrs, dict) or not isinstance(attrs.get("env", ""), str):
        raise CheckpointError(f"{f}: meta.dataset_attrs must be an object whose env is a string")
    doc["folder"] = str(folder)
    return doc


def require_trained(path: str | os.PathLike, steps: int, objective: dict) -> None:
    """Refuse a run (a CheckpointError naming the difference) unless it finished `steps`
    steps with the loss weights of `objective`: a comparison of runs (a learning curve, a
    sweep) may reuse one only if it is trained as the others are."""
    from .config import WEIGHTS

    doc = read_doc(path)
    trained = doc["config"]["train"]["steps"]
    if trained != steps or doc["step"] != steps:
        raise CheckpointError(
            f"{path}: trained {doc['step']} of {trained} steps, the comparison uses {steps}"
        )
    for w in WEIGHTS:
        got, want = doc["config"]["objective"][w], objective[w]
        if got != want:
            raise CheckpointError(
                f"{path}: trained with objective.{w} {got}, the comparison uses {want}"
            )


def _safetensors(file: Path, what: str) -> dict[str, torch.Tensor]:
    """Every tensor of a safetensors file; a file it cannot parse is a CheckpointError."""
    try:
        return load_file(file)
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise CheckpointError(f"{file}: not a readable {what} safetensors file ({e})") from None


def _float16_modules(doc: dict) -> tuple[str, ...]:
    """The modules an export stored in float16 (config.json's export.float16)."""
    export = doc.get("export", {})
    half = export.get("float16", []) if isinstance(export, dict) else None
    if not isinstance(half, list) or not all(isinstance(m, str) for m in half):
        raise CheckpointError(f"{doc['folder']}/config.json: export.float16 must list module names")
    return tuple(half)


def _check_header(
    file: Path, expected: dict[str, torch.Tensor], float16: tuple[str, ...] = ()
) -> None:
    """Names, shapes and dtypes from the file's header against the model's, before any
    tensor is read: swapped, missing or resized tensors are named, nothing is allocated.
    Tensors of the modules in `float16` (an export's) may be stored as F16 for an F32."""
    try:
        with safe_open(file, "pt") as f:
            header = {
                k: (tuple(f.get_slice(k).get_shape()), f.get_slice(k).get_dtype()) for k in f.keys()
            }
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise CheckpointError(f"{file}: not a readable safetensors file ({e})") from None
    missing = sorted(set(expected) - set(header))
    unexpected = sorted(set(header) - set(expected))
    if missing or unexpected:
        raise CheckpointError(
            f"{file}: weights do not match the config (missing {missing[:3]}, "
            f"unexpected {unexpected[:3]})"
        )
    for k, v in expected.items():
        shape, dtype = header[k]
        if shape != tuple(v.shape):
            raise CheckpointError(
                f"{file}: tensor {k!r} is {list(shape)}, the config's model needs {list(v.shape)}"
            )
        if v.dtype == torch.float32 and dtype == "F16" and k.split(".", 1)[0] in float16:
            continue  # stored so by `export`, loaded back as fp32
        if dtype != _DTYPES.get(v.dtype):
            raise CheckpointError(
                f"{file}: tensor {k!r} is {dtype}, the model's is {_DTYPES.get(v.dtype)}"
            )


_DTYPES = {torch.float32: "F32", torch.bfloat16: "BF16", torch.float16: "F16", torch.int64: "I64"}


def weights_sha256(path: str | os.PathLike) -> str:
    """The sha256 of a checkpoint's model.safetensors: it names the weights a result was
    measured on, so a later comparison can tell whether it may reuse that result."""
    import hashlib

    h = hashlib.sha256()
    with open(resolve(path) / "model.safetensors", "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load_weights(
    path: str | os.PathLike, model: torch.nn.Module, map_location: str = "cpu"
) -> None:
    """Load model.safetensors into `model`; every tensor must match by name, shape and dtype
    (float16 for float32 only in the modules config.json's `export.float16` lists), and be
    finite."""
    doc = read_doc(path)
    file = Path(doc["folder"]) / "model.safetensors"
    _check_header(file, model.state_dict(), _float16_modules(doc))
    state = _safetensors(file, "weights")
    for k, v in state.items():
        if v.is_floating_point() and not torch.isfinite(v).all():
            raise CheckpointError(f"{file}: tensor {k!r} holds NaN or infinite values")
    model.load_state_dict({k: v.to(map_location) for k, v in state.items()})  # copy_ casts


def export(path: str | os.PathLike, out: str | os.PathLike, float16: tuple[str, ...] = ()) -> Path:
    """The shipped form of a checkpoint (a run directory or a step folder): its weights and
    config.json, without optimiser state. Floating tensors of the top-level modules named
    in `float16` (e.g. "predictor", "decoder") are stored as float16, half their bytes;
    they load back into the fp32 model. Written under a temporary name and renamed over
    `out`, replacing an earlier export."""
    doc = read_doc(path)
    folder = Path(doc.pop("folder"))
    state = _safetensors(folder / "model.safetensors", "weights")
    modules = {k.split(".", 1)[0] for k in state}
    unknown = sorted(set(float16) - modules)
    if unknown:
        raise CheckpointError(
            f"{folder}: no module {unknown} to store in float16 (has {sorted(modules)})"
        )
    for k, v in state.items():
        if not v.is_floating_point():
            continue
        if not torch.isfinite(v).all():
            raise CheckpointError(f"{folder}/model.safetensors: tensor {k!r} is not finite")
        if k.split(".", 1)[0] in float16:
            state[k] = v.half().contiguous()
            if not torch.isfinite(state[k]).all():
                raise CheckpointError(f"tensor {k!r} overflows float16: keep its module in float32")
    out = Path(out)
    if out.exists() and not (out / "model.safetensors").is_file():
        raise CheckpointError(f"{out}: exists and is not a checkpoint folder; not replacing it")
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic.remove_stale(out.parent, out.name)
    atomic.recover_folder(out)  # an export killed mid-swap
    tmp = atomic.temp_path(out)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    save_file(state, tmp / "model.safetensors")
    doc["export"] = {"from": str(folder), "float16": sorted(float16)}
    (tmp / "config.json").write_text(json.dumps(doc, indent=1))
    atomic.replace_folder(tmp, out)
    return out


def config_of(doc: dict) -> Config:
    """The config of a checkpoint's doc (`read_doc`), with plan values left unset (None)
    taken from the defaults of the env its data came from (config.ENV_PLAN_DEFAULTS)."""
    try:
        cfg = Config.from_json(doc["config"])
    except ConfigError as e:
        raise CheckpointError(f"{doc['folder']}/config.json: {e}") from None
    cfg.plan = cfg.plan.resolved(doc.get("meta", {}).get("dataset_attrs", {}).get("env"))
    return cfg


def load(path: str | os.PathLike, map_location: str = "cpu") -> tuple:
    """-> (WorldModel in eval mode, Config, Normaliser, doc dict).

    Plan values left unset (None) take the defaults of the env the model was trained on.
    The weights are checked against the config on the meta device (no memory) first.
    """
    from .model.world_model import WorldModel

    doc = read_doc(path)
    cfg = config_of(doc)
    norm = Normaliser.from_json(
        doc["normaliser"],
        source=f"{doc['folder']}/config.json normaliser",
        widths={"action": cfg.raw_action_dim},
        error=CheckpointError,
    )
    with torch.device("meta"):
        shapes = WorldModel(cfg).state_dict()
    _check_header(Path(doc["folder"]) / "model.safetensors", shapes, _float16_modules(doc))
    model = WorldModel(cfg)
    load_weights(doc["folder"], model, map_location)
    model.eval()
    return model, cfg, norm, doc


def load_optimizer(path: str | os.PathLike, optimizer: torch.optim.Optimizer) -> None:
    f = resolve(path) / "optim.safetensors"
    if not f.exists():
        return
    tensors = _safetensors(f, "optimiser")
    params = [p for group in optimizer.param_groups for p in group["params"]]
    for key, v in tensors.items():
        i, _, k = key.partition(".")
        if not i.isdigit() or int(i) >= len(params) or not k:
            raise CheckpointError(f"{f}: tensor {key!r} names no parameter of the optimiser")
        if k != "step" and v.shape != params[int(i)].shape:
            raise CheckpointError(
                f"{f}: {key!r} is {list(v.shape)}, its parameter {list(params[int(i)].shape)}"
            )
        if not torch.isfinite(v).all():
            raise CheckpointError(f"{f}: tensor {key!r} holds NaN or infinite values")
    _load_optim(optimizer, tensors)
