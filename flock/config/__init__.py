"""Typed configuration: the one place where flock's numbers live.

Defaults are the paper's Table 1 (the world) and Table 2 (Double DQN), with the
details that ``docs/spec.md`` pins down. ``params.yaml`` holds the same
values for the DVC pipeline; :func:`load_config` reads it and
:func:`apply_overrides` applies ``section.key=value`` strings from the CLI.
Every section checks its fields on construction (:func:`~flock.config.checks.validate`,
from the checks each field declares) and raises :class:`ConfigError` with a message
that names the offending field.

The sections: :mod:`flock.config.world` (env, reward, generate, evaluate) and
:mod:`flock.config.learn` (each driver's run settings, each algorithm's numbers);
:mod:`flock.config.overlay` applies an algorithm's offline and fine-tuning overlay;
:mod:`flock.config.load` reads and overrides them; :mod:`flock.config.seeds` says what a
training seed's run is; :mod:`flock.config.renames` turns an old key into one line naming
its new one, and moves an old checkpoint's config.
"""

from flock.config.checks import ConfigError, Section, setting, validate
from flock.config.learn import (
    COMPILE_MODES,
    FROM_INIT_METHODS,
    BCConfig,
    CloningConfig,
    DaggerConfig,
    DDQNConfig,
    DQNConfig,
    DRQNConfig,
    OfflineConfig,
    OnlineConfig,
    RunConfig,
    TD3Config,
)
from flock.config.load import Config, apply_overrides, config_from_saved, load_config
from flock.config.overlay import for_stage
from flock.config.renames import RENAMED, old_key_message
from flock.config.world import (
    RADII_MODES,
    REWARD_KINDS,
    UPDATE_ORDERS,
    EnvConfig,
    EvaluateConfig,
    GenerateConfig,
    RewardConfig,
)

__all__ = [
    "COMPILE_MODES", "FROM_INIT_METHODS", "RADII_MODES", "RENAMED", "REWARD_KINDS", "UPDATE_ORDERS", "BCConfig", "CloningConfig", "Config",
    "ConfigError", "DaggerConfig", "DDQNConfig", "DQNConfig", "DRQNConfig", "EnvConfig", "EvaluateConfig", "GenerateConfig",
    "OfflineConfig", "OnlineConfig", "RewardConfig", "RunConfig", "Section", "TD3Config", "apply_overrides",
    "config_from_saved", "for_stage", "load_config", "old_key_message", "setting", "validate",
]  # fmt: skip
