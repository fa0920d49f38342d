"""The ``flock`` command line: parses and validates, then calls library functions.

Heavy libraries (numba, torch, rerun, pandas) are imported inside the commands
that need them, so ``flock --help`` starts fast.
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from flock.config import Config, ConfigError, load_config
from flock.errors import FlockError

F = TypeVar("F", bound=Callable[..., Any])

#: Errors that bad input can cause: one line on stderr and exit 1, never a traceback.
USER_ERRORS = (FlockError, ConfigError, ValueError, OSError)

app = typer.Typer(
    name="flock",
    help="Teach an agent to flock: Reynolds-expert datasets, behaviour cloning, offline and online Double DQN.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
env_app = typer.Typer(help="The flocking environment.", no_args_is_help=True)
app.add_typer(env_app, name="env")

ParamsOpt = Annotated[
    Path | None,
    typer.Option(
        "--params", help="parameters file (default: ./params.yaml if present, else the paper's defaults)"
    ),
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="override a parameter, e.g. --set env.update=synchronous (repeatable)"),
]


def guarded(fn: F) -> F:
    """Turn user errors raised by a command into one clear line and exit code 1."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except USER_ERRORS as exc:
            typer.echo(f"flock: error: {exc}", err=True)
            raise typer.Exit(1) from None
        except KeyboardInterrupt:
            typer.echo("flock: interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]


def resolve_config(params: Path | None, overrides: list[str] | None) -> Config:
    """The config in effect: ``--params`` (or ./params.yaml when present), then ``--set`` overrides."""
    if params is None and Path("params.yaml").is_file():
        params = Path("params.yaml")
    return load_config(params, overrides or [])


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


def main() -> None:
    """Console-script entry point."""
    app(prog_name="flock")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
