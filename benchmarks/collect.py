"""Collection rate (env steps/s, 2 workers, 64 px pixels) and what the data looks like.

Push-T: how far the block moves and turns over 25-step windows, how many windows
start already solved. Reacher: the fraction of near-static steps, windows solved
at the start. Writes results/collect-<env>.json.

    python benchmarks/collect.py pusht --episodes 100
    python benchmarks/collect.py reacher --episodes 40
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import write_result  # noqa: E402

from qantara import envs  # noqa: E402
from qantara.data.collect import collect  # noqa: E402
from qantara.data.stats import started_solved  # noqa: E402

GOAL = 25


def windows(ep_len, ep_off):
    for n, off in zip(ep_len, ep_off):
        for s in range(n - GOAL):
            yield off + s


def pusht_stats(f) -> dict:
    from qantara.envs.checks import wrap_angle as wrap
    from qantara.envs.pusht import ANGLE_TOL, POS_TOL

    st = f["state"][()]
    rows = np.fromiter(windows(f["ep_len"][()], f["ep_offset"][()]), np.int64)
    move = np.linalg.norm(st[rows + GOAL, 2:4] - st[rows, 2:4], axis=1)
    turn = np.degrees(np.abs(wrap(st[rows + GOAL, 4] - st[rows, 4])))
    a, g = st[rows], st[rows + GOAL]  # the env's success test, vectorised
    solved = np.sum(
        (np.linalg.norm(a[:, :4] - g[:, :4], axis=1) < POS_TOL)
        & (np.abs(wrap(a[:, 4] - g[:, 4])) < ANGLE_TOL)
    )
    coll = f["collector"][()]
    return {
        "windows": len(rows),
        "block_move_px": {"median": float(np.median(move)), "p90": float(np.percentile(move, 90))},
        "block_turn_deg": {"median": float(np.median(turn)), "p90": float(np.percentile(turn, 90))},
        "windows_moving_over_20px_or_20deg": float(np.mean((move > 20) | (turn > 20))),
        "windows_started_solved": float(solved / len(rows)),
        "goal_directed_episode_fraction": float(coll[f["ep_offset"][()]].mean()),
    }


def reacher_stats(f) -> dict:
    from qantara.envs.checks import wrap_angle as wrap
    from qantara.envs.reacher import TOLERANCE

    st = f["state"][()]
    rows = np.fromiter(windows(f["ep_len"][()], f["ep_offset"][()]), np.int64)
    speed = np.abs(st[:, 2:4]).max(1)
    solved = np.all(np.abs(wrap(st[rows, :2] - st[rows + GOAL, :2])) < TOLERANCE, axis=1)
    return {
        "windows": len(rows),
        "near_static_step_fraction_qvel_below_0.1": float(np.mean(speed < 0.1)),
        "near_static_step_fraction_qvel_below_0.5": float(np.mean(speed < 0.5)),
        "windows_started_solved": float(solved.mean()),
        "shoulder_range_rad": [float(st[:, 0].min()), float(st[:, 0].max())],
    }


STATS = {"pusht": pusht_stats, "reacher": reacher_stats}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("env", choices=envs.names())
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--render-every", type=int, help="cube: render 1 row in k")
    ap.add_argument("--look", choices=["fast", "original"], help="cube: rendering look")
    ap.add_argument("--out")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "data.h5"
        steps = envs.spec(args.env).episode_steps
        kw = {"render_every": args.render_every} if args.render_every else {}
        env_kw = {"look": args.look} if args.look else {}
        rate = collect(
            args.env,
            args.episodes,
            path,
            seed=0,
            workers=args.workers,
            image_size=64,
            max_steps=steps,
            collector_kwargs=kw,
            env_kwargs=env_kw,
        )
        doc = {"command": "python benchmarks/collect.py " + shlex.join(sys.argv[1:]), **rate}
        doc.pop("path")
        doc["bytes_per_row"] = path.stat().st_size / (rate["env_steps"] + rate["episodes"])
        doc["data"] = {}
        if args.env in STATS:
            with h5py.File(path) as f:
                doc["data"] = STATS[args.env](f)
        doc["data"]["started_solved"] = started_solved(args.env, path, max_windows=2000)
    out = Path(args.out or f"results/collect-{args.env}.json")
    write_result(out, doc)


if __name__ == "__main__":
    main()
