"""The sections of the learners and their drivers (paper Table 2, docs/spec.md): one frozen dataclass each.

By concern: each driver has one section for its run settings (``bc``: the epochs loop,
``offline``, ``online``: steps, evaluation cadence and episodes, replay, worlds, seed,
compile); each algorithm has one section holding all its own numbers (``ddqn`` for
Double DQN and DQN, ``drqn``, ``td3`` for TD3, DDPG and TD3+BC, ``cloning`` for the
behaviour-cloning step of bc, cbc and rbc). A field ``offline_<name>`` or
``finetune_<name>`` of an algorithm's section is its overlay: it replaces ``<name>`` in
the offline stage or when fine-tuning from ``--init``, applied in one place
(:func:`flock.config.overlay.for_stage`). Every field is a
:func:`~flock.config.checks.setting` that declares what it accepts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from flock.config.checks import Section
from flock.config.checks import setting as _help

#: ``<driver>.compile``: whether a training stage compiles its update step (docs/performance.md).
COMPILE_MODES = ("auto", "on", "off")
#: ``<algorithm>.finetune_method``: how a run from ``--init`` fills its replay (docs/finetuning.md).
FINETUNE_METHODS = ("dataset", "wsrl", "calql", "pex")
#: The methods that fill the replay with the ``--init`` policy's own steps, without ``--data``.
FROM_INIT_METHODS = ("wsrl", "pex")


def _finetune_method(default: str) -> str:
    """The ``finetune_method`` field of an algorithm that fine-tunes online (one help text for all)."""
    return _help(
        "fine-tuning from --init: dataset (--data joins the replay, as the algorithm says), wsrl (no --data: "
        "the --init policy acts alone for wsrl_steps environment steps, filling the replay, before the first "
        "update), calql (drqn: as dataset, the CQL term calibrated by each episode's Monte-Carlo returns) or pex "
        "(td3, ddpg: as wsrl, the --init actor kept frozen beside the learning one, the critics choosing "
        "between them)",
        default,
        choices=FINETUNE_METHODS,
    )


def _wsrl_steps() -> int:
    """The ``wsrl_steps`` field: WSRL's warm-up, in place of ``online.learning_starts``."""
    return _help(
        "finetune_method wsrl or pex: environment steps the --init policy acts before the first update (in place of "
        "online.learning_starts); must be shorter than the run",
        5000,
        low=1,
    )


@dataclass(frozen=True)
class RunConfig(Section):
    """What every driver's section holds: the seed, the training evaluations and the compiled step."""

    seed: int = _help("seed of the initial weights, the minibatch order and the exploration", 0, low=0)
    eval_episodes: int = _help(
        "episodes of each evaluation during training (20 x 50 = the paper's 1000 steps)", 20, low=1
    )
    compile: str = _help(
        "compile the update step with torch.compile: auto (runs of at least compile_min_updates "
        "updates, on the CPU or CUDA), on, or off (eager, the readable reference)",
        "auto",
        choices=COMPILE_MODES,
    )
    compile_min_updates: int = _help(
        "with compile: auto, the fewest updates a run needs to be compiled: a cold compile costs "
        "10 to 60 s per update step, a compiled update saves about 0.5 ms",
        50_000,
        low=0,
    )
    compile_cache: str = _help(
        "folder of the compiled-graph cache, kept between runs; empty: $TORCHINDUCTOR_CACHE_DIR, "
        "else ~/.cache/flock/compile",
        "",
        nonempty=False,
    )


@dataclass(frozen=True)
class BCConfig(RunConfig):
    """``flock train --stage bc``: the epochs loop of behaviour cloning (bc, cbc, rbc), early stopping."""

    section = "bc"

    epochs: int = _help("maximum passes over the training episodes", 40, low=1)
    val_fraction: float = _help(
        "fraction of episodes held out for validation (split by episode)", 0.1, above=0, below=1
    )
    patience: int = _help("epochs without a better validation score before stopping", 6, low=1)


@dataclass(frozen=True)
class OfflineConfig(RunConfig):
    """``flock train --stage offline``: the offline driver's run on a dataset (ddqn, dqn, drqn, td3bc)."""

    section = "offline"

    steps: int = _help("gradient updates", 20_000, low=1)
    eval_every: int = _help("updates between evaluations", 5000, low=1)


@dataclass(frozen=True)
class OnlineConfig(RunConfig):
    """``flock train --stage online``: the online driver's run in FlockVectorEnv (ddqn, dqn, drqn, td3, ddpg)."""

    section = "online"

    steps: int = _help("environment steps from scratch; the paper's 500,000", 500_000, low=1)
    finetune_steps: int = _help("environment steps when starting from a checkpoint (--init)", 100_000, low=1)
    num_envs: int = _help(
        "worlds stepped together per seed; training world e is seeded seed * num_envs + e", 8, low=1
    )
    learning_starts: int = _help("environment steps before the first update", 1000, low=0)
    buffer_size: int = _help(
        "replay capacity in transitions (a recurrent learner keeps buffer_size / env.episode_steps episodes)",
        100_000,
        low=1,
    )
    eval_every: int = _help("environment steps between evaluations", 10_000, low=1)
    checkpoint_every: int = _help("environment steps between checkpoints", 50_000, low=1)


@dataclass(frozen=True)
class DaggerConfig(Section):
    """``flock train --stage dagger``: rounds of rollouts labelled by the expert (docs/spec.md, section 12).

    Round 0 clones a* on ``episodes`` expert episodes; round r rolls out the mixture that acts
    with a* with probability ``beta_r = max(0, beta_start * (1 - r / beta_rounds))`` and with the
    last policy otherwise, labels every visited state with a* (a*_c), and clones on all rounds so far
    with the ``bc`` driver's settings.
    """

    section = "dagger"

    rounds: int = _help("rounds, round 0 (behaviour cloning on a*) included", 20, low=1)
    episodes: int = _help("episodes each round rolls out (50 x 50 steps = 2,500 expert labels)", 50, low=1)
    beta_start: float = _help("beta of round 0: the probability that a* acts", 1.0, low=0, high=1)
    beta_rounds: int = _help("rounds over which beta falls linearly to 0 (the imitation library's 15)", 15, low=1)
    warm_start: bool = _help("each round starts from the last round's weights (false: from scratch)", False)
    world_seed: int = _help(
        "episode i of round r starts from world seed world_seed + r * episodes + i: worlds no other round, "
        "no default dataset and no evaluation uses",
        2_000_000,
        low=0,
    )
    eval_episodes: int = _help("episodes of the score after each round, for the curve of score against labels", 100, low=1)
    record_episodes: int = _help(
        "episodes of each round recorded for Rerun (round_<rr>/rollouts.rrd), the states where the learner's "
        "own action is not a*'s marked; 0: none",
        5,
        low=0,
    )

    def beta(self, r: int) -> float:
        """The probability that a* acts in round ``r``."""
        return max(0.0, self.beta_start * (1.0 - r / self.beta_rounds))


@dataclass(frozen=True)
class CloningConfig(Section):
    """The supervised step of behaviour cloning (bc, cbc, rbc); each clones into its algorithm's network."""

    section = "cloning"

    batch_size: int = _help("minibatch size (rbc: this many transitions as whole episodes)", 256, low=1)
    lr: float = _help("Adam learning rate", 1e-3, above=0)
    label_temperature: float = _help(
        "0: one-hot a* targets; > 0: softmax((r_k - max r) / T) over the expert's nine one-step rewards",
        0.1,
        low=0,
    )


@dataclass(frozen=True)
class DDQNConfig(Section):
    """Double DQN and DQN (paper Table 2, docs/spec.md, section 5): online from scratch, offline_*, finetune_*."""

    section = "ddqn"

    hidden: tuple[int, ...] = _help("hidden widths of the Linear-BatchNorm-LeakyReLU blocks", (64, 32, 16))
    negative_slope: float = _help("LeakyReLU negative slope", 0.01, low=0)
    gamma: float = _help("discount factor", 0.9, low=0, high=1)
    lr: float = _help("Adam learning rate", 1e-3, above=0)
    batch_size: int = _help("minibatch size", 34, low=1)
    target_update: int = _help("updates between target-network syncs", 20_000, low=1)
    train_freq: int = _help("online: environment steps per gradient update", 1, low=1)
    eps_start: float = _help("initial exploration epsilon", 0.9, low=0, high=1)
    eps_end: float = _help("final exploration epsilon", 0.01, low=0, high=1)
    eps_decay_steps: int = _help("steps of linear epsilon decay", 250_000, low=1)
    cql_alpha: float = _help("weight of the discrete CQL penalty; 0 = plain Double DQN", 0.0, low=0)
    all_actions: bool = _help(
        "back up all nine actions of every stored state, their rewards and next states recomputed from "
        "the stored worlds (a dataset's only); false: the replayed actions",
        False,
    )
    freeze_bn: bool = _help("keep BatchNorm on its running statistics while training", False)
    eval_episodes: int = _help(
        "episodes of each evaluation during training, in place of the driver's <stage>.eval_episodes (0): "
        "from scratch the paper's 20",
        0,
        low=0,
    )
    offline_eval_episodes: int = _help(
        "eval_episodes offline: 600 put the standard error of a score near 0.005, where 20 leave it near 0.03 "
        "(docs/finetuning.md)",
        600,
        low=0,
    )
    offline_lr: float = _help("lr offline", 1e-4, above=0)
    offline_batch_size: int = _help("batch_size offline", 256, low=1)
    offline_target_update: int = _help("target_update offline (in updates)", 2000, low=1)
    offline_all_actions: bool = _help(
        "all_actions offline (with false, offline_cql_alpha 1.0 works best)", True
    )
    offline_cql_alpha: float = _help(
        "cql_alpha offline (1.0 suits offline_all_actions=false; with all nine actions backed up nothing is "
        "unseen)",
        0.0,
        low=0,
    )
    finetune_lr: float = _help("lr when fine-tuning from a checkpoint (--init)", 1e-4, above=0)
    finetune_batch_size: int = _help("batch_size when fine-tuning from a checkpoint", 34, low=1)
    finetune_eps_start: float = _help("eps_start when fine-tuning from a checkpoint", 0.05, low=0, high=1)
    finetune_cql_alpha: float = _help(
        "cql_alpha when fine-tuning from a checkpoint: the CQL weight kept (0 = plain DDQN)", 0.1, low=0
    )
    finetune_freeze_bn: bool = _help(
        "freeze_bn when fine-tuning: keep BatchNorm on the checkpoint's running statistics", True
    )
    finetune_eval_episodes: int = _help("eval_episodes when fine-tuning from a checkpoint (--init)", 600, low=0)
    finetune_method: str = _finetune_method("dataset")
    wsrl_steps: int = _wsrl_steps()


#: The name the Double DQN section had as a class: still importable.
DQNConfig = DDQNConfig


@dataclass(frozen=True)
class DRQNConfig(Section):
    """DRQN (docs/spec.md, section 9): the recurrent Q-network, whole-episode updates, offline_*, finetune_*."""

    section = "drqn"

    cell: Literal["lstm", "gru"] = _help(
        "the recurrent layer: lstm or gru", "lstm", choices=("lstm", "gru"), either=True
    )
    input_size: int = _help("width of the Linear-LeakyReLU layer before the recurrent one", 64, low=1)
    memory_size: int = _help("width of the LSTM or GRU state", 64, low=1)
    head: tuple[int, ...] = _help(
        "hidden widths of the Linear-LeakyReLU layers after it", (32, 16), nonempty=False
    )
    negative_slope: float = _help("LeakyReLU negative slope", 0.01, low=0)
    gamma: float = _help("discount factor", 0.9, low=0, high=1)
    lr: float = _help("Adam learning rate", 1e-3, above=0)
    batch_episodes: int = _help("whole episodes per update (17 x 50 steps)", 17, low=1)
    train_every: int = _help(
        "online: environment steps between updates; 17 episodes of 50 steps every 25 steps replay "
        "Table 2's 34 transitions per step",
        25,
        low=1,
    )
    target_update: int = _help(
        "updates (online: environment steps) between target-network syncs", 20_000, low=1
    )
    eps_start: float = _help("initial exploration epsilon", 0.9, low=0, high=1)
    eps_end: float = _help("final exploration epsilon", 0.01, low=0, high=1)
    eps_decay_steps: int = _help("steps of linear epsilon decay", 250_000, low=1)
    eval_episodes: int = _help(
        "episodes of each evaluation during training, offline and online, in place of the driver's "
        "<stage>.eval_episodes (0); 600 put the standard error of a score near 0.005, where 20 leave it near 0.03",
        0,
        low=0,
    )
    cql_alpha: float = _help("weight of the discrete CQL penalty; 0 = plain Double DQN", 0.0, low=0)
    all_actions: bool = _help("back up all nine actions of every stored step (a dataset's only)", False)
    offline_lr: float = _help("lr offline", 1e-4, above=0)
    offline_batch_episodes: int = _help(
        "batch_episodes offline (5 x 50 = 250 transitions); offline.steps and offline.eval_every count these "
        "updates",
        5,
        low=1,
    )
    offline_target_update: int = _help("target_update offline", 2000, low=1)
    offline_all_actions: bool = _help("all_actions offline", True)
    offline_cql_alpha: float = _help("cql_alpha offline", 0.0, low=0)
    finetune_lr: float = _help("lr when fine-tuning from a checkpoint (--init)", 1e-4, above=0)
    finetune_eps_start: float = _help("eps_start when fine-tuning", 0.05, low=0, high=1)
    finetune_cql_alpha: float = _help("cql_alpha when fine-tuning", 0.1, low=0)
    finetune_method: str = _finetune_method("dataset")
    wsrl_steps: int = _wsrl_steps()


@dataclass(frozen=True)
class TD3Config(Section):
    """Continuous control (docs/spec.md, section 7): TD3 / DDPG online, TD3+BC offline, continuous BC, one actor-critic family.

    DDPG (``--algo ddpg``) is TD3 with ``twin_critics``, ``policy_delay`` and
    ``target_noise`` switched off; TD3+BC (``--algo td3bc``) is TD3 whose actor loss
    adds a behaviour-cloning term. Every number of the three is here; ``offline_*`` and
    ``finetune_*`` replace their base setting in the offline stage and when fine-tuning
    from ``--init`` (:func:`~flock.config.overlay.for_stage`). Step counts, seeds and
    evaluation cadence are the drivers' (``offline``, ``online``).
    """

    section = "td3"

    actor_hidden: tuple[int, ...] = _help(
        "actor layer widths (LeakyReLU, no BatchNorm), then a tanh to the velocity in [-1, 1]^2", (64, 32, 16)
    )
    critic_hidden: tuple[int, ...] = _help("critic layer widths: (observation, velocity) -> Q", (64, 64))
    negative_slope: float = _help("LeakyReLU negative slope of the actor and the critics", 0.01, low=0)
    gamma: float = _help("discount factor", 0.9, low=0, high=1)
    layer_norm: bool = _help("LayerNorm after every hidden layer of the critics", False)
    twin_critics: bool = _help("two critics, the target takes their minimum (TD3); false: one (DDPG)", True)
    policy_delay: int = _help("critic updates per actor and target update (TD3: 2; DDPG: 1)", 2, low=1)
    target_noise: float = _help(
        "std of the Gaussian noise on the target action (TD3's smoothing: 0.2; DDPG: 0)", 0.2, low=0
    )
    noise_clip: float = _help("the target noise is clipped to [-noise_clip, noise_clip]", 0.5, low=0)
    tau: float = _help("Polyak rate of the target networks at every actor update", 0.005, above=0, high=1)
    actor_lr: float = _help("Adam learning rate of the actor", 1e-3, above=0)
    critic_lr: float = _help("Adam learning rate of the critics", 1e-3, above=0)
    batch_size: int = _help("minibatch size online (Table 2's 34)", 34, low=1)
    offline_batch_size: int = _help("minibatch size offline (TD3+BC)", 256, low=1)
    eval_episodes: int = _help(
        "episodes of each evaluation during training, offline and online, in place of the driver's "
        "<stage>.eval_episodes (0); 600 put the standard error of a score near 0.005, where 20 leave it near "
        "0.03 (params.yaml gives the continuous learners 600)",
        0,
        low=0,
    )
    explore_noise: float = _help("std of the Gaussian exploration noise on the actor's velocity", 0.1, low=0)
    random_steps: int = _help(
        "online from scratch: uniformly random velocities for this many steps", 10_000, low=0
    )
    alpha: float = _help(
        "TD3+BC: lambda = alpha / mean |Q| weighs the Q term against the BC term", 2.5, above=0
    )
    normalize_states: bool = _help(
        "standardise observations by the dataset's mean and std (TD3+BC); false: by the observation bounds",
        True,
    )
    bc_target: str = _help(
        "TD3+BC's BC term pulls towards: expert (the dataset's a*_c labels) or behaviour (the action taken)",
        "expert",
        choices=("expert", "behaviour"),
        either=True,
    )
    sampled_actions: int = _help(
        "TD3+BC: extra velocities per stored state whose reward and next state are recomputed from the "
        "stored world and backed up by the critics (around a*_c and the taken action); 0: dataset actions only",
        8,
        low=0,
    )
    sampled_uniform: int = _help(
        "TD3+BC: how many of the sampled_actions are drawn uniformly on the box instead (a*_c stays first, "
        "so at most sampled_actions - 1)",
        7,
        low=0,
    )
    sample_noise: float = _help(
        "std of the Gaussian around a*_c and the taken action for sampled_actions", 0.3, low=0
    )
    actor_backups: bool = _help(
        "TD3+BC: the critics also back up the actor's own velocity at every minibatch state, its reward and "
        "next state stepped from the stored world (no extrapolated Q at the actor's actions)",
        False,
    )
    critic_warmup: int = _help(
        "TD3+BC: the first critic_warmup updates fit the critics (and their targets) to the --init actor, "
        "which stays fixed; 0: the actor moves from the first update",
        5000,
        low=0,
    )
    finetune_critic_warmup: int = _help(
        "critic_warmup when fine-tuning (--init): the actor stays at its start while the critics learn its "
        "online values; 0: the actor moves from the first update; must be shorter than the run",
        5000,
        low=0,
    )
    finetune_random_steps: int = _help("random_steps when fine-tuning (--init): none", 0, low=0)
    bc_weight: float = _help(
        "online: weight of a BC term towards the replayed action in the actor loss, lambda = alpha / mean |Q| "
        "(0: plain TD3)",
        0.0,
        low=0,
    )
    bc_anneal: int = _help(
        "online: actor updates over which the BC term's weight falls linearly from bc_weight (or "
        "finetune_bc_weight) to 0, then stays there (0: it stays at bc_weight; docs/finetuning.md)",
        0,
        low=0,
    )
    finetune_actor_lr: float = _help(
        "actor learning rate when fine-tuning from a checkpoint (--init)", 1e-4, above=0
    )
    finetune_critic_lr: float = _help(
        "critic learning rate when fine-tuning from a checkpoint (--init)", 1e-4, above=0
    )
    finetune_explore_noise: float = _help("exploration noise std when fine-tuning (--init)", 0.05, low=0)
    finetune_bc_weight: float = _help(
        "bc_weight when fine-tuning: keeps TD3+BC's actor loss with this weight on the BC term, towards the "
        "replayed velocities (0: plain TD3, as the policy set's learning actor is by default)",
        0.0,
        low=0,
    )
    symmetric_sampling: bool = _help(
        "fine-tuning with --data: half of every minibatch from the dataset, half from the online replay "
        "(RLPD); false: the dataset only seeds the replay",
        True,
    )
    finetune_method: str = _finetune_method("pex")
    wsrl_steps: int = _wsrl_steps()
    pex_margin: float = _help(
        "finetune_method pex: the learned actor's velocity is taken where the critics value it more than "
        "this above the start actor's (the smaller critic's Q, about -6.5 at the start; 0: wherever it is "
        "higher; docs/finetuning.md)",
        0.3,
        low=0,
    )
