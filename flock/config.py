"""Typed configuration: the one place where flock's numbers live.

Defaults are the paper's Table 1 (the world) and Table 2 (Double DQN), with the
details that ``docs/spec.md`` pins down. ``params.yaml`` holds the same
values for the DVC pipeline; :func:`load_config` reads it and
:func:`apply_overrides` applies ``section.key=value`` strings from the CLI.
Every dataclass validates itself on construction and raises
:class:`ConfigError` with a message that names the offending field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

from flock.errors import FlockError

UPDATE_ORDERS = ("sequential", "synchronous")
RADII_MODES = ("fixed", "per_episode")


class ConfigError(FlockError, ValueError):
    """A configuration value is invalid; the message names the field."""


def _help(text: str, default: Any) -> Any:
    return field(default=default, metadata={"help": text})


def _require(ok: bool, name: str, message: str) -> None:
    if not ok:
        raise ConfigError(f"{name}: {message}")


def _check_number(obj: Any, name: str, *, positive: bool = False, nonneg: bool = False) -> None:
    value = getattr(obj, name)
    if isinstance(value, str):  # YAML 1.1 reads 3e-5 (no dot) as a string
        try:
            value = float(value)
        except ValueError:
            pass
        else:
            object.__setattr__(obj, name, value)
    _require(
        isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value),
        f"{type(obj).section}.{name}",
        f"must be a finite number, got {value!r}",
    )
    if positive:
        _require(value > 0, f"{type(obj).section}.{name}", f"must be > 0, got {value!r}")
    if nonneg:
        _require(value >= 0, f"{type(obj).section}.{name}", f"must be >= 0, got {value!r}")


def _check_int(obj: Any, name: str, minimum: int) -> None:
    value = getattr(obj, name)
    _require(
        isinstance(value, int) and not isinstance(value, bool),
        f"{type(obj).section}.{name}",
        f"must be an integer, got {value!r}",
    )
    _require(value >= minimum, f"{type(obj).section}.{name}", f"must be >= {minimum}, got {value!r}")


@dataclass(frozen=True)
class EnvConfig:
    """The boids world, the agent's observation and the reward (paper Table 1, docs/spec.md, sections 1-3)."""

    section = "env"

    size: float = _help("side of the square world [0, size]^2", 50.0)
    population: int = _help("members in the world; member 0 is the learning agent", 10)
    learners: int = _help(
        "learning members 0..learners-1, the rest Reynolds boids (1 <= learners <= population; "
        "docs/many_learners.md)",
        1,
    )
    inner_radius: float = _help("separation radius R_i (inclusive)", 3.0)
    outer_radius: float = _help("perception radius R_o for cohesion and alignment (inclusive)", 10.0)
    border_distance: float = _help("distance from a wall at which the border push starts", 10.0)
    alignment_strength: float = _help("weight of the alignment rule", 0.3)
    cohesion_strength: float = _help("weight of the cohesion rule", 0.005)
    separation_strength: float = _help("weight of the separation rule (a sum, not a mean)", 0.1)
    border_strength: float = _help("per-coordinate push away from a wall", 0.5)
    update: Literal["sequential", "synchronous"] = _help(
        "member update order: 'sequential' (AgentPy, default) or 'synchronous'", "sequential"
    )
    episode_steps: int = _help("steps per episode; episodes end by truncation", 50)
    w_f: float = _help("weight of the flocking error eps_f in the reward", 1.0)
    w_g: float = _help("weight of the grouping error eps_g in the reward", 1.0)
    grouping_offset: float = _help("constant of eps_g = -(offset + distance to centre) when alone", 10.0)
    radii: Literal["fixed", "per_episode"] = _help(
        "fixed: every world has inner_radius and outer_radius (the paper's); per_episode: each "
        "episode draws its own at reset, uniform in the two ranges below (docs/spec.md, section 8)",
        "fixed",
    )
    inner_radius_range: tuple[float, float] = _help("per_episode: R_i uniform on [low, high]", (2.0, 4.0))
    outer_radius_range: tuple[float, float] = _help(
        "per_episode: R_o uniform on [low, high]; low must exceed the inner range's high", (6.0, 14.0)
    )
    observe_radii: bool = _help(
        "append the world's (inner, outer) radii to the observation (13 values, docs/spec.md, section 8): the "
        "reference for what memory can recover",
        False,
    )

    def __post_init__(self) -> None:
        for name in (
            "size",
            "inner_radius",
            "outer_radius",
            "border_distance",
            "alignment_strength",
            "cohesion_strength",
            "separation_strength",
            "border_strength",
            "w_f",
            "w_g",
            "grouping_offset",
        ):
            _check_number(self, name, nonneg=True)
        _check_number(self, "size", positive=True)
        _check_number(self, "outer_radius", positive=True)
        _require(
            self.inner_radius <= self.outer_radius,
            "env.inner_radius",
            f"must not exceed env.outer_radius ({self.inner_radius} > {self.outer_radius})",
        )
        _check_int(self, "population", 2)
        _check_int(self, "learners", 1)
        _require(
            self.learners <= self.population,
            "env.learners",
            f"must not exceed env.population ({self.learners} > {self.population})",
        )
        _check_int(self, "episode_steps", 1)
        _require(
            self.update in UPDATE_ORDERS,
            "env.update",
            f"must be one of {', '.join(UPDATE_ORDERS)}, got {self.update!r}",
        )
        _require(
            self.radii in RADII_MODES,
            "env.radii",
            f"must be one of {', '.join(RADII_MODES)}, got {self.radii!r}",
        )
        for name in ("inner_radius_range", "outer_radius_range"):
            value = getattr(self, name)
            _require(
                isinstance(value, (tuple, list))
                and len(value) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
                and all(math.isfinite(v) for v in value),
                f"env.{name}",
                f"must be two finite numbers [low, high], got {value!r}",
            )
            low, high = float(value[0]), float(value[1])
            _require(low > 0, f"env.{name}", f"must be positive, got [{low}, {high}]")
            _require(low <= high, f"env.{name}", f"is inverted: low {low} > high {high}")
            object.__setattr__(self, name, (low, high))
        _require(isinstance(self.observe_radii, bool), "env.observe_radii", "must be true or false")
        _require(
            self.inner_radius_range[1] < self.outer_radius_range[0],
            "env.inner_radius_range",
            f"must lie below env.outer_radius_range (inner high {self.inner_radius_range[1]} >= "
            f"outer low {self.outer_radius_range[0]})",
        )


@dataclass(frozen=True)
class DQNConfig:
    """Double DQN hyperparameters (paper Table 2, docs/spec.md, section 5)."""

    section = "dqn"

    hidden: tuple[int, ...] = _help("hidden widths of the Linear-BatchNorm-LeakyReLU blocks", (64, 32, 16))
    negative_slope: float = _help("LeakyReLU negative slope", 0.01)
    gamma: float = _help("discount factor", 0.9)
    lr: float = _help("Adam learning rate", 1e-3)
    buffer_size: int = _help("replay buffer capacity (transitions)", 100_000)
    batch_size: int = _help("minibatch size", 34)
    target_update: int = _help("environment steps between target-network syncs", 20_000)
    train_freq: int = _help("environment steps per gradient update", 1)
    eps_start: float = _help("initial exploration epsilon", 0.9)
    eps_end: float = _help("final exploration epsilon", 0.01)
    eps_decay_steps: int = _help("steps of linear epsilon decay", 250_000)
    eval_every: int = _help("environment steps between evaluations", 10_000)
    eval_episodes: int = _help(
        "episodes of each evaluation during training (20 x 50 = the paper's 1000 steps)", 20
    )

    def __post_init__(self) -> None:
        _require(
            isinstance(self.hidden, (tuple, list))
            and len(self.hidden) > 0
            and all(isinstance(h, int) and h > 0 for h in self.hidden),
            "dqn.hidden",
            f"must be a non-empty list of positive integers, got {self.hidden!r}",
        )
        object.__setattr__(self, "hidden", tuple(self.hidden))
        for name in ("negative_slope", "lr", "eps_start", "eps_end"):
            _check_number(self, name, nonneg=True)
        _check_number(self, "lr", positive=True)
        _check_number(self, "gamma")
        _require(0 <= self.gamma <= 1, "dqn.gamma", f"must lie in [0, 1], got {self.gamma!r}")
        for name in ("eps_start", "eps_end"):
            _require(0 <= getattr(self, name) <= 1, f"dqn.{name}", "must lie in [0, 1]")
        for name in (
            "buffer_size",
            "batch_size",
            "target_update",
            "train_freq",
            "eps_decay_steps",
            "eval_every",
            "eval_episodes",
        ):
            _check_int(self, name, 1)


@dataclass(frozen=True)
class DRQNConfig:
    """The recurrent Q-network (docs/spec.md, section 9) and its whole-episode replay; the rest is the dqn section's."""

    section = "drqn"

    cell: Literal["lstm", "gru"] = _help("the recurrent layer: lstm or gru", "lstm")
    input_size: int = _help("width of the Linear-LeakyReLU layer before the recurrent one", 64)
    memory_size: int = _help("width of the LSTM or GRU state", 64)
    head: tuple[int, ...] = _help("hidden widths of the Linear-LeakyReLU layers after it", (32, 16))
    batch_episodes: int = _help("online: whole episodes per update (17 x 50 steps)", 17)
    train_every: int = _help(
        "online: environment steps between updates; 17 episodes of 50 steps every 25 steps replay "
        "Table 2's 34 transitions per step",
        25,
    )
    buffer_episodes: int = _help("online: replay capacity in episodes (2000 x 50 = Table 2's 100,000)", 2000)
    offline_batch_episodes: int = _help(
        "offline: whole episodes per update (5 x 50 = 250 transitions, near offline.batch_size); "
        "offline.steps, offline.target_update and offline.eval_every count these updates",
        5,
    )

    def __post_init__(self) -> None:
        _require(self.cell in ("lstm", "gru"), "drqn.cell", f"must be lstm or gru, got {self.cell!r}")
        _require(
            isinstance(self.head, (tuple, list)) and all(isinstance(h, int) and h > 0 for h in self.head),
            "drqn.head",
            f"must be a list of positive integers, got {self.head!r}",
        )
        object.__setattr__(self, "head", tuple(self.head))
        for name in ("input_size", "memory_size", "batch_episodes", "train_every", "buffer_episodes",
                     "offline_batch_episodes"):
            _check_int(self, name, 1)


@dataclass(frozen=True)
class GenerateConfig:
    """``flock generate``: Reynolds-expert trajectories into MCAP datasets."""

    section = "generate"

    episodes: int = _help("episodes to generate (50 transitions each)", 1000)
    seed: int = _help("episode i starts as FlockEnv().reset(seed=seed + i)", 0)
    policy: str = _help("behaviour policy: expert, random or a checkpoint path", "expert")
    epsilon: float = _help("probability of a uniform random action instead of the policy's", 0.0)
    actions: str = _help(
        "discrete: the nine actions (a* labels); continuous: velocities in [-1, 1]^2, the expert a*_c "
        "on the 33 x 33 grid (docs/spec.md, section 7), epsilon drawing uniform velocities; both label a*",
        "discrete",
    )
    shard_episodes: int = _help("episodes per MCAP shard", 250)
    batch_worlds: int = _help("worlds simulated together (memory vs speed)", 1000)

    def __post_init__(self) -> None:
        _check_int(self, "episodes", 1)
        _check_int(self, "seed", 0)
        _check_int(self, "shard_episodes", 1)
        _check_int(self, "batch_worlds", 1)
        _check_number(self, "epsilon")
        _require(0 <= self.epsilon <= 1, "generate.epsilon", f"must lie in [0, 1], got {self.epsilon!r}")
        _require(
            self.actions in ("discrete", "continuous"),
            "generate.actions",
            f"must be discrete or continuous, got {self.actions!r}",
        )
        _require(
            isinstance(self.policy, str) and self.policy != "",
            "generate.policy",
            "must be a non-empty string",
        )


@dataclass(frozen=True)
class EvaluateConfig:
    """Evaluation worlds: fixed seeds that no training episode uses (docs/spec.md, section 5)."""

    section = "evaluate"

    episodes: int = _help(
        "episodes of `flock evaluate` and the results table; 1000 puts the standard error of a "
        "normalized score near 0.004 (training evaluations use dqn.eval_episodes)",
        1000,
    )
    seed: int = _help(
        "evaluation episode i starts from seed + i; far from every training seed", 1_000_000_000
    )

    def __post_init__(self) -> None:
        _check_int(self, "episodes", 1)
        _check_int(self, "seed", 0)


@dataclass(frozen=True)
class BCConfig:
    """``flock train --stage bc``: cross-entropy on a* from the dataset's observations."""

    section = "bc"

    epochs: int = _help("maximum passes over the training episodes", 40)
    batch_size: int = _help("minibatch size", 256)
    lr: float = _help("Adam learning rate", 1e-3)
    val_fraction: float = _help("fraction of episodes held out for validation (split by episode)", 0.1)
    patience: int = _help("epochs without a better validation agreement before stopping", 6)
    label_temperature: float = _help(
        "0: one-hot a* targets; > 0: softmax((r_k - max r) / T) over the expert's nine one-step rewards", 0.1
    )
    seed: int = _help("seed of the split, the initial weights and the minibatch order", 0)

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "patience"):
            _check_int(self, name, 1)
        _check_int(self, "seed", 0)
        _check_number(self, "lr", positive=True)
        _check_number(self, "val_fraction")
        _require(
            0 < self.val_fraction < 1, "bc.val_fraction", f"must lie in (0, 1), got {self.val_fraction!r}"
        )
        _check_number(self, "label_temperature", nonneg=True)


@dataclass(frozen=True)
class OfflineConfig:
    """``flock train --stage offline``: Double DQN (optionally conservative) on the dataset."""

    section = "offline"

    steps: int = _help("gradient updates", 20_000)
    batch_size: int = _help("minibatch size", 256)
    lr: float = _help("Adam learning rate", 1e-4)
    target_update: int = _help("updates between target-network syncs", 2000)
    all_actions: bool = _help(
        "back up all nine actions of every stored state, their rewards and next states "
        "recomputed from the stored worlds; false: the dataset's actions only",
        True,
    )
    cql_alpha: float = _help(
        "weight of the discrete CQL penalty; 0 = plain Double DQN "
        "(1.0 suits all_actions=false; with all nine actions backed up nothing is unseen)",
        0.0,
    )
    eval_every: int = _help("updates between evaluations", 5000)
    seed: int = _help("seed of the initial weights and the minibatch order", 0)

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "target_update", "eval_every"):
            _check_int(self, name, 1)
        _check_int(self, "seed", 0)
        _check_number(self, "lr", positive=True)
        _check_number(self, "cql_alpha", nonneg=True)
        _require(isinstance(self.all_actions, bool), "offline.all_actions", "must be true or false")


@dataclass(frozen=True)
class OnlineConfig:
    """``flock train --stage online``: Double DQN in FlockVectorEnv with the dqn section's settings."""

    section = "online"

    steps: int = _help("environment steps (one gradient update each); the paper's 500,000", 500_000)
    num_envs: int = _help(
        "worlds stepped together; each world step is one environment step with its own update", 8
    )
    learning_starts: int = _help("environment steps before the first update", 1000)
    finetune_steps: int = _help("environment steps when starting from a checkpoint (--init)", 100_000)
    finetune_eps_start: float = _help("initial epsilon when starting from a checkpoint (--init)", 0.05)
    finetune_lr: float = _help("Adam learning rate when starting from a checkpoint (--init)", 1e-4)
    finetune_cql_alpha: float = _help(
        "CQL weight kept during fine-tuning from a checkpoint (0 = plain DDQN)", 0.1
    )
    finetune_batch_size: int = _help("minibatch size when fine-tuning from a checkpoint", 34)
    finetune_freeze_bn: bool = _help(
        "keep BatchNorm on the checkpoint's running statistics when fine-tuning", True
    )
    checkpoint_every: int = _help("environment steps between checkpoints", 50_000)
    seed: int = _help(
        "seed of the weights and the exploration; training world e is seeded seed * num_envs + e", 0
    )

    def __post_init__(self) -> None:
        for name in ("steps", "finetune_steps", "num_envs", "checkpoint_every"):
            _check_int(self, name, 1)
        _check_int(self, "learning_starts", 0)
        _check_int(self, "seed", 0)
        _check_number(self, "finetune_eps_start")
        _require(0 <= self.finetune_eps_start <= 1, "online.finetune_eps_start", "must lie in [0, 1]")
        _check_number(self, "finetune_lr", positive=True)
        _check_int(self, "finetune_batch_size", 1)
        _require(
            isinstance(self.finetune_freeze_bn, bool), "online.finetune_freeze_bn", "must be true or false"
        )
        _check_number(self, "finetune_cql_alpha", nonneg=True)


@dataclass(frozen=True)
class TD3Config:
    """Continuous control (docs/spec.md, section 7): TD3 / DDPG online, TD3+BC offline, continuous BC, one actor-critic family.

    DDPG (``--algo ddpg``) is TD3 with ``twin_critics``, ``policy_delay`` and
    ``target_noise`` switched off; TD3+BC (``--algo td3bc``) is TD3 whose actor loss
    adds a behaviour-cloning term. Step counts, seeds and evaluation cadence come from
    the ``offline`` and ``online`` sections, BC's epochs and split from ``bc``.
    """

    section = "td3"

    actor_hidden: tuple[int, ...] = _help(
        "actor layer widths (LeakyReLU, no BatchNorm), then a tanh to the velocity in [-1, 1]^2", (64, 32, 16)
    )
    critic_hidden: tuple[int, ...] = _help("critic layer widths: (observation, velocity) -> Q", (64, 64))
    layer_norm: bool = _help("LayerNorm after every hidden layer of the critics", False)
    twin_critics: bool = _help("two critics, the target takes their minimum (TD3); false: one (DDPG)", True)
    policy_delay: int = _help("critic updates per actor and target update (TD3: 2; DDPG: 1)", 2)
    target_noise: float = _help(
        "std of the Gaussian noise on the target action (TD3's smoothing: 0.2; DDPG: 0)", 0.2
    )
    noise_clip: float = _help("the target noise is clipped to [-noise_clip, noise_clip]", 0.5)
    tau: float = _help("Polyak rate of the target networks at every actor update", 0.005)
    actor_lr: float = _help("Adam learning rate of the actor (online from scratch, offline)", 1e-3)
    critic_lr: float = _help("Adam learning rate of the critics (online from scratch, offline)", 1e-3)
    batch_size: int = _help("minibatch size online (Table 2's 34); offline uses offline.batch_size", 34)
    explore_noise: float = _help("std of the Gaussian exploration noise on the actor's velocity", 0.1)
    random_steps: int = _help("online from scratch: uniformly random velocities for this many steps", 10_000)
    alpha: float = _help("TD3+BC: lambda = alpha / mean |Q| weighs the Q term against the BC term", 2.5)
    normalize_states: bool = _help(
        "standardise observations by the dataset's mean and std (TD3+BC); false: by the observation bounds",
        True,
    )
    bc_target: str = _help(
        "TD3+BC's BC term pulls towards: expert (the dataset's a*_c labels) or behaviour (the action taken)",
        "expert",
    )
    sampled_actions: int = _help(
        "TD3+BC: extra velocities per stored state whose reward and next state are recomputed from the "
        "stored world and backed up by the critics (around a*_c and the taken action); 0: dataset actions only",
        8,
    )
    sampled_uniform: int = _help(
        "TD3+BC: how many of the sampled_actions are drawn uniformly on the box instead (a*_c stays first, "
        "so at most sampled_actions - 1)",
        7,
    )
    sample_noise: float = _help("std of the Gaussian around a*_c and the taken action for sampled_actions", 0.3)
    actor_backups: bool = _help(
        "TD3+BC: the critics also back up the actor's own velocity at every minibatch state, its reward and "
        "next state stepped from the stored world (no extrapolated Q at the actor's actions)",
        False,
    )
    critic_warmup: int = _help(
        "TD3+BC: the first critic_warmup updates fit the critics (and their targets) to the --init actor, "
        "which stays fixed; 0: the actor moves from the first update",
        5000,
    )
    finetune_actor_lr: float = _help("actor learning rate when fine-tuning from a checkpoint (--init)", 1e-4)
    finetune_critic_lr: float = _help("critic learning rate when fine-tuning from a checkpoint (--init)", 1e-4)
    finetune_explore_noise: float = _help("exploration noise std when fine-tuning (--init)", 0.05)
    finetune_bc_weight: float = _help(
        "fine-tuning keeps TD3+BC's actor loss with lambda = alpha / mean |Q| and this weight on the BC "
        "term towards the replayed action (0: plain TD3)",
        0.0,
    )
    symmetric_sampling: bool = _help(
        "fine-tuning with --data: half of every minibatch from the dataset, half from the online replay "
        "(RLPD); false: the dataset only seeds the replay",
        True,
    )

    def __post_init__(self) -> None:
        for name in ("actor_hidden", "critic_hidden"):
            value = getattr(self, name)
            if isinstance(value, list):
                object.__setattr__(self, name, tuple(value))
                value = getattr(self, name)
            _require(
                isinstance(value, tuple)
                and len(value) > 0
                and all(isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in value),
                f"td3.{name}",
                f"must be a non-empty list of positive integers, got {value!r}",
            )
        for name in ("layer_norm", "twin_critics", "normalize_states", "symmetric_sampling", "actor_backups"):
            _require(isinstance(getattr(self, name), bool), f"td3.{name}", "must be true or false")
        _check_int(self, "policy_delay", 1)
        _check_int(self, "batch_size", 1)
        _check_int(self, "random_steps", 0)
        _check_int(self, "sampled_actions", 0)
        _check_int(self, "critic_warmup", 0)
        _check_int(self, "sampled_uniform", 0)
        for name in ("actor_lr", "critic_lr", "finetune_actor_lr", "finetune_critic_lr", "alpha"):
            _check_number(self, name, positive=True)
        for name in ("target_noise", "noise_clip", "explore_noise", "sample_noise", "finetune_explore_noise",
                     "finetune_bc_weight"):
            _check_number(self, name, nonneg=True)
        _check_number(self, "tau", positive=True)
        _require(self.tau <= 1, "td3.tau", f"must lie in (0, 1], got {self.tau!r}")
        _require(
            self.bc_target in ("expert", "behaviour"),
            "td3.bc_target",
            f"must be expert or behaviour, got {self.bc_target!r}",
        )


#: ``train.compile``: whether a training stage compiles its update step (docs/performance.md).
COMPILE_MODES = ("auto", "on", "off")


@dataclass(frozen=True)
class TrainConfig:
    """How every training stage runs its update step: compiled or eager (docs/performance.md)."""

    section = "train"

    compile: str = _help(
        "compile the update step with torch.compile: auto (runs of at least compile_min_updates "
        "updates, on the CPU or CUDA), on, or off (eager, the readable reference)",
        "auto",
    )
    compile_min_updates: int = _help(
        "with compile: auto, the fewest updates a run needs to be compiled: a cold compile costs "
        "10 to 60 s per update step, a compiled update saves about 0.5 ms",
        50_000,
    )
    compile_cache: str = _help(
        "folder of the compiled-graph cache, kept between runs; empty: $TORCHINDUCTOR_CACHE_DIR, "
        "else ~/.cache/flock/compile",
        "",
    )

    def __post_init__(self) -> None:
        # YAML 1.1 reads on/off as booleans.
        if isinstance(self.compile, bool):
            object.__setattr__(self, "compile", "on" if self.compile else "off")
        _require(
            self.compile in COMPILE_MODES,
            "train.compile",
            f"must be one of {', '.join(COMPILE_MODES)}, got {self.compile!r}",
        )
        _check_int(self, "compile_min_updates", 0)
        _require(isinstance(self.compile_cache, str), "train.compile_cache", "must be a folder path")


@dataclass(frozen=True)
class Config:
    """Everything flock reads: one section per dataclass, as in ``params.yaml``."""

    env: EnvConfig = field(default_factory=EnvConfig)
    dqn: DQNConfig = field(default_factory=DQNConfig)
    generate: GenerateConfig = field(default_factory=GenerateConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    bc: BCConfig = field(default_factory=BCConfig)
    offline: OfflineConfig = field(default_factory=OfflineConfig)
    online: OnlineConfig = field(default_factory=OnlineConfig)
    td3: TD3Config = field(default_factory=TD3Config)
    drqn: DRQNConfig = field(default_factory=DRQNConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (tuples as lists), fit for YAML, JSON and checkpoints."""
        out: dict[str, dict[str, Any]] = {}
        for f in fields(self):
            section = dataclasses.asdict(getattr(self, f.name))
            out[f.name] = {k: list(v) if isinstance(v, tuple) else v for k, v in section.items()}
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> Config:
        """Build from a nested dict; unknown sections are ignored, unknown keys are errors."""
        data = data or {}
        if not isinstance(data, dict):
            raise ConfigError("config: expected a mapping of sections")
        kwargs = {}
        for f in fields(cls):
            section_cls = f.default_factory  # type: ignore[misc]
            kwargs[f.name] = _build_section(section_cls, data.get(f.name) or {})
        return cls(**kwargs)


def _build_section(section_cls: type, values: dict[str, Any]) -> Any:
    if not isinstance(values, dict):
        raise ConfigError(f"{section_cls.section}: expected a mapping, got {values!r}")
    known = {f.name: f for f in fields(section_cls)}
    unknown = sorted(set(values) - set(known))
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
                f"{p}: must be a mapping of sections (env:, dqn:, ...), not a {type(data).__name__}"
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
        if section not in data:
            raise ConfigError(f"{section}: unknown section (known: {', '.join(data)})")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
        data[section][name] = value
    return Config.from_dict(data)
