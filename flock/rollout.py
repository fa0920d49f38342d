"""Policies and batched rollouts.

A policy (:class:`Policy`) maps a batch of observations ``(E, 11)`` (``(E, 13)`` with
``env.observe_radii``) and the env's
``info`` (which carries the expert label ``expert_action`` for those observations)
to actions, and is told where episodes start so that it can keep state per world. :func:`rollout` runs one episode in each of a batch of seeded worlds
and returns every per-step array that datasets, metrics and recordings need.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from flock.config import EnvConfig
from flock.errors import FlockError
from flock.records import LearnersRollout, Rollout
from flock.world import sim
from flock.world.dynamics import Backend
from flock.world.spaces import OBS_DIM, OBS_DIM_WITH_RADII


@runtime_checkable
class Policy(Protocol):
    """Anything that picks actions for a batch of worlds, keeping any state per world.

    ``reset(mask)`` starts new episodes in the worlds where ``mask`` (E,) is true: a
    recurrent policy clears those worlds' memory there. ``act(obs, info)`` gives the
    actions for observations (E, obs_dim): int64 indices (E,) for discrete actions,
    float velocities (E, 2) for continuous ones. A policy whose network takes a fixed
    number of observation values may say so in an ``obs_dim`` attribute (optional, not
    part of the protocol): :func:`rollout` then refuses an env of another width in one line.
    """

    name: str

    def reset(self, mask: np.ndarray) -> None: ...

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray: ...


class StatelessPolicy:
    """A policy without memory: ``reset`` does nothing, and calling it is ``act``."""

    name = "stateless"

    def reset(self, mask: np.ndarray) -> None:
        """Nothing to clear."""

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        return self.act(obs, info if info is not None else {})


class RandomPolicy(StatelessPolicy):
    """Uniform random actions from its own seeded generator."""

    name = "random"

    def __init__(self, seed: int | None = None) -> None:
        self.reseed(seed)

    def reseed(self, seed: int | None) -> None:
        """Start the draws again from ``seed`` (``flock generate`` does so per batch of worlds)."""
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return self.rng.integers(0, sim.N_ACTIONS, size=len(obs))


class ExpertPolicy(StatelessPolicy):
    """The Reynolds expert a* (docs/spec.md, section 4), read from the env's label."""

    name = "expert"

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        if "expert_action" not in info:
            raise ValueError("ExpertPolicy needs an env made with label_expert=True")
        return np.asarray(info["expert_action"], dtype=np.int64)


class RandomContinuousPolicy(RandomPolicy):
    """Uniform random velocities on ``[-1, 1]^2`` from its own seeded generator (the random row of docs/spec.md, section 7)."""

    action_kind = "continuous"

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=(len(obs), 2))


class ContinuousExpertPolicy(StatelessPolicy):
    """The continuous Reynolds expert a*_c (docs/spec.md, section 7), read from the env's label."""

    name = "expert"
    action_kind = "continuous"

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        if "expert_velocity" not in info:
            raise ValueError("ContinuousExpertPolicy needs an env made with label_expert=True")
        return np.asarray(info["expert_velocity"], dtype=np.float64)


class ReynoldsPolicy(StatelessPolicy):
    """Every learner moves with its own Reynolds velocity: one learner doing so makes the all-Reynolds flock.

    The learner moves first with the boid rule applied to the pre-step state, as member 0
    of the all-boid world does in either update order (docs/many_learners.md).
    """

    name = "boids"
    action_kind = "continuous"
    action_dtype = np.float64  # applied as computed, not rounded to float32

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return np.asarray(info["reynolds_velocity"], dtype=np.float64)


class MixturePolicy:
    """DAgger's behaviour policy (docs/spec.md, section 12): per world and step, the expert with
    probability ``beta``, the learned ``policy`` otherwise.

    The learned policy acts on every step, even where the expert's action is taken, so a recurrent
    one keeps its memory of the whole episode. The draws come from its own seeded generator.
    """

    def __init__(self, policy: Policy, beta: float, seed: int | None = None, salt: int = 0) -> None:
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta {beta}: a probability lies in [0, 1]")
        self.policy, self.beta = policy, float(beta)
        self.action_kind = getattr(policy, "action_kind", "discrete")
        self.expert = builtin_policy("expert", self.action_kind)
        self.name = f"mixture of a* ({self.beta:g}) and {getattr(policy, 'name', 'a policy')}"
        self.salt = salt  # mixed into every seed: two mixtures (two DAgger rounds) draw apart
        self.reseed(seed)
        obs_dim = getattr(policy, "obs_dim", None)
        if obs_dim is not None:
            self.obs_dim = obs_dim

    def reseed(self, seed: int | None) -> None:
        """Start the draws again from ``seed`` (``flock generate`` does so per batch of worlds)."""
        self.rng = np.random.default_rng(None if seed is None else [seed, self.salt])

    def reset(self, mask: np.ndarray) -> None:
        self.policy.reset(mask)

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        own = np.asarray(self.policy.act(obs, info))
        expert = self.expert.act(obs, info)
        take = self.rng.random(len(obs)) < self.beta
        return np.where(take.reshape(-1, *([1] * (own.ndim - 1))), expert, own).astype(own.dtype)


def builtin_policy(name: str, action_kind: str = "discrete", seed: int | None = None) -> Policy:
    """``expert`` (a* or a*_c) or ``random`` (uniform indices or velocities) for an action kind."""
    table = {
        ("expert", "discrete"): ExpertPolicy,
        ("expert", "continuous"): ContinuousExpertPolicy,
        ("random", "discrete"): RandomPolicy,
        ("random", "continuous"): RandomContinuousPolicy,
    }
    if (name, action_kind) not in table:
        raise ValueError(
            f"policy {name!r} with {action_kind!r} actions: choose expert or random, discrete or continuous"
        )
    cls = table[(name, action_kind)]
    return cls(seed) if name == "random" else cls()


def check_obs_width(policy: Policy, width: int, cfg: EnvConfig) -> None:
    """One clear line (FlockError) when ``policy`` declares an ``obs_dim`` other than the env's ``width``.

    The width is 11, or 13 with ``env.observe_radii`` (docs/spec.md, section 8): a network trained on one
    cannot act on the other, and torch's shape error would not say why.
    """
    want = getattr(policy, "obs_dim", None)
    if want is None or int(want) == width:
        return
    if int(want) == OBS_DIM_WITH_RADII and width == OBS_DIM:
        fix = "it was trained with env.observe_radii: true; set it (--set env.observe_radii=true)"
    elif int(want) == OBS_DIM and width == OBS_DIM_WITH_RADII:
        fix = "it was trained with env.observe_radii: false; set it (--set env.observe_radii=false)"
    else:
        fix = f"env.observe_radii is {str(cfg.observe_radii).lower()}"
    raise FlockError(
        f"policy {getattr(policy, 'name', policy)!r} takes {want} observation values, the env gives {width}: {fix}"
    )


def _checked_actions(policy: Policy, actions: np.ndarray, continuous: bool, t: int) -> np.ndarray:
    """A policy's actions as the env takes them: velocities clipped to the box (float64), or int64 indices.

    A non-finite velocity is refused here, naming the policy (the env would refuse it too).
    """
    actions = np.asarray(actions)
    if not continuous:
        return actions.astype(np.int64)
    if not np.isfinite(actions).all():
        raise ValueError(f"policy {getattr(policy, 'name', policy)!r}: non-finite velocity at step {t}")
    return np.clip(actions.astype(np.float64), -1.0, 1.0)


def _worlds_and_kind(seeds: int | Sequence[int], policy: Policy) -> tuple[list[int], bool]:
    """The rollout's world seeds (a count or a list) and whether the policy acts with velocities."""
    seed_list = list(range(seeds)) if isinstance(seeds, (int, np.integer)) else [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("seeds: need at least one world")
    kind = getattr(policy, "action_kind", "discrete")
    if kind not in ("discrete", "continuous"):
        raise ValueError(
            f"policy {getattr(policy, 'name', policy)!r}: action_kind {kind!r} is not discrete or continuous"
        )
    return seed_list, kind == "continuous"


def _empty_rollout(seed_list: list[int], t_max: int, n: int, width: int, space: Any) -> Rollout:
    """A rollout's arrays for ``t_max`` steps of ``len(seed_list)`` worlds of ``n`` members, to be filled."""
    e = len(seed_list)
    return Rollout(
        seeds=np.array(seed_list, dtype=np.int64),
        obs=np.empty((t_max + 1, e, width), np.float32),
        actions=np.empty((t_max, e, *space.shape), space.dtype),
        expert_actions=np.empty((t_max, e), np.int64),
        reynolds_velocity=np.empty((t_max, e, 2)),
        expert_velocity=np.empty((t_max, e, 2)),
        radii=np.empty((t_max, e, 2)),
        rewards=np.empty((t_max, e)),
        eps_f=np.empty((t_max, e)),
        eps_g=np.empty((t_max, e)),
        positions=np.empty((t_max + 1, e, n, 2)),
        velocities=np.empty((t_max + 1, e, n, 2)),
    )


def _explore(
    actions: np.ndarray, rng: np.random.Generator, epsilon: float, continuous: bool, dtype: Any
) -> np.ndarray:
    """Each world's action replaced with probability ``epsilon`` by a uniform one (an index, or a velocity)."""
    e = len(actions)
    explore = rng.random(e) < epsilon
    if continuous:
        uniform = rng.uniform(-1.0, 1.0, size=(e, 2)).astype(dtype)
        return np.where(explore[:, None], uniform, actions)
    return np.where(explore, rng.integers(0, sim.N_ACTIONS, size=e), actions)


def rollout(
    policy: Policy,
    seeds: int | Sequence[int],
    config: EnvConfig | None = None,
    *,
    epsilon: float = 0.0,
    seed: int | None = None,
    backend: Backend = "numba",
    label_continuous: bool | None = None,
) -> Rollout:
    """Run ``policy`` for one episode in each world; world e starts as ``FlockEnv().reset(seed=seeds[e])``.

    ``seeds`` is a list of per-world seeds, or a count E (seeds 0..E-1).
    The env's actions are of the policy's ``action_kind`` (``"discrete"`` when it
    has none; ``"continuous"``: ``FlockVectorEnv(continuous=True)``), and
    ``Rollout.actions`` has the dtype and shape of its ``single_action_space``:
    ``(T, E)`` int64 indices or ``(T, E, 2)`` float32 velocities, as the env
    applied them (continuous velocities clipped to the box).
    With ``epsilon > 0`` each action is replaced, with that probability, by a
    uniform random one drawn from a generator seeded with ``seed``: one of the
    nine indices, or a velocity uniform on ``[-1, 1]^2``.
    ``label_continuous`` labels every state with a*_c too (``expert_velocity``;
    default: for continuous policies, NaN otherwise); datasets label both.
    ``Rollout.obs`` is what the policy saw, the env's ``single_observation_space``:
    11 values, or 13 with ``env.observe_radii`` (datasets store the first 11).
    A policy with an ``obs_dim`` of another width is refused (:func:`check_obs_width`).
    """
    from flock.envs.boids import FlockVectorEnv

    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon: must lie in [0, 1], got {epsilon}")
    seed_list, continuous = _worlds_and_kind(seeds, policy)
    cfg = config or EnvConfig()
    env = FlockVectorEnv(
        len(seed_list), cfg, backend=backend, label_expert=True, continuous=continuous,
        label_continuous=label_continuous,
    )  # fmt: skip
    width = env.single_observation_space.shape[0]
    check_obs_width(policy, width, cfg)
    space = env.single_action_space
    rng = np.random.default_rng(seed)
    t_max, e = cfg.episode_steps, len(seed_list)
    out = _empty_rollout(seed_list, t_max, cfg.population, width, space)
    obs, info = env.reset(seed=seed_list)
    policy.reset(np.ones(e, dtype=bool))
    for t in range(t_max):
        out.obs[t] = obs
        out.positions[t] = env.positions
        out.velocities[t] = env.velocities
        out.expert_actions[t] = info["expert_action"]
        out.reynolds_velocity[t] = info["reynolds_velocity"]
        out.expert_velocity[t] = info.get("expert_velocity", np.nan)
        out.radii[t] = env.radii
        actions = _checked_actions(policy, policy.act(obs, info), continuous, t).astype(space.dtype)
        if epsilon > 0:
            actions = _explore(actions, rng, epsilon, continuous, space.dtype)
        out.actions[t] = actions
        obs, reward, _, _, info = env.step(actions)
        out.rewards[t] = reward
        out.eps_f[t] = info["eps_f"]
        out.eps_g[t] = info["eps_g"]
    out.obs[t_max] = obs
    out.positions[t_max] = env.positions
    out.velocities[t_max] = env.velocities
    return out


#: ``info`` entries of a vector env of k learners with one row per learner, passed on flattened.
_PER_LEARNER_INFO = ("expert_action", "reynolds_velocity", "expert_velocity", "action_rewards", "action_obs")


def _empty_learners_rollout(
    seed_list: list[int], t_max: int, n: int, k: int, width: int, continuous: bool
) -> LearnersRollout:
    """A rollout's arrays for ``t_max`` steps of ``len(seed_list)`` worlds of ``n`` members, ``k`` learners."""
    e = len(seed_list)
    act_shape = (2,) if continuous else ()
    return LearnersRollout(
        seeds=np.array(seed_list, dtype=np.int64),
        obs=np.empty((t_max + 1, e, k, width), np.float32),
        actions=np.empty((t_max, e, k, *act_shape), np.float32 if continuous else np.int64),
        expert_actions=np.empty((t_max, e, k), np.int64),
        reynolds_velocity=np.empty((t_max, e, k, 2)),
        expert_velocity=np.empty((t_max, e, k, 2)),
        radii=np.empty((t_max, e, 2)),
        rewards=np.empty((t_max, e, k)),
        eps_f=np.empty((t_max, e, k)),
        eps_g=np.empty((t_max, e, k)),
        positions=np.empty((t_max + 1, e, n, 2)),
        velocities=np.empty((t_max + 1, e, n, 2)),
    )


def rollout_learners(
    policy: Policy,
    seeds: int | Sequence[int],
    config: EnvConfig | None = None,
    *,
    learners: int | None = None,
    epsilon: float = 0.0,
    seed: int | None = None,
    backend: Backend = "numba",
    label_continuous: bool | None = None,
) -> LearnersRollout:
    """Run ``policy`` for every learner of each world for one episode; world e starts from ``seeds[e]``.

    The worlds are :class:`~flock.envs.learners.LearnersVectorEnv`'s with ``learners`` (default
    ``env.learners``) learners. The policy acts for every learner through the one-learner
    protocol: observations ``(E * k, d)``, world e's learner i in row ``e * k + i``, and
    the ``info`` labels flattened the same way (a*_i for ``expert``); ``reset`` gets
    each world's mask repeated for its learners, so a recurrent policy keeps one state
    per learner. Continuous velocities are clipped, stored and applied in float32, as
    :func:`rollout` does, unless the policy has ``action_dtype = np.float64`` (then applied
    in float64: :class:`ReynoldsPolicy`, whose one learner is then exactly a boid). A policy
    with an ``obs_dim`` of another width is refused (:func:`check_obs_width`).
    With ``epsilon > 0`` each learner's action at each step is replaced, independently with that
    probability, by a uniform random one (an index, or a velocity on ``[-1, 1]^2``) drawn from a
    generator seeded with ``seed``, as :func:`rollout` does for its one learner.
    """
    from flock.envs.learners import LearnersVectorEnv

    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon: must lie in [0, 1], got {epsilon}")
    seed_list, continuous = _worlds_and_kind(seeds, policy)
    cfg = config or EnvConfig()
    env = LearnersVectorEnv(
        len(seed_list), cfg, backend=backend, label_expert=True, continuous=continuous,
        label_continuous=label_continuous, learners=learners,
    )  # fmt: skip
    k = env.learners
    width = env.single_observation_space.shape[-1]
    check_obs_width(policy, width, cfg)
    t_max, e = cfg.episode_steps, len(seed_list)
    act_shape = (2,) if continuous else ()
    out = _empty_learners_rollout(seed_list, t_max, cfg.population, k, width, continuous)
    rng = np.random.default_rng(seed)
    act_dtype = getattr(policy, "action_dtype", np.float32) if continuous else np.int64
    obs, info = env.reset(seed=seed_list)
    policy.reset(np.ones(e * k, dtype=bool))
    for t in range(t_max):
        out.obs[t] = obs
        out.positions[t] = env.positions
        out.velocities[t] = env.velocities
        out.expert_actions[t] = info["expert_action"]
        out.reynolds_velocity[t] = info["reynolds_velocity"]
        out.expert_velocity[t] = info.get("expert_velocity", np.nan)
        out.radii[t] = env.radii
        flat_info = {
            key: info[key].reshape(e * k, *info[key].shape[2:]) for key in _PER_LEARNER_INFO if key in info
        }
        flat_info["radii"] = np.repeat(info["radii"], k, axis=0)
        actions = _checked_actions(policy, policy.act(obs.reshape(e * k, width), flat_info), continuous, t)
        if actions.shape != (e * k, *act_shape):
            raise ValueError(
                f"policy {getattr(policy, 'name', policy)!r}: {actions.shape} actions for {e * k} learners"
            )
        actions = actions.astype(act_dtype)
        if epsilon > 0:  # each learner's action on its own
            actions = _explore(actions, rng, epsilon, continuous, act_dtype)
        actions = actions.reshape(e, k, *act_shape)
        out.actions[t] = actions
        obs, reward, _, _, info = env.step(actions)
        out.rewards[t] = reward
        out.eps_f[t] = info["eps_f"]
        out.eps_g[t] = info["eps_g"]
    out.obs[t_max] = obs
    out.positions[t_max] = env.positions
    out.velocities[t_max] = env.velocities
    return out
