"""Write the LeRobot v3.0 test fixture with the `lerobot` package itself (run in the side
environment of lerobot_side_env.sh, never in the project's: lerobot pins an older torch).

    python benchmarks/data/lerobot_fixture.py --out tests/fixtures/lerobot-v3

A dot pushed around a 64 px canvas by its actions, 4 episodes of 12-25 frames at 10 fps:
one camera as video (LeRobot's default AV1 encoding), one as PNG images, a 2-d state and
a 2-d action. Beside the dataset, `expected.npz` holds the frames and arrays as they were
handed to LeRobot, and `MADE_BY.json` the command and package versions.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np


def scene(rng: np.random.Generator, length: int):
    """Frames, states and actions of one episode: a dot whose velocity is the action."""
    pos = rng.uniform(12, 52, size=2)
    frames, states, actions = [], [], []
    yy, xx = np.mgrid[0:64, 0:64]
    for _ in range(length):
        act = rng.uniform(-1, 1, size=2).astype(np.float32)
        img = np.zeros((64, 64, 3), np.uint8)
        img[..., 2] = 40 + (yy + xx).astype(np.uint8) // 2  # a gradient floor
        disk = (yy - pos[1]) ** 2 + (xx - pos[0]) ** 2 <= 36
        img[disk] = (230, 120, 30)
        frames.append(img)
        states.append(pos.astype(np.float32).copy())
        actions.append(act)
        pos = np.clip(pos + 3 * act, 6, 58)
    return np.stack(frames), np.stack(states), np.stack(actions)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("tests/fixtures/lerobot-v3"))
    args = ap.parse_args()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.image": {
            "dtype": "video",
            "shape": (64, 64, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.images.top": {
            "dtype": "image",
            "shape": (64, 64, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.state": {"dtype": "float32", "shape": (2,), "names": ["x", "y"]},
        "action": {"dtype": "float32", "shape": (2,), "names": ["vx", "vy"]},
    }
    if args.out.exists():
        shutil.rmtree(args.out)
    ds = LeRobotDataset.create(
        repo_id="qantara/lerobot-fixture",
        fps=10,
        features=features,
        root=args.out,
        use_videos=True,
    )
    rng = np.random.default_rng(0)
    expected: dict[str, np.ndarray] = {}
    for e, length in enumerate((25, 12, 20, 16)):
        frames, states, actions = scene(rng, length)
        for t in range(length):
            ds.add_frame(
                {
                    "observation.image": frames[t],
                    "observation.images.top": frames[t],
                    "observation.state": states[t],
                    "action": actions[t],
                    "task": "push the dot",
                }
            )
        ds.save_episode()
        expected |= {f"frames_{e}": frames, f"state_{e}": states, f"action_{e}": actions}
    ds.finalize()
    np.savez_compressed(args.out / "expected.npz", **expected)
    made = {
        "command": "python benchmarks/data/lerobot_fixture.py " + " ".join(sys.argv[1:]),
        "python": sys.version.split()[0],
        "packages": {p: version(p) for p in ("lerobot", "torch", "av", "datasets", "pyarrow")},
    }
    (args.out / "MADE_BY.json").write_text(json.dumps(made, indent=2) + "\n")
    print(json.dumps(made, indent=2))


if __name__ == "__main__":
    main()
