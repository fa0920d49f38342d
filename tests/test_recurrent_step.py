"""The recurrent network's sequence step: the fast states and next values against the per-step reference.

``RecurrentQNetwork.states`` rebuilds an LSTM's cell states from one unroll and a scan;
``states_reference`` steps the layer once per time step. ``next_values`` shares each state's
projection over its nine next observations; ``step_from`` on the repeated states is its reference.
The offline all-actions DRQN update built on them is held to the previous update (its loss and
gradients), and perturbing one gate of the fast path shows the comparisons can fail.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from flock.config import load_config
from flock.learn.algos.drqn import DRQN
from flock.learn.losses import all_actions_loss, all_actions_target
from flock.learn.recurrent import RecurrentQNetwork, linear_scan
from flock.world.sim import N_ACTIONS, OBS_DIM

torch.set_num_threads(1)
TOL = {"rtol": 1e-5, "atol": 1e-6}


def network(cell: str, seed: int = 0, gain: float = 1.0) -> RecurrentQNetwork:
    """A network with non-trivial input normalisation; ``gain`` scales the recurrent weights (saturated gates)."""
    torch.manual_seed(seed)
    net = RecurrentQNetwork(cell=cell)
    net.set_normalization(np.linspace(-1, 1, OBS_DIM), np.linspace(0.5, 2, OBS_DIM))
    with torch.no_grad():
        for p in net.rnn.parameters():
            p.mul_(gain)
    return net


def reference_next_values(net: RecurrentQNetwork, seq: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
    """The previous path: per-step states, each repeated for its A next observations, one step each."""
    b, t, a, d = next_obs.shape
    states = net.states_reference(seq)
    rep = states.unsqueeze(3).expand(-1, -1, -1, a, -1).reshape(len(states), b * t * a, -1)
    return net.step_from(next_obs.reshape(-1, d), rep).reshape(b, t, a, N_ACTIONS)


@pytest.mark.parametrize("steps", [1, 2, 3, 7, 8, 50, 65])
def test_linear_scan_equals_the_sequential_recurrence(steps):
    g = torch.Generator().manual_seed(steps)
    a, b = torch.rand(3, steps, 5, generator=g), torch.randn(3, steps, 5, generator=g)
    x, expected = torch.zeros(3, 5), []
    for t in range(steps):
        x = a[:, t] * x + b[:, t]
        expected.append(x)
    torch.testing.assert_close(linear_scan(a, b), torch.stack(expected, 1), **TOL)


@pytest.mark.parametrize("cell", ["lstm", "gru"])
@pytest.mark.parametrize("gain", [1.0, 4.0])
def test_states_equal_the_per_step_reference(cell, gain):
    net = network(cell, gain=gain)
    obs = torch.randn(4, 50, OBS_DIM, generator=torch.Generator().manual_seed(1)) * 2
    with torch.no_grad():
        ref = net.states_reference(obs)
        fast = net.states(obs)
        out, _ = net.unroll(obs)
        given = net.states(obs, out)
    assert fast.shape == ref.shape == ((2 if cell == "lstm" else 1), 4, 50, 64)
    torch.testing.assert_close(fast, ref, **TOL)
    torch.testing.assert_close(given, fast, rtol=0, atol=0)
    if cell == "lstm":  # the cell state is not bounded as the output is: the test covers |c| > 1
        assert ref[1].abs().max() > 1.0


@pytest.mark.parametrize("cell", ["lstm", "gru"])
@pytest.mark.parametrize("gain", [1.0, 4.0])
def test_next_values_equal_step_from_on_the_repeated_states(cell, gain):
    net = network(cell, seed=2, gain=gain)
    g = torch.Generator().manual_seed(3)
    seq, next_obs = (
        torch.randn(3, 50, OBS_DIM, generator=g),
        torch.randn(3, 50, N_ACTIONS, OBS_DIM, generator=g),
    )
    with torch.no_grad():
        ref = reference_next_values(net, seq, next_obs)
        fast = net.next_values(next_obs, net.states(seq))
    assert fast.shape == (3, 50, N_ACTIONS, N_ACTIONS)
    torch.testing.assert_close(fast, ref, **TOL)


@pytest.mark.parametrize(("cell", "gates"), [("lstm", 4), ("gru", 3)])
def test_a_wrong_gate_in_the_fast_path_fails_the_comparison(cell, gates):
    """An error of 1e-3 in any one gate's pre-activation, or in the scan, is caught by the tolerance above."""
    net = network(cell, seed=4)
    g = torch.Generator().manual_seed(5)
    seq, next_obs = (
        torch.randn(2, 20, OBS_DIM, generator=g),
        torch.randn(2, 20, N_ACTIONS, OBS_DIM, generator=g),
    )
    with torch.no_grad():
        ref = reference_next_values(net, seq, next_obs)
        for k in range(gates):
            wrong = copy.deepcopy(net)
            hid = wrong.memory_size
            wrong.rnn.bias_hh_l0[k * hid : (k + 1) * hid] += 1e-3
            with pytest.raises(AssertionError):
                torch.testing.assert_close(wrong.next_values(next_obs, wrong.states(seq)), ref, **TOL)
            # the same error in the step only (states right) is caught too
            with pytest.raises(AssertionError):
                torch.testing.assert_close(wrong.next_values(next_obs, net.states(seq)), ref, **TOL)
    if cell == "lstm":
        states = net.states(seq).detach()
        states[1, :, 7] *= 1.001  # one step's cell state a little off, as a wrong scan would give
        with pytest.raises(AssertionError):
            torch.testing.assert_close(states, net.states_reference(seq).detach(), **TOL)


class _Rows:
    """Dataset rows of whole episodes in order, enough for the offline constructor."""

    def __init__(self, e: int, t: int, rng: np.random.Generator) -> None:
        obs = rng.normal(size=(e, t + 1, OBS_DIM)).astype(np.float32)
        self.obs, self.next_obs = obs[:, :-1].reshape(-1, OBS_DIM), obs[:, 1:].reshape(-1, OBS_DIM)
        self.step = np.tile(np.arange(t), e)
        self.actions = rng.integers(0, N_ACTIONS, e * t)
        self.rewards, self.terminated = rng.normal(size=e * t), np.zeros(e * t, bool)


def offline_drqn(cell: str) -> tuple[DRQN, tuple[torch.Tensor, ...]]:
    cfg = load_config(None, [f"drqn.cell={cell}", "offline.steps=10"])
    t, rng = cfg.env.episode_steps, np.random.default_rng(0)
    rows = _Rows(6, t, rng)
    n = len(rows.obs)
    outcomes = (rng.normal(size=(n, N_ACTIONS)), rng.normal(size=(n, N_ACTIONS, OBS_DIM)).astype(np.float32))
    algo = DRQN(cfg, "offline", device=torch.device("cpu"), obs_mean=np.zeros(OBS_DIM), obs_std=np.ones(OBS_DIM),
                data=rows, outcomes=outcomes)  # fmt: skip
    algo.ready()
    with torch.no_grad():  # a target net other than the online one, as between two syncs
        for p in algo.target.parameters():
            p.add_(0.05 * torch.randn_like(p))
    idx = torch.as_tensor([[0, 3, 5]])
    return algo, tuple(a[idx] for a in algo.offline_arrays())


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_the_all_actions_update_has_the_previous_paths_loss_and_gradients(cell):
    algo, batch = offline_drqn(cell)
    obs, _, rewards, next_obs = (x[0] for x in batch)
    seq = obs[:, :-1]
    params = list(algo.net.parameters())
    q, _ = algo.net(seq)
    with torch.no_grad():
        y = all_actions_target(reference_next_values(algo.net, seq, next_obs),
                               reference_next_values(algo.target, seq, next_obs), rewards, algo.gamma)  # fmt: skip
    ref_loss = all_actions_loss(q.reshape(1, -1, N_ACTIONS), y.reshape(1, -1, N_ACTIONS))
    ref_grads = torch.autograd.grad(ref_loss.sum(), params)
    before = [p.detach().clone() for p in algo.target.parameters()]
    loss = algo.update(batch)["loss"]
    torch.testing.assert_close(loss, ref_loss.detach(), rtol=1e-6, atol=0)
    for p, ref in zip(params, ref_grads):
        assert p.grad is not None and p.grad.abs().sum() > 0  # the online Q takes gradients
        torch.testing.assert_close(p.grad, ref, rtol=1e-5, atol=1e-8)
    for p, b in zip(algo.target.parameters(), before):  # the targets take none: the target net is untouched
        assert p.grad is None
        torch.testing.assert_close(p.detach(), b, rtol=0, atol=0)
