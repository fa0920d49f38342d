"""The command-line skeleton: help, version, env info and its errors."""

import json
import subprocess
import sys

from typer.testing import CliRunner

from flock import __version__
from flock.cli import app

runner = CliRunner()


def test_help_and_version():
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0 and "env" in r.stdout
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and __version__ in r.stdout


def test_env_info_prints_the_config_in_effect(tmp_path):
    r = runner.invoke(app, ["env", "info", "--json", "--set", "env.update=synchronous"])
    assert r.exit_code == 0
    data = json.loads(r.stdout)
    assert data["env"]["update"] == "synchronous" and data["env"]["size"] == 50
    r = runner.invoke(app, ["env", "info"])
    assert r.exit_code == 0 and "env.outer_radius" in r.stdout


def test_bad_config_is_one_line_and_exit_1(tmp_path):
    for args, needle in [
        (["--set", "env.inner_radius=-1"], "env.inner_radius"),
        (["--set", "env.population=1"], "env.population"),
        (["--params", str(tmp_path / "none.yaml")], "no such parameters file"),
    ]:
        r = runner.invoke(app, ["env", "info", *args])
        assert r.exit_code == 1, r.output
        assert needle in r.stderr and "Traceback" not in r.output
        assert len(r.stderr.strip().splitlines()) == 1


def test_help_does_not_import_numba_or_torch():
    code = "import sys, flock.cli; print(sorted(m for m in ('numba', 'torch', 'rerun', 'pandas') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
