"""Code the tests share: paths, hand-built worlds and rollouts, the AgentPy oracle, readers and runners.

Not tests themselves (pytest collects only ``test_*.py``). ``tests/`` is on ``sys.path`` when pytest
runs (it holds the root ``conftest.py``), so a test imports these as ``from support.paths import ROOT``.
"""
