"""Environment registry: `make(name, **kwargs)` builds an env, `spec(name)` describes it.

Each entry names the module holding the env class and its scripted collector
(`collect_episode(env, rng, max_steps)`), imported only when used, so a user of
Two-Room needs neither MuJoCo nor pymunk loaded. Adding an environment is one
module and one `register` line.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field

import gymnasium as gym

from ..errors import ConfigError


@dataclass(frozen=True)
class EnvSpec:
    name: str
    module: str  # e.g. "qantara.envs.tworoom"
    env_class: str
    action_dim: int
    description: str
    episode_steps: int = 100  # default episode length of the collector
    env_kwargs: dict = field(default_factory=dict)
    policies: tuple[str, ...] = ()  # the collector's `policy` choices (first = default)
    # the module of its `collect_episode`, where it is not the env's own
    collector_module: str = ""
    gym_id: str = ""  # its gymnasium id (`gym.make(gym_id)` once qantara.envs is imported)

    def make(self, **kwargs) -> gym.Env:
        cls = getattr(importlib.import_module(self.module), self.env_class)
        return cls(**{**self.env_kwargs, **kwargs})

    def check_collector(self, collector_kwargs: dict) -> None:
        """A `policy` the collector does not have is an error naming the choices."""
        if "policy" in collector_kwargs and collector_kwargs["policy"] not in self.policies:
            choices = ", ".join(self.policies) or "none: it has one collector"
            raise ConfigError(
                f"{self.name}: unknown collector policy {collector_kwargs['policy']!r} "
                f"(choices: {choices})"
            )

    def run_episode(self, env, rng, max_steps: int, **collector_kwargs) -> dict:
        """One collector episode: per-row arrays (pixels, action with a NaN last row, state...)."""
        self.check_collector(collector_kwargs)
        fn = importlib.import_module(self.collector_module or self.module).collect_episode
        return fn(env, rng, max_steps, **collector_kwargs)


_REGISTRY: dict[str, EnvSpec] = {}


def register(spec: EnvSpec) -> None:
    """Add an env to our registry and, under `spec.gym_id`, to gymnasium's."""
    _REGISTRY[spec.name] = spec
    if spec.gym_id:
        import gymnasium

        if spec.gym_id not in gymnasium.registry:
            gymnasium.register(
                id=spec.gym_id,
                entry_point=f"{spec.module}:{spec.env_class}",
                kwargs=dict(spec.env_kwargs),
                max_episode_steps=spec.episode_steps,
            )


def names() -> list[str]:
    return sorted(_REGISTRY)


def spec(name: str) -> EnvSpec:
    if name not in _REGISTRY:
        raise ConfigError(f"unknown environment {name!r}; known: {', '.join(names())}")
    return _REGISTRY[name]


def goal_subsets(name: str, start_states, goal_states) -> dict:
    """Named boolean masks over evaluation episodes that a table reports apart (Push-T:
    the goals that need the block moved), from the env module's `goal_subsets` if any."""
    module = importlib.import_module(spec(name).module)
    fn = getattr(module, "goal_subsets", None)
    return {} if fn is None else fn(start_states, goal_states)


def make(name: str, **kwargs) -> gym.Env:
    """Build the environment registered under `name`."""
    return spec(name).make(**kwargs)


register(
    EnvSpec(
        "tworoom",
        "qantara.envs.tworoom",
        "TwoRoomEnv",
        2,
        "TwoRoom-v1 navigation, noisy door-then-target expert toward a target in the other "
        "room >= 25 steps away, episodes end on arrival",
        policies=("expert", "uniform"),
        gym_id="qantara/TwoRoom-v0",
    )
)
register(
    EnvSpec(
        "pusht",
        "qantara.envs.pusht",
        "PushTEnv",
        2,
        "Push-T (DINO-WM semantics), scripted expert pushing the T to the drawn goal pose",
        episode_steps=300,
        policies=("expert", "mixed", "weak", "edges"),
        collector_module="qantara.envs.pusht_collect",
        gym_id="qantara/PushT-v0",
    )
)
register(
    EnvSpec(
        "pusht-fixed",
        "qantara.envs.pusht",
        "PushTEnv",
        2,
        "Push-T, classic fixed goal pose (256, 256, pi/4), coverage > 0.95",
        episode_steps=300,
        env_kwargs={"task": "pusht-fixed"},
        policies=("expert", "mixed", "weak", "edges"),
        collector_module="qantara.envs.pusht_collect",
        gym_id="qantara/PushTFixed-v0",
    )
)
register(
    EnvSpec(
        "reacher",
        "qantara.envs.reacher",
        "ReacherEnv",
        2,
        "DMC Reacher-Hard, IK+PD expert with N(0, 0.2^2) action noise and internal targets "
        "every 30-50 steps (or uniform random actions, or half each)",
        episode_steps=200,
        policies=("expert", "random", "mixed"),
        gym_id="qantara/ReacherHard-v0",
    )
)
register(
    EnvSpec(
        "cube",
        "qantara.envs.cube",
        "CubeEnv",
        5,
        "OGBench visual-cube-single, ogbench's Markov oracle with per-episode noise "
        "xi ~ U(0, 0.1) (or its plan oracle)",
        episode_steps=200,
        policies=("markov", "plan"),
        gym_id="qantara/CubeSingle-v0",
    )
)
