"""Qantara: multi-paradigm JEPA world models.

    import qantara
    model, cfg, normaliser, doc = qantara.load_checkpoint("checkpoints/tworoom-cpu-s11")
    policy = qantara.Policy.from_checkpoint("checkpoints/tworoom-cpu-s11", paradigm="bc")

Submodules import torch; `import qantara` alone does not.
"""

import os

__version__ = "0.1.0"
__all__ = ["Policy", "from_pretrained", "load_checkpoint"]


def load_checkpoint(path: str | os.PathLike, device: str = "cpu") -> tuple:
    """-> (WorldModel in eval mode, Config, Normaliser, the checkpoint's JSON doc)."""
    from .checkpoint import load

    return load(path, map_location=device)


def from_pretrained(path_or_repo_id: str | os.PathLike, device: str = "cpu") -> tuple:
    """`load_checkpoint` from a local folder or a Hub repo id (the `hub` extra)."""
    from .hub import from_pretrained

    return from_pretrained(path_or_repo_id, device=device)


def __getattr__(name: str):
    if name == "Policy":
        from .infer.policy import Policy

        return Policy
    raise AttributeError(f"module 'qantara' has no attribute {name!r}")
