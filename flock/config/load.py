"""``Config``, every section together, and the two ways to fill it: a parameters file and overrides."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from flock.config.checks import ConfigError
from flock.config.learn import (
    BCConfig,
    CloningConfig,
    DaggerConfig,
    DDQNConfig,
    DRQNConfig,
    OfflineConfig,
    OnlineConfig,
    TD3Config,
)
from flock.config.renames import OLD_SECTIONS, check_old_key, is_old, upgrade
from flock.config.world import EnvConfig, EvaluateConfig, GenerateConfig, RewardConfig


@dataclass(frozen=True)
class Config:
    """Everything flock reads: one section per concern, as in ``params.yaml``.

    The world, the reward the learners train on and the commands around them (``env``,
    ``reward``, ``generate``, ``evaluate``), each
    driver's run settings (``bc``, ``offline``, ``online``) and each algorithm's numbers
    (``cloning``, ``ddqn``, ``drqn``, ``td3``).
    """

    env: EnvConfig = field(default_factory=EnvConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    generate: GenerateConfig = field(default_factory=GenerateConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    bc: BCConfig = field(default_factory=BCConfig)
    offline: OfflineConfig = field(default_factory=OfflineConfig)
    online: OnlineConfig = field(default_factory=OnlineConfig)
    dagger: DaggerConfig = field(default_factory=DaggerConfig)
    cloning: CloningConfig = field(default_factory=CloningConfig)
    ddqn: DDQNConfig = field(default_factory=DDQNConfig)
    drqn: DRQNConfig = field(default_factory=DRQNConfig)
    td3: TD3Config = field(default_factory=TD3Config)

    def run(self, stage: str) -> BCConfig | OfflineConfig | OnlineConfig:
        """The run settings of a stage's driver: ``bc``, ``offline`` or ``online``."""
        return getattr(self, stage)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (tuples as lists), fit for YAML, JSON and checkpoints."""
        out: dict[str, dict[str, Any]] = {}
        for f in fields(self):
            section = dataclasses.asdict(getattr(self, f.name))
            out[f.name] = {k: list(v) if isinstance(v, tuple) else v for k, v in section.items()}
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> Config:
        """Build from a nested dict; unknown sections are ignored, unknown keys are errors (an old key: one
        line naming its new one)."""
        data = data or {}
        if not isinstance(data, dict):
            raise ConfigError("config: expected a mapping of sections")
        for section in OLD_SECTIONS:
            for key in data.get(section) or {}:
                check_old_key(f"{section}.{key}")
        kwargs = {}
        for f in fields(cls):
            section_cls = f.default_factory  # type: ignore[misc]
            kwargs[f.name] = _build_section(section_cls, data.get(f.name) or {})
        return cls(**kwargs)


def config_from_saved(data: dict[str, Any]) -> Config:
    """The config a checkpoint stored, from this flock or an earlier one (its keys moved, :func:`upgrade`)."""
    return Config.from_dict(upgrade(data) if is_old(data) else data)


def _build_section(section_cls: type, values: dict[str, Any]) -> Any:
    if not isinstance(values, dict):
        raise ConfigError(f"{section_cls.section}: expected a mapping, got {values!r}")
    known = {f.name: f for f in fields(section_cls)}
    unknown = sorted(set(values) - set(known))
    for key in unknown:
        check_old_key(f"{section_cls.section}.{key}")
    if unknown:
        raise ConfigError(f"{section_cls.section}.{unknown[0]}: unknown setting")
    coerced = {}
    for key, value in values.items():
        default = known[key].default
        # YAML writes 50 for 50.0: accept ints where the default is a float.
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        coerced[key] = value
    return section_cls(**coerced)


def load_config(path: str | Path | None = None, overrides: list[str] | None = None) -> Config:
    """Read ``params.yaml`` (or the defaults when ``path`` is None) and apply ``overrides``.

    Every problem with the file (unreadable, not UTF-8, not YAML, a bad value) is a
    :class:`ConfigError` that names it.
    """
    if path is not None:
        import yaml

        p = Path(path)
        if p.is_dir():
            raise ConfigError(f"{p}: a folder, not a parameters file")
        if not p.is_file():
            raise ConfigError(f"{p}: no such parameters file")
        try:
            raw = p.read_bytes()
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read ({exc.strerror})") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(
                f"{p}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at position {exc.start})"
            ) from None
        try:
            data = yaml.safe_load(text) or {}
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
            problem = getattr(exc, "problem", None) or exc.__class__.__name__
            raise ConfigError(f"{p}: not valid YAML ({where}{problem})") from None
        if not isinstance(data, dict):
            raise ConfigError(
                f"{p}: must be a mapping of sections (env:, ddqn:, ...), not a {type(data).__name__}"
            )
        try:
            cfg = Config.from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f"{p}: {exc}") from None
    else:
        cfg = Config()
    return apply_overrides(cfg, overrides or [])


def apply_overrides(cfg: Config, overrides: list[str]) -> Config:
    """Apply ``section.key=value`` strings (values parsed as YAML scalars)."""
    if not overrides:
        return cfg
    import yaml

    data = cfg.to_dict()
    for item in overrides:
        key, sep, raw = item.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot or not name:
            raise ConfigError(f"{item}: override must look like section.key=value")
        check_old_key(key.strip())
        if section not in data:
            raise ConfigError(f"{section}: unknown section (known: {', '.join(data)})")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
        data[section][name] = value
    return Config.from_dict(data)
