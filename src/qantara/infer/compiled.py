"""The predictor's blocks compiled by inductor for inference, the code kept on disk.

A planning call is many small elementwise ops per layer around a few matmuls (norms,
AdaLN modulation, RoPE, a softmax over a handful of keys); inductor fuses them.
Compiling costs a minute or more on a CPU, so the generated code goes to inductor's
on-disk caches (FX graph and autograd) in one directory: a machine pays the compile
once, and every later process only re-traces (`benchmarks/speed/compile_cpu.py` measures
the cold and the warm first call). Opt-in (`plan.compile`): it pays only where the
calls outlast the tracing, and whether it pays at all depends on the CPU.
"""

from __future__ import annotations

import copy
import functools
import os
from pathlib import Path

import torch

from ..errors import ConfigError
from ..model.predictor import Predictor

CACHE_ENV = "TORCHINDUCTOR_CACHE_DIR"  # inductor's own variable; a user's setting wins
DEFAULT_CACHE = Path.home() / ".cache" / "qantara" / "inductor"


def cache_dir() -> Path:
    """Where compiled code is kept: $TORCHINDUCTOR_CACHE_DIR, else ~/.cache/qantara/inductor
    (inductor's own default lies under /tmp, which a reboot empties)."""
    return Path(os.environ.get(CACHE_ENV, DEFAULT_CACHE))


def compiled(predictor: Predictor, backend="inductor") -> Predictor:
    """A copy of `predictor` whose blocks run compiled; the original stays eager.

    Shapes are dynamic (rows and cached keys change from call to call), so one graph
    per block serves every call; the first call of a process traces and, on a cold
    cache, compiles. A machine where the backend cannot compile (inductor on a CPU needs
    a C++ compiler) gets a ConfigError naming `plan.compile`, not the compiler's log."""
    os.environ.setdefault(CACHE_ENV, str(DEFAULT_CACHE))
    import torch._inductor.config as inductor

    inductor.fx_graph_cache = True
    out = copy.deepcopy(predictor)
    for blk in out.blocks:
        blk.forward = _named_failure(torch.compile(blk.forward, dynamic=True, backend=backend))
    return out


def _named_failure(fn):
    from torch._dynamo.exc import BackendCompilerFailed

    @functools.wraps(fn)
    def call(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except BackendCompilerFailed as e:
            cause = e.inner_exception
            why = f"{type(cause).__name__}: {''.join(str(cause).splitlines()[:1])}"
            raise ConfigError(
                f"plan.compile: the predictor could not be compiled on this machine ({why}); "
                "set plan.compile False to run it eagerly"
            ) from e

    return call
