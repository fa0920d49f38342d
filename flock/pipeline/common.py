"""What every ``flock`` command shares: the config options and the one-line error handling."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from flock.config import Config, ConfigError, load_config
from flock.errors import FlockError

F = TypeVar("F", bound=Callable[..., Any])

#: Errors that bad input can cause: one line on stderr and exit 1, never a traceback.
USER_ERRORS = (FlockError, ConfigError, ValueError, OSError)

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
