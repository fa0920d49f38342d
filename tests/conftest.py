"""Shared fixtures: configs and the training tests' tiny dataset."""

from __future__ import annotations

import pytest

from flock.config import EnvConfig

from support.rollouts import outcomes_from_rollout, transitions_from_rollout


@pytest.fixture(params=["sequential", "synchronous"])
def cfg(request: pytest.FixtureRequest) -> EnvConfig:
    return EnvConfig(update=request.param)


@pytest.fixture(scope="module")
def tiny_rollout():
    """30 expert episodes with 30% random actions: the training tests' dataset."""
    from flock.rollout import ExpertPolicy, rollout

    return rollout(ExpertPolicy(), 30, epsilon=0.3, seed=0)


@pytest.fixture(scope="module")
def tiny_data(tiny_rollout):
    return transitions_from_rollout(tiny_rollout)


@pytest.fixture(scope="module")
def tiny_outcomes(tiny_rollout):
    return outcomes_from_rollout(tiny_rollout)
