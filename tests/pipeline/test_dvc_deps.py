"""dvc.yaml's code deps cannot drift: every flock module a stage's command imports is covered."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import yaml

from support.paths import ROOT

#: ``flock <command>`` -> the module that defines that command.
COMMANDS = {"generate": "flock.cli.generate", "train": "flock.cli.train", "evaluate": "flock.cli.train",
            "report": "flock.cli.report", "data": "flock.cli.generate", "view": "flock.cli.view",
            "aggregate": "flock.cli.aggregate", "sweep": "flock.cli.sweep"}  # fmt: skip
#: The pipelines: the main one and the seed study (its stages run in the repository root, ``wdir: ..``).
PIPELINES = ("dvc.yaml", "studies/dvc.yaml")


def all_stages() -> dict[str, dict]:
    """``pipeline:stage`` -> its spec, for every stage of every pipeline."""
    return {
        f"{p}:{name}": spec
        for p in PIPELINES
        for name, spec in yaml.safe_load((ROOT / p).read_text())["stages"].items()
    }


def stage_commands() -> dict[str, list[str]]:
    out = {}
    for name, stage in all_stages().items():
        cmds = stage["cmd"] if isinstance(stage["cmd"], list) else [stage["cmd"]]
        out[name] = [shlex.split(c)[1] for c in cmds]
    return out


def imported_files(module: str) -> set[Path]:
    """The files of every flock module that ``module`` imports, directly or not (lazy imports too)."""
    grimp = pytest.importorskip("grimp")
    graph = grimp.build_graph("flock")
    mods = graph.find_upstream_modules(module) | {module, "flock", "flock.cli"}
    files = set()
    for m in mods:
        base = ROOT / Path(*m.split("."))
        files.add(base / "__init__.py" if base.is_dir() else base.with_suffix(".py"))
    return files


def script_modules(script: Path) -> set[str]:
    """The flock modules a script imports at its top level."""
    return set(re.findall(r"^from (flock[\w.]*) import", script.read_text(), flags=re.MULTILINE))


def covered(path: Path, deps: list[str]) -> bool:
    rel = path.relative_to(ROOT)
    return any(rel == Path(d) or Path(d) in rel.parents for d in deps)


@pytest.mark.parametrize("stage", sorted(stage_commands()))
def test_stage_deps_cover_every_module_its_command_imports(stage: str) -> None:
    deps = all_stages()[stage]["deps"]
    missing = set()
    for command in stage_commands()[stage]:
        if command.endswith(".py"):  # ``python script.py``: the script is a dep, and so is what it imports
            assert covered(ROOT / command, deps), f"{stage}: runs {command}, which its deps do not cover"
            for module in script_modules(ROOT / command):
                missing |= {str(f.relative_to(ROOT)) for f in imported_files(module) if not covered(f, deps)}
            continue
        assert command in COMMANDS, f"{stage}: flock {command} is not mapped to its module in this test"
        missing |= {
            str(f.relative_to(ROOT)) for f in imported_files(COMMANDS[command]) if not covered(f, deps)
        }
    assert not missing, f"dvc.yaml stage {stage} runs code its deps do not cover: {sorted(missing)}"


def test_the_check_notices_a_missing_dep() -> None:
    """The check itself can fail: without flock/world, the train stages miss the kernels."""
    files = imported_files("flock.cli.train")
    assert not all(covered(f, ["flock/learn", "flock/cli"]) for f in files)
    assert any(f.relative_to(ROOT).parts[:2] == ("flock", "world") for f in files)


def test_dvc_ignores_what_python_writes_beside_the_code() -> None:
    ignored = (ROOT / ".dvcignore").read_text().split()
    assert "__pycache__/" in ignored and "*.nbi" in ignored
