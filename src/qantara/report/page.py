"""`qantara report`: one static HTML page per run, viewable offline.

The page holds the run's config and data, its loss curves, a success-rate table per
evaluation (both success rates, latency and throughput), the evaluations' episode
GIFs, the decoded rollouts and the noise square. Every image is a file beside
`index.html`, referenced by a relative path; no script, no stylesheet or font is
fetched, so the folder can be zipped, mailed or opened from a file manager.
"""

from __future__ import annotations

import html
import json
import os
import shutil
from pathlib import Path

from .. import atomic, checkpoint
from ..errors import DatasetError
from .noise_square import plot_noise_square
from .plots import plot_losses, plot_success
from .rollouts import decoded_rollouts, plot_rollouts

STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
table { border-collapse: collapse; margin: 0.5em 0 1em; }
td, th { border: 1px solid #ccc; padding: 0.3em 0.7em; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
img { max-width: 100%; border: 1px solid #eee; }
pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; font-size: 0.8em; }
.note { color: #666; font-size: 0.9em; }
"""


def _esc(x) -> str:
    return html.escape(str(x))


def _pct(x) -> str:
    return "-" if x is None else f"{x:.1f}"


def _ms(x) -> str:
    return "-" if x is None else f"{x:.1f}"


def sr_table(result: dict) -> str:
    head = (
        "<tr><th>paradigm</th><th>SR (%)</th><th>std over seeds</th>"
        "<th>SR, unsolved starts (%)</th><th>episodes</th><th>started solved</th>"
        "<th>latency ms / env step (batch 1)</th><th>throughput ms / env step</th></tr>"
    )
    rows = [
        f"<tr><td>{_esc(name)}</td><td>{_pct(r['success_rate'])}</td>"
        f"<td>{_pct(r['success_rate_std'])}</td><td>{_pct(r['success_rate_unsolved_start'])}</td>"
        f"<td>{r['episodes']}</td><td>{r['started_solved']}</td>"
        f"<td>{_ms(r.get('latency_ms_per_step'))}</td>"
        f"<td>{_ms(r.get('throughput_ms_per_step'))}</td></tr>"
        for name, r in result["paradigms"].items()
    ]
    return "<table>" + head + "".join(rows) + "</table>"


def _read_eval(path: Path) -> dict:
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetError(f"{path}: not an evaluation JSON ({e})") from None
    if not isinstance(doc, dict) or "paradigms" not in doc:
        raise DatasetError(f"{path}: not an evaluation JSON (no 'paradigms')")
    return doc


def build_report(
    run_dir: str | os.PathLike,
    evals: list[str | os.PathLike] = (),
    out_dir: str | os.PathLike | None = None,
    data: str | os.PathLike | None = None,
    rollout_episodes: int = 3,
    rollout_steps: int = 6,
) -> Path:
    """Write `out_dir/index.html` (default RUN_DIR/report) and its images; returns its path.

    run_dir: a run directory or a checkpoint folder. data: the dataset the rollouts are
    drawn from (default: the first evaluation's data, else the training data).
    """
    run_dir = Path(run_dir)
    out = Path(out_dir) if out_dir else run_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    model, cfg, norm, doc = checkpoint.load(run_dir)
    meta = doc.get("meta", {})
    results = [(Path(p), _read_eval(Path(p))) for p in evals]
    parts = [f"<h1>Qantara run report: {_esc(run_dir.name)}</h1>"]
    parts.append(
        f"<p class='note'>checkpoint {_esc(doc['folder'])}, step {doc.get('step')} of "
        f"{meta.get('total_steps', '?')}; preset {_esc(cfg.preset)}, model {_esc(cfg.model)}</p>"
    )

    parts.append("<h2>Data</h2>")
    attrs = meta.get("dataset_attrs", {})
    rows = "".join(f"<tr><td>{_esc(k)}</td><td>{_esc(v)}</td></tr>" for k, v in attrs.items())
    parts.append(
        f"<p>training data: <code>{_esc(meta.get('data', '?'))}</code>; episodes shorter than "
        f"one clip skipped: {meta.get('skipped_episodes', '?')}</p><table>{rows}</table>"
    )

    parts.append("<h2>Training</h2>")
    metrics = run_dir / "metrics.csv"
    if metrics.exists():
        plot_losses(metrics, out / "losses.png", f"{run_dir.name}")
        parts.append("<img src='losses.png' alt='loss curves'>")
    else:
        parts.append("<p class='note'>no metrics.csv in this folder (a shipped checkpoint)</p>")
    if cfg.model == "qantara":
        modes = tuple(cfg.objective.modes)
        chain = cfg.objective.chain == "cumprod"
        plot_noise_square(out / "noise-square.png", modes, cumulative=chain)
        parts.append(
            "<h3>Where training samples (tau_a, tau_z)</h3><img src='noise-square.png' "
            "alt='noise square' style='max-width:480px'>"
        )

    parts.append("<h2>Evaluation</h2>")
    if not results:
        parts.append("<p class='note'>no evaluation given (--eval JSON)</p>")
    for i, (path, res) in enumerate(results):
        parts.append(
            f"<h3>{_esc(path.name)}</h3><p class='note'>data <code>{_esc(res.get('data'))}"
            f"</code>, {res.get('episodes_per_seed')} episodes x eval seeds "
            f"{_esc(res.get('eval_seeds'))}</p>"
        )
        parts.append(sr_table(res))
        plot_success(res, out / f"success-{i}.png", path.stem)
        parts.append(f"<img src='success-{i}.png' alt='success rates' style='max-width:420px'>")
        gif = res.get("gif")
        if gif and Path(gif).exists():
            shutil.copyfile(gif, out / f"episodes-{i}.gif")
            parts.append(
                f"<p>episodes (observation | goal; green once solved, red if never):</p>"
                f"<img src='episodes-{i}.gif' alt='episodes'>"
            )

    parts.append("<h2>Decoded rollouts</h2>")
    source = data or (results[0][1].get("data") if results else None) or meta.get("data")
    if cfg.model != "qantara":
        parts.append(f"<p class='note'>a {_esc(cfg.model)} checkpoint: no rollouts drawn</p>")
    elif model.decoder is None:
        parts.append("<p class='note'>this checkpoint has no decoder (objective.w_decoder = 0)</p>")
    elif not source or not Path(source).exists():
        parts.append(f"<p class='note'>no dataset to draw from ({_esc(source)} not found)</p>")
    else:
        r = decoded_rollouts(model, cfg, norm, source, rollout_episodes, rollout_steps)
        plot_rollouts(r, out / "rollouts.png", f"open-loop rollouts from one frame ({source})")
        mse = "".join(
            f"<tr><td>{_esc(k)}</td>" + "".join(f"<td>{x:.3f}</td>" for x in v) + "</tr>"
            for k, v in r["latent_mse_per_step"].items()
        )
        steps = "".join(f"<th>t={t + 1}</th>" for t in range(rollout_steps))
        parts.append(
            "<img src='rollouts.png' alt='decoded rollouts'><p>latent MSE against the encoded "
            f"truth, per step:</p><table><tr><th>actions</th>{steps}</tr>{mse}</table>"
        )

    parts.append("<h2>Config</h2>")
    parts.append(f"<pre>{_esc(json.dumps(cfg.to_json(), indent=1))}</pre>")
    page = (
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>Qantara report: {_esc(run_dir.name)}</title><style>{STYLE}</style></head>"
        f"<body>{''.join(parts)}</body></html>"
    )
    index = out / "index.html"
    atomic.write_text(index, page)
    return index
