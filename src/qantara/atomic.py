"""Atomic file writes: a kill at any moment leaves either the old file or the new one.

Write to a temporary name beside the target, fsync it, rename it over the target,
then fsync the folder so the rename itself survives a crash. Temporary names start
with '.' and contain '.tmp', so `remove_stale` can clear what a killed writer left.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def temp_path(path: str | os.PathLike) -> Path:
    """The temporary name a writer of `path` uses (unique per process)."""
    p = Path(path)
    return p.with_name(f".{p.name}.tmp-{os.getpid()}")


def fsync_dir(folder: str | os.PathLike) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def commit(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Rename a finished temporary file or folder over `path`, durably: the file (or every
    file of the folder) reaches the disk before the rename publishes it."""
    tmp, path = Path(tmp), Path(path)
    for f in [tmp] if tmp.is_file() else [p for p in tmp.iterdir() if p.is_file()]:
        with open(f, "rb+") as fh:
            os.fsync(fh.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    try:
        tmp.write_bytes(data)
        commit(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: str | os.PathLike, text: str) -> None:
    write_bytes(path, text.encode())


def write_json(path: str | os.PathLike, doc, indent: int = 2) -> None:
    write_text(path, json.dumps(doc, indent=indent))


def remove_stale(folder: str | os.PathLike, name: str = "") -> list[Path]:
    """Delete temporary files and folders a killed writer left in `folder` (those of
    target `name` only, if given); returns what was removed."""
    import shutil

    folder = Path(folder)
    if not folder.is_dir():
        return []
    pattern = f".{name}.tmp*" if name else ".*.tmp*"
    removed = []
    for p in folder.glob(pattern):
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p)
    return removed


def recover_folder(out: str | os.PathLike) -> None:
    """Undo a folder swap a kill interrupted (see `replace_folder`): the old folder goes
    back where `out` is missing, and is dropped where the new one made it."""
    import shutil

    out = Path(out)
    for old in out.parent.glob(f".{out.name}.old.tmp-*"):
        if out.exists():
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(old, out)


def replace_folder(tmp: str | os.PathLike, out: str | os.PathLike) -> None:
    """Publish the finished folder `tmp` as `out`, replacing a folder there: moved aside
    first, so a kill from here on leaves either folder, never a half one."""
    import shutil

    out = Path(out)
    old = out.with_name(f".{out.name}.old.tmp-{os.getpid()}")
    if out.exists():
        os.replace(out, old)
    commit(tmp, out)
    shutil.rmtree(old, ignore_errors=True)
