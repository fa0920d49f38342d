"""Typed configuration: the one place where flock's numbers live.

Defaults are the paper's Table 1 (the world) and Table 2 (Double DQN), with the
details that ``docs/spec.md`` pins down. ``params.yaml`` holds the same
values for the DVC pipeline; :func:`load_config` reads it and
:func:`apply_overrides` applies ``section.key=value`` strings from the CLI.
Every section checks its fields on construction (:func:`~flock.config.checks.validate`,
from the checks each field declares) and raises :class:`ConfigError` with a message
that names the offending field.

The sections: :mod:`flock.config.world` (env, generate, evaluate) and
:mod:`flock.config.learn` (the learners and their drivers); :mod:`flock.config.load`
reads and overrides them.
"""

from flock.config.checks import ConfigError, Section, setting, validate
from flock.config.learn import (
    COMPILE_MODES,
    BCConfig,
    DQNConfig,
    DRQNConfig,
    OfflineConfig,
    OnlineConfig,
    TD3Config,
    TrainConfig,
)
from flock.config.load import Config, apply_overrides, load_config
from flock.config.world import RADII_MODES, UPDATE_ORDERS, EnvConfig, EvaluateConfig, GenerateConfig

__all__ = [
    "COMPILE_MODES", "RADII_MODES", "UPDATE_ORDERS", "BCConfig", "Config", "ConfigError", "DQNConfig",
    "DRQNConfig", "EnvConfig", "EvaluateConfig", "GenerateConfig", "OfflineConfig", "OnlineConfig",
    "Section", "TD3Config", "TrainConfig", "apply_overrides", "load_config", "setting", "validate",
]  # fmt: skip
