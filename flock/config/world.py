"""The sections of the world and of the commands around it: env, generate, evaluate."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from flock.config.checks import Section, require
from flock.config.checks import setting as _help

UPDATE_ORDERS = ("sequential", "synchronous")
RADII_MODES = ("fixed", "per_episode")
REWARD_KINDS = ("paper", "flocking")


@dataclass(frozen=True)
class EnvConfig(Section):
    """The boids world, the agent's observation and the reward (paper Table 1, docs/spec.md, sections 1-3)."""

    section = "env"

    size: float = _help("side of the square world [0, size]^2", 50.0, above=0)
    population: int = _help("members in the world; member 0 is the learning agent", 10, low=2)
    learners: int = _help(
        "learning members 0..learners-1, the rest Reynolds boids (1 <= learners <= population; "
        "docs/many_learners.md)",
        1,
        low=1,
    )
    inner_radius: float = _help("separation radius R_i (inclusive)", 3.0, low=0)
    outer_radius: float = _help("perception radius R_o for cohesion and alignment (inclusive)", 10.0, above=0)
    border_distance: float = _help("distance from a wall at which the border push starts", 10.0, low=0)
    alignment_strength: float = _help("weight of the alignment rule", 0.3, low=0)
    cohesion_strength: float = _help("weight of the cohesion rule", 0.005, low=0)
    separation_strength: float = _help("weight of the separation rule (a sum, not a mean)", 0.1, low=0)
    border_strength: float = _help("per-coordinate push away from a wall", 0.5, low=0)
    update: Literal["sequential", "synchronous"] = _help(
        "member update order: 'sequential' (AgentPy, default) or 'synchronous'",
        "sequential",
        choices=UPDATE_ORDERS,
    )
    episode_steps: int = _help("steps per episode; episodes end by truncation", 50, low=1)
    w_f: float = _help("weight of the flocking error eps_f in the reward", 1.0, low=0)
    w_g: float = _help("weight of the grouping error eps_g in the reward", 1.0, low=0)
    grouping_offset: float = _help(
        "constant of eps_g = -(offset + distance to centre) when alone", 10.0, low=0
    )
    radii: Literal["fixed", "per_episode"] = _help(
        "fixed: every world has inner_radius and outer_radius (the paper's); per_episode: each "
        "episode draws its own at reset, uniform in the two ranges below (docs/spec.md, section 8)",
        "fixed",
        choices=RADII_MODES,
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

    def check(self) -> None:
        """What ties two fields together: the radii in order, no more learners than members."""
        require(
            self.inner_radius <= self.outer_radius,
            "env.inner_radius",
            f"must not exceed env.outer_radius ({self.inner_radius} > {self.outer_radius})",
        )
        require(
            self.learners <= self.population,
            "env.learners",
            f"must not exceed env.population ({self.learners} > {self.population})",
        )
        require(
            self.inner_radius_range[1] < self.outer_radius_range[0],
            "env.inner_radius_range",
            f"must lie below env.outer_radius_range (inner high {self.inner_radius_range[1]} >= "
            f"outer low {self.outer_radius_range[0]})",
        )


@dataclass(frozen=True)
class RewardConfig(Section):
    """The reward a learner trains on (docs/rewards.md): the paper's, reweighted, or ``flocking``.

    The world's own reward (``env.w_f``, ``env.w_g``) is what a* maximises, what datasets
    store and what every score is measured on; this section changes only what the
    learning stages optimise, so every variant is scored on the same scale.
    """

    section = "reward"

    kind: Literal["paper", "flocking"] = _help(
        "paper: w_f * eps_f + w_g * eps_g (equations 1-3); flocking: alignment, cohesion, separation and "
        "isolation terms of the agent's next observation alone, no look-ahead at the Reynolds velocity",
        "paper",
        choices=REWARD_KINDS,
        either=True,
    )
    w_f: float = _help("paper: weight of the flocking error eps_f", 1.0, low=0)
    w_g: float = _help("paper: weight of the grouping error eps_g", 1.0, low=0)
    alignment: float = _help(
        "flocking: weight of cos(v', a') - 1, the agent's heading against its neighbours' mean velocity", 1.0, low=0
    )
    cohesion: float = _help(
        "flocking: weight of -|c'| / R_o, the distance to the neighbours' centre of mass", 1.0, low=0
    )
    separation: float = _help(
        "flocking: weight of -(1 - |s'| / R_i), how far inside the separation radius the close neighbours are",
        1.0,
        low=0,
    )
    isolation: float = _help(
        "flocking: weight of the paper's eps_g = -(grouping_offset + distance to the centre) with no neighbour",
        1.0,
        low=0,
    )


@dataclass(frozen=True)
class GenerateConfig(Section):
    """``flock generate``: Reynolds-expert trajectories into MCAP datasets."""

    section = "generate"

    episodes: int = _help("episodes to generate (50 transitions each)", 1000, low=1)
    seed: int = _help("episode i starts as FlockEnv().reset(seed=seed + i)", 0, low=0)
    policy: str = _help("behaviour policy: expert, random or a checkpoint path", "expert")
    epsilon: float = _help(
        "probability of a uniform random action instead of the policy's", 0.0, low=0, high=1
    )
    actions: str = _help(
        "discrete: the nine actions (a* labels); continuous: velocities in [-1, 1]^2, the expert a*_c "
        "on the 33 x 33 grid (docs/spec.md, section 7), epsilon drawing uniform velocities; both label a*",
        "discrete",
        choices=("discrete", "continuous"),
        either=True,
    )
    shard_episodes: int = _help("episodes per MCAP shard", 250, low=1)
    batch_worlds: int = _help("worlds simulated together (memory vs speed)", 1000, low=1)


@dataclass(frozen=True)
class EvaluateConfig(Section):
    """Evaluation worlds: fixed seeds that no training episode uses (docs/spec.md, section 5)."""

    section = "evaluate"

    episodes: int = _help(
        "episodes of `flock evaluate` and the results table; 1000 puts the standard error of a "
        "normalized score near 0.004 (training evaluations use <stage>.eval_episodes)",
        1000,
        low=1,
    )
    seed: int = _help(
        "evaluation episode i starts from seed + i; far from every training seed", 1_000_000_000, low=0
    )
