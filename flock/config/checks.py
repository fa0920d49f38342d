"""Checks declared on the fields: a field says what it accepts, one function checks every section.

A section's field is made with :func:`setting`: its help text, its default and
what it accepts (``low``/``high`` bounds, ``above``/``below`` for strict ones,
``choices``). :func:`validate` reads that metadata and the default's type (a
float, an int, a bool, a string, a tuple of positive ints, a ``(low, high)``
pair) and raises :class:`ConfigError` naming ``section.field``. Checks that tie
two fields together stay in the section's own ``check`` method.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, Field, field, fields
from typing import Any

from flock.errors import FlockError


class ConfigError(FlockError, ValueError):
    """A configuration value is invalid; the message names the field."""


def setting(
    text: str,
    default: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    above: float | None = None,
    below: float | None = None,
    choices: tuple[str, ...] | None = None,
    either: bool = False,
    nonempty: bool = True,
) -> Any:
    """A config field: its help text, its default, and what it accepts (checked by :func:`validate`).

    ``low``/``high``: inclusive bounds; ``above``/``below``: strict ones; ``choices``: the
    strings it may be (``either``: say "a or b" rather than "one of a, b"); ``nonempty``:
    a tuple of widths needs at least one.
    """
    meta = {"help": text, "low": low, "high": high, "above": above, "below": below,
            "choices": choices,
            "either": either, "nonempty": nonempty}  # fmt: skip
    return field(default=default, metadata=meta)


def require(ok: bool, name: str, message: str) -> None:
    """Raise :class:`ConfigError` ``name: message`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"{name}: {message}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _bounds(value: float, name: str, meta: Any) -> None:
    low, high, above, below = (meta.get(k) for k in ("low", "high", "above", "below"))
    if (low is not None or above is not None) and (high is not None or below is not None):
        lo, hi = (low, "[") if low is not None else (above, "(")
        top, end = (high, "]") if high is not None else (below, ")")
        ok = (value >= lo if low is not None else value > lo) and (
            value <= top if high is not None else value < top
        )
        require(ok, name, f"must lie in {hi}{lo:g}, {top:g}{end}, got {value!r}")
    elif low is not None:
        require(value >= low, name, f"must be >= {low:g}, got {value!r}")
    elif above is not None:
        require(value > above, name, f"must be > {above:g}, got {value!r}")


def _check_float(obj: Any, f: Field, name: str) -> None:
    value = getattr(obj, f.name)
    if isinstance(value, str):  # YAML 1.1 reads 3e-5 (no dot) as a string
        try:
            value = float(value)
        except ValueError:
            pass
        else:
            object.__setattr__(obj, f.name, value)
    require(_is_number(value), name, f"must be a finite number, got {value!r}")
    _bounds(value, name, f.metadata)


def _check_int(obj: Any, f: Field, name: str) -> None:
    value = getattr(obj, f.name)
    require(
        isinstance(value, int) and not isinstance(value, bool), name, f"must be an integer, got {value!r}"
    )
    _bounds(value, name, f.metadata)


def _check_str(obj: Any, f: Field, name: str) -> None:
    value, choices = getattr(obj, f.name), f.metadata.get("choices")
    if choices is None:
        require(isinstance(value, str), name, f"must be a string, got {value!r}")
        require(value != "" or not f.metadata.get("nonempty", True), name, "must be a non-empty string")
        return
    if isinstance(value, bool) and "on" in choices:  # YAML 1.1 reads on/off as booleans
        value = "on" if value else "off"
        object.__setattr__(obj, f.name, value)
    said = " or ".join(choices) if f.metadata.get("either") else "one of " + ", ".join(choices)
    require(value in choices, name, f"must be {said}, got {value!r}")


def _check_widths(obj: Any, f: Field, name: str) -> None:
    value = getattr(obj, f.name)
    ok = isinstance(value, (tuple, list)) and all(
        isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in value
    )
    nonempty = f.metadata.get("nonempty", True)
    what = "a non-empty list" if nonempty else "a list"
    require(
        ok and (len(value) > 0 or not nonempty), name, f"must be {what} of positive integers, got {value!r}"
    )
    object.__setattr__(obj, f.name, tuple(value))


def _check_range(obj: Any, f: Field, name: str) -> None:
    value = getattr(obj, f.name)
    require(
        isinstance(value, (tuple, list)) and len(value) == 2 and all(_is_number(v) for v in value),
        name,
        f"must be two finite numbers [low, high], got {value!r}",
    )
    low, high = float(value[0]), float(value[1])
    require(low > 0, name, f"must be positive, got [{low}, {high}]")
    require(low <= high, name, f"is inverted: low {low} > high {high}")
    object.__setattr__(obj, f.name, (low, high))


def _kind(default: Any) -> Any:
    if isinstance(default, bool):
        return None
    if isinstance(default, float):
        return _check_float
    if isinstance(default, int):
        return _check_int
    if isinstance(default, str):
        return _check_str
    if isinstance(default, tuple) and default and isinstance(default[0], float):
        return _check_range
    return _check_widths


def validate(obj: Any) -> None:
    """Check every field of a config section against its declared metadata (the one place this is done)."""
    section = type(obj).section
    for f in fields(obj):
        name = f"{section}.{f.name}"
        if f.default is MISSING:
            continue
        check = _kind(f.default)
        if check is None:
            require(isinstance(getattr(obj, f.name), bool), name, "must be true or false")
        else:
            check(obj, f, name)
    own = getattr(obj, "check", None)
    if own is not None:
        own()


class Section:
    """Base of every config section: frozen dataclass fields, checked on construction by :func:`validate`."""

    section = ""

    def __post_init__(self) -> None:
        validate(self)
