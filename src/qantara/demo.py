"""`qantara demo`: the whole pipeline on Two-Room at CPU scale, end to end.

collect -> train (cpu preset) -> evaluate CEM, BC and video-inverse from the
one checkpoint -> print the table, save the curves, the bar chart, a GIF and the
run's HTML report (decoded rollouts and the noise square included).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from .config import preset
from .data.collect import collect
from .errors import ResumeConfigMismatch
from .eval.evaluate import evaluate, markdown_table, save_result
from .report.page import build_report
from .report.plots import plot_losses, plot_success
from .train.loop import train


def demo(
    out: str = "runs/demo",
    episodes: int = 400,
    steps: int = 1200,
    eval_episodes: int = 20,
    seed: int = 11,
) -> dict:
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    data = out_dir / "tworoom.h5"
    if not data.exists():
        print(f"[1/3] collecting {episodes} Two-Room episodes -> {data}")
        collect("tworoom", episodes, data, seed=seed, workers=2)
    else:
        print(f"[1/3] reusing {data}")
    cfg = preset("cpu")
    cfg.train.steps, cfg.train.seed = steps, seed
    run = out_dir / "model"
    print(f"[2/3] training the cpu preset for {steps} steps -> {run}")
    try:
        train(data, cfg, run, resume=True)
    except ResumeConfigMismatch:  # a demo run of another version: keep it, start afresh
        kept = run.with_name(f"model-previous-{time.strftime('%Y%m%d-%H%M%S')}")
        run.rename(kept)
        print(f"      {run} was trained with another config; moved it to {kept}")
        train(data, cfg, run, resume=True)
    plot_losses(run / "metrics.csv", out_dir / "losses.png", "Qantara cpu preset, Two-Room")
    print(f"[3/3] evaluating cem, bc, video_inverse on {eval_episodes} episodes")
    res = evaluate(
        run,
        data,
        ["cem", "bc", "video_inverse"],
        episodes=eval_episodes,
        seeds=(0,),
        gif=str(out_dir / "episodes.gif"),
    )
    res["command"] = "qantara demo"
    res["minutes"] = (time.perf_counter() - t0) / 60
    save_result(out_dir / "eval.json", res)
    plot_success(res, out_dir / "success.png", "Two-Room, cpu preset (demo)")
    index = build_report(run, [out_dir / "eval.json"], out_dir / "report", data)
    print(markdown_table(res))
    print(f"\nfigures: {out_dir}/losses.png, {out_dir}/success.png, {out_dir}/episodes.gif")
    print(f"report: {index}")
    print(f"total {res['minutes']:.1f} min; results in {out_dir / 'eval.json'}")
    return json.loads((out_dir / "eval.json").read_text())
