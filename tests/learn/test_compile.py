"""The compiled update step against its eager reference, for every algorithm.

Each case builds an algorithm twice from the same seed, one eager and one with its
``compiled_steps`` compiled by :func:`flock.learn.compile.compile_steps`, and feeds both the
same few hundred minibatches. After every update the two must agree to float tolerance
(losses, weights, statistics and optimizer moments); then the compiled one is set back to
the eager one's state, so that rounding differences, which Adam turns into whole steps for
parameters whose gradient is pure rounding noise (the bias before a BatchNorm), cannot pile
up. A deliberately wrong compiled step fails the same comparison, so the comparison can fail.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from flock.config import load_config
from flock.errors import FlockError
from flock.learn import compile as fcompile
from flock.learn.algos import get
from flock.learn.optim import LeanAdam

torch.set_num_threads(1)
UPDATES = 200


@pytest.fixture(scope="module", autouse=True)
def compile_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("compile-cache")
    old = os.environ.get("TORCHINDUCTOR_CACHE_DIR")
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = str(folder)
    yield folder
    if old is None:
        os.environ.pop("TORCHINDUCTOR_CACHE_DIR", None)
    else:
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = old


def _cfg(*extra: str):
    return load_config(None, ["bc.compile=on", "offline.compile=on", "online.compile=on", "ddqn.offline_batch_size=32", "td3.offline_batch_size=32", "cloning.batch_size=64", *extra])


def _tensors(algo: Any) -> dict[str, torch.Tensor]:
    """Every tensor an update may change: module weights and statistics, and Adam's moments."""
    out = {}
    for name, module in algo.modules().items():
        if isinstance(module, torch.nn.Module):
            out.update({f"{name}.{k}": v for k, v in module.state_dict(keep_vars=True).items()})
    for attr, value in vars(algo).items():
        if isinstance(value, LeanAdam):
            exp_avg, exp_avg_sq, steps = value._state
            out.update({f"{attr}.exp_avg": exp_avg, f"{attr}.exp_avg_sq": exp_avg_sq, f"{attr}.step": steps})
    return out


def _set_state(dst: Any, src: Any) -> None:
    """Copy every tensor of ``src`` into ``dst`` in place (the compiled steps keep their inputs)."""
    theirs = _tensors(src)
    with torch.no_grad():
        for key, mine in _tensors(dst).items():
            mine.copy_(theirs[key])
    dst.load_state(copy.deepcopy(src.state()))


def _lr(algo: Any) -> float:
    return max(v.opt.param_groups[0]["lr"] for v in vars(algo).values() if isinstance(v, LeanAdam))


def _build(name: str, stage: str, cfg: Any, compiled: bool, **kw: Any) -> Any:
    algo = get(name).from_config(cfg, stage, device=torch.device("cpu"), **kw)
    mode = dataclasses.replace(cfg.offline, compile="on" if compiled else "off")
    fcompile.compile_steps(algo, mode, 10**9, torch.device("cpu"))
    assert algo.compiled == compiled
    if not compiled:
        for value in vars(algo).values():
            if isinstance(value, LeanAdam):
                value.prime()
    algo.ready()
    return algo


#: A Linear's bias before a BatchNorm: the BatchNorm subtracts it again, so its gradient is pure
#: rounding noise and Adam moves it by a whole step either way; the running mean follows it.
BEFORE_BN = re.compile(r"blocks\.\d+\.(linear\.)?bias$")


def check_equal(eager: Any, comp: Any, batches: list[tuple[torch.Tensor, ...]]) -> None:
    """Both algorithms step through ``batches``; after each update they agree, then are made equal again."""
    lr = _lr(eager)
    for i, batch in enumerate(batches):
        before = {k: v.detach().clone() for k, v in _tensors(eager).items()}
        le, lc = eager.update(batch), comp.update(batch)
        assert le.keys() == lc.keys(), i
        for key in le:
            torch.testing.assert_close(lc[key], le[key], rtol=1e-4, atol=1e-6, msg=f"update {i}: {key}")
        te, tc = _tensors(eager), _tensors(comp)
        for key, start in before.items():
            if BEFORE_BN.search(key):
                continue
            if key.endswith("running_mean"):  # follows the bias above by a tenth of a step
                torch.testing.assert_close(tc[key], te[key], rtol=0, atol=0.3 * lr, msg=f"update {i}: {key}")
            elif te[key].is_floating_point() and not re.search(r"exp_avg|running_var|step$", key):
                # a parameter: its change agrees to a fraction of one Adam step
                moved_e, moved_c = te[key] - start, tc[key] - start
                torch.testing.assert_close(moved_c, moved_e, rtol=0, atol=0.3 * lr, msg=f"update {i}: {key}")
            else:  # statistics and Adam's moments
                torch.testing.assert_close(tc[key], te[key], rtol=1e-3, atol=1e-6, msg=f"update {i}: {key}")
        _set_state(comp, eager)


def _transitions(s: int, b: int, n: int, continuous: bool = False, seed: int = 0) -> list[tuple]:
    g = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(n):
        actions = (
            torch.rand(s, b, 2, generator=g) * 2 - 1
            if continuous
            else torch.randint(0, 9, (s, b), generator=g)
        )
        out.append((
            torch.randn(s, b, 11, generator=g), actions, torch.randn(s, b, generator=g),
            torch.randn(s, b, 11, generator=g), torch.rand(s, b, generator=g) < 0.05,
        ))  # fmt: skip
    return out


def _rows(arrays: tuple[torch.Tensor, ...], s: int | None, b: int, n: int, seed: int = 0) -> list[tuple]:
    """``n`` minibatches of dataset rows as the offline driver draws them: (S, B) or, for epochs, (B,)."""
    rng = np.random.default_rng(seed)
    size = len(arrays[0])
    shape = (b,) if s is None else (s, b)
    return [tuple(a[torch.as_tensor(rng.integers(0, size, shape))] for a in arrays) for _ in range(n)]


NORM = {"obs_mean": np.zeros(11), "obs_std": np.ones(11)}


def _pair(name: str, stage: str, *extra: str, **kw: Any) -> tuple[Any, Any]:
    cfg = _cfg(*extra)
    return _build(name, stage, cfg, False, **kw), _build(name, stage, cfg, True, **kw)


ONLINE = [
    ("ddqn", None, False, ()),
    ("ddqn", [0, 1], False, ()),
    ("dqn", None, False, ()),
    ("td3", None, True, ("td3.batch_size=34",)),
    ("ddpg", [0, 1], True, ("td3.batch_size=34",)),
]


@pytest.mark.parametrize("name,seeds,continuous,extra", ONLINE, ids=lambda v: str(v))
def test_online_steps_compile_to_their_eager_reference(name, seeds, continuous, extra):
    eager, comp = _pair(name, "online", *extra, seeds=seeds, **NORM)
    s = len(eager.seeds)
    check_equal(eager, comp, _transitions(s, 34, UPDATES, continuous))
    assert fcompile.compile_seconds(comp) > 0


def test_offline_double_dqn_backing_up_all_nine_actions_compiles(tiny_data, tiny_outcomes):
    kw = dict(
        data=tiny_data, outcomes=tiny_outcomes, obs_mean=tiny_data.obs.mean(0), obs_std=tiny_data.obs.std(0)
    )
    eager, comp = _pair("ddqn", "offline", **kw)
    check_equal(eager, comp, _rows(eager.offline_arrays(), 1, 32, UPDATES))


def test_offline_cql_on_the_dataset_actions_compiles(tiny_data):
    kw = dict(data=tiny_data, obs_mean=tiny_data.obs.mean(0), obs_std=tiny_data.obs.std(0))
    eager, comp = _pair("ddqn", "offline", "ddqn.offline_all_actions=false", "drqn.offline_all_actions=false", "ddqn.offline_cql_alpha=1.0", "drqn.offline_cql_alpha=1.0", **kw)
    check_equal(eager, comp, _rows(eager.offline_arrays(), 1, 32, UPDATES))


@pytest.fixture(scope="module")
def continuous_data(tiny_data):
    """The discrete test dataset with random velocities as its actions and a*_c labels."""
    data = copy.copy(tiny_data)
    rng = np.random.default_rng(0)
    data.actions = rng.uniform(-1, 1, (len(data.obs), 2)).astype(np.float32)
    data.expert_velocity = rng.uniform(-1, 1, (len(data.obs), 2)).astype(np.float32)
    return data


def test_td3bc_compiles(continuous_data):
    data = continuous_data
    kw = dict(data=data, obs_mean=data.obs.mean(0), obs_std=data.obs.std(0))
    eager, comp = _pair("td3bc", "offline", "td3.sampled_actions=0", "td3.critic_warmup=20", **kw)
    check_equal(eager, comp, _rows(eager.offline_arrays(), 1, 32, UPDATES))


@pytest.mark.parametrize("name", ["bc", "cbc"])
def test_behaviour_cloning_steps_compile(name, continuous_data):
    eager, comp = _pair(name, "bc", train=continuous_data, val=continuous_data)
    check_equal(eager, comp, _rows(eager.offline_arrays(), None, 64, UPDATES))


def test_a_wrong_compiled_step_fails_the_comparison():
    """The compiled step of a TD3 with another discount: the comparison must catch it."""
    eager, comp = _pair("td3", "online", "td3.batch_size=34", **NORM)
    comp.gamma = 0.5  # read when the step is traced: the compiled graph discounts by 0.5
    with pytest.raises(AssertionError):
        check_equal(eager, comp, _transitions(1, 34, 5, continuous=True))


# -- when it compiles, and bad input -------------------------------------------------------------


def test_auto_compiles_long_runs_only_and_reads_the_config_alone():
    cfg = load_config(None).offline
    assert cfg.compile == "auto"
    assert not fcompile.wants_compile(cfg, cfg.compile_min_updates - 1)
    assert fcompile.wants_compile(cfg, cfg.compile_min_updates)
    assert fcompile.wants_compile(load_config(None, ["bc.compile=on", "offline.compile=on", "online.compile=on"]).offline, 1)
    assert not fcompile.wants_compile(load_config(None, ["bc.compile=off", "offline.compile=off", "online.compile=off"]).offline, 10**9)


def test_a_short_run_stays_eager():
    cfg = load_config(None)
    algo = get("ddqn").from_config(cfg, "online", device=torch.device("cpu"), **NORM)
    assert not fcompile.compile_steps(algo, cfg.offline, 1000, torch.device("cpu"))
    assert not algo.compiled and not isinstance(algo._dqn_update, fcompile.CompiledStep)


@pytest.mark.parametrize("value", ["maybe", "1", "yes please"])
def test_a_bad_compile_mode_names_the_allowed_values(value):
    with pytest.raises(FlockError, match="bc.compile: must be one of auto, on, off"):
        load_config(None, [f"bc.compile={value}"])


def test_yaml_on_and_off_read_as_the_modes(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text("offline:\n  compile: on\n")
    assert load_config(p).offline.compile == "on"
    p.write_text("online:\n  compile: off\n")
    assert load_config(p).online.compile == "off"


def test_no_cxx_compiler_is_one_line(monkeypatch):
    monkeypatch.setenv("CXX", "no-such-compiler-anywhere")
    with pytest.raises(FlockError, match="no C.. compiler found"):
        fcompile.check_toolchain(torch.device("cpu"))
    monkeypatch.delenv("CXX")
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(FlockError, match="g\\+\\+ or clang\\+\\+"):
        fcompile.check_toolchain(torch.device("cpu"))


def _cli(args: list[str], cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "flock.cli", *args], cwd=cwd, capture_output=True, text=True,
        env={**os.environ, **(env or {})}, timeout=600,
    )  # fmt: skip


TINY_ONLINE = [
    "train", "--stage", "online", "--no-progress", "--no-record", "--set", "online.steps=300",
    "--set", "online.learning_starts=100", "--set", "online.eval_every=300", "--set", "bc.eval_episodes=2", "--set", "offline.eval_episodes=2", "--set", "online.eval_episodes=2", "--set", "td3.eval_episodes=2",
    "--set", "evaluate.episodes=2", "--set", "online.num_envs=4",
]  # fmt: skip


def test_cli_bad_input_is_one_line(tmp_path):
    locked = tmp_path / "locked"
    locked.write_text("a file, not a folder")
    cases = [
        (["--set", "bc.compile=sometimes", "--set", "offline.compile=sometimes", "--set", "online.compile=sometimes"], {}, "bc.compile: must be one of auto, on, off"),
        (["--set", "bc.compile=on", "--set", "offline.compile=on", "--set", "online.compile=on"], {"CXX": "no-such-compiler-anywhere"}, "no C++ compiler found"),
        (["--set", "bc.compile=on", "--set", "offline.compile=on", "--set", "online.compile=on", "--set", f"bc.compile_cache={locked}/cache", "--set", f"offline.compile_cache={locked}/cache", "--set", f"online.compile_cache={locked}/cache"], {}, "cannot write the compile cache"),
    ]  # fmt: skip
    for extra, env, text in cases:
        r = _cli([*TINY_ONLINE, "--out", str(tmp_path / "run"), *extra], tmp_path, env)
        assert r.returncode != 0, r.stdout + r.stderr
        assert text in r.stderr + r.stdout, r.stderr
        assert "Traceback" not in r.stderr + r.stdout
        assert not (tmp_path / "run" / "model.pt").exists()


SCRIPT = """
import json, sys, torch
torch.set_num_threads(1)
from flock.config import load_config
from flock.learn.algos import get
from flock.learn.compile import compile_steps, compile_seconds
import numpy as np
cfg = load_config(None, ["bc.compile=on", "offline.compile=on", "online.compile=on"])
algo = get("td3").from_config(cfg, "online", device=torch.device("cpu"), obs_mean=np.zeros(11), obs_std=np.ones(11))
compile_steps(algo, cfg.offline, 1, torch.device("cpu"))
algo.ready()
g = torch.Generator().manual_seed(0)
for _ in range(40):
    algo.update((torch.randn(1, 34, 11, generator=g), torch.rand(1, 34, 2, generator=g) * 2 - 1,
                 torch.randn(1, 34, generator=g), torch.randn(1, 34, 11, generator=g), torch.zeros(1, 34, dtype=torch.bool)))
torch.save({k: v for k, v in algo.actor.state_dict().items()}, sys.argv[1])
print(json.dumps({"compile_seconds": compile_seconds(algo)}))
"""


def test_a_cold_and_a_warm_cache_give_the_same_bits(tmp_path):
    env = {"TORCHINDUCTOR_CACHE_DIR": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1"}
    runs = []
    for name in ("cold", "warm"):
        r = subprocess.run(
            [sys.executable, "-c", SCRIPT, str(tmp_path / f"{name}.pt")], capture_output=True, text=True,
            env={**os.environ, **env}, timeout=600,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        runs.append(json.loads(r.stdout.strip().splitlines()[-1]))
    cold, warm = (torch.load(tmp_path / f"{n}.pt") for n in ("cold", "warm"))
    for key in cold:
        assert torch.equal(cold[key], warm[key]), key
    assert any((tmp_path / "cache").iterdir())


# -- recurrent learners: 10-step episodes, so that the unrolled graphs compile quickly ----------------

SHORT = ("env.episode_steps=10",)


@pytest.fixture(scope="module")
def short_episodes():
    """20 expert episodes of 10 steps with 30% random actions, and every action's outcome."""
    from flock.config import EnvConfig
    from flock.rollout import ExpertPolicy, rollout

    from support.rollouts import outcomes_from_rollout, transitions_from_rollout

    env = EnvConfig(episode_steps=10)
    r = rollout(ExpertPolicy(), 20, env, epsilon=0.3, seed=0)
    return transitions_from_rollout(r), outcomes_from_rollout(r, env)


def test_recurrent_bc_compiles(short_episodes):
    data, _ = short_episodes
    eager, comp = _pair("rbc", "bc", *SHORT, "cloning.batch_size=40", train=data, val=data)
    check_equal(eager, comp, _rows(eager.offline_arrays(), None, eager.batch_size, 60))


def test_offline_drqn_backing_up_all_nine_actions_compiles(short_episodes):
    data, outcomes = short_episodes
    kw = dict(data=data, outcomes=outcomes, obs_mean=data.obs.mean(0), obs_std=data.obs.std(0))
    eager, comp = _pair("drqn", "offline", *SHORT, "drqn.offline_batch_episodes=2", **kw)
    check_equal(eager, comp, _rows(eager.offline_arrays(), 1, 2, 60))


def test_online_drqn_sequence_step_compiles(short_episodes):
    data, _ = short_episodes
    kw = dict(obs_mean=data.obs.mean(0), obs_std=data.obs.std(0))
    eager, comp = _pair("drqn", "online", *SHORT, "drqn.batch_episodes=4", **kw)
    # whole episodes as the episode replay gives them: (obs (T + 1), actions, rewards, terminated)
    cfg = _cfg(*SHORT, "ddqn.offline_all_actions=false", "drqn.offline_all_actions=false")
    source = get("drqn").from_config(cfg, "offline", device=torch.device("cpu"), data=data, **kw)
    check_equal(eager, comp, _rows(source.offline_arrays(), 1, 4, 60))


# -- exact resume and the same bits, compiled --------------------------------------------------------


class Killed(BaseException):
    """Stands for a kill: nothing in flock catches it."""


RESUME = [
    "bc.compile=on", "offline.compile=on", "online.compile=on", "bc.eval_episodes=2", "offline.eval_episodes=2", "online.eval_episodes=2", "td3.eval_episodes=2", "evaluate.episodes=2", "online.steps=300", "online.num_envs=4",
    "online.learning_starts=40", "online.checkpoint_every=80", "online.eval_every=100", "ddqn.target_update=60", "drqn.target_update=60",
    "td3.random_steps=60", "td3.batch_size=16",
]  # fmt: skip


@pytest.mark.parametrize("algo", ["ddqn", "td3"])
def test_a_killed_compiled_run_resumes_to_the_same_bytes(algo, tmp_path, monkeypatch):
    from flock.learn import drivers, train

    from support.resume import same_outputs

    cfg = load_config(None, RESUME)
    train.train_online(cfg, tmp_path / "straight", algo=algo)
    again = tmp_path / "again"
    train.train_online(cfg, again, algo=algo)
    same_outputs(tmp_path / "straight", again)  # two compiled runs of one seed: the same bits
    real = drivers.save_checkpoint

    def crash(path, **kw):
        real(path, **kw)
        if Path(path).name == "checkpoint.pt":
            raise Killed

    monkeypatch.setattr(drivers, "save_checkpoint", crash)
    out = tmp_path / "killed"
    with pytest.raises(Killed):
        train.train_online(cfg, out, algo=algo)
    monkeypatch.undo()
    train.train_online(cfg, out, algo=algo, resume=True)
    same_outputs(tmp_path / "straight", out)
    assert json.loads((out / "timing.json").read_text())["compiled"] is True


def test_a_torch_that_cannot_compile_trains_eagerly_under_auto_and_says_so_under_on(monkeypatch):
    monkeypatch.setattr(fcompile, "torch_can_compile", lambda: False)
    algo = get("ddqn").from_config(load_config(None), "online", device=torch.device("cpu"), **NORM)
    assert not fcompile.compile_steps(algo, load_config(None).offline, 10**9, torch.device("cpu"))
    with pytest.raises(FlockError, match="cannot compile a training step"):
        fcompile.compile_steps(algo, load_config(None, ["bc.compile=on", "offline.compile=on", "online.compile=on"]).offline, 1, torch.device("cpu"))
