"""Fuzz every file the project reads, and count how each malformed input ends.

Four families, each case malformed by construction (hypothesis draws which fault and
where): HDF5 datasets (read for training and for evaluation), their stats JSON,
checkpoints (model.safetensors, config.json, `latest`) and config overrides. A case
passes when it ends in the project's own error (`qantara.errors.QantaraError`) whose
message names the file (or the override); it fails as a traceback (any other exception),
an acceptance (no error at all), a hang (over 10 s) or an allocation over the file's
size plus a bound (Python and numpy allocations, via tracemalloc).

    python benchmarks/fuzz.py [--cases 800] [--seed 0] [--out results/fuzz.json]
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import shutil
import signal
import struct
import sys
import tempfile
import time
import traceback
import tracemalloc
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401  (the blosc filter of the base dataset's pixels)
import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))

from qantara.errors import QantaraError  # noqa: E402

TIME_LIMIT_S = 10.0
MEMORY_BOUND = 64 * 2**20  # bytes allowed beyond the size of the files a case reads
SHARES = {"dataset": 0.45, "stats": 0.12, "checkpoint": 0.3, "override": 0.13}


class Hang(Exception):
    pass


# ---------------------------------------------------------------------------- datasets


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


# ------------------------------------------------------------------------- the harness


class Harness:
    def __init__(self, work: Path, seed: int):
        from qantara import checkpoint
        from qantara.config import preset
        from qantara.data.clips import ClipDataset
        from qantara.data.collect import collect
        from qantara.model.world_model import WorldModel
        from qantara.normaliser import Normaliser

        self.work, self.seed, self.n = work, seed, 0
        self.base = work / "base.h5"
        collect("tworoom", 6, self.base, seed=4, workers=1, max_steps=45, image_size=16)
        self.base_bytes = self.base.read_bytes()
        self.cols, self.attrs = read_columns(self.base)
        assert max(self.cols["ep_len"]) > 26, "base dataset needs an episode with a goal"
        ds = ClipDataset(self.base)  # the base is valid, so each fault below is the cause
        self.stats_doc = json.loads((work / "base.h5.stats.json").read_text())
        self.widths = {k: len(v) for k, v in self.stats_doc["mean"].items()}
        cfg = preset("cpu")
        cfg.encoder.cnn_channels, cfg.encoder.projector_hidden = (8, 8), 16
        cfg.encoder.latent_dim = cfg.predictor.latent_dim = 8
        cfg.predictor.width, cfg.predictor.depth, cfg.predictor.heads = 16, 1, 2
        cfg.predictor.head_dim, cfg.predictor.mlp_dim, cfg.predictor.head_hidden = 8, 16, 16
        cfg = cfg.with_action_dim(ds.action_dim).validate()
        self.ckpt_run = work / "base-run"
        checkpoint.save(self.ckpt_run, WorldModel(cfg), cfg, ds.normaliser, 5, meta={})
        checkpoint.load(self.ckpt_run)
        self.ckpt_dir = self.ckpt_run / "step_0000005"
        self.ckpt_doc = json.loads((self.ckpt_dir / "config.json").read_text())
        self.Normaliser = Normaliser
        self.results: list[dict] = []

    def fresh(self, name: str) -> Path:
        self.n += 1
        d = self.work / f"case{self.n:05d}"
        d.mkdir()
        return d / name

    def run(self, family: str, label: str, fn, named: str, size: int) -> None:
        """Run one case under the time limit and the memory count; record how it ended."""
        tracemalloc.reset_peak()
        before = tracemalloc.get_traced_memory()[0]
        signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT_S)
        t0 = time.perf_counter()
        outcome, message = "accepted", ""
        try:
            fn()
        except Hang:
            outcome = "hang"
        except QantaraError as e:
            message = str(e)
            outcome = "clear_error" if named in message and "\n" not in message else "unnamed"
        except Exception as e:  # noqa: BLE001  (the point: any other exception is a bug)
            outcome, message = "traceback", "".join(traceback.format_exception_only(e)).strip()
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] - before
        if outcome == "clear_error" and peak > size + MEMORY_BOUND:
            outcome = "over_memory"
        self.results.append(
            {
                "family": family,
                "case": label,
                "outcome": outcome,
                "seconds": round(seconds, 4),
                "peak_bytes": int(peak),
                "file_bytes": int(size),
                "message": message[:400],
            }
        )

    # each family: one hypothesis property, drawing a case and running it on its targets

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

    def checkpoint_case(self, data) -> None:
        from safetensors.torch import load_file, save_file

        from qantara import checkpoint

        run = self.fresh("run")
        shutil.copytree(self.ckpt_run, run)
        folder = run / "step_0000005"
        model, cfg = folder / "model.safetensors", folder / "config.json"
        named = str(run)
        part = data.draw(st.sampled_from(["weights", "config", "latest", "missing"]), label="part")
        if part == "weights":
            kind = data.draw(
                st.sampled_from(
                    [
                        "truncate",
                        "random",
                        "huge-header",
                        "forged-shape",
                        "swap",
                        "reshape",
                        "dtype",
                        "drop",
                        "extra",
                        "nonfinite",
                    ]
                )
            )
            raw = model.read_bytes()
            tensors = load_file(model)
            names = sorted(tensors)
            if kind == "truncate":
                k = data.draw(st.integers(0, len(raw) - 1))
                model.write_bytes(raw[:k])
                kind = f"truncated at {k} of {len(raw)}"
            elif kind == "random":
                model.write_bytes(data.draw(st.binary(max_size=2048)))
            elif kind == "huge-header":
                model.write_bytes(struct.pack("<Q", data.draw(st.integers(2**33, 2**63))) + raw[8:])
            elif kind == "forged-shape":
                n = struct.unpack("<Q", raw[:8])[0]
                header = json.loads(raw[8 : 8 + n])
                k = data.draw(st.sampled_from(sorted(k for k in header if k != "__metadata__")))
                header[k]["shape"] = [data.draw(st.sampled_from([10**9, 2**40, 10**15]))]
                h = json.dumps(header).encode()
                h += b" " * (-len(h) % 8)
                model.write_bytes(struct.pack("<Q", len(h)) + h + raw[8 + n :])
            else:
                if kind == "swap":
                    pairs = [
                        (a, b) for a in names for b in names if tensors[a].shape != tensors[b].shape
                    ]
                    a, b = data.draw(st.sampled_from(pairs))
                    tensors[a], tensors[b] = tensors[b], tensors[a]
                else:
                    k = data.draw(st.sampled_from(names))
                    t = tensors[k]
                    if kind == "reshape":
                        tensors[k] = t.reshape(-1) if t.dim() != 1 else t.reshape(1, -1)
                    elif kind == "dtype":
                        import torch

                        dt = data.draw(st.sampled_from([torch.float64, torch.float16, torch.int64]))
                        tensors[k] = t.to(dt)
                    elif kind == "drop":
                        tensors.pop(k)
                    elif kind == "extra":
                        tensors[k + ".extra"] = t.clone()
                    else:
                        t = t.clone().reshape(-1)
                        t[data.draw(st.integers(0, t.numel() - 1))] = data.draw(
                            st.sampled_from([math.nan, math.inf, -math.inf])
                        )
                        tensors[k] = t.reshape(tensors[k].shape)
                    kind = f"{kind} {k}"
                save_file({k: v.contiguous() for k, v in tensors.items()}, model)
        elif part == "config":
            kind = self._config_fault(data, cfg)
        elif part == "latest":
            kind = data.draw(st.sampled_from(["garbage", "missing-step", "traversal", "empty"]))
            text = {
                "garbage": None,
                "missing-step": "step_0999999",
                "traversal": "../../base-run/step_0000005",
                "empty": "",
            }[kind]
            if text is None:
                (run / "latest").write_bytes(data.draw(st.binary(min_size=1, max_size=64)))
            else:
                (run / "latest").write_text(text)
        else:
            kind = data.draw(st.sampled_from(["model.safetensors", "config.json"]))
            (folder / kind).unlink()
        size = sum(p.stat().st_size for p in folder.iterdir())
        self.run("checkpoint", f"{part}: {kind}", lambda: checkpoint.load(run), named, size)
        shutil.rmtree(run.parent)

    def _config_fault(self, data, path: Path) -> str:
        doc = json.loads(json.dumps(self.ckpt_doc))
        kind = data.draw(
            st.sampled_from(
                [
                    "truncated",
                    "non-utf8",
                    "not-object",
                    "missing-key",
                    "step",
                    "leaf-type",
                    "leaf-range",
                    "architecture",
                    "unknown-key",
                    "section-type",
                    "normaliser",
                    "meta",
                ]
            ),
            label="config fault",
        )
        leaves = _leaves(doc["config"])
        if kind == "truncated":
            full = json.dumps(doc)
            path.write_text(full[: data.draw(st.integers(0, len(full) - 1))])
            return kind
        if kind == "non-utf8":
            path.write_bytes(b"\xff" + data.draw(st.binary(max_size=100)))
            return kind
        if kind == "not-object":
            doc = data.draw(st.sampled_from([[], 1, "x", None]))
        elif kind == "missing-key":
            doc.pop(data.draw(st.sampled_from(["config", "normaliser", "step"])))
        elif kind == "step":
            doc["step"] = data.draw(st.sampled_from([-1, "5", 5.5, None, True, [5]]))
        elif kind == "leaf-type":
            key = data.draw(st.sampled_from(sorted(leaves)))
            v = leaves[key]
            wrong = [w for w in ("x", [1], {"a": 1}, 1.5, True) if type(w) is not type(v)]
            if v is not None:  # plan.iterations may be None; nothing else may
                wrong.append(None)
            if isinstance(v, float):
                wrong = [w for w in wrong if not isinstance(w, int) or isinstance(w, bool)]
            _set(doc["config"], key, data.draw(st.sampled_from(wrong)))
            kind = f"{kind} {key}"
        elif kind == "leaf-range":
            key, value = data.draw(st.sampled_from(RANGE_FAULTS))
            _set(doc["config"], key, value)
            kind = f"{kind} {key}={value}"
        elif kind == "architecture":
            key = data.draw(st.sampled_from(ARCHITECTURE))
            _set(doc["config"], key, leaves[key] + data.draw(st.integers(1, 64)))
            kind = f"{kind} {key}"
        elif kind == "unknown-key":
            section = data.draw(st.sampled_from(["encoder", "predictor", "train", "plan"]))
            doc["config"][section]["no_such_key"] = 1
        elif kind == "section-type":
            section = data.draw(st.sampled_from(["encoder", "predictor", "objective", "plan"]))
            doc["config"][section] = data.draw(st.sampled_from([[], 1, "x", None]))
        elif kind == "normaliser":
            doc["normaliser"] = data.draw(
                st.sampled_from(
                    [
                        None,
                        [],
                        {"mean": {}},
                        {"mean": {"action": [0.0]}, "std": {"action": [1.0]}},  # 1 of 2 dims
                        {"mean": {"action": [0.0, 0.0]}, "std": {"action": [1.0, 0.0]}},
                        {"mean": {"action": [0.0, math.nan]}, "std": {"action": [1.0, 1.0]}},
                    ]
                )
            )
        else:
            doc["meta"] = data.draw(
                st.sampled_from([[], "x", {"dataset_attrs": []}, {"dataset_attrs": {"env": 3}}])
            )
        path.write_text(json.dumps(doc))
        return kind

    def override_case(self, data) -> None:
        from qantara.cli.eval import plan_from_flags
        from qantara.config import preset
        from qantara.config.flags import merged, parse_flags, read_config_file

        kind = data.draw(
            st.sampled_from(["junk", "unknown", "type", "range", "choice", "plan", "file"])
        )
        if kind == "junk":
            word = data.draw(st.text("abcdefghijklmnopqrstuvwxyz._=0123456789", min_size=1))
            flags, named = [word], word
        elif kind == "unknown":
            key = data.draw(st.sampled_from(["nosection.x", "train.no_key", "encoder.width.x"]))
            flags, named = [f"--{key}", "1"], key
        elif kind == "type":
            key, kind_of = data.draw(st.sampled_from(TYPED_KEYS))
            junk = data.draw(st.sampled_from(["abc", "1.5.2", "[1]", "0x", "true?"]))
            if kind_of == "int" and data.draw(st.booleans()):
                junk = "2.5"
            flags, named = [f"--{key}", junk], key
        elif kind == "range":
            key, value = data.draw(st.sampled_from(RANGE_FAULTS))
            flags, named = [f"--{key}", _text(value)], key
        elif kind == "choice":
            flags = data.draw(st.sampled_from(BAD_CHOICES))
            named = flags[0][2:]
        elif kind == "plan":  # what `qantara eval --plan.key VALUE` does with it
            flags = data.draw(st.sampled_from(BAD_PLAN_FLAGS))
            named = flags[0][2:]
            run = str(self.ckpt_run)
            self.run("override", " ".join(flags), lambda: plan_from_flags(run, flags), named, 0)
            return
        else:  # a YAML / JSON config file with a wrong-typed or unknown key
            key = data.draw(st.sampled_from(sorted(_leaves(self.ckpt_doc["config"]))))
            value = data.draw(st.sampled_from(["x", [1], {"a": 1}, None]))
            if key == "plan.iterations" and value is None:
                value = "x"
            doc: dict = {}
            _set_nested(doc, key, value)
            path = self.fresh(data.draw(st.sampled_from(["c.json", "c.yaml"])))
            path.write_text(json.dumps(doc))  # JSON is YAML too
            size = path.stat().st_size

            def read():
                merged(preset("cpu"), read_config_file(path), str(path))

            self.run("override", f"config file {key}={value!r}", read, str(path), size)
            shutil.rmtree(path.parent)
            return
        self.run(
            "override", " ".join(flags), lambda: parse_flags(preset("cpu"), flags, "t"), named, 0
        )


def _leaves(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_leaves(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _set(d: dict, key: str, value) -> None:
    *path, last = key.split(".")
    for p in path:
        d = d[p]
    d[last] = value


def _set_nested(d: dict, key: str, value) -> None:
    *path, last = key.split(".")
    for p in path:
        d = d.setdefault(p, {})
    d[last] = value


def _text(v) -> str:
    return {math.inf: "inf", -math.inf: "-inf"}.get(v, "nan" if v != v else str(v))


RANGE_FAULTS = [
    ("encoder.latent_dim", 0),
    ("encoder.image_size", -64),
    ("predictor.depth", 0),
    ("predictor.heads", -2),
    ("predictor.dropout", 1.5),
    ("predictor.dropout", math.nan),
    ("objective.gamma", -1.0),
    ("objective.gamma", math.inf),
    ("objective.w_sigreg", -0.1),
    ("objective.sigreg_projections", 0),
    ("train.lr", -1e-3),
    ("train.lr", math.nan),
    ("train.batch_size", 0),
    ("train.warmup_frac", 2.0),
    ("train.grad_clip", 0.0),
    ("train.seed", -3),
    ("plan.candidates", 0),
    ("plan.elites", 1),
    ("plan.init_std", -1.0),
    ("plan.history", 99),
    ("num_frames", 1),
    ("frameskip", 0),
]
ARCHITECTURE = [
    "predictor.width",
    "predictor.mlp_dim",
    "predictor.head_hidden",
    "predictor.depth",
    "encoder.projector_hidden",
]
BAD_CHOICES = [
    ["--objective.modes", "forward", "nope"],
    ["--objective.modes"],
    ["--objective.chain", "sometimes"],
    ["--plan.precision", "fp8"],
    ["--encoder.kind", "resnet"],
    ["--encoder.cnn_channels", "8", "x"],
    ["--objective.bridge", "maybe"],
]
BAD_PLAN_FLAGS = [
    ["--plan.candidates"],
    ["--plan.elites", "1"],
    ["--plan.horizon", "0"],
    ["--plan.nokey", "3"],
    ["--plan.init_std", "-1"],
    ["--train.lr", "1"],
    ["--plan.history", "9"],
    ["--plan.iterations", "many"],
]
TYPED_KEYS = [
    ("train.steps", "int"),
    ("train.lr", "float"),
    ("predictor.depth", "int"),
    ("objective.gamma", "float"),
    ("objective.bridge", "bool"),
    ("plan.iterations", "int"),
    ("plan.init_std", "float"),
    ("encoder.cnn_channels", "tuple"),
]


def fuzz(harness: Harness, family: str, n: int, seed: int) -> None:
    prop = getattr(harness, f"{family}_case")

    @hypothesis_seed(seed)
    @settings(
        max_examples=n,
        database=None,
        deadline=None,
        phases=[Phase.generate],  # count cases; never shrink (no case raises)
        suppress_health_check=list(HealthCheck),
    )
    @given(st.data())
    def cases(data):
        prop(data)

    cases()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=800, help="hypothesis examples in all")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="results/fuzz.json")
    args = p.parse_args()
    from _timing import write_result

    def on_alarm(signum, frame):
        raise Hang()

    signal.signal(signal.SIGALRM, on_alarm)
    t0 = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="fuzz-"))
    try:
        harness = Harness(work, args.seed)
        tracemalloc.start()
        for family, share in SHARES.items():
            fuzz(harness, family, max(1, round(args.cases * share)), args.seed)
        tracemalloc.stop()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    res = harness.results
    count = {o: sum(r["outcome"] == o for r in res) for o in OUTCOMES}
    failures = [r for r in res if r["outcome"] != "clear_error"]
    doc = {
        "command": "python benchmarks/fuzz.py " + shlex.join(sys.argv[1:]),
        "cases": len(res),
        "clear_errors": count["clear_error"],
        "tracebacks": count["traceback"],
        "hangs": count["hang"],
        "accepted": count["accepted"],
        "unnamed_errors": count["unnamed"],
        "over_memory": count["over_memory"],
        "per_family": {
            f: {o: sum(r["outcome"] == o for r in res if r["family"] == f) for o in OUTCOMES}
            for f in SHARES
        },
        "max_case_seconds": max(r["seconds"] for r in res),
        "max_case_peak_bytes_over_file": max(r["peak_bytes"] - r["file_bytes"] for r in res),
        "time_limit_s": TIME_LIMIT_S,
        "memory_bound_bytes": MEMORY_BOUND,
        "failures": failures[:20],
        "examples": [
            {k: r[k] for k in ("family", "case", "message")}
            for r in _one_per_case_kind([r for r in res if r["outcome"] == "clear_error"])
        ],
        "seconds": round(time.perf_counter() - t0, 1),
    }
    write_result(args.out, doc)


OUTCOMES = ("clear_error", "traceback", "hang", "accepted", "unnamed", "over_memory")


def _one_per_case_kind(res: list[dict], limit: int = 80) -> list[dict]:
    seen, out = set(), []
    for r in res:
        key = (r["family"], " ".join(r["case"].split(" ")[:3]))
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out[:limit]


if __name__ == "__main__":
    main()
