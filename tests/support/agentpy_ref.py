"""The paper's environment rebuilt on AgentPy: the ground truth flock is compared with.

The boid code is AgentPy's own flocking example, with the paper's learning agent
as member 0 (its velocity is its action). :class:`AgentPyFlockEnv` steps it the
way an env built on it must: from one pre-step state, the action world and the
Reynolds world, then the reward. It is slow on purpose (the baseline of the
benchmarks) and needs the optional ``agentpy`` package (``pip install
flock[test]``); nothing else in flock imports it.
"""

from __future__ import annotations

import agentpy as ap
import numpy as np

from flock.config import EnvConfig
from flock.world.sim import ACTIONS, FLOCKING_TERMS


def _normalize(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v)
    if norm == 0:
        return v
    return v / norm


class Boid(ap.Agent):
    """AgentPy's flocking-example boid (``update_velocity`` is its code, parameterised)."""

    def setup(self) -> None:
        self.velocity = np.zeros(2)

    def setup_pos(self, space: ap.Space) -> None:
        self.space = space
        self.neighbors = space.neighbors
        self.pos = space.positions[self]

    def update_velocity(self) -> None:
        p = self.p
        pos = self.pos
        nbs = self.neighbors(self, distance=p.outer_radius)
        nbs_len = len(nbs)
        nbs_pos_array = np.array(nbs.pos)
        nbs_vec_array = np.array(nbs.velocity)
        if nbs_len > 0:
            center = np.sum(nbs_pos_array, 0) / nbs_len
            v1 = (center - pos) * p.cohesion_strength
        else:
            v1 = np.zeros(2)
        v2 = np.zeros(2)
        for nb in self.neighbors(self, distance=p.inner_radius):
            v2 -= nb.pos - pos
        v2 *= p.separation_strength
        if nbs_len > 0:
            average_v = np.sum(nbs_vec_array, 0) / nbs_len
            v3 = (average_v - self.velocity) * p.alignment_strength
        else:
            v3 = np.zeros(2)
        v4 = np.zeros(2)
        d = p.border_distance
        s = p.size
        for i in range(2):
            if pos[i] < d:
                v4[i] += p.border_strength
            elif pos[i] > s - d:
                v4[i] -= p.border_strength
        self.velocity = self.velocity + (v1 + v2 + v3 + v4)
        self.velocity = _normalize(self.velocity)

    def update_position(self) -> None:
        self.space.move_by(self, self.velocity)


class LearningAgent(Boid):
    """Member 0: moves with the velocity the model hands it (an action or the Reynolds velocity)."""

    def update_velocity(self) -> None:
        self.velocity = np.array(self.model.agent_velocity, dtype=np.float64)


class FlockModel(ap.Model):
    """AgentPy's boids model with the learning agent first; parameters are an EnvConfig's fields.

    ``inner_radius`` and ``outer_radius`` are its radius parameters: a config with
    other radii gives the oracle of a world with those radii.
    """

    def setup(self) -> None:
        self.space = ap.Space(self, shape=[self.p.size] * 2)
        self.members = ap.AgentList(self, 1, LearningAgent) + ap.AgentList(self, self.p.population - 1, Boid)
        self.space.add_agents(self.members, positions=[np.zeros(2) for _ in range(self.p.population)])
        self.members.setup_pos(self.space)
        self.agent_velocity = np.zeros(2)

    def set_state(self, positions: np.ndarray, velocities: np.ndarray) -> None:
        for m, x, v in zip(self.members, positions, velocities):
            self.space.move_to(m, np.array(x, dtype=np.float64))
            m.velocity = np.array(v, dtype=np.float64)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return (
            np.array([self.space.positions[m] for m in self.members]),
            np.array([m.velocity for m in self.members]),
        )

    def step(self) -> None:
        if self.p["update"] == "sequential":  # p.update is dict.update
            self.members.update_velocity()
        else:  # every member from the same pre-step snapshot
            snapshot = [m.velocity.copy() for m in self.members]
            new = []
            for m in self.members:
                for other, v in zip(self.members, snapshot):
                    other.velocity = v.copy()
                m.update_velocity()
                new.append(m.velocity)
            for m, v in zip(self.members, new):
                m.velocity = v
        self.members.update_position()

    def reynolds_velocity(self) -> np.ndarray:
        """The boid rule applied to the agent from the current state."""
        agent = self.members[0]
        saved = agent.velocity.copy()
        Boid.update_velocity(agent)
        rv = agent.velocity
        agent.velocity = saved
        return rv

    def observe(self) -> np.ndarray:
        agent = self.members[0]
        p = np.array(self.space.positions[agent])
        outer = self.space.neighbors(agent, distance=self.p.outer_radius)
        inner = self.space.neighbors(agent, distance=self.p.inner_radius)
        n = len(outer)
        a = np.mean(np.array(outer.velocity), 0) if n else np.zeros(2)
        c = np.mean(np.array(outer.pos), 0) - p if n else np.zeros(2)
        s = p - np.mean(np.array(inner.pos), 0) if len(inner) else np.zeros(2)
        return np.concatenate([p, agent.velocity, a, c, s, [n]])


def make_model(cfg: EnvConfig, positions: np.ndarray, velocities: np.ndarray) -> FlockModel:
    """An AgentPy model in the given state (positions and velocities (N, 2))."""
    model = FlockModel({f: getattr(cfg, f) for f in cfg.__dataclass_fields__})
    model.sim_setup()
    model.set_state(positions, velocities)
    return model


class AgentPyFlockEnv:
    """An env on AgentPy, as the paper's: each step is the action world, the Reynolds world and the reward."""

    def __init__(self, cfg: EnvConfig, positions: np.ndarray, velocities: np.ndarray) -> None:
        self.cfg = cfg
        self.model = make_model(cfg, positions, velocities)

    def _next(self, pre: tuple[np.ndarray, np.ndarray], velocity: np.ndarray) -> np.ndarray:
        self.model.set_state(*pre)
        self.model.agent_velocity = velocity
        self.model.step()
        return self.model.observe()

    def _reward(self, obs: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
        eps_f = -float(np.sum((obs[FLOCKING_TERMS] - ref[FLOCKING_TERMS]) ** 2)) / 6.0
        dist = float(np.linalg.norm(obs[:2] - self.cfg.size / 2))
        eps_g = -(self.cfg.grouping_offset + dist) if obs[10] == 0 else 0.0
        return self.cfg.w_f * eps_f + self.cfg.w_g * eps_g, eps_f, eps_g

    def step(self, action: int) -> tuple[np.ndarray, float, float, float]:
        """Advance by the discrete ``action``; returns (obs, reward, eps_f, eps_g)."""
        return self.step_velocity(ACTIONS[action])

    def step_velocity(self, velocity: np.ndarray) -> tuple[np.ndarray, float, float, float]:
        """Advance with the agent moving by ``velocity`` (a continuous action, as given)."""
        pre = self.model.state()
        ref = self._next(pre, self.model.reynolds_velocity())
        obs = self._next(pre, np.asarray(velocity, dtype=np.float64))
        return (obs, *self._reward(obs, ref))

    def expert_step(self) -> tuple[int, np.ndarray]:
        """One-step look-ahead over all nine actions, then step with the best: returns (a*, rewards)."""
        pre = self.model.state()
        ref = self._next(pre, self.model.reynolds_velocity())
        rewards = np.array([self._reward(self._next(pre, a), ref)[0] for a in ACTIONS])
        best = int(np.argmax(rewards))
        self._next(pre, ACTIONS[best])
        return best, rewards
