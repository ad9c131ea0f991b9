"""Does LeRobot's own `LeRobotDataset` open our export, with the frames, actions and
episode boundaries of the file it came from? Run in the side environment of
lerobot_side_env.sh (the `lerobot` package, h5py and hdf5plugin), on a folder that
`qantara export-dataset DATA.h5 --format lerobot --out DIR` wrote:

    python benchmarks/data/lerobot_roundtrip.py --data DATA.h5 --export DIR \
        --out results/data/lerobot-roundtrip.json

Compared frame by frame: the image (uint8, exact: PNG is lossless), the action (float32,
exact, except each episode's last row, NaN in our layout and written as zeros), the
episode index and the frame index.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="the HDF5 file the export was made from")
    ap.add_argument("--export", required=True, help="the LeRobot folder qantara wrote")
    ap.add_argument("--out", default="results/data/lerobot-roundtrip.json")
    args = ap.parse_args()
    import h5py
    import hdf5plugin  # noqa: F401 (the pixels' compression filter)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("qantara/roundtrip", root=args.export)
    with h5py.File(args.data, "r") as f:
        ep_len, ep_offset = f["ep_len"][:], f["ep_offset"][:]
        pixels, action = f["pixels"][:], f["action"][:]
    rows = np.concatenate([np.arange(o, o + n) for o, n in zip(ep_offset, ep_len)])
    last = set((np.cumsum(ep_len) - 1).tolist())
    frames_equal = actions_equal = index_equal = 0
    worst_pixel, worst_action = 0, 0.0
    for i, r in enumerate(rows):
        item = ds[i]
        img = item["observation.image"]  # float (3, H, W) in [0, 1]
        img = (img.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        diff = int(np.abs(img.astype(int) - pixels[r].astype(int)).max())
        worst_pixel = max(worst_pixel, diff)
        frames_equal += diff == 0
        a = item["action"].numpy()
        want = np.zeros_like(a) if i in last else action[r]
        err = float(np.abs(a - want).max())
        worst_action = max(worst_action, err)
        actions_equal += err == 0.0
        e = int(np.searchsorted(np.cumsum(ep_len), i, side="right"))
        index_equal += int(item["episode_index"]) == e and int(item["frame_index"]) == i - (
            int(np.cumsum(ep_len)[e] - ep_len[e])
        )
    bounds = [
        (int(ep["dataset_from_index"]), int(ep["dataset_to_index"])) for ep in ds.meta.episodes
    ]
    starts = np.cumsum(ep_len) - ep_len
    doc = {
        "command": "python benchmarks/data/lerobot_roundtrip.py " + " ".join(sys.argv[1:]),
        "frames": len(rows),
        "episodes": len(ep_len),
        "lerobot_frames": len(ds),
        "lerobot_episodes": ds.meta.total_episodes,
        "frames_equal": frames_equal,
        "actions_equal": actions_equal,
        "episode_and_frame_index_equal": index_equal,
        "episode_bounds_equal": bounds == [(int(s), int(s + n)) for s, n in zip(starts, ep_len)],
        "max_pixel_difference": worst_pixel,
        "max_action_difference": worst_action,
        "all_equal": bool(
            frames_equal == actions_equal == index_equal == len(rows) == len(ds)
            and bounds == [(int(s), int(s + n)) for s, n in zip(starts, ep_len)]
        ),
        "provenance": {
            "git_commit": subprocess.run(
                ["git", "rev-parse", "HEAD"], capture_output=True, text=True
            ).stdout.strip(),
            "cpu": platform.processor() or _cpu(),
            "python": sys.version.split()[0],
            "packages": {p: version(p) for p in ("lerobot", "torch", "datasets", "pyarrow", "av")},
        },
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc, indent=2))
    sys.exit(0 if doc["all_equal"] else 1)


def _cpu() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.machine()


if __name__ == "__main__":
    main()
