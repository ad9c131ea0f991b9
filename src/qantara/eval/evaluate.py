"""`qantara eval`: every paradigm of one checkpoint on the same starts and goals."""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numpy as np

from .. import atomic, checkpoint, envs
from ..config import apply_plan
from ..data.hdf5 import content_sha256
from ..infer.policy import Policy, paradigm_class
from ..provenance import cpu_model, provenance
from .protocol import load_eval_data, measure_latency, run_episodes


def evaluate(
    ckpt: str | os.PathLike,
    data_path: str | os.PathLike,
    paradigms: list[str],
    episodes: int = 50,
    seeds: tuple[int, ...] = (0,),
    env_name: str | None = None,
    cached: bool = True,
    progress: bool = True,
    gif: str | None = None,
    plan_overrides: dict | None = None,
    device: str = "cpu",
    latency_episodes: int = 5,
) -> dict:
    """Success rates, starts already solved, latency and throughput per paradigm.

    success_rate counts every episode; success_rate_unsolved_start only those that did
    not start inside the success region. latency_ms_per_step is the paper's figure (batch
    1, its own short run, median over `latency_episodes` after a warm-up episode);
    throughput_ms_per_step is the lockstep evaluation's policy time per episode step.
    """
    model, cfg, norm, doc = checkpoint.load(ckpt, map_location=device)
    cfg = apply_plan(cfg, plan_overrides or {})  # e.g. elites > candidates fails here, by name
    out: dict = {
        "checkpoint": doc["folder"],
        "checkpoint_sha256": checkpoint.weights_sha256(doc["folder"]),
        "data": str(data_path),
        # the episodes themselves: two results compare only on the same digest
        "data_sha256": content_sha256(data_path),
        "episodes_per_seed": episodes,
        "eval_seeds": list(seeds),
        "plan": dataclasses.asdict(cfg.plan),
        "config": cfg.to_json(),  # the checkpoint's, with the plan as evaluated
        "paradigms": {},
    }
    for name in paradigms:  # e.g. bc on a LeWM checkpoint fails here, naming what it serves
        paradigm_class(cfg.model, name)
    gif_frames, gif_solved = {}, {}
    for name in paradigms:
        t_start = time.perf_counter()
        per_seed, per_seed_unsolved, started, ms, records = [], [], [], [], []
        subsets: dict[str, list] = {}  # subset name -> per seed (rate, episodes)
        latency = {}
        for seed in seeds:
            data = load_eval_data(data_path, starts_seed=seed, episodes=episodes)
            env = env_name or data["env"]
            probe = envs.make(env, image_size=data["image_size"])
            policy = Policy(
                model,
                cfg,
                norm,
                name,
                probe.action_space.low,
                probe.action_space.high,
                device=device,
                cached=cached,
            )
            precision = str(policy.dtype).replace("torch.", "")
            path = "cached" if policy.paradigm.cached else "full recompute"
            r = run_episodes(
                env,
                policy,
                data,
                seed=seed,
                progress=progress,
                record=3 if gif and seed == seeds[0] else 0,
                desc=f"{name} seed {seed}",
            )
            unsolved = ~r["started_solved"]
            per_seed.append(100.0 * r["success"].mean())
            per_seed_unsolved.append(
                100.0 * r["success"][unsolved].mean() if unsolved.any() else None
            )
            started.append(int(r["started_solved"].sum()))
            masks = envs.goal_subsets(env, data["start_state"], data["goal_state"])
            for key, mask in masks.items():
                rate = 100.0 * r["success"][mask].mean() if mask.any() else None
                subsets.setdefault(key, []).append((rate, int(mask.sum())))
            ms.append(r["ms_per_step"])
            records += episode_records(seed, data["starts"], r)
            out["episodes_skipped_short"] = data["starts"].skipped_episodes
            if r["frames"]:
                gif_frames[name] = r["frames"]
                gif_solved[name] = [int(x) for x in r["first_success"][: len(r["frames"])]]
            if latency_episodes and seed == seeds[0]:
                n = latency_episodes + 1
                lat_data = load_eval_data(data_path, starts_seed=seed, episodes=n)
                latency = measure_latency(env, policy, lat_data, latency_episodes, 1, seed=seed)
        unsolved_rates = [x for x in per_seed_unsolved if x is not None]
        out["paradigms"][name] = {
            "success_rate": float(np.mean(per_seed)),
            "success_rate_std": float(np.std(per_seed)),
            "success_rate_per_seed": per_seed,
            "success_rate_unsolved_start": (
                float(np.mean(unsolved_rates)) if unsolved_rates else None
            ),
            "success_rate_unsolved_start_per_seed": per_seed_unsolved,
            "episodes": episodes * len(seeds),
            "started_solved": int(sum(started)),
            **{
                f"success_rate_{key}": (
                    float(np.mean([x for x, _ in v if x is not None]))
                    if any(x is not None for x, _ in v)
                    else None
                )
                for key, v in subsets.items()
            },
            **{f"episodes_{key}": int(sum(n for _, n in v)) for key, v in subsets.items()},
            "latency_ms_per_step": latency.get("latency_ms_per_step"),
            **{k: v for k, v in latency.items() if k != "latency_ms_per_step"},
            "throughput_ms_per_step": float(np.mean(ms)),
            "wall_seconds": time.perf_counter() - t_start,
            "predictor_precision": precision,
            "rollout": path,
            "per_episode": records,
        }
    p = out["paradigms"]
    if "cem" in p and "bc" in p and p["bc"]["latency_ms_per_step"]:
        out["latency_ratio_cem_over_bc"] = (
            p["cem"]["latency_ms_per_step"] / p["bc"]["latency_ms_per_step"]
        )
    if gif and gif_frames:
        write_gif(gif, gif_frames, gif_solved)
        out["gif"] = gif
    return out


def saved_result(
    path: str | os.PathLike,
    ckpt: str | os.PathLike,
    data_path: str | os.PathLike,
    paradigm: str,
    episodes: int,
    seeds: tuple[int, ...],
    latency_episodes: int,
) -> tuple[dict | None, str]:
    """A saved evaluation's entry for `paradigm` if it measured what `evaluate` would measure
    now with the checkpoint's own plan: the same weights, evaluation set, episodes, eval seeds
    and latency episodes, on this CPU (latency depends on it). -> (entry, "") or (None, why
    not). A comparison reuses it instead of evaluating the same thing again."""
    import json

    path = Path(path)
    if not path.is_file():
        return None, f"{path}: no such file"
    try:
        saved = json.loads(path.read_text())
        entry = saved["paradigms"].get(paradigm)
        cfg = checkpoint.config_of(checkpoint.read_doc(ckpt))
        checks = {
            "paradigm": entry is not None,
            "weights": same_weights(saved, path, ckpt),
            "evaluation set": Path(saved["data"]).resolve() == Path(data_path).resolve(),
            "episodes": saved["episodes_per_seed"] == episodes,
            "eval seeds": saved["eval_seeds"] == list(seeds),
            "plan": saved["plan"] == dataclasses.asdict(cfg.plan),
            "latency episodes": entry is not None
            and entry.get("latency_episodes") == latency_episodes,
            "CPU": saved["provenance"]["cpu"] == cpu_model(),
        }
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        return None, f"{path}: unreadable as an evaluation ({e!r})"
    differ = [k for k, ok in checks.items() if not ok]
    return (None, f"{path}: other {', '.join(differ)}") if differ else (entry, "")


def same_weights(saved: dict, path: Path, ckpt: str | os.PathLike) -> bool:
    """Whether `saved` was measured on ckpt's weights: by the sha256 it records, or, for an
    evaluation saved before evaluations recorded one, by git: the weights now are the
    blob committed by the last commit that touched the evaluation's file."""
    if "checkpoint_sha256" in saved:
        return saved["checkpoint_sha256"] == checkpoint.weights_sha256(ckpt)
    import subprocess

    weights = checkpoint.resolve(ckpt) / "model.safetensors"

    def git(cwd: Path, *args: str) -> str | None:
        out = subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True)
        return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else None

    commit = git(path.parent, "log", "-1", "--format=%H", "--", path.name)
    then = commit and git(weights.parent, "rev-parse", f"{commit}:./{weights.name}")
    return bool(then) and then == git(weights.parent, "hash-object", weights.name)


def episode_records(seed: int, starts, r: dict) -> list[dict]:
    """One record per episode: where it started, when (if ever) it succeeded, its cost."""
    return [
        {
            "seed": seed,
            "start_row": int(starts.rows[i]),
            "episode": int(starts.episode[i]),
            "start_step": int(starts.step[i]),
            "started_solved": bool(r["started_solved"][i]),
            "first_success_step": int(r["first_success"][i]) if r["success"][i] else None,
            "env_steps": int(r["episode_steps"][i]),
            "policy_seconds": float(r["episode_seconds"][i]),
        }
        for i in range(len(starts.rows))
    ]


def write_gif(
    path: str | os.PathLike,
    frames_by_paradigm: dict[str, list[list[np.ndarray]]],
    solved_at: dict[str, list[int]] | None = None,
    scale: int = 3,
) -> None:
    """Rows = paradigms (labelled), columns = recorded episodes; each tile is observation |
    goal, framed green from the step the episode is solved (`solved_at`: the first solved
    step, 0 if it started solved, -1 if never), red at the end if it never is."""
    import imageio.v2 as imageio
    from PIL import Image, ImageDraw

    names = list(frames_by_paradigm)
    solved_at = solved_at or {}
    # an episode that is over (solved) holds its last frame
    T = max(len(ep) for eps in frames_by_paradigm.values() for ep in eps)
    video = []
    for t in range(T):
        rows = []
        for n in names:
            tiles = []
            for i, ep in enumerate(frames_by_paradigm[n]):
                tile = ep[min(t, len(ep) - 1)].repeat(scale, 0).repeat(scale, 1)
                first = (solved_at.get(n) or [-1] * (i + 1))[i]
                if 0 <= first <= t:
                    colour, text = (40, 170, 60), f"solved at step {first}"
                elif first < 0 and t == T - 1:
                    colour, text = (210, 40, 40), "not solved"
                else:
                    colour, text = (200, 200, 200), ""
                img = Image.fromarray(np.pad(tile, ((4, 4), (4, 4), (0, 0))))
                draw = ImageDraw.Draw(img)
                draw.rectangle([0, 0, img.width - 1, img.height - 1], outline=colour, width=4)
                ink = {"fill": (255, 255, 255), "stroke_width": 1, "stroke_fill": (0, 0, 0)}
                draw.text((8, 6), "observation", **ink)
                draw.text((img.width // 2 + 4, 6), "goal", **ink)
                if text:
                    draw.text((8, img.height - 18), text, **{**ink, "fill": colour})
                tiles.append(np.asarray(img))
            row = np.concatenate(tiles, 1)
            label = Image.new("RGB", (110, row.shape[0]), (255, 255, 255))
            ImageDraw.Draw(label).text((4, 4), f"{n}\nstep {t}", fill=(0, 0, 0))
            rows.append(np.concatenate([np.asarray(label), row], axis=1))
        video.append(np.concatenate(rows, axis=0))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, video, duration=0.1, loop=0)


def markdown_table(result: dict) -> str:
    def pct(x):
        return "-" if x is None else f"{x:.1f}"

    def ms(x):
        return "-" if x is None else f"{x:.2f}"

    lines = [
        "| paradigm | SR (%) | SR, unsolved starts (%) | std over seeds | episodes | "
        "started solved | latency ms / env step (batch 1) | throughput ms / env step (lockstep) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in result["paradigms"].items():
        lines.append(
            f"| {name} | {pct(r['success_rate'])} | {pct(r['success_rate_unsolved_start'])} | "
            f"{r['success_rate_std']:.1f} | {r['episodes']} | {r['started_solved']} | "
            f"{ms(r['latency_ms_per_step'])} | {ms(r['throughput_ms_per_step'])} |"
        )
    for name, r in result["paradigms"].items():
        for key in sorted(k[len("episodes_") :] for k in r if k.startswith("episodes_")):
            lines.append(
                f"\n{name}: SR on episodes where {key.replace('_', ' ')} "
                f"({r['episodes_' + key]} episodes): {pct(r['success_rate_' + key])}"
            )
    precisions = {n: r.get("predictor_precision", "-") for n, r in result["paradigms"].items()}
    cpu = (result.get("provenance") or {}).get("cpu", "this machine")
    lines.append(
        f"\nHost: {cpu}; predictor precision: "
        + ", ".join(f"{n} {p}" for n, p in precisions.items())
    )
    if "latency_ratio_cem_over_bc" in result:
        lines.append(
            f"\nLatency ratio CEM / BC per env step (batch 1): "
            f"{result['latency_ratio_cem_over_bc']:.1f}x"
        )
    return "\n".join(lines)


def with_provenance(result: dict) -> dict:
    """The result with the code, host and precision that made it, which its table names; one
    that already has it (`qantara eval` attaches it before printing) is returned as it is."""
    if "provenance" in result:
        return result
    return {**result, "provenance": provenance(result.get("command"))}


def save_result(path: str | os.PathLike, result: dict) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    result = with_provenance(result)
    atomic.write_json(path, result)  # the table below names the host from this provenance
    atomic.write_text(path.with_suffix(".md"), markdown_table(result) + "\n")
