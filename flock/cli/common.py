"""What every ``flock`` command shares: the config options and the one-line error handling."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from flock.pipeline.common import USER_ERRORS

F = TypeVar("F", bound=Callable[..., Any])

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
