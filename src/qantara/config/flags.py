"""Reading a config from the command line and from files: one system for every command.

The config dataclasses (schema.py) are the schema; tyro turns them into typed flags,
`--section.key VALUE`, with every key's type, default (the preset's, or the resumed
checkpoint's) and doc in `--help`. A YAML or JSON file (`--config FILE`) holds any subset
of the keys and is applied first; flags win over it. Errors become one-line ConfigErrors.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
from pathlib import Path

from ..errors import ConfigError
from .schema import Config


def read_config_file(path: str | os.PathLike) -> dict:
    """A YAML (.yaml / .yml) or JSON file of config keys, nested by section."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file")
    text = path.read_text()
    try:
        if path.suffix in (".yaml", ".yml"):
            import yaml

            doc = yaml.safe_load(text)
        else:
            doc = json.loads(text)
    except Exception as e:  # noqa: BLE001  (yaml and json each have their own errors)
        raise ConfigError(
            f"{path}: not a readable config file ({str(e).splitlines()[0]})"
        ) from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: a config file holds a mapping of sections to keys")
    return doc


def merged(base: Config, doc: dict, source: str) -> Config:
    """`base` with the keys of `doc` (any subset, nested by section) replaced, type-checked."""

    def merge(a: dict, b: dict) -> dict:
        out = dict(a)
        for k, v in b.items():
            out[k] = merge(a[k], v) if isinstance(a.get(k), dict) and isinstance(v, dict) else v
        return out

    try:
        return Config.from_json(merge(base.to_json(), doc))
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None


def parse_flags(default: Config, args: list[str], prog: str, help_only: bool = False) -> Config:
    """`--section.key VALUE` flags over `default`, every value typed by the dataclasses.

    With `help_only`, prints the help (every key, its type, default and doc) and exits.
    """
    import tyro

    # FlagConversionOff: booleans take a value (--objective.bridge False), like every other key
    kw = dict(
        default=default, prog=prog, use_underscores=True, config=(tyro.conf.FlagConversionOff,)
    )
    if help_only:
        return tyro.cli(Config, args=["--help"], **kw)
    buf = io.StringIO()
    try:
        with contextlib.redirect_stderr(buf), contextlib.redirect_stdout(buf):
            cfg = tyro.cli(Config, args=args, **kw)
    except SystemExit:
        raise ConfigError(_one_line(buf.getvalue()) or f"bad arguments {args}") from None
    return cfg.validate()


def _one_line(box: str) -> str:
    """tyro's boxed error as one line: its title and its first paragraph."""
    lines = [ln.strip(" │╭╮╰╯") for ln in box.splitlines()]
    lines = [ln for ln in lines if ln and set(ln) - set("─-")]  # no separators
    if not lines:
        return ""
    title, body = lines[0], []
    for ln in lines[1:]:
        if ln.startswith(("Argument helptext", "For full helptext")):
            break
        body.append(ln)
    if body and body[0].startswith(title):
        title = ""
    text = f"{title}: {' '.join(body)}" if title and body else title or " ".join(body)
    return re.sub(r"\s+", " ", text)
