"""The declared dependency floors and constraints-min.txt (what CI installs as the lowest versions) agree."""

from __future__ import annotations

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

from support.paths import ROOT

tomllib = pytest.importorskip("tomllib")  # Python 3.11+


def floors() -> dict[str, str]:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    out = {}
    for dep in deps:
        req = Requirement(dep)
        low = [s.version for s in req.specifier if s.operator == ">="]
        assert low, f"{dep}: every dependency declares a floor"
        out[req.name.lower()] = low[0]
    return out


def pins() -> dict[str, str]:
    out = {}
    for line in (ROOT / "constraints-min.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, _, version = line.partition("==")
            out[name.strip().lower()] = version.strip()
    return out


def test_constraints_min_pins_every_floor_and_nothing_else() -> None:
    f, p = floors(), pins()
    assert set(p) - {"torch"} == set(f) - {"torch"}
    for name, version in f.items():
        if name != "torch":  # 2.13.0, the CPU build on local disk; see the file's comment
            assert Version(p[name]) == Version(version), (
                f"{name}: floor {version}, constraints-min pins {p[name]}"
            )
