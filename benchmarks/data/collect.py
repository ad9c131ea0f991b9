"""Collection rate (env steps/s, 2 workers, 64 px pixels) and what the data looks like.

Every env: episode lengths and the fraction of 25-step windows that start already
solved. Push-T: the collector's action std (DINO-WM's human demos: ~0.20 per axis),
how far the block moves and turns over 25-step windows, and for the fixed-goal
expert the fraction of episodes that end with coverage > 0.95 and their lengths.
Reacher: the fraction of near-static steps. Two-Room: episodes crossing the door. Push-T: steps
that move the block. Cube: windows whose cube stays within 0.04 m. Writes
results/data/collect-<env>[-<policy>].json.

    python benchmarks/data/collect.py tworoom --episodes 200
    python benchmarks/data/collect.py pusht --episodes 50
    python benchmarks/data/collect.py reacher --episodes 40 [--policy random]
    python benchmarks/data/collect.py cube --episodes 10 --render-every 5 [--policy plan]

--from-data PATH measures a dataset already collected (the suite's whole training set, say)
instead of collecting a sample: the same figures, no rate, the file's collection attrs beside.

    python benchmarks/data/collect.py cube --from-data data/cube-cpu.h5 \
        --out results/data/collect-cube-suite-train.json
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara import envs  # noqa: E402
from qantara.data.collect import collect  # noqa: E402
from qantara.data.hdf5 import env_attribute, open_dataset  # noqa: E402
from qantara.data.stats import started_solved  # noqa: E402
from qantara.errors import DatasetError  # noqa: E402

GOAL = 25
COMMAND = "python benchmarks/data/collect.py " + shlex.join(sys.argv[1:])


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
    ep_len, off = f["ep_len"][()], f["ep_offset"][()]
    act = f["action"][()]
    act = act[~np.isnan(act).any(1)]
    out = {}
    if (coll == 2).any():  # the fixed-goal expert
        final = f["coverage"][()][off + ep_len - 1]
        done = final > 0.95
        out["expert"] = {
            "episodes_ending_with_coverage_over_0.95": float(done.mean()),
            "final_coverage_median": float(np.median(final)),
            "steps_of_those_episodes": {
                "mean": float((ep_len[done] - 1).mean()) if done.any() else None,
                "median": float(np.median(ep_len[done] - 1)) if done.any() else None,
                "max": int((ep_len[done] - 1).max()) if done.any() else None,
            },
        }
    # a step moves the block when it shifts > 0.5 px or turns > 0.5 deg (within episodes)
    inside = np.ones(len(st) - 1, bool)
    inside[(off + ep_len - 1)[:-1]] = False  # no step across an episode boundary
    shift = np.linalg.norm(np.diff(st[:, 2:4], axis=0), axis=1)
    spin = np.degrees(np.abs(wrap(np.diff(st[:, 4]))))
    pushing = ((shift > 0.5) | (spin > 0.5))[inside]
    return {
        **out,
        "steps_moving_block": float(pushing.mean()),
        "action_std_per_axis": act.std(0).tolist(),
        "dino_wm_human_demo_action_std_per_axis": 0.20,
        "windows": len(rows),
        "block_move_px": {"median": float(np.median(move)), "p90": float(np.percentile(move, 90))},
        "block_turn_deg": {"median": float(np.median(turn)), "p90": float(np.percentile(turn, 90))},
        "windows_moving_over_20px_or_20deg": float(np.mean((move > 20) | (turn > 20))),
        "windows_started_solved": float(solved / len(rows)),
        "episodes_by_collector": {
            name: float((coll[off] == code).mean())
            for code, name in enumerate(("weak", "edges", "expert"))
        },
    }


def cube_stats(f) -> dict:
    from qantara.envs.cube import CUBE_QPOS, SUCCESS_RADIUS

    qpos = f["qpos"][()]
    rows = np.fromiter(windows(f["ep_len"][()], f["ep_offset"][()]), np.int64)
    cube = qpos[:, CUBE_QPOS]
    still = np.linalg.norm(cube[rows + GOAL] - cube[rows], axis=1) <= SUCCESS_RADIUS
    return {"windows": len(rows), "windows_cube_within_0.04m_25_steps_later": float(still.mean())}


def reacher_stats(f) -> dict:
    from qantara.envs.reacher import TOLERANCE

    st = f["state"][()]
    rows = np.fromiter(windows(f["ep_len"][()], f["ep_offset"][()]), np.int64)
    speed = np.abs(st[:, 2:4]).max(1)
    solved = np.all(np.abs(st[rows, :2] - st[rows + GOAL, :2]) < TOLERANCE, axis=1)  # no wrap
    return {
        "windows": len(rows),
        "near_static_step_fraction_qvel_below_0.1": float(np.mean(speed < 0.1)),
        "near_static_step_fraction_qvel_below_0.5": float(np.mean(speed < 0.5)),
        "windows_started_solved": float(solved.mean()),
        "shoulder_range_rad": [float(st[:, 0].min()), float(st[:, 0].max())],
    }


def tworoom_stats(f) -> dict:
    from qantara.envs.tworoom import TwoRoomLayout

    reached, off, ep_len = f["reached"][()], f["ep_offset"][()], f["ep_len"][()]
    # the expert's noise alone, without walls: the fraction of 25-step walks along a fixed
    # unit direction that end within the success radius of their start
    L, rng = TwoRoomLayout(), np.random.default_rng(0)
    steps = np.clip(np.array([1.0, 0.0]) + rng.normal(0.0, 2.0, (20000, GOAL, 2)), -1, 1)
    walk = L.speed * steps.sum(1)
    st = f["state"][()]
    crossed = np.array(
        [len(np.unique(st[o : o + n, 0] < L.wall_x)) == 2 for o, n in zip(off, ep_len)]
    )
    return {
        "episodes_crossing_the_door": float(crossed.mean()),
        "episodes_arriving": float(reached[off + ep_len - 1].mean()),
        "free_space_walks_ending_within_16_of_their_start": float(
            np.mean(np.linalg.norm(walk, axis=1) < L.success_radius)
        ),
    }


def lengths(f) -> dict:
    n = f["ep_len"][()] - 1  # env steps (rows - 1)
    return {
        "min": int(n.min()),
        "mean": float(n.mean()),
        "median": float(np.median(n)),
        "max": int(n.max()),
    }


STATS = {
    "pusht": pusht_stats,
    "reacher": reacher_stats,
    "tworoom": tworoom_stats,
    "cube": cube_stats,
}


def data_figures(env: str, path: Path) -> dict:
    with h5py.File(path) as f:
        figures = {"episode_steps": lengths(f)}
        if env in STATS:
            figures.update(STATS[env](f))
    figures["started_solved"] = started_solved(env, path, max_windows=2000)
    return figures


def measure_existing(env: str, path: Path) -> dict:
    with open_dataset(path) as f:  # a missing or unreadable file: a DatasetError naming it
        if env_attribute(path, f) != env:
            raise DatasetError(f"{path}: holds env {f.attrs.get('env')!r}, not {env!r}")
        attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
        n_eps = len(f["ep_len"])
    return {
        "command": COMMAND,
        "env": env,
        "dataset": str(path),
        "dataset_bytes": path.stat().st_size,
        "episodes": n_eps,
        "collection_attrs": attrs,
        "data": data_figures(env, path),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("env", choices=envs.names())
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--render-every", type=int, help="cube: render 1 row in k")
    ap.add_argument("--look", choices=["fast", "original"], help="cube, reacher: rendering look")
    ap.add_argument("--policy", help="the collector (see qantara collect)")
    ap.add_argument("--out")
    ap.add_argument("--from-data", type=Path, help="measure this dataset; collect nothing")
    args = ap.parse_args()
    if args.from_data:
        out = Path(args.out or f"results/data/collect-{args.env}-{args.from_data.stem}.json")
        write_result(out, measure_existing(args.env, args.from_data))
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "data.h5"
        steps = envs.spec(args.env).episode_steps
        kw = {"render_every": args.render_every} if args.render_every else {}
        if args.policy:
            kw["policy"] = args.policy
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
        doc = {"command": COMMAND, **rate}
        doc.pop("path")
        doc["bytes_per_row"] = path.stat().st_size / (rate["env_steps"] + rate["episodes"])
        doc["data"] = data_figures(args.env, path)
    default = envs.spec(args.env).policies[:1]
    suffix = f"-{args.policy}" if args.policy and (args.policy,) != default else ""
    out = Path(args.out or f"results/data/collect-{args.env}{suffix}.json")
    write_result(out, doc)


if __name__ == "__main__":
    main()
