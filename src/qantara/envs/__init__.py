"""Environment registry: `make(name, **kwargs)` builds an env, `collector(name)` its data policy.

Each entry names the env class, the scripted collector that generates its
offline dataset and the dataset columns the env reads back (`state` for
`set_state`). Adding an environment touches only its module and one line here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class EnvSpec:
    name: str
    make_env: Callable[..., object]
    # run_episode(env, rng, max_steps) -> dict of per-step arrays (see data.collect)
    run_episode: Callable[..., dict]
    action_dim: int
    description: str
    episode_steps: int = 100  # default episode length of the collector


_REGISTRY: dict[str, EnvSpec] = {}


def register(spec: EnvSpec) -> None:
    _REGISTRY[spec.name] = spec


def names() -> list[str]:
    return sorted(_REGISTRY)


def spec(name: str) -> EnvSpec:
    if name not in _REGISTRY:
        raise KeyError(f"unknown environment {name!r}; known: {', '.join(names())}")
    return _REGISTRY[name]


def make(name: str, **kwargs):
    """Build the environment registered under `name`."""
    return spec(name).make_env(**kwargs)


def _make_tworoom(**kw):
    from .tworoom import TwoRoomEnv

    return TwoRoomEnv(**kw)


def _tworoom_episode(env, rng, max_steps):
    from .tworoom import collect_episode

    return collect_episode(env, rng, max_steps)


register(
    EnvSpec(
        "tworoom",
        _make_tworoom,
        _tworoom_episode,
        2,
        "PLDM Two-Room navigation, noisy door-then-target expert",
    )
)


def _make_reacher(**kw):
    from .reacher import ReacherEnv

    return ReacherEnv(**kw)


def _reacher_episode(env, rng, max_steps):
    from .reacher import collect_episode

    return collect_episode(env, rng, max_steps)


register(
    EnvSpec(
        "reacher",
        _make_reacher,
        _reacher_episode,
        2,
        "DMC Reacher-Hard, noisy IK+PD expert with internal targets every 30-50 steps",
        episode_steps=200,
    )
)


def _make_pusht(**kw):
    from .pusht import PushTEnv

    return PushTEnv(**kw)


def _make_pusht_fixed(**kw):
    from .pusht import PushTEnv

    return PushTEnv(task="pusht-fixed", **kw)


def _pusht_episode(env, rng, max_steps):
    from .pusht import collect_episode

    return collect_episode(env, rng, max_steps)


register(
    EnvSpec(
        "pusht",
        _make_pusht,
        _pusht_episode,
        2,
        "Push-T (DINO-WM semantics), 50% weak random pushes near the block, "
        "50% goal-directed edge pushes",
        episode_steps=200,
    )
)
register(
    EnvSpec(
        "pusht-fixed",
        _make_pusht_fixed,
        _pusht_episode,
        2,
        "Push-T, classic fixed goal pose (256, 256, pi/4), coverage > 0.95",
        episode_steps=200,
    )
)
