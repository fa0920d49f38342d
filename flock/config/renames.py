"""Keys of earlier flock versions and where their numbers live now.

A parameters file or an override that names an old key is one line naming the new one
(:func:`check_old_key`); a config stored by an earlier flock (a checkpoint's) is moved to
the new keys by :func:`upgrade`, so old checkpoints still load.
"""

from __future__ import annotations

from typing import Any

from flock.config.checks import ConfigError

_DRIVERS = ("bc", "offline", "online")

#: old ``section.key`` -> the new keys that hold its number (every one of them, for an old config).
RENAMED: dict[str, tuple[str, ...]] = {
    "dqn.hidden": ("ddqn.hidden",),
    "dqn.negative_slope": ("ddqn.negative_slope", "drqn.negative_slope", "td3.negative_slope"),
    "dqn.gamma": ("ddqn.gamma", "drqn.gamma", "td3.gamma"),
    "dqn.lr": ("ddqn.lr", "drqn.lr"),
    "dqn.buffer_size": ("online.buffer_size",),
    "dqn.batch_size": ("ddqn.batch_size",),
    "dqn.target_update": ("ddqn.target_update", "drqn.target_update"),
    "dqn.train_freq": ("ddqn.train_freq",),
    "dqn.eps_start": ("ddqn.eps_start", "drqn.eps_start"),
    "dqn.eps_end": ("ddqn.eps_end", "drqn.eps_end"),
    "dqn.eps_decay_steps": ("ddqn.eps_decay_steps", "drqn.eps_decay_steps"),
    "dqn.eval_every": ("online.eval_every",),
    "dqn.eval_episodes": tuple(f"{d}.eval_episodes" for d in _DRIVERS),
    "offline.batch_size": ("ddqn.offline_batch_size", "td3.offline_batch_size"),
    "offline.lr": ("ddqn.offline_lr", "drqn.offline_lr"),
    "offline.target_update": ("ddqn.offline_target_update", "drqn.offline_target_update"),
    "offline.all_actions": ("ddqn.offline_all_actions", "drqn.offline_all_actions"),
    "offline.cql_alpha": ("ddqn.offline_cql_alpha", "drqn.offline_cql_alpha"),
    "online.finetune_eps_start": ("ddqn.finetune_eps_start", "drqn.finetune_eps_start"),
    "online.finetune_lr": ("ddqn.finetune_lr", "drqn.finetune_lr"),
    "online.finetune_cql_alpha": ("ddqn.finetune_cql_alpha", "drqn.finetune_cql_alpha"),
    "online.finetune_batch_size": ("ddqn.finetune_batch_size",),
    "online.finetune_freeze_bn": ("ddqn.finetune_freeze_bn",),
    "bc.batch_size": ("cloning.batch_size",),
    "bc.lr": ("cloning.lr",),
    "bc.label_temperature": ("cloning.label_temperature",),
    "drqn.offline_batch_episodes": ("drqn.offline_batch_episodes",),
    "drqn.buffer_episodes": ("online.buffer_size",),
    "train.compile": tuple(f"{d}.compile" for d in _DRIVERS),
    "train.compile_min_updates": tuple(f"{d}.compile_min_updates" for d in _DRIVERS),
    "train.compile_cache": tuple(f"{d}.compile_cache" for d in _DRIVERS),
}
#: Old sections that are gone altogether.
OLD_SECTIONS = ("dqn", "train")


def old_key_message(key: str) -> str | None:
    """The one line for an old ``section.key`` (None when ``key`` is not an old one)."""
    new = RENAMED.get(key)
    if new is None or new == (key,):
        return None
    if key == "drqn.buffer_episodes":
        return f"{key}: renamed; use online.buffer_size (in transitions: episodes x env.episode_steps)"
    return f"{key}: renamed; use {', '.join(new)}"


def check_old_key(key: str) -> None:
    """Raise the one-line :class:`ConfigError` when ``key`` is an old key."""
    message = old_key_message(key)
    if message is not None:
        raise ConfigError(message)


def is_old(data: dict[str, Any]) -> bool:
    """Whether a stored config dict has the shape of an earlier flock (its ``dqn`` or ``train`` section)."""
    return any(s in data for s in OLD_SECTIONS)


def upgrade(data: dict[str, Any]) -> dict[str, Any]:
    """A config dict of an earlier flock with every number moved to its new keys (the others kept)."""
    old = {s: dict(v or {}) for s, v in data.items() if isinstance(v, dict)}
    new: dict[str, dict[str, Any]] = {s: {} for s in old if s not in OLD_SECTIONS}
    for section, values in old.items():
        for key, value in values.items():
            name = f"{section}.{key}"
            targets = RENAMED.get(name, () if section in OLD_SECTIONS else (name,))
            if name == "drqn.buffer_episodes":
                continue  # online.buffer_size (transitions) already holds the same replay
            for target in targets:
                s, _, k = target.partition(".")
                new.setdefault(s, {})[k] = value
    return new
