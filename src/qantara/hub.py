"""Checkpoints in the Hugging Face Hub's layout: a folder (or a Hub repo) holding
`config.json`, `model.safetensors` and a `README.md` model card.

The shipped form `qantara export` writes is already that layout; this module adds the
card (data, recipe, metrics, the training commit, the licence) and loading by repo id
through `huggingface_hub` (the optional extra `qantara[hub]`). A local folder needs no
network and no extra. Loading still goes through `checkpoint.load`: shapes checked against
the config before anything is allocated, no unpickling. Pushing is huggingface_hub's own
call: `huggingface_hub.upload_folder(repo_id=..., folder_path=FOLDER)`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from . import atomic, checkpoint
from .errors import CheckpointError

CARD = "README.md"
KINDS = {"qantara": "Qantara world model", "lewm": "LeWM baseline", "gcbc": "GCBC baseline"}
LICENCE = "mit"


def resolve(path_or_repo_id: str | os.PathLike, revision: str | None = None) -> Path:
    """A local checkpoint folder (or run directory) as is; anything else is taken for a Hub
    repo id and fetched (config, weights, card) into huggingface_hub's cache."""
    local = Path(path_or_repo_id)
    if local.exists():
        return local
    repo = str(path_or_repo_id)
    try:
        from huggingface_hub import snapshot_download
    except ImportError:
        raise CheckpointError(
            f"{repo}: no such checkpoint folder; to fetch it as a Hub repo id install the "
            "hub extra (pip install 'qantara[hub]')"
        ) from None
    try:
        folder = snapshot_download(
            repo, revision=revision, allow_patterns=["config.json", "model.safetensors", CARD]
        )
    except Exception as e:  # offline, unknown repo, no network: one clear line
        offline = os.environ.get("HF_HUB_OFFLINE", "") not in ("", "0")
        why = "HF_HUB_OFFLINE is set and it is not in the local cache" if offline else str(e)
        raise CheckpointError(
            f"{repo}: not a local checkpoint folder, and the Hub repo could not be fetched "
            f"({why.splitlines()[0] if why else type(e).__name__})"
        ) from None
    return Path(folder)


def from_pretrained(
    path_or_repo_id: str | os.PathLike, revision: str | None = None, device: str = "cpu"
) -> tuple:
    """-> (WorldModel in eval mode, Config, Normaliser, doc), from a folder or a repo id."""
    return checkpoint.load(resolve(path_or_repo_id, revision), map_location=device)


def save_pretrained(
    path: str | os.PathLike,
    out: str | os.PathLike,
    float16: tuple[str, ...] = (),
    metrics: str | os.PathLike | None = None,
) -> Path:
    """The shipped form of a checkpoint (`checkpoint.export`) with its model card; `metrics`
    an evaluation JSON of `qantara eval` whose success rates the card lists."""
    out = checkpoint.export(path, out, float16)
    write_card(out, metrics)
    return out


def write_card(
    folder: str | os.PathLike, metrics: str | os.PathLike | None = None, note: str = ""
) -> Path:
    """(Re)write the model card of an exported checkpoint folder, atomically; `note` is a
    sentence the card's metrics section adds (e.g. what the evaluation was made on)."""
    folder = Path(folder)
    doc = checkpoint.read_doc(folder)
    result = None
    if metrics is not None:
        try:
            result = json.loads(Path(metrics).read_text())
        except (OSError, ValueError) as e:
            raise CheckpointError(f"{metrics}: not a readable evaluation JSON ({e})") from None
    text = model_card(doc, result, name=folder.name, note=note)
    try:  # the Hub's own parser checks the card's metadata block, where it is installed
        from huggingface_hub import ModelCard

        ModelCard(text)
    except ImportError:
        pass
    atomic.write_text(folder / CARD, text)
    return folder / CARD


def _metrics_table(result: dict) -> list[str]:
    prov = result.get("provenance") or {}
    rows = [
        "| paradigm | success rate % | SR, unsolved starts % | episodes | latency ms / step |",
        "|---|---|---|---|---|",
    ]
    for name, r in (result.get("paradigms") or {}).items():
        sr = f"{r['success_rate']:.1f}"
        if r.get("success_rate_std") is not None:
            sr += f" +- {r['success_rate_std']:.1f}"
        unsolved = r.get("success_rate_unsolved_start")
        lat = r.get("latency_ms_per_step")
        rows.append(
            f"| {name} | {sr} | {'-' if unsolved is None else f'{unsolved:.1f}'} | "
            f"{r.get('episodes', '-')} | {'-' if lat is None else f'{lat:.1f}'} |"
        )
    host = prov.get("cpu", "an unrecorded host")
    rows += ["", f"Evaluated on {host}: `{result.get('command', '')}`."]
    return rows


def model_card(doc: dict, result: dict | None = None, name: str | None = None, note="") -> str:
    """The card's text: Hub metadata, then data, recipe, metrics, provenance, use, licence."""
    cfg = doc["config"]
    meta = doc.get("meta", {})
    attrs = meta.get("dataset_attrs", {})
    env = attrs.get("env", "unknown")
    prov = meta.get("provenance") or {}
    model = cfg.get("model", "qantara")
    name = name or f"{env}-{model}"
    t, o, p = cfg["train"], cfg["objective"], cfg["predictor"]
    from .model.world_model import EXTENSIONS, MODEL_PARADIGMS

    served = ", ".join(MODEL_PARADIGMS.get(model, ()))
    if EXTENSIONS.get(model):
        served += f" (and {', '.join(EXTENSIONS[model])})"
    lines = [
        "---",
        "library_name: qantara",
        f"license: {LICENCE}",
        "tags:",
        "- world-model",
        "- jepa",
        "- robotics",
        f"- {env}",
        "---",
        "",
        f"# {name}",
        "",
        f"A {KINDS.get(model, model)} of the Qantara library, trained end to end from pixels on "
        f"`{env}`. One checkpoint serves the paradigms {served}, chosen at "
        "run time.",
        "",
        "## Data",
        "",
        f"- dataset: `{meta.get('data', 'unrecorded')}` (env `{env}`; attributes "
        f"{json.dumps({k: v for k, v in attrs.items() if k != 'env'})})",
        f"- clips: {cfg['num_frames']} frames every {cfg['frameskip']} env steps, "
        f"{cfg['encoder']['image_size']} px",
        "",
        "## Recipe",
        "",
        f"- preset `{cfg.get('preset')}`, {t['steps'] or 'epochs'} steps at batch "
        f"{t['batch_size']}, lr {t['lr']}, seed {t['seed']}",
        f"- encoder `{cfg['encoder']['kind']}`, latent {cfg['encoder']['latent_dim']}; "
        f"predictor width {p['width']}, depth {p['depth']}, {p['heads']} x {p['head_dim']} heads",
        f"- objective: w_state {o['w_state']}, w_action {o['w_action']}, w_sigreg "
        f"{o['w_sigreg']}, modes {', '.join(o['modes'])}, gamma {o['gamma']}",
        f"- stored in float16: {', '.join(doc.get('export', {}).get('float16', [])) or 'nothing'}",
        "",
        "## Metrics",
        "",
        *(_metrics_table(result) if result else ["Not evaluated with this card."]),
        *(["", note] if note else []),
        "",
        "## Provenance",
        "",
        f"- training commit `{prov.get('git_commit', 'unrecorded')}`"
        f"{' (with uncommitted changes)' if prov.get('git_dirty') else ''}",
        f"- trained on {prov.get('cpu', 'an unrecorded host')}, "
        f"{meta.get('train_precision', 'fp32')}, torch "
        f"{(prov.get('packages') or {}).get('torch', 'unrecorded')}",
        f"- step {doc.get('step')} of {meta.get('total_steps', '?')}",
        "",
        "## Use",
        "",
        "```python",
        "import qantara",
        f'policy = qantara.Policy.from_pretrained("{name}", paradigm="bc")  # a folder or repo id',
        "action = policy.act(obs['pixels'])  # cem also needs goal=goal_pixels",
        "```",
        "",
        "## Licence",
        "",
        "MIT, as the Qantara library.",
        "",
    ]
    return "\n".join(lines)
