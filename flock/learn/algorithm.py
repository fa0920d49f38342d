"""What an algorithm is to the drivers: a small protocol, and a base class with its defaults.

An algorithm holds its networks and optimizers and knows its maths; the drivers
(:mod:`flock.learn.drivers`) own everything around it: stepping worlds, replay,
minibatch draws, evaluation cadence, progress, NaN guards, checkpoints and exact
resume. One algorithm is one file in :mod:`flock.learn.algos` plus one registry line.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
import torch

from flock.config import FROM_INIT_METHODS, Config, EnvConfig, RunConfig, for_stage
from flock.errors import FlockError
from flock.rollout import Policy

A = TypeVar("A", bound="Algorithm")


@dataclass(frozen=True)
class Setup:
    """What an algorithm is built from: its own section, the driver's run settings and the run's facts.

    :func:`setup` reads them from the whole config once, for every algorithm: the seeds,
    one ``--init`` per seed, and the stage switch (``own`` is the algorithm's section with
    the overlay of its stage, :func:`flock.config.for_stage`; ``total`` the driver's length).
    """

    #: ``bc``, ``offline`` or ``online``.
    stage: str
    #: The algorithm's section (``ddqn``, ``drqn``, ``td3``, ``cloning``) as this stage uses it.
    own: Any
    #: The stage's driver section (``bc``, ``offline`` or ``online``).
    run: RunConfig
    #: The world's settings (episode length, the observation box, the stored worlds' dynamics).
    env: EnvConfig
    device: torch.device
    #: The training seeds, one member each.
    seeds: list[int]
    #: One ``--init`` checkpoint per seed; None: from scratch.
    inits: list[str | Path | None]
    #: Whether the seeds were given as a list (an ensemble, even of one member).
    ensemble: bool
    #: Online from ``--init``: the ``finetune_*`` overlay and ``online.finetune_steps``.
    finetune: bool
    #: Epochs (bc) or steps of the run.
    total: int
    #: Cloning algorithms: the section of the network they clone into (``ddqn``, ``drqn``, ``td3``).
    network: Any = None
    #: Input normalisation of the networks (offline and online).
    obs_mean: np.ndarray | None = None
    obs_std: np.ndarray | None = None
    #: The dataset's rows and their recomputed outcomes (offline; online with ``--data``).
    data: Any = None
    outcomes: Any = None
    #: Behaviour cloning: the training and validation rows, and optional soft targets.
    train: Any = None
    val: Any = None
    targets: np.ndarray | None = None


def setup(
    cls: type[Algorithm], cfg: Config, stage: str, *, device: str | torch.device = "cpu",
    init: str | Path | list[str | Path] | None = None, seeds: list[int] | None = None, **facts: Any,
) -> Setup:  # fmt: skip
    """The one place the config becomes an algorithm's inputs: seeds, ``--init`` per seed, the stage switch."""
    run = cfg.run(stage)
    seed_list = list(seeds) if seeds is not None else [run.seed]
    if not cls.batched and len(seed_list) != 1:
        raise FlockError(f"{cls.name} trains one seed per run; give --seeds one at a time")
    inits = list(init) if isinstance(init, (list, tuple)) else [init] * len(seed_list)
    if len(inits) != len(seed_list):
        raise FlockError(f"{stage}: {len(inits)} --init checkpoints for {len(seed_list)} seeds")
    finetune = stage == "online" and inits[0] is not None
    own = for_stage(getattr(cfg, cls.section), stage, finetune)
    if cls.switches:
        own = dataclasses.replace(own, **cls.switches)
    total = run.epochs if stage == "bc" else run.finetune_steps if finetune else run.steps
    network = getattr(cfg, cls.network_section) if cls.network_section else None
    return Setup(
        stage, own, run, cfg.env, torch.device(device), seed_list, inits, seeds is not None, finetune,
        total, network, **facts,
    )  # fmt: skip


class Algorithm:
    """The interface the drivers call, with defaults for the optional parts.

    Required: :meth:`new_member` and :meth:`assemble` (the constructor's hooks; :meth:`prepare`
    is optional), :meth:`modules`, :meth:`member`, :meth:`policy` and :meth:`update`.
    The offline driver also calls :meth:`offline_arrays`; the online driver calls
    :meth:`act`.

    An algorithm trains one member per seed of :attr:`seeds` at once (an ensemble:
    stacked weights, per-member statistics and optimizer state), each member as a
    single-seed run of its seed would. Batches carry a leading member axis (S, B, ...)
    and :meth:`update` returns each loss per member (S,). An algorithm that cannot be
    batched sets :attr:`batched` to False and runs one seed at a time.
    """

    #: Registry name, written into every checkpoint.
    name: ClassVar[str] = ""
    #: The config section holding its numbers (``ddqn``, ``drqn``, ``td3``, ``cloning``).
    section: ClassVar[str] = ""
    #: Settings of its section this algorithm pins (DDPG switches TD3's three off).
    switches: ClassVar[dict[str, Any]] = {}
    #: Cloning algorithms: the section of the network they build (``Setup.network``).
    network_section: ClassVar[str] = ""
    #: Which actions it emits and learns from.
    action: ClassVar[Literal["discrete", "continuous"]] = "discrete"
    #: Whether its policy keeps state per world.
    recurrent: ClassVar[bool] = False
    #: The stages it can run: ``bc`` and ``offline`` use the offline driver, ``online`` the online one.
    stages: ClassVar[tuple[str, ...]] = ()
    #: The names of the losses :meth:`update` returns, in curve order.
    loss_names: ClassVar[tuple[str, ...]] = ("loss",)

    #: The methods that are whole update steps (tensors in, tensors out, module state changed in
    #: place): with ``<stage>.compile`` the driver compiles each (:mod:`flock.learn.compile`).
    compiled_steps: ClassVar[tuple[str, ...]] = ()
    #: Whether ``<stage>.compile: auto`` compiles long runs of this algorithm: False where the compiled
    #: step measured slower than the eager one (``on`` still compiles it).
    compile_pays: ClassVar[bool] = True
    #: Set by the driver before :meth:`ready`: whether the steps above are compiled.
    compiled: bool = False

    #: Whether one instance can train several seeds at once.
    batched: ClassVar[bool] = True
    #: Online with a dataset: the share of every minibatch drawn from it (RLPD's symmetric
    #: sampling: 0.5); 0 seeds the replay buffer with the dataset instead.
    offline_fraction: float = 0.0
    #: Online: environment steps between updates.
    train_freq: int = 1
    #: The ``<section>.finetune_method`` values it can fine-tune with (docs/finetuning.md).
    finetune_methods: ClassVar[tuple[str, ...]] = ("dataset", "wsrl")

    #: The training seeds, one member each.
    seeds: list[int]
    #: Minibatch size of one update.
    batch_size: int
    #: Total steps (online), or epochs / steps (offline), of this run.
    total: int

    def __init__(self, setup: Setup) -> None:
        """Every algorithm starts here: member k is built right after ``torch.manual_seed(seed_k)``,
        as a single-seed run of that seed would build it, from its ``--init`` checkpoint when given."""
        self.stage, self.device, self.seeds, self.total = setup.stage, setup.device, setup.seeds, setup.total
        self.own, self.run = setup.own, setup.run
        #: Fine-tuning from ``--init``: the section's ``finetune_method`` (None otherwise, docs/finetuning.md);
        #: online, the environment steps before the first update (``wsrl_steps`` for wsrl).
        self.finetune_method: str | None = getattr(setup.own, "finetune_method", None) if setup.finetune else None
        self.learning_starts: int = getattr(setup.run, "learning_starts", 0)
        if self.finetune_method is not None and self.finetune_method not in self.finetune_methods:
            raise FlockError(
                f"{self.section}.finetune_method: --algo {self.name} has no method {self.finetune_method} "
                f"(its methods: {', '.join(self.finetune_methods)})"
            )
        if self.finetune_method in FROM_INIT_METHODS:
            self.learning_starts = setup.own.wsrl_steps
            if self.learning_starts >= self.total:
                raise FlockError(
                    f"{self.section}.wsrl_steps ({self.learning_starts}) is not shorter than the run "
                    f"({self.total} steps): no update would run"
                )
        self.eval_every = getattr(setup.run, "eval_every", 1)
        self.data, self.outcomes = setup.data, setup.outcomes
        self.prepare(setup)
        members = []
        for seed, init in zip(setup.seeds, setup.inits):
            torch.manual_seed(seed)
            members.append(self.new_member(init, setup))
        self.assemble(members, setup)

    @classmethod
    def from_config(cls: type[A], cfg: Config, stage: str, **facts: Any) -> A:
        """This algorithm for ``stage`` of ``cfg`` (:func:`setup` reads the config; ``facts``: its keywords)."""
        return cls(setup(cls, cfg, stage, **facts))

    def prepare(self, setup: Setup) -> None:
        """Before any network: read the settings of :attr:`own` and check the inputs (one line each)."""

    def new_member(self, init: str | Path | None, setup: Setup) -> Any:
        """One member's networks, from scratch or from ``init`` (the global torch seed is its seed)."""
        raise NotImplementedError

    def assemble(self, members: list[Any], setup: Setup) -> None:
        """The members as one algorithm: stacked networks, targets, optimizers, training tensors."""
        raise NotImplementedError

    def modules(self) -> dict[str, Any]:
        """Everything a checkpoint must hold, by name: objects with ``state_dict``/``load_state_dict``."""
        raise NotImplementedError

    def member(self, k: int) -> torch.nn.Module:
        """Member ``k``'s policy network, as its model file holds it."""
        raise NotImplementedError

    def policy(self, name: str, k: int = 0) -> Policy:
        """Member ``k``'s greedy policy, for evaluation and recording."""
        raise NotImplementedError

    def update(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        """One gradient step on a minibatch of every member; returns the named losses, per member (S,)."""
        raise NotImplementedError

    @classmethod
    def policy_from_checkpoint(cls, ckpt: dict[str, Any], path: Any, device: str) -> Policy:
        """Rebuild the greedy policy a checkpoint of this algorithm holds (default: the Table 2 Q-network)."""
        from pathlib import Path

        from flock.learn.checkpoint import network_from_checkpoint
        from flock.learn.nets import QPolicy

        net = network_from_checkpoint(ckpt, path)
        net.eval()
        return QPolicy(net, name=f"{ckpt['stage']}:{Path(path).name}", device=device)

    # -- optional hooks -------------------------------------------------------------

    def ready(self) -> None:
        """Called once the modules hold their final (initial or resumed) weights, before training."""

    def on_step(self, step: int) -> None:
        """After the update (if any) of ``step``: target syncs and schedules."""

    def log_values(self) -> dict[str, float]:
        """Extra values for the curve rows at an evaluation (after the losses), the same for every member."""
        return {}

    def state(self) -> dict[str, Any]:
        """Resumable state beyond :meth:`modules` (tensors and plain values)."""
        return {}

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state` returned."""

    # -- offline driver -------------------------------------------------------------

    #: ``"steps"``: ``total`` uniform minibatches, evaluated every ``eval_every``;
    #: ``"epochs"``: ``total`` passes in a fresh random order, evaluated after each.
    schedule: ClassVar[Literal["steps", "epochs"]] = "steps"
    eval_every: int = 1

    def offline_arrays(self) -> tuple[torch.Tensor, ...]:
        """The training rows as tensors, indexed together to form a minibatch."""
        raise NotImplementedError

    @classmethod
    def candidates(cls, own: Any, rows: Any) -> np.ndarray | None:
        """Velocities (M, K, 2) per dataset row whose outcomes, recomputed from the stored worlds, the
        offline stage should receive as ``outcomes`` (continuous algorithms; ``own``: its offline
        section); None: none needed."""
        return None

    def end_round(self, step: int, values: dict[str, float]) -> bool:
        """After the evaluation of a round (``values`` is its curve row); True stops training."""
        return False

    def round_values(self) -> dict[str, float]:
        """Values measured before a round's evaluation (a validation metric, say; unbatched algorithms)."""
        return {}

    def finish(self, step: int) -> tuple[int, dict[str, Any]]:
        """Final touches before saving the policy; returns its step and extra metrics."""
        return step, {}

    # -- online driver ----------------------------------------------------------------

    def reset(self, mask: np.ndarray) -> None:
        """Episodes start in the worlds where ``mask`` is true: a recurrent actor clears their state."""

    def act(
        self,
        obs: np.ndarray,
        step: int,
        rngs: list[np.random.Generator],
        upcoming: tuple[torch.Tensor, ...] | None,
    ) -> np.ndarray:
        """Exploring actions for a vector step starting after ``step``.

        ``obs`` holds member k's worlds in its k-th block of rows; ``rngs`` one generator
        per member. ``upcoming`` holds this vector step's minibatches (drawn before
        acting, stacked: (S, count * B, ...)), or None when no update follows: an
        algorithm may share work between acting and its updates.
        """
        raise NotImplementedError
