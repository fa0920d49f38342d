"""The one place a stage's numbers are chosen: an algorithm's section with its overlay applied.

A field ``offline_<name>`` of an algorithm's section replaces ``<name>`` in the offline
stage; ``finetune_<name>`` replaces it online when the run starts from ``--init``. Every
algorithm reads its numbers from the view this returns, never from the overlay fields.
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

S = TypeVar("S")

#: The overlay prefix of each stage; ``bc`` and ``online`` from scratch use the base fields.
PREFIXES = {"offline": "offline_", "finetune": "finetune_"}


def overlay_names(section: Any, prefix: str) -> dict[str, str]:
    """``{base: overlay}`` field names of ``section`` for one prefix (``offline_`` or ``finetune_``)."""
    names = {f.name for f in dataclasses.fields(section)}
    return {n[len(prefix) :]: n for n in names if n.startswith(prefix) and n[len(prefix) :] in names}


def for_stage(section: S, stage: str, finetune: bool = False) -> S:
    """``section`` as ``stage`` (``bc``, ``offline`` or ``online``; ``finetune``: from ``--init``) uses it."""
    key = "offline" if stage == "offline" else "finetune" if finetune and stage == "online" else None
    if key is None:
        return section
    pairs = overlay_names(section, PREFIXES[key])
    return dataclasses.replace(section, **{base: getattr(section, name) for base, name in pairs.items()})  # type: ignore[type-var]
