"""Where the repository and the tests' fixtures are, wherever a test file sits under ``tests/``."""

from __future__ import annotations

from pathlib import Path

#: The repository root (``tests/support/paths.py`` -> ``.``).
ROOT = Path(__file__).resolve().parents[2]
#: The ``tests/`` folder, which pytest puts on ``sys.path`` (it holds the root ``conftest.py``).
TESTS = ROOT / "tests"
#: Files the tests compare against: old datasets, old checkpoints, a quick report.
FIXTURES = TESTS / "fixtures"
