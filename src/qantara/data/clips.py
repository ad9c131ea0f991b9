"""Windowed clips for training: T frames every `frameskip` rows, with action chunks.

A clip starting at row s of an episode holds frames s, s+fs, ..., s+(T-1)fs and
the T-1 action tokens between them: token t is the `fs` raw actions of rows
s+t*fs .. s+(t+1)*fs-1, flattened to fs*A numbers (SPEC section 2). Clips start
at every offset. Non-pixel columns are z-scored with per-dimension statistics.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np
import torch

from .. import atomic
from ..errors import ConfigError
from ..normaliser import Normaliser
from .hdf5 import DatasetError, open_dataset, validate

NORMALISED = ("action", "proprio", "state")


def stats_path(data_path: str | os.PathLike) -> Path:
    p = Path(data_path)
    return p.with_name(p.name + ".stats.json")


def read_stats(path: Path, widths: dict[str, int]) -> Normaliser:
    """The dataset's stats JSON (written by the first training on it); a malformed one is a
    DatasetError that says so: it is a cache, deleting it makes the next run refit it."""
    fix = "delete it to refit the statistics"
    try:
        doc = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetError(f"{path}: not a stats JSON ({e}); {fix}") from None
    norm = Normaliser.from_json(doc, source=str(path), widths=widths)
    missing = sorted(set(widths) - set(norm.mean))
    if missing:
        raise DatasetError(f"{path}: no statistics for column {missing[0]!r}; {fix}")
    return norm


class ClipDataset(torch.utils.data.Dataset):
    """Clips of `num_frames` frames every `frameskip` rows, from one HDF5 file.

    Pixels are read lazily from compressed chunks unless the column fits under
    `max_memory_bytes`, in which case it is loaded once (much faster on CPU).
    Items: pixels (T, H, W, 3) uint8, action (T-1, fs*A) float32 normalised.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        num_frames: int = 4,
        frameskip: int = 5,
        max_memory_bytes: int = 3 * 2**30,
        normaliser: Normaliser | None = None,
        goal_after: int = 0,
    ):
        """goal_after > 0: each clip also holds `goal_pixels`, the frame that many rows
        after the clip's second-to-last frame (the current frame of a BC context), in the
        same episode (hindsight goals for goal-conditioned BC); clips without one are
        left out."""
        self.path = Path(path)
        if num_frames < 2 or frameskip < 1:
            raise ConfigError(
                f"need num_frames >= 2 and frameskip >= 1, got {num_frames}, {frameskip}"
            )
        self.T, self.fs, self.goal_after = num_frames, frameskip, goal_after
        self.span = (num_frames - 1) * frameskip + 1  # rows a clip touches
        if goal_after:
            self.span = max(self.span, (num_frames - 2) * frameskip + goal_after + 1)
        with open_dataset(self.path) as f:
            cols = validate(self.path, f)
            self.ep_len = cols["ep_len"][()].astype(np.int64)
            self.ep_offset = cols["ep_offset"][()].astype(np.int64)
            raw_action = cols["action"][()].astype(np.float32)
            self.columns = {n: (d.shape, d.dtype) for n, d in cols.items()}
            extra = {n: cols[n][()] for n in NORMALISED[1:] if n in cols}
            rendered = cols["rendered"][()].astype(bool) if "rendered" in cols else None
            px = cols["pixels"]
            self.image_shape = px.shape[1:]
            self._pixels_mem = px[()] if px.size <= max_memory_bytes else None
            self.attrs = dict(f.attrs)
        self.action_dim = raw_action.shape[1]
        if normaliser is None:
            normaliser = self._load_or_fit_stats({"action": raw_action, **extra})
        self.normaliser = normaliser
        act = normaliser.normalise("action", raw_action)
        self.action = np.nan_to_num(act, nan=0.0).astype(np.float32)  # last rows -> 0
        # episodes vary in length (Two-Room ends on arrival): those shorter than one clip
        # are skipped and counted, never a reason to reject the file
        self.skipped_episodes = int((self.ep_len < self.span).sum())
        starts = [
            off + np.arange(max(n - self.span + 1, 0))
            for off, n in zip(self.ep_offset, self.ep_len)
        ]
        self.starts = np.concatenate(starts).astype(np.int64)
        if len(self.starts) == 0:
            raise DatasetError(
                f"{self.path}: no episode is long enough for one clip ({self.span} rows: "
                f"{num_frames} frames every {frameskip}); the longest has {self.ep_len.max()}"
            )
        if rendered is not None:  # datasets that rendered only some rows: clips on those
            frames = self.frame_rows(self.starts)
            self.starts = self.starts[rendered[frames].all(1)]
            if len(self.starts) == 0:
                raise DatasetError(
                    f"{self.path}: no clip has all {self.T} frames rendered (column 'rendered')"
                )
        self._h5 = None

    def _load_or_fit_stats(self, columns: dict[str, np.ndarray]) -> Normaliser:
        sp = stats_path(self.path)
        if sp.exists() and sp.stat().st_mtime >= self.path.stat().st_mtime:
            widths = {k: int(np.prod(v.shape[1:])) for k, v in columns.items()}
            return read_stats(sp, widths)
        norm = Normaliser.fit(columns)
        atomic.write_json(sp, norm.to_json(), indent=1)
        return norm

    def __len__(self) -> int:
        return len(self.starts)

    def _pixel_rows(self, rows: np.ndarray) -> np.ndarray:
        if self._pixels_mem is not None:
            return self._pixels_mem[rows]
        if self._h5 is None:  # opened per process: h5py handles do not survive fork
            self._h5 = h5py.File(self.path, "r")
        flat = rows.reshape(-1)
        order = np.argsort(flat)
        uniq, inv = np.unique(flat[order], return_inverse=True)
        try:
            data = self._h5["pixels"][uniq]
        except OSError as e:  # a corrupt chunk found mid-training
            raise DatasetError(f"{self.path}: column 'pixels' unreadable ({e})") from None
        out = np.empty((len(flat),) + data.shape[1:], data.dtype)
        out[order] = data[inv]
        return out.reshape(rows.shape + data.shape[1:])

    def frame_rows(self, starts: np.ndarray, goal_offsets=None) -> np.ndarray:
        """(n, T) rows of the clip frames, (n, T+1) with the goal frame last: `goal_offsets`
        rows (default goal_after) after the current frame, at most goal_after."""
        rows = starts[:, None] + self.fs * np.arange(self.T)[None]
        if self.goal_after:
            ahead = self.goal_after if goal_offsets is None else np.asarray(goal_offsets)
            if np.any(ahead < 1) or np.any(ahead > self.goal_after):
                raise ValueError(f"goal offsets must lie in [1, {self.goal_after}]")
            goal = starts + (self.T - 2) * self.fs + ahead
            rows = np.concatenate([rows, goal[:, None]], 1)
        return rows

    def goal_offsets(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Hindsight goal distances, GCSL-style: uniform over the distances a goal-conditioned
        policy is queried at in evaluation (the goal fixed, one query per action token:
        frameskip, 2 x frameskip, ..., goal_after env steps ahead), which are also rows
        every dataset that renders one row in `frameskip` holds."""
        choices = np.arange(self.fs, self.goal_after + 1, self.fs)
        if len(choices) == 0 or choices[-1] != self.goal_after:
            choices = np.arange(1, self.goal_after + 1)
        return rng.choice(choices, size=n)

    def batch(self, index, goal_offsets=None) -> dict[str, torch.Tensor]:
        """Vectorised gather of clips `index` (array of clip ids); `goal_offsets` per clip
        (with goal_after), else every goal goal_after rows ahead."""
        s = self.starts[np.asarray(index)]
        act_rows = s[:, None] + np.arange((self.T - 1) * self.fs)[None]
        action = self.action[act_rows].reshape(len(s), self.T - 1, self.fs * self.action_dim)
        pixels = self._pixel_rows(self.frame_rows(s, goal_offsets))
        frames = np.ascontiguousarray(pixels[:, : self.T])
        out = {"pixels": torch.from_numpy(frames), "action": torch.from_numpy(action)}
        if self.goal_after:
            out["goal_pixels"] = torch.from_numpy(np.ascontiguousarray(pixels[:, self.T]))
        return out

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        b = self.batch([i])
        return {k: v[0] for k, v in b.items()}
