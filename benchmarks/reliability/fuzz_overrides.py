"""fuzz.py's overrides family: config flags and files out of range, of the wrong type or
naming no key."""

from __future__ import annotations

import json
import math
import shutil

import hdf5plugin  # noqa: F401  (the blosc filter of the base dataset's pixels)
from hypothesis import strategies as st


def leaves(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(leaves(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def set_key(d: dict, key: str, value) -> None:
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


class OverrideCases:
    """The Harness's override property (a mixin: `self` is the Harness)."""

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
            key = data.draw(st.sampled_from(sorted(leaves(self.ckpt_doc["config"]))))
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
