"""The AgentPy oracle under the name the benchmarks import (they put ``tests/`` on ``sys.path``).

It lives in ``tests/support/agentpy_ref.py``; the tests import it from there.
"""

from support.agentpy_ref import AgentPyFlockEnv, make_model

__all__ = ["AgentPyFlockEnv", "make_model"]
