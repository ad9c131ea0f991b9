"""LeRobot v3.0 dataset folders into this project's HDF5 layout, and ours out as v3.0.

A v3.0 folder keeps one row per frame in `data/chunk-*/file-*.parquet` (its features and
`episode_index`, `frame_index`, `index`, `timestamp`, `task_index`), one row per episode in
`meta/episodes/chunk-*/file-*.parquet` (its length, its span of global indices and, for each
video key, its file and [from_timestamp, to_timestamp) within it), the schema in
`meta/info.json`. A camera is either PNG images inside the rows (`dtype: image`) or MP4
files shared by consecutive episodes (`dtype: video`).

LeRobot's action at frame t is the one taken there, as ours is; our layout keeps the last
row's action NaN (it leads to no recorded frame), so `convert` drops each episode's last
action and `export` writes zeros there. The reader and writer use pyarrow and PyAV (the
`lerobot` extra); the `lerobot` package itself pins an older torch and is never imported.
"""

from __future__ import annotations

import io
import json
import os
import shutil
from pathlib import Path

import numpy as np

from .. import atomic
from ..errors import DatasetError

VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
INDEX_FEATURES = {  # the per-frame bookkeeping every v3.0 dataset has
    "timestamp": "float32",
    "frame_index": "int64",
    "episode_index": "int64",
    "index": "int64",
    "task_index": "int64",
}
EXTRA = "pip install 'qantara[lerobot]'"


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise DatasetError(f"LeRobot datasets need pyarrow: {EXTRA}") from None
    return pa, pq


def read_info(root: str | os.PathLike) -> dict:
    """meta/info.json of a v3.0 folder, checked: its version and its features."""
    root = Path(root)
    f = root / "meta" / "info.json"
    if not root.is_dir():
        raise DatasetError(f"{root}: no such LeRobot dataset folder")
    if not f.is_file():
        raise DatasetError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    try:
        info = json.loads(f.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetError(f"{f}: malformed ({e})") from None
    version = info.get("codebase_version") if isinstance(info, dict) else None
    if version != VERSION:
        raise DatasetError(
            f"{root}: LeRobot dataset version {version!r}; this reader reads {VERSION} "
            "(LeRobot's own converter upgrades older ones)"
        )
    if not isinstance(info.get("features"), dict) or not info.get("fps"):
        raise DatasetError(f"{f}: malformed (needs 'features' and 'fps')")
    return info


def _read_tables(folder: Path, columns: list[str] | None = None):
    pa, pq = _pyarrow()
    files = sorted(folder.glob("chunk-*/file-*.parquet"))
    if not files:
        raise DatasetError(f"{folder}: no chunk-*/file-*.parquet files")
    try:
        return pa.concat_tables(pq.read_table(f, columns=columns) for f in files)
    except (pa.ArrowInvalid, OSError, KeyError) as e:
        raise DatasetError(f"{folder}: unreadable parquet ({e})") from None


def _vectors(column) -> np.ndarray:
    """A per-frame numeric feature as a float32 (rows, width) array."""
    values = column.combine_chunks() if hasattr(column, "combine_chunks") else column
    out = np.asarray(values.to_pylist(), dtype=np.float32)
    return out.reshape(len(out), -1)


def _pick_image_key(info: dict, root: Path, image_key: str | None) -> str:
    cameras = [k for k, f in info["features"].items() if f.get("dtype") in ("image", "video")]
    if image_key is None:
        if len(cameras) != 1:
            raise DatasetError(
                f"{root}: {len(cameras)} camera features ({', '.join(cameras) or 'none'}); "
                "choose one with --image-key"
            )
        return cameras[0]
    if image_key not in cameras:
        raise DatasetError(
            f"{root}: no camera feature {image_key!r} (cameras: {', '.join(cameras) or 'none'})"
        )
    return image_key


def _resize(frame: np.ndarray, size: int) -> np.ndarray:
    from PIL import Image

    if not size or frame.shape[:2] == (size, size):
        return frame
    return np.asarray(Image.fromarray(frame).resize((size, size), Image.Resampling.BILINEAR))


class _VideoReader:
    """Frames of a camera's MP4 files, decoded in order (episodes follow each other in a
    file), each resized as it is decoded so that memory holds one frame, not a file."""

    def __init__(self, root: Path, key: str, fps: float, size: int):
        self.root, self.key, self.size, self.tolerance = root, key, size, 0.5 / fps
        self.path: Path | None = None
        self.container, self.current = None, None

    def frames(self, chunk: int, file: int, times: np.ndarray, episode: int) -> np.ndarray:
        path = self.root / VIDEO_PATH.format(video_key=self.key, chunk_index=chunk, file_index=file)
        if path != self.path or self.current is None or times[0] < self.current[0] - self.tolerance:
            self._open(path)
        out = []
        for t in times:
            while self.current is not None and self.current[0] < t - self.tolerance:
                self._advance()
            if self.current is None or abs(self.current[0] - t) > self.tolerance:
                raise DatasetError(
                    f"{path}: episode {episode} needs a frame at {t:.3f} s, which the video "
                    "does not hold"
                )
            out.append(self.current[1])
        return np.stack(out)

    def _open(self, path: Path) -> None:
        try:
            import av
        except ImportError:
            raise DatasetError(f"LeRobot video features need PyAV: {EXTRA}") from None
        self.close()
        if not path.is_file():
            raise DatasetError(f"{path}: missing (named by meta/episodes)")
        self._errors = (av.error.FFmpegError, IndexError, ValueError)
        try:
            self.container = av.open(str(path))
            stream = self.container.streams.video[0]
            self.time_base, self.decoded = stream.time_base, self.container.decode(stream)
        except self._errors as e:
            raise DatasetError(f"{path}: undecodable video ({e})") from None
        self.path = path
        self._advance()
        if self.current is None:
            raise DatasetError(f"{path}: undecodable video (no frame decoded)")

    def _advance(self) -> None:
        try:
            frame = next(self.decoded, None)
        except self._errors as e:
            raise DatasetError(f"{self.path}: undecodable video ({e})") from None
        if frame is None:
            self.current = None
            return
        image = _resize(frame.to_ndarray(format="rgb24"), self.size)
        self.current = (float(frame.pts * self.time_base), image)

    def close(self) -> None:
        if self.container is not None:
            self.container.close()
        self.container, self.current = None, None


def _png_frames(column, root: Path, size: int) -> np.ndarray:
    from PIL import Image

    out = []
    for cell in column.to_pylist():
        data = (cell or {}).get("bytes")
        source = io.BytesIO(data) if data else root / ((cell or {}).get("path") or "")
        try:
            with Image.open(source) as im:
                out.append(_resize(np.asarray(im.convert("RGB")), size))
        except (OSError, ValueError) as e:
            raise DatasetError(f"{root}: undecodable image ({e})") from None
    return np.stack(out)


def convert(
    root: str | os.PathLike,
    out: str | os.PathLike,
    image_key: str | None = None,
    action_key: str = "action",
    state_key: str | None = None,
    image_size: int = 64,
    max_episodes: int | None = None,
) -> dict:
    """A v3.0 folder -> our HDF5 file (written atomically): frames of `image_key` (the one
    camera when None), resized square to `image_size` (0 keeps them), `action_key` as
    `action`, `state_key` (optional) as `proprio`. Reads one data file at a time, and
    videos frame by frame. Returns what was written."""
    from .hdf5 import EpisodeWriter, open_dataset, validate

    _, pq = _pyarrow()
    root, out = Path(root), Path(out)
    info = read_info(root)
    features, fps = info["features"], float(info["fps"])
    key = _pick_image_key(info, root, image_key)
    for name, what in ((action_key, "--action-key"), (state_key, "--state-key")):
        if name is not None and name not in features:
            numeric = [k for k, f in features.items() if f.get("dtype") not in ("image", "video")]
            raise DatasetError(f"{root}: no feature {name!r} for {what} (features: {numeric})")
    video = features[key]["dtype"] == "video"
    columns = ["index", "episode_index", "timestamp", action_key]
    columns += [state_key] if state_key else []
    columns += [] if video else [key]
    episodes = _read_tables(root / "meta" / "episodes").sort_by("episode_index").to_pylist()
    episodes = episodes[:max_episodes] if max_episodes is not None else episodes
    data_path = info.get("data_path") or DATA_PATH
    reader = _VideoReader(root, key, fps, image_size) if video else None
    attrs = {"source": f"lerobot {VERSION}", "lerobot_root": str(root), "fps": fps}
    attrs |= {
        "image_key": key,
        "action_key": action_key,
        "robot_type": info.get("robot_type") or "",
    }
    table_file = None
    try:
        with EpisodeWriter(out, attrs=attrs) as w:
            for ep in episodes:
                e, lo, hi = ep["episode_index"], ep["dataset_from_index"], ep["dataset_to_index"]
                file = root / data_path.format(
                    chunk_index=ep["data/chunk_index"], file_index=ep["data/file_index"]
                )
                if file != table_file:  # one data file in memory at a time
                    if not file.is_file():
                        raise DatasetError(f"{file}: missing (named by episode {e})")
                    try:
                        table = pq.read_table(file, columns=columns).sort_by("index")
                    except (OSError, KeyError, ValueError) as err:
                        raise DatasetError(f"{file}: unreadable parquet ({err})") from None
                    index, table_file = table["index"].to_numpy(), file
                a, b = np.searchsorted(index, [lo, hi])
                part = table.slice(a, b - a)
                if b - a != hi - lo or hi - lo != ep["length"]:
                    raise DatasetError(
                        f"{root}: episode {e} spans indices {lo}..{hi} ({ep['length']} frames), "
                        f"{file.name} holds {b - a} of them"
                    )
                if set(part["episode_index"].to_pylist()) != {e}:
                    raise DatasetError(f"{root}: rows {lo}..{hi} are not all episode {e}'s")
                if video:
                    times = part["timestamp"].to_numpy().astype(np.float64)
                    times = times + ep[f"videos/{key}/from_timestamp"]
                    chunk, vfile = ep[f"videos/{key}/chunk_index"], ep[f"videos/{key}/file_index"]
                    pixels = reader.frames(chunk, vfile, times, e)
                else:
                    pixels = _png_frames(part[key], root, image_size)
                action = _vectors(part[action_key])
                action[-1] = np.nan  # the last frame's action leads to no recorded frame
                episode = {"pixels": pixels.astype(np.uint8), "action": action}
                if state_key:
                    episode["proprio"] = _vectors(part[state_key])
                w.append(episode)
    finally:
        if reader is not None:
            reader.close()
    try:
        with open_dataset(out) as f:
            validate(out, f)
    except DatasetError:
        out.unlink(missing_ok=True)
        raise
    return {"episodes": len(episodes), "frames": int(sum(ep["length"] for ep in episodes))}


def _pandas_index_metadata(column: str) -> bytes:
    """The pandas metadata that makes `pd.read_parquet` take `column` as the index (LeRobot
    reads meta/tasks.parquet so, its index the task strings)."""
    meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [],
        "columns": [
            {
                "name": column,
                "field_name": column,
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": None,
                "field_name": "__index_level_0__",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
    }
    return json.dumps(meta).encode()


def export(
    data: str | os.PathLike,
    out: str | os.PathLike,
    fps: int = 10,
    task: str | None = None,
    image_key: str = "observation.image",
) -> dict:
    """Our HDF5 file -> a v3.0 folder `out` (replaced whole, atomically): frames as PNG
    images (lossless), `action`, and `proprio` / `state` as `observation.state` /
    `observation.environment_state`; one task (the env's name unless `task`)."""
    from PIL import Image

    from .hdf5 import open_dataset, validate

    pa, pq = _pyarrow()
    out = Path(out)
    if out.exists() and not (out / "meta" / "info.json").is_file():
        raise DatasetError(f"{out}: exists and is not a LeRobot dataset; not replacing it")
    png, px_sum, px_sq, px_lo, px_hi = [], np.zeros(3), np.zeros(3), np.full(3, 255), np.zeros(3)
    with open_dataset(data) as f:
        validate(data, f)
        ep_len = f["ep_len"][:].astype(np.int64)
        ep_offset = f["ep_offset"][:].astype(np.int64)
        rows = np.concatenate([np.arange(o, o + k) for o, k in zip(ep_offset, ep_len)])
        action = f["action"][:][rows].astype(np.float32)
        kept = {"observation.state": "proprio", "observation.environment_state": "state"}
        named = {k: f[v][:][rows].astype(np.float32) for k, v in kept.items() if v in f}
        named = {k: v.reshape(len(v), -1) for k, v in named.items()}
        task = task or str(f.attrs.get("env", "task"))
        for o, k in zip(ep_offset, ep_len):
            block = f["pixels"][o : o + k]
            for frame in block:
                buf = io.BytesIO()
                Image.fromarray(frame).save(buf, format="PNG")
                png.append({"bytes": buf.getvalue(), "path": None})
            x = block.reshape(-1, 3).astype(np.float64)
            px_sum, px_sq = px_sum + x.sum(0), px_sq + (x**2).sum(0)
            px_lo, px_hi = np.minimum(px_lo, x.min(0)), np.maximum(px_hi, x.max(0))
        h, w = f["pixels"].shape[1:3]
    n, episodes_n = len(rows), len(ep_len)
    last = np.cumsum(ep_len) - 1
    stats_action = np.delete(action, last, 0)  # without our NaN rows
    action[last] = 0.0  # LeRobot wants a value in every frame
    frame = np.concatenate([np.arange(k) for k in ep_len])
    episode = np.repeat(np.arange(episodes_n), ep_len)

    def vec(x):
        return pa.FixedSizeListArray.from_arrays(pa.array(x.reshape(-1), pa.float32()), x.shape[1])

    image_type = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    columns = {
        image_key: pa.array(png, image_type),
        "action": vec(action),
        **{k: vec(v) for k, v in named.items()},
        "timestamp": pa.array((frame / fps).astype(np.float32)),
        "frame_index": pa.array(frame),
        "episode_index": pa.array(episode),
        "index": pa.array(np.arange(n, dtype=np.int64)),
        "task_index": pa.array(np.zeros(n, np.int64)),
    }
    names = ["height", "width", "channels"]
    features = {image_key: {"dtype": "image", "shape": [int(h), int(w), 3], "names": names}}
    for k in ("action", *named):
        features[k] = {"dtype": "float32", "shape": [columns[k].type.list_size], "names": None}
    features |= {k: {"dtype": t, "shape": [1], "names": None} for k, t in INDEX_FEATURES.items()}
    starts = np.cumsum(ep_len) - ep_len
    zeros = pa.array(np.zeros(episodes_n, np.int64))
    episodes = {
        "episode_index": pa.array(np.arange(episodes_n, dtype=np.int64)),
        "tasks": pa.array([[task]] * episodes_n, pa.list_(pa.string())),
        "length": pa.array(ep_len),
        "data/chunk_index": zeros,
        "data/file_index": zeros,
        "dataset_from_index": pa.array(starts),
        "dataset_to_index": pa.array(starts + ep_len),
        "meta/episodes/chunk_index": zeros,
        "meta/episodes/file_index": zeros,
    }
    count = n * int(h) * int(w)
    mean = px_sum / count
    std = np.sqrt(np.maximum(px_sq / count - mean**2, 0.0))
    stats = {
        image_key: {
            name: (v / 255.0).reshape(3, 1, 1).tolist()
            for name, v in (("mean", mean), ("std", std), ("min", px_lo), ("max", px_hi))
        }
        | {"count": [n]}
    }
    for k, v in {"action": stats_action, **named}.items():
        stats[k] = {"mean": v.mean(0).tolist(), "std": v.std(0).tolist()}
        stats[k] |= {"min": v.min(0).tolist(), "max": v.max(0).tolist(), "count": [len(v)]}
    info = {
        "codebase_version": VERSION,
        "robot_type": None,
        "total_episodes": episodes_n,
        "total_frames": n,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": fps,
        "splits": {"train": f"0:{episodes_n}"},
        "data_path": DATA_PATH,
        "video_path": None,
        "features": features,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic.remove_stale(out.parent, out.name)
    atomic.recover_folder(out)
    tmp = atomic.temp_path(out)
    try:
        (tmp / "data" / "chunk-000").mkdir(parents=True)
        (tmp / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
        pq.write_table(pa.table(columns), tmp / DATA_PATH.format(chunk_index=0, file_index=0))
        pq.write_table(pa.table(episodes), tmp / EPISODES_PATH)
        tasks = pa.table({"task_index": pa.array([0], pa.int64()), "__index_level_0__": [task]})
        tasks = tasks.replace_schema_metadata({b"pandas": _pandas_index_metadata("task_index")})
        pq.write_table(tasks, tmp / "meta" / "tasks.parquet")
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=2))
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=2))
        atomic.replace_folder(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"episodes": episodes_n, "frames": n, "out": str(out)}
