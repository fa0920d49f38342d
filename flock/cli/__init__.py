"""The ``flock`` command line: parses and validates, then calls library functions.

Heavy libraries (numba, torch, rerun, pandas) are imported inside the commands
that need them, so ``flock --help`` starts fast.
"""

from __future__ import annotations

import json
import sys
from typing import Annotated

import typer

from flock.cli.common import FlockGroup, ParamsOpt, SetOpt, guarded
from flock.pipeline.common import USER_ERRORS, resolve_config

__all__ = ["USER_ERRORS", "ParamsOpt", "SetOpt", "app", "guarded", "main", "resolve_config"]

app = typer.Typer(
    name="flock",
    cls=FlockGroup,
    help="Teach an agent to flock: Reynolds-expert datasets; behaviour cloning, offline RL and online RL with discrete "
    "or continuous actions, with or without memory; evaluation, reports and results over seeds.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
env_app = typer.Typer(help="The flocking environment: the configuration in effect.", no_args_is_help=True)
app.add_typer(env_app, name="env")


def _version(value: bool) -> None:
    if value:
        from flock import __version__

        typer.echo(f"flock {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="print the version and exit")
    ] = False,
) -> None:
    """Teach an agent to flock."""


@env_app.command("info")
@guarded
def env_info(
    params: ParamsOpt = None,
    set_: SetOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON instead of a table")] = False,
) -> None:
    """Print the configuration in effect (paper Tables 1 and 2 unless overridden)."""
    cfg = resolve_config(params, set_)
    data = cfg.to_dict()
    if as_json:
        typer.echo(json.dumps(data, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    from flock import ENV_ID

    table = Table(title=f"{ENV_ID} configuration")
    table.add_column("setting")
    table.add_column("value", justify="right")
    for section, values in data.items():
        for key, value in values.items():
            table.add_row(f"{section}.{key}", str(value))
    Console().print(table)


# One module of commands per stage; the library code they call lives in flock.pipeline.
from flock.cli import aggregate as _aggregate  # noqa: E402
from flock.cli import generate as _generate  # noqa: E402
from flock.cli import report as _report  # noqa: E402
from flock.cli import sweep as _sweep  # noqa: E402
from flock.cli import train as _train  # noqa: E402
from flock.cli import view as _view  # noqa: E402

_generate.register(app)
_train.register(app)
_view.register(app)
_report.register(app)
_aggregate.register(app)
_sweep.register(app)


def main() -> None:
    """Console-script entry point."""
    app(prog_name="flock")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
