"""What the benchmarks share beyond the package's timing helpers (`qantara.timing`, re-
exported here): their config flags, writing a result file with its provenance, and an
earlier commit checked out to time against."""

from __future__ import annotations

import contextlib
import json
import subprocess
import tempfile
from pathlib import Path

from qantara import atomic
from qantara.provenance import CPU_FLAGS, cpu_flags, provenance  # noqa: F401 (the benchmarks')
from qantara.timing import bf16_refusal, interleaved, median_seconds, precisions  # noqa: F401

CONFIG_FLAGS: list[str] = []  # --section.key VALUE flags given to the benchmark


def parse_args(ap) -> object:
    """The benchmark's own options; every other argument is a config flag
    (`--section.key VALUE`, as for `qantara train`) applied to each preset it builds."""
    args, flags = ap.parse_known_args()
    CONFIG_FLAGS[:] = flags
    from qantara.errors import ConfigError

    try:
        configured("cpu")  # a bad flag fails now, as one line naming it
    except ConfigError as e:
        ap.error(str(e))
    return args


def configured(name: str):
    """The preset `name` with the benchmark's config flags applied."""
    from qantara.config import preset
    from qantara.config.flags import parse_flags

    return parse_flags(preset(name), CONFIG_FLAGS, f"benchmark --preset {name}")


def write_result(path, doc: dict) -> None:
    """Write `doc` as JSON (atomically: a killed run leaves the old file) and print it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {**doc, "provenance": provenance(doc.get("command"))}
    atomic.write_json(path, doc)
    print(json.dumps(doc, indent=2))


def rev_sha(rev: str) -> str:
    """The full sha of a revision of this repository."""
    git = ["git", "-C", str(Path(__file__).resolve().parents[1]), "rev-parse", rev]
    return subprocess.run(git, capture_output=True, text=True, check=True).stdout.strip()


@contextlib.contextmanager
def worktree(rev: str):
    """Commit `rev` of this repository checked out in a temporary git worktree (removed
    afterwards): yields (full sha, the tree's path); its parent is scratch space."""
    root = Path(__file__).resolve().parents[1]
    git = ["git", "-C", str(root)]
    sha = rev_sha(rev)
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(
            [*git, "worktree", "add", "--detach", str(tree), sha], check=True, capture_output=True
        )
        try:
            yield sha, tree
        finally:
            subprocess.run([*git, "worktree", "remove", "--force", str(tree)], check=False)
