"""fuzz.py's checkpoints family: model.safetensors, config.json and `latest`, malformed."""

from __future__ import annotations

import json
import math
import shutil
import struct
from pathlib import Path

import hdf5plugin  # noqa: F401  (the blosc filter of the base dataset's pixels)
from fuzz_overrides import ARCHITECTURE, RANGE_FAULTS, leaves, set_key  # noqa: E402
from hypothesis import strategies as st


class CheckpointCases:
    """The Harness's checkpoint property (a mixin: `self` is the Harness)."""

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
        keys = leaves(doc["config"])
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
            key = data.draw(st.sampled_from(sorted(keys)))
            v = keys[key]
            wrong = [w for w in ("x", [1], {"a": 1}, 1.5, True) if type(w) is not type(v)]
            if v is not None:  # plan.iterations may be None; nothing else may
                wrong.append(None)
            if isinstance(v, float):
                wrong = [w for w in wrong if not isinstance(w, int) or isinstance(w, bool)]
            set_key(doc["config"], key, data.draw(st.sampled_from(wrong)))
            kind = f"{kind} {key}"
        elif kind == "leaf-range":
            key, value = data.draw(st.sampled_from(RANGE_FAULTS))
            set_key(doc["config"], key, value)
            kind = f"{kind} {key}={value}"
        elif kind == "architecture":
            key = data.draw(st.sampled_from(ARCHITECTURE))
            set_key(doc["config"], key, keys[key] + data.draw(st.integers(1, 64)))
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
