"""What every ``flock`` command shares: the config options and the one-line error handling."""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from typer.core import TyperGroup

try:  # typer 0.29 carries its own click
    from typer._click.exceptions import BadParameter, MissingParameter, NoArgsIsHelpError, UsageError
except ImportError:  # pragma: no cover - a typer that uses click itself
    from click.exceptions import BadParameter, MissingParameter, NoArgsIsHelpError, UsageError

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


def _range(param: Any) -> str:
    """``x>=1``, ``1<=x<=65535``: an option's ``min=``/``max=`` as click writes them, or ''."""
    lo, hi = getattr(param, "min", None), getattr(param, "max", None)
    if lo is not None and hi is not None:
        return f"{lo}<=x<={hi}"
    if lo is not None:
        return f"x>={lo}"
    if hi is not None:
        return f"x<={hi}"
    return ""


def _bad_value(exc: BadParameter) -> str:
    """What was wrong with a value and what the option allows (typer checks values with pydantic)."""
    errors = getattr(exc.__cause__, "errors", None)
    first = errors()[0] if callable(errors) and errors() else None
    allowed = _range(exc.param)
    if first is None:
        message = exc.message
    elif first["type"].startswith(("greater_than", "less_than")) and allowed:
        message = f"{first['input']} is not in the range {allowed}"
    elif first["type"] in ("int_parsing", "int_from_float", "float_parsing"):
        kind = "an integer" if first["type"].startswith("int") else "a number"
        message = f"{first['input']!r} is not {kind}" + (f" (allowed: {allowed})" if allowed else "")
    elif first["type"] == "value_error" and "error" in first.get("ctx", {}):
        message = str(first["ctx"]["error"])
    else:
        message = first["msg"]
    return message.rstrip(".")


def usage_line(exc: UsageError) -> str:
    """A usage error as one line: the option, what was wrong with it, and what it accepts."""
    if isinstance(exc, BadParameter) and not isinstance(exc, MissingParameter) and exc.param is not None:
        opts = getattr(exc.param, "opts", None)
        name = max(opts, key=len) if opts and opts[0].startswith("-") else exc.param.human_readable_name
        text = f"{name}: {_bad_value(exc)}"
    else:
        text = exc.format_message()
    text = " ".join(part.strip() for part in text.splitlines() if part.strip()).rstrip(".")
    return f"flock: error: {text}"


@contextlib.contextmanager
def _one_line_usage_errors() -> Iterator[None]:
    try:
        yield
    except NoArgsIsHelpError:
        raise  # ``flock`` (or ``flock data``) alone: the help
    except UsageError as exc:
        typer.echo(usage_line(exc), err=True)
        raise typer.Exit(exc.exit_code) from None


class FlockGroup(TyperGroup):
    """The ``flock`` group: a usage error anywhere below it (a bad option value, a missing or
    unknown option, an unknown command) is one line on stderr, with the usual exit code 2."""

    def make_context(self, *args: Any, **kwargs: Any) -> Any:
        with _one_line_usage_errors():
            return super().make_context(*args, **kwargs)

    def invoke(self, ctx: Any) -> Any:
        with _one_line_usage_errors():
            return super().invoke(ctx)
