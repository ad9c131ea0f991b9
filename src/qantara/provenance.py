"""What made a result: code version, packages, machine and command, recorded in every JSON.

A number is only as good as what can be said of where it came from: the commit (and
whether the tree had uncommitted changes), the versions of the packages that compute it,
the CPU and thread count or the GPU it ran on, and the command line.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

PACKAGES = (
    "qantara",
    "torch",
    "numpy",
    "h5py",
    "gymnasium",
    "safetensors",
    "mujoco",
    "dm_control",
    "pymunk",
    "ogbench",
    "pygame",
    "opencv-python-headless",
    "stable-worldmodel",  # the conformance oracle (a test dependency)
    "tyro",
)


def _git(*args: str) -> str | None:
    root = Path(__file__).resolve().parents[2]  # the checkout, for an editable install
    try:
        out = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


# the vector and matrix-unit flags that decide which precisions a CPU runs natively
CPU_FLAGS = ("avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile")


def _cpuinfo(field: str) -> str | None:
    """The value of the first `field` line of /proc/cpuinfo (None where there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(field):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


# what decides a number: a result made with uncommitted changes here is marked, and the
# suite and sweep runners refuse to record one unless told to (ALLOW_DIRTY=1)
SOURCE_PATHS = ("src", "benchmarks", "pyproject.toml", "constraints.txt", "Makefile")


def source_changes() -> list[str] | None:
    """Tracked files under SOURCE_PATHS with uncommitted changes (None outside a git tree)."""
    out = _git("status", "--porcelain", "--untracked-files=no", "--", *SOURCE_PATHS)
    if out is None:
        return None
    return [line.split(maxsplit=1)[1] for line in out.splitlines() if line.strip()]


def require_clean_source() -> int:
    """`python -m qantara.provenance --require-clean`: exit 2 naming the changed files when
    the code has uncommitted changes, unless ALLOW_DIRTY=1 (the result is then marked)."""
    changed = source_changes()
    if changed and os.environ.get("ALLOW_DIRTY") != "1":
        shown = ", ".join(changed[:5]) + (" ..." if len(changed) > 5 else "")
        print(
            f"refusing to record a result from uncommitted code ({shown}): commit first, "
            "or set ALLOW_DIRTY=1 to record it marked as dirty",
            file=sys.stderr,
        )
        return 2
    return 0


def cpu_model() -> str:
    return _cpuinfo("model name") or platform.processor() or platform.machine()


def cpu_flags() -> list[str]:
    """Which of CPU_FLAGS this CPU has (benchmarks time bf16 only with bf16 units)."""
    words = set((_cpuinfo("flags") or "").split())
    return [f for f in CPU_FLAGS if f in words]


def provenance(command: str | None = None) -> dict:
    """The record stored under "provenance" in every results JSON."""
    import torch

    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no") if commit else None
    changed = source_changes() if commit else None
    cuda = torch.cuda.is_available()
    return {
        "command": command if command is not None else " ".join(sys.argv),
        "git_commit": commit,
        "git_dirty": None if status is None else bool(status),
        # uncommitted changes to the code that computes results (SOURCE_PATHS), not to results
        "git_dirty_source": None if changed is None else bool(changed),
        "packages": versions,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": cpu_model(),
        # one model name covers machines with and without bf16 units: the flags tell them apart
        "cpu_flags": cpu_flags(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "device": torch.cuda.get_device_name(0) if cuda else "cpu",
    }


if __name__ == "__main__":
    if sys.argv[1:] != ["--require-clean"]:
        sys.exit("usage: python -m qantara.provenance --require-clean")
    sys.exit(require_clean_source())
