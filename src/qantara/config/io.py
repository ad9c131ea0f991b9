"""Configs to and from JSON: every value type-checked by the schema's annotations, unknown
keys refused by name, and the differences between two configs listed key by key."""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from typing import Literal

from ..errors import ConfigError


def config_differences(a: dict, b: dict, prefix: str = "") -> list[tuple[str, object, object]]:
    """(key, value in a, value in b) for every leaf where two config JSON dicts differ."""
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += config_differences(va, vb, f"{prefix}{k}.")
        elif json.loads(json.dumps(va)) != json.loads(json.dumps(vb)):
            out.append((f"{prefix}{k}", va, vb))
    return out


def _typed(value, t, key: str):
    """`value` read from JSON as type `t`, or a ConfigError naming the key."""
    if dataclasses.is_dataclass(t):
        return build(t, value, key + ".")
    if typing.get_origin(t) in (typing.Union, types.UnionType):
        options = typing.get_args(t)
        if value is None and type(None) in options:
            return None
        (t,) = [o for o in options if o is not type(None)]
    if typing.get_origin(t) is Literal:
        options = typing.get_args(t)
        if value not in options or type(value) not in {type(o) for o in options}:
            raise ConfigError(f"{key} must be one of {list(options)}, got {value!r}")
        return value
    if typing.get_origin(t) is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key} must be a list, got {value!r}")
        inner = typing.get_args(t)[0]
        return tuple(_typed(v, inner, f"{key}[{i}]") for i, v in enumerate(value))
    ok = {
        bool: isinstance(value, bool),
        int: isinstance(value, int) and not isinstance(value, bool),
        float: isinstance(value, int | float) and not isinstance(value, bool),
        str: isinstance(value, str),
    }[t]
    if not ok:
        raise ConfigError(f"{key} must be {t.__name__}, got {value!r}")
    if t is float:
        if not math.isfinite(value):
            raise ConfigError(f"{key} must be a finite number, got {value!r}")
        return float(value)
    return value


def build(cls, d: dict, prefix: str = ""):
    """A config dataclass from its JSON dict, every value type-checked; absent keys keep
    their defaults, unknown keys are an error."""
    if not isinstance(d, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'} must be a mapping, got {d!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ConfigError(f"unknown config key {prefix}{unknown[0]} (known: {sorted(names)})")
    kw = {k: _typed(v, hints[k], prefix + k) for k, v in d.items()}
    return cls(**kw)
