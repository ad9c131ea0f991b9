"""The dataset file: stable-worldmodel's flat HDF5 layout (SPEC section 6).

One row per env step, all episodes concatenated. Per-episode `ep_len` (int32)
and `ep_offset` (int64); per-row `ep_idx`, `step_idx`, `pixels` (N, H, W, 3)
uint8, `action` (N, A) float32 whose last row per episode is NaN, plus
env-specific columns. Files are written to a temporary name and renamed, so a
killed writer never leaves a half-file under the final name.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
from pathlib import Path

import h5py
import hdf5plugin
import numpy as np

from .. import atomic
from ..errors import DatasetError

PER_EPISODE = ("ep_len", "ep_offset")
# columns the project reads as numbers: anything else in them is a dataset error
NUMERIC = ("action", "proprio", "state", "qpos", "qvel", "ep_idx", "step_idx", "rendered")
MAX_IMAGE_SIDE = 1024  # frames larger than this are a malformed header, not a dataset


@contextlib.contextmanager
def open_dataset(path: str | os.PathLike):
    """Open a dataset file for reading; what HDF5 cannot read becomes a DatasetError.

    Covers the reads made inside the `with` block too (a truncated file or a corrupt
    chunk fails there, not at open).
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such file" if not path.exists() else f"{path}: not a file")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise DatasetError(f"{path}: not a readable HDF5 file ({_short(e)})") from None
    try:
        with f:
            yield f
    except OSError as e:
        raise DatasetError(f"{path}: unreadable data ({_short(e)})") from None


def env_attribute(path: str | os.PathLike, f: h5py.File) -> str | None:
    """The environment an open dataset names in its `env` attribute (None for data from
    elsewhere without one)."""
    env = f.attrs.get("env", None)
    if env is not None and not isinstance(env, str):
        raise DatasetError(f"{path}: attribute 'env' must be a string, got {env!r}")
    return env


def dataset_env(path: str | os.PathLike) -> str | None:
    """`env_attribute` of a dataset file, so that training can pick that environment's preset."""
    with open_dataset(path) as f:
        return env_attribute(path, f)


def _short(e: Exception) -> str:
    return str(e).split("\n")[0][:300]


def _pixel_compression() -> dict:
    # blosc-zstd reads 2-3x faster than gzip at a smaller size (ENVS.md)
    return dict(hdf5plugin.Blosc(cname="zstd", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))


class EpisodeWriter:
    """Append episodes (dicts of equal-length per-step arrays) to a new HDF5 file.

    Use as a context manager; the file appears under `path` only on a clean exit, with
    `attrs` as they are then.
    """

    def __init__(self, path: str | os.PathLike, attrs: dict | None = None, chunk_rows: int = 64):
        self.path = Path(path)
        self.tmp = atomic.temp_path(self.path)
        self.attrs = dict(attrs or {})
        self.chunk_rows = chunk_rows
        self.f: h5py.File | None = None
        self.rows = 0
        self.ep_len: list[int] = []
        self.ep_offset: list[int] = []
        self.schema: dict[str, tuple] | None = None  # fixed by the first episode

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic.remove_stale(self.path.parent, self.path.name)  # a killed writer's leftovers
        self.f = h5py.File(self.tmp, "w", track_order=True)
        return self

    def _create(self, name: str, arr: np.ndarray) -> None:
        shape = (0,) + arr.shape[1:]
        kw = {}
        if name == "pixels":
            kw = _pixel_compression()
            chunks = (min(self.chunk_rows, 16),) + arr.shape[1:]
        else:
            chunks = (1024,) + arr.shape[1:]
        self.f.create_dataset(
            name,
            shape=shape,
            maxshape=(None,) + arr.shape[1:],
            dtype=arr.dtype,
            chunks=chunks,
            track_times=False,
            **kw,
        )

    def _check_schema(self, episode: dict[str, np.ndarray]) -> None:
        """The first episode fixes the columns, their dtypes and row shapes."""
        e = len(self.ep_len)
        for name, arr in episode.items():
            if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
                raise DatasetError(
                    f"{self.path}: column {name!r} of episode {e} is not numeric ({arr.dtype})"
                )
        schema = {k: (v.dtype, v.shape[1:]) for k, v in episode.items()}
        if self.schema is None:
            self.schema = schema
            return
        for name in sorted(set(self.schema) - set(schema)):
            raise DatasetError(f"{self.path}: episode {e} lacks column {name!r}")
        for name in sorted(set(schema) - set(self.schema)):
            raise DatasetError(
                f"{self.path}: episode {e} has a new column {name!r} (the first episode fixes "
                f"the columns: {sorted(self.schema)})"
            )
        for name, (dtype, shape) in schema.items():
            if (dtype, shape) != self.schema[name]:
                want = self.schema[name]
                raise DatasetError(
                    f"{self.path}: column {name!r} of episode {e} is {dtype} rows of {shape}, "
                    f"episode 0's are {want[0]} rows of {want[1]}"
                )

    def append(self, episode: dict[str, np.ndarray]) -> None:
        if "action" not in episode:
            raise DatasetError(f"{self.path}: episode {len(self.ep_len)} has no 'action' column")
        n = len(episode["action"])
        episode = {k: np.asarray(v) for k, v in episode.items()}
        episode["ep_idx"] = np.full(n, len(self.ep_len), np.int32)
        episode["step_idx"] = np.arange(n, dtype=np.int32)
        self._check_schema(episode)
        for name, arr in episode.items():
            if len(arr) != n:
                raise DatasetError(
                    f"{self.path}: column {name!r} has {len(arr)} rows, "
                    f"action has {n} (episode {len(self.ep_len)})"
                )
            if name not in self.f:
                self._create(name, arr)
            d = self.f[name]
            d.resize(self.rows + n, axis=0)
            d[self.rows :] = arr
        self.ep_len.append(n)
        self.ep_offset.append(self.rows)
        self.rows += n

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                for k, v in self.attrs.items():  # written on commit: set until then
                    self.f.attrs[k] = v
                self.f.create_dataset(
                    "ep_len", data=np.asarray(self.ep_len, np.int32), track_times=False
                )
                self.f.create_dataset(
                    "ep_offset", data=np.asarray(self.ep_offset, np.int64), track_times=False
                )
            self.f.close()
            if exc_type is None:
                atomic.commit(self.tmp, self.path)
        finally:
            if self.tmp.exists():
                self.tmp.unlink()
        return False


def flat_key(key: str) -> str:
    """stable-worldmodel nests `a/b` keys as groups; we read them as `a_b`."""
    return key.replace("/", "_")


def list_columns(f: h5py.File) -> dict[str, h5py.Dataset]:
    out: dict[str, h5py.Dataset] = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            out[flat_key(name)] = obj

    f.visititems(visit)
    return out


def content_sha256(path: str | os.PathLike, rows_per_read: int = 4096) -> str:
    """The sha256 of a dataset's content: each column's name, dtype, shape and values, in
    name order. It names the episodes a result was measured on: a file collected again
    (another machine, other chunking or compression, whose bytes differ) keeps the digest
    exactly when every value came out the same; one changed value gives a new one."""
    h = hashlib.sha256()
    with open_dataset(path) as f:
        for name, d in sorted(list_columns(f).items()):
            h.update(f"{name}|{d.dtype.str}|{d.shape}\n".encode())
            if d.shape == ():
                h.update(np.ascontiguousarray(d[()]).tobytes())
                continue
            for lo in range(0, d.shape[0], rows_per_read):
                h.update(np.ascontiguousarray(d[lo : lo + rows_per_read]).tobytes())
    return h.hexdigest()


def validate(
    path: str | os.PathLike, f: h5py.File, min_len: int = 1, state_columns: tuple[str, ...] = ()
) -> dict[str, h5py.Dataset]:
    """Check the layout; return the columns. Raises DatasetError naming what is wrong."""
    cols = list_columns(f)
    for need in ("ep_len", "ep_offset", "pixels", "action", *state_columns):
        if need not in cols:
            raise DatasetError(f"{path}: missing column {need!r} (has {sorted(cols)})")
    for name, d in cols.items():
        _check_stored(path, name, d)
    for name in PER_EPISODE:
        d = cols[name]
        if d.ndim != 1 or not np.issubdtype(d.dtype, np.integer):
            raise DatasetError(
                f"{path}: column {name!r} must be 1-D integers, got {d.shape} {d.dtype}"
            )
    ep_len = np.asarray(cols["ep_len"][()]).astype(np.int64)
    ep_off = np.asarray(cols["ep_offset"][()]).astype(np.int64)
    if len(ep_len) == 0:
        raise DatasetError(f"{path}: has no episodes (ep_len is empty)")
    if ep_len.shape != ep_off.shape:
        raise DatasetError(f"{path}: ep_len has {len(ep_len)} entries, ep_offset {len(ep_off)}")
    n = cols["action"].shape[0]
    if ep_len.sum() != n:
        raise DatasetError(
            f"{path}: ep_len sums to {ep_len.sum()} rows but column 'action' has {n} rows"
        )
    expect = np.concatenate([[0], np.cumsum(ep_len)[:-1]])
    bad = np.flatnonzero(ep_off != expect)
    if bad.size:
        e = int(bad[0])
        raise DatasetError(
            f"{path}: ep_offset[{e}] = {ep_off[e]} disagrees with ep_len "
            f"(episode {e} should start at row {expect[e]})"
        )
    short = np.flatnonzero(ep_len < min_len)
    if short.size:
        e = int(short[0])
        raise DatasetError(
            f"{path}: episode {e} (rows {ep_off[e]}..{ep_off[e] + ep_len[e] - 1}) "
            f"has {ep_len[e]} steps, shorter than {min_len}"
        )
    px = cols["pixels"]
    if px.dtype != np.uint8 or px.ndim != 4 or px.shape[-1] != 3:
        raise DatasetError(
            f"{path}: column 'pixels' must be (N, H, W, 3) uint8, got {px.shape} {px.dtype}"
        )
    if not (1 <= px.shape[1] <= MAX_IMAGE_SIDE and 1 <= px.shape[2] <= MAX_IMAGE_SIDE):
        raise DatasetError(
            f"{path}: column 'pixels' has {px.shape[1]}x{px.shape[2]} frames; "
            f"frames must be 1..{MAX_IMAGE_SIDE} px a side"
        )
    for name, d in cols.items():
        if name in PER_EPISODE:
            continue
        if d.shape[0] != n:
            raise DatasetError(f"{path}: column {name!r} has {d.shape[0]} rows, expected {n}")
    for name in {*NUMERIC, *state_columns} & set(cols):
        dt = cols[name].dtype
        if not (np.issubdtype(dt, np.number) or dt == np.bool_):
            raise DatasetError(f"{path}: column {name!r} must be numeric, got {dt}")
    for name, label, expected in (
        ("ep_idx", "episode", np.repeat(np.arange(len(ep_len)), ep_len)),
        ("step_idx", "step", np.concatenate([np.arange(k) for k in ep_len])),
    ):
        if name in cols:
            got = np.asarray(cols[name][()]).reshape(-1)
            bad = np.flatnonzero(got != expected)
            if bad.size:
                r = int(bad[0])
                raise DatasetError(
                    f"{path}: column {name!r} is {got[r]} at row {r}, but ep_len/ep_offset put "
                    f"that row at {label} {expected[r]}"
                )
    act = cols["action"]
    if act.ndim != 2 or not np.issubdtype(act.dtype, np.floating):
        raise DatasetError(
            f"{path}: column 'action' must be (N, A) float, got {act.shape} {act.dtype}"
        )
    a = np.asarray(act[()])
    bad_rows = ~np.isfinite(a).all(axis=1)
    last = ep_off + ep_len - 1
    bad_rows[last] = False  # the last row of an episode has no action (NaN by convention)
    if bad_rows.any():
        r = int(np.flatnonzero(bad_rows)[0])
        e = int(np.searchsorted(ep_off, r, side="right") - 1)
        what = "NaN" if np.isnan(a[r]).any() else "infinite"
        raise DatasetError(
            f"{path}: column 'action' is {what} at row {r} (episode {e}, step "
            f"{r - ep_off[e]}), inside the episode"
        )
    if np.isinf(a[last]).any():
        r = int(last[np.flatnonzero(np.isinf(a[last]).any(axis=1))[0]])
        raise DatasetError(f"{path}: column 'action' is infinite at row {r}")
    for name, d in cols.items():  # NaN / inf anywhere else is a broken recording
        if name == "action" or not np.issubdtype(d.dtype, np.floating) or d.ndim < 1:
            continue
        v = np.asarray(d[()]).reshape(len(d), -1)
        bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
        if bad.size:
            r = int(bad[0])
            what = "NaN" if np.isnan(v[r]).any() else "infinite"
            raise DatasetError(f"{path}: column {name!r} is {what} at row {r}")
    return cols


def _check_stored(path, name: str, d: h5py.Dataset) -> None:
    """Every declared row must be stored: a header that declares more rows than the file
    holds (a truncated or unfinished write, or a forged shape) is refused before any read,
    so a small file can never make us allocate its declared size."""
    if d.size == 0:
        return
    if d.chunks is None:
        stored = d.id.get_storage_size()
        if stored < d.size * d.dtype.itemsize:
            raise DatasetError(
                f"{path}: column {name!r} declares {d.shape} {d.dtype} but the file stores "
                f"{stored} of its {d.size * d.dtype.itemsize} bytes"
            )
        return
    want = math.prod(math.ceil(n / c) for n, c in zip(d.shape, d.chunks))
    have = d.id.get_num_chunks()
    if have < want:
        raise DatasetError(
            f"{path}: column {name!r} declares {d.shape} but the file stores only {have} of "
            f"its {want} chunks (a truncated or unfinished write)"
        )


def describe(path: str | os.PathLike) -> str:
    """A human-readable summary: episodes, rows, columns with shapes and dtypes."""
    path = Path(path)
    with open_dataset(path) as f:
        cols = list_columns(f)
        lines = [f"{path}"]
        if "ep_len" in cols:
            ep_len = cols["ep_len"][()]
            lines.append(
                f"  episodes: {len(ep_len)}   rows: {int(ep_len.sum())}   "
                f"length min/mean/max: {ep_len.min()}/{ep_len.mean():.1f}/{ep_len.max()}"
            )
        for k, v in f.attrs.items():
            lines.append(f"  attr {k}: {v}")
        for name, d in cols.items():
            comp = d.compression or ("filter" if d._filters else "none")
            lines.append(f"  {name:<14} {str(d.shape):<22} {str(d.dtype):<8} {comp}")
    return "\n".join(lines)
