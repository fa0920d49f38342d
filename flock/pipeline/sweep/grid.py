"""A sweep's grid: ``--grid section.key=v1,v2`` options, their combinations and the groups' folder names."""

from __future__ import annotations

import hashlib
import itertools
import re

from flock.errors import FlockError

DEFAULT_GROUP = "default"


def _split_values(text: str) -> list[str]:
    """``1e-3,1e-4`` -> ``['1e-3', '1e-4']``; commas inside brackets stay (``[64, 32],[32, 16]``)."""
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    parts.append("".join(cur).strip())
    return parts


def parse_grid(items: list[str] | None) -> list[tuple[str, list[str]]]:
    """``--grid section.key=v1,v2`` options as ``[(key, [values])]``, in the order given."""
    grid: list[tuple[str, list[str]]] = []
    for item in items or []:
        key, sep, values = item.partition("=")
        key = key.strip()
        section, dot, name = key.partition(".")
        if not sep or not dot or not section or not name:
            raise FlockError(
                f"--grid {item}: expected section.key=value1,value2,... e.g. ddqn.offline_lr=1e-3,1e-4"
            )
        vals = _split_values(values)
        if any(v == "" for v in vals):
            raise FlockError(f"--grid {item}: an empty value (values are separated by commas)")
        if len(set(vals)) != len(vals):
            raise FlockError(f"--grid {item}: a value is given twice")
        if any(k == key for k, _ in grid):
            raise FlockError(f"--grid {key}: given twice; list all its values in one --grid")
        grid.append((key, vals))
    return grid


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=,+\[\]-]+", "_", re.sub(r"\s+", "", text))


def group_name(overrides: list[str]) -> str:
    """A group's folder name from its overrides: readable and safe on any file system."""
    if not overrides:
        return DEFAULT_GROUP
    name = _safe(",".join(overrides))
    if len(name) > 120:  # file names stop at 255 bytes; keep it readable and unique
        name = name[:100] + "-" + hashlib.sha256(",".join(overrides).encode()).hexdigest()[:12]
    return name


def expand_grid(grid: list[tuple[str, list[str]]]) -> dict[str, list[str]]:
    """Every combination of the grid's values, by group name: ``{name: ['k1=v1', 'k2=v2']}``."""
    groups: dict[str, list[str]] = {}
    keys = [k for k, _ in grid]
    for combo in itertools.product(*(vals for _, vals in grid)):
        overrides = [f"{k}={v}" for k, v in zip(keys, combo)]
        name = group_name(overrides)
        if name in groups:
            raise FlockError(
                f"--grid: {', '.join(overrides)} and {', '.join(groups[name])} give the same folder name {name}"
            )
        groups[name] = overrides
    return groups
