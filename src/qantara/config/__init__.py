"""Typed configuration: the schema (schema.py), its JSON form (io.py), the presets per scale
(presets.py) and the command line and config files (flags.py)."""

from .io import config_differences
from .presets import ENV_CPU_OVERRIDES, apply_plan, preset
from .schema import (
    ENV_PLAN_DEFAULTS,
    GOAL_OFFSET,
    PLAN_FALLBACK,
    WEIGHTS,
    Config,
    Mode,
    ObjectiveConfig,
    PlanConfig,
    TrainConfig,
)

__all__ = [
    "ENV_CPU_OVERRIDES",
    "ENV_PLAN_DEFAULTS",
    "GOAL_OFFSET",
    "PLAN_FALLBACK",
    "WEIGHTS",
    "Config",
    "Mode",
    "ObjectiveConfig",
    "PlanConfig",
    "TrainConfig",
    "apply_plan",
    "config_differences",
    "preset",
]
