"""Running ``flock`` in-process and reading the one line a failed command writes."""

from __future__ import annotations

from typer.testing import CliRunner

from flock.cli import app

runner = CliRunner()


def invoke(*args, **kwargs):
    return runner.invoke(app, [str(a) for a in args], **kwargs)


def one_line(result, code: int = 1) -> str:
    """The single stderr line of a failed command (no traceback, no usage box)."""
    assert result.exit_code == code, (result.exit_code, result.output)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("flock: error: "), result.stderr
    assert "Traceback" not in result.output
    return lines[0]
