"""Fine-tuning methods and switches (docs/finetuning.md): WSRL and the dataset, the critic warm-up, their bad
input, and evaluations of their own size."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import yaml
from typer.testing import CliRunner

from flock.cli import app
from flock.config import load_config
from flock.learn import drivers
from flock.learn.algos.td3 import TD3

torch.set_num_threads(1)
runner = CliRunner()
SMALL = [
    "bc.eval_episodes=2", "offline.eval_episodes=2", "online.eval_episodes=2", "td3.eval_episodes=2", "evaluate.episodes=2",
    "online.steps=120", "online.finetune_steps=120", "online.num_envs=4", "online.learning_starts=40",
    "online.checkpoint_every=120", "online.eval_every=60", "td3.random_steps=40", "td3.batch_size=16",
    "td3.finetune_critic_warmup=20", "td3.wsrl_steps=60", "td3.finetune_method=wsrl",
]  # fmt: skip


def sets(*extra: str) -> list[str]:
    return [a for s in (*SMALL, *extra) for a in ("--set", s)]


def scratch_model(tmp_path_factory, algo: str, *extra: str):
    """A tiny from-scratch online run of ``algo``: its model.pt, to fine-tune from."""
    out = tmp_path_factory.mktemp(algo) / "run"
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", algo, "--out", str(out), "--no-progress",
                            "--no-record", *sets(*extra)])  # fmt: skip
    assert r.exit_code == 0, r.output
    return out / "model.pt"


@pytest.fixture(scope="module")
def td3_model(tmp_path_factory):
    return scratch_model(tmp_path_factory, "td3")


@pytest.fixture(scope="module")
def ddqn_model(tmp_path_factory):
    return scratch_model(tmp_path_factory, "ddqn")


@pytest.fixture(scope="module")
def cdata(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "d"
    r = runner.invoke(app, ["generate", "--actions", "continuous", "--episodes", "4", "--out", str(out), "--no-progress",
                            "--no-record"])  # fmt: skip
    assert r.exit_code == 0, r.output
    return out


def _train(out, init, *extra: str, data=None):
    more = ["--data", str(data)] if data is not None else []
    return runner.invoke(app, ["train", "--stage", "online", "--algo", "td3", "--init", str(init), "--out", str(out),
                               "--no-progress", "--no-record", *more, *sets(*extra)])  # fmt: skip


def _first_updates(monkeypatch) -> list[int]:
    """Patch the online loop to record the step of every update; returns the list it fills."""
    steps: list[int] = []
    real = drivers._train_chunk

    def recording(algo, batch, run, chunk, updates, *rest):
        steps.extend(updates)
        return real(algo, batch, run, chunk, updates, *rest)

    monkeypatch.setattr(drivers, "_train_chunk", recording)
    return steps


@pytest.mark.parametrize("algo", ["td3", "ddqn"])
def test_wsrl_acts_with_the_start_policy_alone_for_wsrl_steps(algo, td3_model, ddqn_model, tmp_path, monkeypatch):
    steps = _first_updates(monkeypatch)
    init = {"td3": td3_model, "ddqn": ddqn_model}[algo]
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", algo, "--init", str(init), "--out",
                            str(tmp_path / "w"), "--no-progress", "--no-record",
                            *sets(f"{algo}.finetune_method=wsrl", f"{algo}.wsrl_steps=72")])  # fmt: skip
    assert r.exit_code == 0, r.output
    freq = 1 if algo == "td3" else load_config(None, []).ddqn.train_freq
    assert steps and min(steps) > 72 and min(steps) <= 72 + max(freq, 1)
    steps.clear()
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", algo, "--init", str(init), "--out",
                            str(tmp_path / "d"), "--no-progress", "--no-record",
                            *sets(f"{algo}.finetune_method=dataset")])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert min(steps) <= 40 + max(freq, 1)  # the dataset method keeps online.learning_starts (40)


def test_wsrl_is_the_run_without_data_that_starts_learning_after_wsrl_steps(td3_model, tmp_path):
    """WSRL equals a run without --data whose updates start after wsrl_steps: the same weights."""
    assert _train(tmp_path / "wsrl", td3_model, "td3.wsrl_steps=60").exit_code == 0
    plain = ("td3.finetune_method=dataset", "online.learning_starts=60")
    assert _train(tmp_path / "plain", td3_model, *plain).exit_code == 0
    a = torch.load(tmp_path / "wsrl" / "model.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "plain" / "model.pt", weights_only=True)["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    start = torch.load(td3_model, weights_only=True)["model"]
    assert any(not torch.equal(a[k], start[k]) for k in a if k.startswith("actor."))  # it learned


@pytest.mark.parametrize(
    ("extra", "with_data", "text"),
    [
        ((), True, "td3.finetune_method is wsrl, which fine-tunes without --data"),
        (("td3.wsrl_steps=120",), False, "td3.wsrl_steps (120) is not shorter than the run (120 steps)"),
        (("td3.finetune_method=bogus",), False, "td3.finetune_method"),
        (("td3.finetune_critic_warmup=500",), False, "td3.finetune_critic_warmup (500 updates) is not shorter"),
    ],
)
def test_a_method_the_run_cannot_follow_is_one_line(td3_model, cdata, tmp_path, extra, with_data, text):
    r = _train(tmp_path / "bad", td3_model, "td3.wsrl_steps=60", *extra, data=cdata if with_data else None)
    assert r.exit_code != 0 and text in r.output, r.output
    assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "bad" / "model.pt").exists()


def _batch(seed: int, b: int = 16):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(1, b, 11, generator=g), torch.rand(1, b, 2, generator=g) * 2 - 1,
        torch.randn(1, b, generator=g), torch.randn(1, b, 11, generator=g), torch.zeros(1, b, dtype=torch.bool),
    )  # fmt: skip


def _finetuning(init, *extra: str) -> TD3:
    cfg = load_config(None, [*SMALL, *extra])
    algo = TD3.from_config(cfg, "online", device=torch.device("cpu"), obs_mean=np.zeros(11), obs_std=np.ones(11),
                           init=init)  # fmt: skip
    algo.ready()
    return algo


def test_a_fine_tuning_critic_warmup_holds_the_start_actor(td3_model):
    algo = _finetuning(td3_model, "td3.finetune_critic_warmup=4", "td3.critic_warmup=0")
    assert algo.warmup == 4
    actor0 = algo.actor_opt.flat.detach().clone()
    critic0 = algo.critic_opt.flat.detach().clone()
    for k in range(1, 5):
        assert "actor_loss" not in algo.update(_batch(k))
    assert torch.equal(algo.actor_opt.flat, actor0) and not torch.equal(algo.critic_opt.flat, critic0)
    algo.update(_batch(5))
    assert "actor_loss" in algo.update(_batch(6))
    assert not torch.equal(algo.actor_opt.flat, actor0)


def test_an_annealed_bc_weight_falls_linearly_to_zero_after_the_warmup(td3_model):
    algo = _finetuning(td3_model, "td3.finetune_critic_warmup=4", "td3.finetune_bc_weight=5", "td3.bc_anneal=10")
    weights = []
    for k in range(1, 31):
        algo.updates = k  # the weight the k-th update's actor step takes
        weights.append(float(algo.bc_weight_now()))
    d = algo.policy_delay
    want = [5.0 * max(0.0, 1 - max(0, k - 4) // d / 10) for k in range(1, 31)]
    assert weights == pytest.approx(want) and weights[0] == 5.0 and weights[-1] == 0.0
    held = _finetuning(td3_model, "td3.finetune_bc_weight=5")
    held.updates = 10**6
    assert float(held.bc_weight_now()) == 5.0  # bc_anneal 0: the weight stays


def test_an_annealed_bc_weight_moves_the_actor_otherwise_than_a_constant_one(td3_model):
    runs = []
    for extra in ([], ["td3.bc_anneal=1"]):
        algo = _finetuning(td3_model, "td3.finetune_critic_warmup=0", "td3.finetune_bc_weight=5", *extra)
        for k in range(1, 7):
            algo.update(_batch(k))
        runs.append(algo.actor_opt.flat.detach().clone())
    assert not torch.equal(*runs)


def test_fine_tuning_moves_the_actor_at_once_without_a_warmup(td3_model):
    algo = _finetuning(td3_model, "td3.critic_warmup=9", "td3.finetune_critic_warmup=0")  # offline's is not it
    assert algo.warmup == 0
    algo.update(_batch(1))
    assert "actor_loss" in algo.update(_batch(2))
    assert _finetuning(None, "td3.finetune_critic_warmup=9").warmup == 0  # from scratch: no warm-up


def _evaluation_sizes(monkeypatch) -> list[int | None]:
    """Patch the drivers' evaluation to record the episodes of every call; returns the list it fills."""
    seen: list[int | None] = []
    real = drivers.evaluate

    def counting(policy, cfg, episodes=None, **kw):
        seen.append(episodes)
        return real(policy, cfg, episodes=episodes, **kw)

    monkeypatch.setattr(drivers, "evaluate", counting)
    return seen


@pytest.mark.parametrize(("extra", "want"), [(("td3.eval_episodes=0",), 2), (("td3.eval_episodes=3",), 3)])
def test_training_evaluations_take_the_algorithms_episodes(tmp_path, monkeypatch, extra, want):
    seen = _evaluation_sizes(monkeypatch)
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", "td3", "--out", str(tmp_path / "o"),
                            "--no-progress", "--no-record", *sets(*extra)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert len(seen) >= 3 and set(seen) == {want}  # every evaluation during training and the final one
    curve = (tmp_path / "o" / "curve.csv").read_text().splitlines()
    assert len(curve) >= 3


# -- Cal-QL: DRQN's calibrated CQL term -------------------------------------------------------------


def test_mc_returns_are_the_discounted_sums_to_the_end_of_the_episode():
    from flock.learn.losses import mc_returns

    rewards = torch.randn(2, 3, 7, generator=torch.Generator().manual_seed(0))
    want = torch.zeros_like(rewards)
    for t in range(7):  # the readable reference: sum over the rest of the episode
        want[..., t] = sum(0.9 ** (k - t) * rewards[..., k] for k in range(t, 7))
    assert torch.allclose(mc_returns(rewards, 0.9), want, atol=1e-6)


def test_the_calibrated_cql_term_floors_every_pushed_down_value():
    from flock.learn.losses import cql_penalty

    q = torch.tensor([[[0.0, 1.0, -2.0], [3.0, 0.0, 0.0]]])
    a = torch.tensor([[1, 0]])
    low = torch.full((1, 2), -10.0)
    assert torch.allclose(cql_penalty(q, a, low), cql_penalty(q, a))  # a floor below every Q changes nothing
    high = torch.tensor([[5.0, 5.0]])
    by_hand = ((5 + np.log(3) - 1.0) + (5 + np.log(3) - 3.0)) / 2
    assert cql_penalty(q, a, high).item() == pytest.approx(by_hand, rel=1e-6)


DRQN_SMALL = [
    "online.steps=400", "online.finetune_steps=400", "online.learning_starts=0", "drqn.batch_episodes=2",
    "drqn.train_every=5", "drqn.target_update=50", "drqn.eval_episodes=2", "evaluate.episodes=2",
]  # fmt: skip


@pytest.fixture(scope="module")
def drqn_model(tmp_path_factory):
    return scratch_model(tmp_path_factory, "drqn", *DRQN_SMALL)


def _drqn(init, method: str):
    from flock.learn.algos.drqn import DRQN

    cfg = load_config(None, [*SMALL, *DRQN_SMALL, f"drqn.finetune_method={method}", "drqn.finetune_cql_alpha=1"])
    algo = DRQN.from_config(cfg, "online", device=torch.device("cpu"), obs_mean=np.zeros(11), obs_std=np.ones(11),
                            init=init)  # fmt: skip
    algo.ready()
    return algo


@pytest.mark.parametrize(("reward", "acts"), [(100.0, True), (-1000.0, False)])
def test_calql_changes_the_update_exactly_where_the_returns_lie_above_q(drqn_model, reward, acts):
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(1, 2, 51, 11, generator=g)
    batch = (obs, torch.randint(0, 9, (1, 2, 50), generator=g), torch.full((1, 2, 50), reward),
             torch.zeros(1, 2, 50, dtype=torch.bool))  # fmt: skip
    cal, plain = _drqn(drqn_model, "calql"), _drqn(drqn_model, "dataset")
    assert cal.calibrated and not plain.calibrated
    assert (cal.update(batch)["loss"].item() != plain.update(batch)["loss"].item()) is acts


def test_a_calql_fine_tuning_run_trains_and_records_its_method(drqn_model, tmp_path):
    weights = {}
    for method in ("calql",):
        r = runner.invoke(app, ["train", "--stage", "online", "--algo", "drqn", "--init", str(drqn_model), "--out",
                                str(tmp_path / method), "--no-progress", "--no-record",
                                *sets(*DRQN_SMALL, f"drqn.finetune_method={method}", "drqn.finetune_cql_alpha=1")])  # fmt: skip
        assert r.exit_code == 0, r.output
        weights[method] = torch.load(tmp_path / method / "model.pt", weights_only=True)["model"]
    start = torch.load(drqn_model, weights_only=True)["model"]
    assert any(not torch.equal(weights["calql"][k], start[k]) for k in start)  # it updated
    saved = yaml.safe_load((tmp_path / "calql" / "config.yaml").read_text())
    assert saved["drqn"]["finetune_method"] == "calql"


@pytest.mark.parametrize("algo", ["td3", "ddqn"])
def test_a_method_the_algorithm_does_not_have_is_one_line(algo, td3_model, ddqn_model, tmp_path):
    init = {"td3": td3_model, "ddqn": ddqn_model}[algo]
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", algo, "--init", str(init), "--out",
                            str(tmp_path / "x"), "--no-progress", "--no-record",
                            *sets(f"{algo}.finetune_method=calql")])  # fmt: skip
    assert r.exit_code != 0 and "Traceback" not in r.output, r.output
    methods = "dataset, wsrl, pex" if algo == "td3" else "dataset, wsrl"
    want = f"{algo}.finetune_method: --algo {algo} has no method calql (its methods: {methods})"
    assert r.output.strip() == f"flock: error: {want}"


def test_td3_fine_tunes_as_a_policy_set_by_default():
    """The default that measured best (docs/finetuning.md): a policy set, margin 0.3, no BC term, critic warm-up."""
    t = load_config(None, []).td3
    assert (t.finetune_method, t.pex_margin, t.finetune_bc_weight, t.finetune_critic_warmup) == ("pex", 0.3, 0, 5000)


@pytest.mark.parametrize(
    ("stage", "finetune", "want"), [("offline", False, 600), ("online", True, 600), ("online", False, 20)]
)
def test_double_dqn_evaluates_on_600_episodes_offline_and_fine_tuning_and_20_from_scratch(stage, finetune, want):
    """The defaults (docs/finetuning.md): the paper's 20 for the from-scratch curve, 600 where best and last five
    must mean something."""
    from flock.config import for_stage

    cfg = load_config(None, [])
    assert (for_stage(cfg.ddqn, stage, finetune).eval_episodes or cfg.run(stage).eval_episodes) == want


@pytest.mark.parametrize(("init", "want"), [(True, 3), (False, 2)])
def test_double_dqn_fine_tuning_evaluates_on_its_own_episodes(ddqn_model, tmp_path, monkeypatch, init, want):
    seen = _evaluation_sizes(monkeypatch)
    more = ["--init", str(ddqn_model)] if init else []
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", "ddqn", *more, "--out", str(tmp_path / "o"),
                            "--no-progress", "--no-record", *sets("ddqn.finetune_eval_episodes=3")])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert len(seen) >= 2 and set(seen) == {want}  # from scratch: online.eval_episodes (2 here)
