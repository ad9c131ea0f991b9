"""fuzz.py's datasets family: HDF5 files malformed column by column or byte by byte, and
their stats JSON (read for training and for evaluation)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401  (the blosc filter of the base dataset's pixels)
import numpy as np
from hypothesis import strategies as st


def read_columns(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    with h5py.File(path, "r") as f:
        return {k: v[()] for k, v in f.items()}, dict(f.attrs)


class Declared:
    """A column whose header declares `shape` but whose rows were never written."""

    def __init__(self, shape, dtype, chunks):
        self.shape, self.dtype, self.chunks = shape, dtype, chunks


def write_h5(path: Path, cols: dict, attrs: dict) -> None:
    with h5py.File(path, "w") as f:
        for k, v in attrs.items():
            f.attrs[k] = v
        for name, v in cols.items():
            if isinstance(v, Declared):
                f.create_dataset(name, shape=v.shape, dtype=v.dtype, chunks=v.chunks)
            else:
                f.create_dataset(name, data=v)


def _episode_rows(cols) -> list[tuple[int, int]]:
    return [(int(o), int(n)) for o, n in zip(cols["ep_offset"], cols["ep_len"])]


def _inner_row(draw, cols) -> int:
    """A row inside an episode (not its last row, whose action is NaN by convention)."""
    o, n = draw(st.sampled_from([e for e in _episode_rows(cols) if e[1] > 1]))
    return o + draw(st.integers(0, n - 2))


REQUIRED = ("ep_len", "ep_offset", "pixels", "action", "state")
BAD_DTYPES = {
    "pixels": ["float32", "int16", "uint16", "bool"],
    "action": ["int8", "int32", "bool", "S8"],
    "ep_len": ["float32", "S8"],
    "ep_offset": ["float64", "S8"],
    "state": ["S8"],
    "ep_idx": ["S8"],
}


def m_drop_column(draw, cols, attrs):
    name = draw(st.sampled_from(REQUIRED))
    cols.pop(name)
    return f"drop {name}", ("train", "eval") if name != "state" else ("eval",)


def m_wrong_dtype(draw, cols, attrs):
    name = draw(st.sampled_from(sorted(BAD_DTYPES)))
    dtype = draw(st.sampled_from(BAD_DTYPES[name]))
    v = cols[name]
    cols[name] = v.astype("S8") if dtype == "S8" else np.nan_to_num(v).astype(dtype)
    return f"{name} as {dtype}", ("train", "eval") if name != "state" else ("eval",)


def m_wrong_rank(draw, cols, attrs):
    choice = draw(st.sampled_from(["pixels3", "pixels4ch", "action1", "action3", "ep_len2"]))
    px, act = cols["pixels"], cols["action"]
    cols.update(
        {
            "pixels3": {"pixels": px[..., 0]},
            "pixels4ch": {"pixels": np.concatenate([px, px[..., :1]], -1)},
            "action1": {"action": act[:, 0]},
            "action3": {"action": act[:, :, None]},
            "ep_len2": {"ep_len": cols["ep_len"][:, None]},
        }[choice]
    )
    return choice, ("train", "eval")


def m_offsets(draw, cols, attrs):
    off, n = cols["ep_offset"].copy(), cols["ep_len"].copy()
    e = len(n)
    kind = draw(st.sampled_from(["shuffle", "overlap", "shift", "negative", "len+", "len+-"]))
    i = draw(st.integers(1, e - 1))
    if kind == "shuffle":
        perm = np.roll(np.arange(e), draw(st.integers(1, e - 1)))
        off = off[perm]
    elif kind == "overlap":
        off[i] = off[i - 1]
    elif kind == "shift":
        off[i:] += draw(st.integers(1, 5))
    elif kind == "negative":
        off[i] = -draw(st.integers(1, 10**6))
    elif kind == "len+":
        n[i] += draw(st.integers(1, 10**6))
    else:
        k = draw(st.integers(1, int(n[i]) - 1))
        n[i] -= k
        n[i - 1] += k
    cols["ep_offset"], cols["ep_len"] = off, n
    return f"offsets {kind}", ("train", "eval")


def m_nonfinite(draw, cols, attrs):
    value = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    name = draw(st.sampled_from(["action", "action-last", "state", "proprio"]))
    col = "action" if name == "action-last" else name
    v = cols[col].copy()
    if name == "action-last":
        if np.isnan(value):
            value = np.inf  # NaN is the convention for a last row
        o, n = draw(st.sampled_from(_episode_rows(cols)))
        r = o + n - 1
    else:
        r = _inner_row(draw, cols) if col == "action" else draw(st.integers(0, len(v) - 1))
    v[r, draw(st.integers(0, v.shape[1] - 1))] = value
    cols[col] = v
    return f"{value} in {name} row {r}", ("train", "eval")


def m_empty(draw, cols, attrs):
    kind = draw(st.sampled_from(["no-rows", "no-pixels", "zero-length-episode"]))
    if kind == "no-rows":
        for k in list(cols):
            cols[k] = cols[k][:0]
    elif kind == "no-pixels":
        cols["pixels"] = cols["pixels"][:0]
    else:
        n = cols["ep_len"].copy()
        i = draw(st.integers(0, len(n) - 2))
        n[i + 1] += n[i]
        n[i] = 0
        cols["ep_len"] = n
        cols["ep_offset"] = np.concatenate([[0], np.cumsum(n)[:-1]]).astype(np.int64)
        for k in ("ep_idx", "step_idx"):
            cols.pop(k, None)
    return kind, ("train", "eval")


def m_huge(draw, cols, attrs):
    kind = draw(st.sampled_from(["action-rows", "pixel-rows", "pixel-side", "ep_len-rows"]))
    big = draw(st.sampled_from([10**9, 10**12, 2**40]))
    if kind == "action-rows":
        cols["action"] = Declared((big, 2), "f4", (1024, 2))
    elif kind == "pixel-rows":
        cols["pixels"] = Declared((big, 16, 16, 3), "u1", (16, 16, 16, 3))
    elif kind == "pixel-side":
        n = len(cols["pixels"])
        cols["pixels"] = Declared((n, 100_000, 100_000, 3), "u1", (1, 64, 64, 3))
    else:
        cols["ep_len"] = Declared((big,), "i4", (4096,))
    return f"declared {kind} {big}", ("train", "eval")


def m_extra(draw, cols, attrs):
    kind = draw(st.sampled_from(["more-rows", "numeric-as-text", "nested-short"]))
    n = len(cols["action"])
    if kind == "more-rows":
        cols["extra"] = np.zeros(n + draw(st.integers(1, 50)), np.float32)
    elif kind == "numeric-as-text":
        cols["proprio"] = cols["proprio"].astype("S8")
    else:
        cols["obs/extra"] = np.zeros(max(n - draw(st.integers(1, n)), 0), np.float32)
    return f"extra {kind}", ("train", "eval")


def m_index(draw, cols, attrs):
    name = draw(st.sampled_from(["ep_idx", "step_idx"]))
    v = cols[name].copy()
    v[draw(st.integers(0, len(v) - 1))] += draw(st.integers(1, 1000))
    cols[name] = v
    return f"{name} disagrees", ("train", "eval")


def m_attrs(draw, cols, attrs):
    kind = draw(st.sampled_from(["env-int", "size-text", "size-huge"]))
    attrs.update(
        {
            "env-int": {"env": 7},
            "size-text": {"image_size": "big"},
            "size-huge": {"image_size": 10**9},
        }[kind]
    )
    return f"attr {kind}", ("eval",)


def m_short(draw, cols, attrs):
    """Episodes too short: for a clip (training) or for a start with a goal 25 steps on."""
    limit = draw(st.sampled_from([("train", 15), ("eval", 25)]))
    target, n = limit
    rows = {k: v[: n * 6] for k, v in cols.items() if k not in ("ep_len", "ep_offset")}
    cols.clear()
    cols.update(rows)
    cols["ep_len"] = np.full(6, n, np.int32)
    cols["ep_offset"] = np.arange(0, 6 * n, n, dtype=np.int64)
    cols["ep_idx"] = np.repeat(np.arange(6), n).astype(np.int32)
    cols["step_idx"] = np.tile(np.arange(n), 6).astype(np.int32)
    return f"episodes of {n} steps", (target,)


STRUCTURAL = [
    m_drop_column,
    m_wrong_dtype,
    m_wrong_rank,
    m_offsets,
    m_nonfinite,
    m_empty,
    m_huge,
    m_extra,
    m_index,
    m_attrs,
    m_short,
]


def bytes_case(draw, base: bytes) -> tuple[bytes, str]:
    kind = draw(st.sampled_from(["truncate", "random", "signature+random", "empty"]))
    if kind == "truncate":
        k = draw(st.integers(0, len(base) - 1))
        return base[:k], f"truncated at {k} of {len(base)} bytes"
    if kind == "empty":
        return b"", "empty file"
    noise = draw(st.binary(min_size=1, max_size=4096))
    head = b"\x89HDF\r\n\x1a\n" if kind == "signature+random" else b""
    return head + noise, kind


class DatasetCases:
    """The Harness's dataset and stats properties (a mixin: `self` is the Harness)."""

    def dataset_case(self, data) -> None:
        from qantara.data.clips import ClipDataset
        from qantara.eval.protocol import load_eval_data

        path = self.fresh("d.h5")
        if data.draw(st.booleans(), label="raw bytes?"):
            raw, label = bytes_case(data.draw, self.base_bytes)
            path.write_bytes(raw)
            targets = ("train", "eval")
        else:
            cols = {k: v.copy() for k, v in self.cols.items()}
            attrs = dict(self.attrs)
            mutate = data.draw(st.sampled_from(STRUCTURAL), label="fault")
            label, targets = mutate(data.draw, cols, attrs)
            write_h5(path, cols, attrs)
        size = path.stat().st_size

        def train():
            ds = ClipDataset(path)
            ds.batch(np.arange(min(len(ds), 4)))

        for target in targets:
            fn = train if target == "train" else (lambda: load_eval_data(path, 0, 4))
            self.run("dataset", f"{target}: {label}", fn, str(path), size)
        shutil.rmtree(path.parent)

    def stats_case(self, data) -> None:
        from qantara.data.clips import ClipDataset, stats_path

        path = self.fresh("d.h5")
        shutil.copy(self.base, path)
        sp = stats_path(path)
        doc = json.loads(json.dumps(self.stats_doc))
        kind = data.draw(
            st.sampled_from(
                [
                    "text",
                    "non-utf8",
                    "truncated",
                    "top-type",
                    "missing-part",
                    "extra-part",
                    "part-type",
                    "item-type",
                    "length",
                    "nonfinite",
                    "std<=0",
                    "columns-differ",
                    "missing-column",
                    "empty-list",
                ]
            ),
            label="fault",
        )
        col = data.draw(st.sampled_from(sorted(doc["mean"])), label="column")
        part = data.draw(st.sampled_from(["mean", "std"]), label="part")
        text = None
        if kind == "text":
            text = data.draw(st.text(max_size=200)).replace("{", "(")
        elif kind == "non-utf8":
            sp.write_bytes(b"\xff\xfe" + data.draw(st.binary(max_size=200)))
        elif kind == "truncated":
            full = json.dumps(doc)
            text = full[: data.draw(st.integers(0, len(full) - 1))]
        elif kind == "top-type":
            doc = data.draw(st.sampled_from([[], 3, "stats", None, True]))
        elif kind == "missing-part":
            doc.pop(part)
        elif kind == "extra-part":
            doc["median"] = doc["mean"]
        elif kind == "part-type":
            doc[part] = data.draw(st.sampled_from([[1.0], 2.0, "x", None]))
        elif kind == "item-type":
            v = doc[part][col]
            v[data.draw(st.integers(0, len(v) - 1))] = data.draw(
                st.sampled_from(["1.0", None, True, [1.0], {"a": 1}])
            )
        elif kind == "length":
            for p in ("mean", "std"):
                doc[p][col] = doc[p][col] + [1.0] * data.draw(st.integers(1, 4))
        elif kind == "nonfinite":
            doc[part][col][0] = data.draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        elif kind == "std<=0":
            doc["std"][col][0] = data.draw(st.sampled_from([0.0, -1.0, -1e-9]))
        elif kind == "columns-differ":
            doc["mean"].pop(col)
        elif kind == "missing-column":
            for p in ("mean", "std"):
                doc[p].pop(col if col != "action" else sorted(doc["mean"])[-1])
        else:
            doc[part][col] = []
        if kind != "non-utf8":
            sp.write_text(text if text is not None else json.dumps(doc))
        size = path.stat().st_size + sp.stat().st_size
        self.run("stats", kind, lambda: ClipDataset(path), str(sp), size)
        shutil.rmtree(path.parent)
