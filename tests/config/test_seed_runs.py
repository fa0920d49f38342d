"""What a training seed is: one config, one folder, one check, for an ensemble, one seed after another and a sweep."""

from pathlib import Path

import pytest

from flock.config import Config
from flock.config.seeds import SEED_FIELDS, check_seeds, folder_seed, seed_folder, seed_folders, with_seed
from flock.errors import FlockError
from flock.learn import train
from flock.pipeline import sweep as sw
from flock.pipeline.common import parse_seeds


def test_a_seed_sets_its_stages_seed_fields_and_nothing_else():
    cfg = Config()
    for stage, fields in SEED_FIELDS.items():
        seeded = with_seed(cfg, stage, 7)
        for field in fields:
            section, name = field.split(".")
            assert getattr(getattr(seeded, section), name) == 7
        changed = {k for k, v in seeded.to_dict().items() if v != cfg.to_dict()[k]}
        assert changed == {f.split(".")[0] for f in fields}


def test_seed_folders_read_back_as_their_seeds():
    assert seed_folder("runs/a", 3) == Path("runs/a/seed_3")
    assert seed_folders("x", [0, 5]) == [Path("x/seed_0"), Path("x/seed_5")]
    assert [folder_seed(p) for p in seed_folders("x", [0, 12])] == [0, 12]
    assert folder_seed("x/seed_") is None and folder_seed("x/seed_1a") is None and folder_seed("x/grid") is None


@pytest.mark.parametrize(
    ("seeds", "message"),
    [([], "seeds []: give at least one seed"), ([1, 1], "seeds [1, 1]: seeds must be distinct and >= 0"),
     ([0, -1], "seeds [0, -1]: seeds must be distinct and >= 0")],
)  # fmt: skip
def test_bad_seed_lists_are_one_line(seeds, message):
    with pytest.raises(FlockError) as err:
        check_seeds(seeds)
    assert str(err.value) == message
    assert check_seeds([2, 0]) == [2, 0]


def test_the_command_line_and_the_sweep_check_seeds_the_same_way():
    with pytest.raises(FlockError, match=r"^--seeds 0,0: seeds must be distinct and >= 0$"):
        parse_seeds("0,0")
    with pytest.raises(FlockError, match=r"^--seeds \[2, 2\]: seeds must be distinct and >= 0$"):
        sw.plan_sweep(Path("unused"), stage="bc", seeds=[2, 2])


def test_an_ensemble_a_seed_alone_and_a_sweep_trial_build_the_same_run(tmp_path):
    """Seed k's config and folder are the same whether it trains in an ensemble, alone or as a trial."""
    cfg = Config()
    batch = train._batch("online", cfg, tmp_path, [0, 4], None)
    assert [r.path for r in batch.runs] == seed_folders(tmp_path, [0, 4])
    assert [r.cfg for r in batch.runs] == [with_seed(cfg, "online", 0), with_seed(cfg, "online", 4)]
    alone: list = []
    train.one_by_one(lambda c, f, i: alone.append((c, f)) or {}, "online", cfg, tmp_path, [0, 4], None, False)
    assert alone == [(r.cfg, r.path) for r in batch.runs]
    plan = sw.plan_sweep(tmp_path, stage="online", seeds=[0, 4])
    assert plan.run_folder("default", 4) == seed_folder(tmp_path.resolve() / "default", 4)
    assert plan.trial_config("default", 4).online == batch.runs[1].cfg.online
