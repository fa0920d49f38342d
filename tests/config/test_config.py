import pytest

from flock.config import Config, ConfigError, DQNConfig, EnvConfig, apply_overrides, load_config

from support.paths import ROOT


def test_defaults_are_the_papers_tables():
    env, dqn = EnvConfig(), DQNConfig()
    assert (env.size, env.population, env.episode_steps) == (50, 10, 50)
    assert (env.inner_radius, env.outer_radius, env.border_distance) == (3, 10, 10)
    assert (env.alignment_strength, env.cohesion_strength) == (0.3, 0.005)
    assert (env.separation_strength, env.border_strength) == (0.1, 0.5)
    assert env.update == "sequential"
    assert dqn.hidden == (64, 32, 16) and dqn.negative_slope == 0.01
    assert (dqn.gamma, dqn.lr, Config().online.buffer_size, dqn.batch_size) == (0.9, 1e-3, 100_000, 34)
    assert (dqn.target_update, dqn.eps_start, dqn.eps_end, dqn.eps_decay_steps) == (
        20_000,
        0.9,
        0.01,
        250_000,
    )
    assert Config().online.steps == 500_000


def test_params_yaml_holds_the_defaults():
    # four documented differences: the pipeline's dataset explores with 30% random actions, its
    # TD3+BC weighs the Q term at alpha 0.5 (measured; Fujimoto & Gu's 2.5 stays the default), and its
    # continuous and recurrent learners evaluate on 600 episodes during training (the drivers' 20 stay
    # the default)
    assert load_config(ROOT / "params.yaml") == apply_overrides(
        Config(), ["generate.epsilon=0.3", "td3.alpha=0.5", "td3.eval_episodes=600", "drqn.eval_episodes=600"]
    )
    assert Config().generate.epsilon == 0.0
    assert Config().td3.alpha == 2.5 and Config().td3.eval_episodes == 0 and Config().drqn.eval_episodes == 0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"inner_radius": -1.0}, "env.inner_radius"),
        ({"outer_radius": -2.0}, "env.outer_radius"),
        ({"inner_radius": 11.0}, "env.inner_radius"),
        ({"population": 1}, "env.population"),
        ({"size": 0.0}, "env.size"),
        ({"size": -5.0}, "env.size"),
        ({"update": "random"}, "env.update"),
        ({"population": 2.5}, "env.population"),
    ],
)
def test_bad_env_config_names_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        EnvConfig(**kwargs)


def test_overrides_and_unknown_keys(tmp_path):
    cfg = apply_overrides(Config(), ["env.update=synchronous", "ddqn.hidden=[8, 8]", "env.size=40"])
    assert cfg.env.update == "synchronous" and cfg.ddqn.hidden == (8, 8) and cfg.env.size == 40.0
    with pytest.raises(ConfigError, match="env.nope"):
        apply_overrides(Config(), ["env.nope=1"])
    with pytest.raises(ConfigError, match="section.key=value"):
        apply_overrides(Config(), ["size=3"])
    bad = tmp_path / "p.yaml"
    bad.write_text("env: {population: 1}\n")
    with pytest.raises(ConfigError, match="env.population"):
        load_config(bad)
    with pytest.raises(ConfigError, match="no such parameters file"):
        load_config(tmp_path / "missing.yaml")


def test_exponent_floats_without_a_dot_are_numbers(tmp_path):
    # YAML 1.1 (PyYAML) reads 3e-5 as a string; the config takes it as the number it means
    cfg = apply_overrides(Config(), ["ddqn.finetune_lr=3e-5", "drqn.finetune_lr=3e-5", "ddqn.lr=1E-3", "drqn.lr=1E-3"])
    assert cfg.ddqn.finetune_lr == 3e-5 and isinstance(cfg.ddqn.finetune_lr, float)
    assert cfg.ddqn.lr == 1e-3
    p = tmp_path / "p.yaml"
    p.write_text("ddqn: {offline_lr: 2e-4}\n")
    assert load_config(p).ddqn.offline_lr == 2e-4
    with pytest.raises(ConfigError, match="dqn.lr: must be a finite number"):
        apply_overrides(Config(), ["ddqn.lr=fast", "drqn.lr=fast"])


def test_round_trip_through_dict():
    cfg = apply_overrides(Config(), ["env.w_f=2.5"])
    assert Config.from_dict(cfg.to_dict()) == cfg
