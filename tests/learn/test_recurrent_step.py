"""The recurrent network's sequence step: the fast states and next values against the per-step reference.

``RecurrentQNetwork.states`` rebuilds an LSTM's cell states from one unroll and a scan;
``states_reference`` steps the layer once per time step. ``next_values`` shares each state's
projection over its nine next observations; ``step_from`` on the repeated states is its reference.
``GRUSequence``'s written-out backward pass is held to autograd through ``nn.GRU``. The offline
all-actions DRQN update built on them is held to the previous update (its loss and gradients),
and perturbing one gate of the fast path shows the comparisons can fail.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from flock.config import load_config
from flock.learn.algos.drqn import DRQN
from flock.learn.losses import all_actions_loss, all_actions_target
from flock.learn.recurrent import GRUSequence, RecurrentQNetwork, linear_scan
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
    algo = DRQN.from_config(cfg, "offline", device=torch.device("cpu"), obs_mean=np.zeros(OBS_DIM), obs_std=np.ones(OBS_DIM),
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


def gru_grads(fn, rnn: torch.nn.GRU, x: torch.Tensor, dout: torch.Tensor) -> tuple[torch.Tensor, ...]:
    weights = [rnn.weight_ih_l0, rnn.weight_hh_l0, rnn.bias_ih_l0, rnn.bias_hh_l0]
    return torch.autograd.grad(fn(x), [x, *weights], dout)


def test_the_gru_sequence_backward_passes_gradcheck():
    torch.manual_seed(6)
    rnn = torch.nn.GRU(4, 3, batch_first=True).double()
    x = torch.randn(2, 6, 4, dtype=torch.float64, requires_grad=True)
    weights = (rnn.weight_ih_l0, rnn.weight_hh_l0, rnn.bias_ih_l0, rnn.bias_hh_l0)
    assert torch.autograd.gradcheck(lambda x, *w: GRUSequence.apply(x, rnn, *w), (x, *weights))


def test_the_gru_sequence_equals_autograd_through_the_layer_and_a_wrong_backward_is_caught():
    torch.manual_seed(7)
    rnn = torch.nn.GRU(64, 64, batch_first=True)
    with torch.no_grad():
        for p in rnn.parameters():
            p.mul_(3.0)  # saturated gates as well as linear ones
    x = torch.randn(5, 50, 64, requires_grad=True)
    dout = torch.randn(5, 50, 64)
    w = (rnn.weight_ih_l0, rnn.weight_hh_l0, rnn.bias_ih_l0, rnn.bias_hh_l0)
    torch.testing.assert_close(GRUSequence.apply(x, rnn, *w), rnn(x)[0], rtol=0, atol=0)
    ref = gru_grads(lambda x: rnn(x)[0], rnn, x, dout)
    fast = gru_grads(lambda x: GRUSequence.apply(x, rnn, *w), rnn, x, dout)
    for name, a, b in zip(("x", "w_ih", "w_hh", "b_ih", "b_hh"), fast, ref):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5 * float(b.abs().max()), msg=name)

    class OneGateOff(GRUSequence):
        @staticmethod
        def backward(ctx, dout):  # the update gate's rows of dW_hh 0.1% off
            grads = list(GRUSequence.backward(ctx, dout))
            grads[3] = grads[3].clone()
            grads[3][64:128] *= 1.001
            return tuple(grads)

    wrong = gru_grads(lambda x: OneGateOff.apply(x, rnn, *w), rnn, x, dout)
    with pytest.raises(AssertionError):
        torch.testing.assert_close(wrong[2], ref[2], rtol=1e-5, atol=1e-5 * float(ref[2].abs().max()))


def test_unroll_takes_the_written_out_gru_backward_only_with_gradients_from_zero():
    net = network("gru", seed=8)
    obs = torch.randn(2, 9, OBS_DIM)
    out, final = net.unroll(obs)
    assert "GRUSequenceBackward" in graph_nodes(out) and "SigmoidBackward0" not in graph_nodes(out)
    ref, ref_final = net._rnn(net.embed(obs), None)
    torch.testing.assert_close(out, ref, rtol=0, atol=0)
    torch.testing.assert_close(final, ref_final, rtol=0, atol=0)
    with torch.no_grad():
        assert net.unroll(obs)[0].grad_fn is None
    q, _ = net(obs)  # the forward pass is autograd through the layer, the reference
    nodes = graph_nodes(q)
    assert "GRUSequenceBackward" not in nodes and "SigmoidBackward0" in nodes  # the layer's steps


def graph_nodes(y: torch.Tensor) -> set[str]:
    """The names of the autograd nodes behind ``y``."""
    seen, todo, names = set(), [y.grad_fn], set()
    while todo:
        node = todo.pop()
        if node is None or node in seen:
            continue
        seen.add(node)
        names.add(type(node).__name__)
        todo.extend(fn for fn, _ in node.next_functions)
    return names
