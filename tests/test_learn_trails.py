"""The two trails of docs/architecture.md: every hop is a static call or import that exists in the code."""

from __future__ import annotations

import ast
import re

import pytest
import yaml

from support.paths import ROOT

#: (file, function or Class.method, a name it must call, import or read), hop by hop.
ONLINE_BATCH = [
    ("flock/cli/train.py", "train_cmd", "run_train"),
    ("flock/pipeline/train.py", "run_train", "train_online"),
    ("flock/learn/train.py", "train_online", "from_config"),
    ("flock/learn/train.py", "train_online", "run_online"),
    ("flock/learn/drivers.py", "run_online", "batch_size"),
    ("flock/learn/drivers.py", "run_online", "_draw"),
    ("flock/learn/drivers.py", "run_online", "_train_chunk"),
    ("flock/learn/drivers.py", "_train_chunk", "batch_size"),
    ("flock/learn/drivers.py", "_train_chunk", "update"),
]
TD3_ALPHA = [
    ("flock/config/load.py", "Config", "TD3Config"),
    ("flock/config/learn.py", "TD3Config", "alpha"),
    ("flock/learn/algos/td3.py", "TD3.prepare", "TD3Config"),
    ("flock/learn/algos/td3.py", "TD3.prepare", "alpha"),
    ("flock/learn/algos/td3.py", "TD3BC.actor_objective", "td3_bc_actor_loss"),
    ("flock/learn/algos/td3.py", "TD3BC.actor_objective", "alpha"),
    ("flock/learn/losses.py", "td3_bc_actor_loss", "alpha"),
]
TRAILS = {"online batch size": ONLINE_BATCH, "td3.alpha": TD3_ALPHA}


def find(tree: ast.Module, dotted: str) -> ast.AST | None:
    """The function or class ``dotted`` names (``Class.method``), at any depth of the module."""
    *outer, name = dotted.split(".")
    scope: ast.AST = tree
    for part in outer:
        found = [n for n in ast.walk(scope) if isinstance(n, ast.ClassDef) and n.name == part]
        if not found:
            return None
        scope = found[0]
    kinds = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)
    return next((n for n in ast.walk(scope) if isinstance(n, kinds) and n.name == name), None)


def names_in(node: ast.AST) -> set[str]:
    """Every name ``node`` uses: variables, attributes, calls, annotated fields and parameters."""
    out = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Name):
            out.add(n.id)
        elif isinstance(n, ast.Attribute):
            out.add(n.attr)
        elif isinstance(n, ast.arg):
            out.add(n.arg)
        elif isinstance(n, ast.Constant) and isinstance(n.value, str):
            out.update(re.findall(r"\w+", n.value))  # string annotations (from __future__ import annotations)
    return out


def module_imports(tree: ast.Module) -> set[str]:
    """The names a module's imports bind, at any depth (imports inside functions included)."""
    nodes = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    return {a.asname or a.name for n in nodes for a in n.names}


def hop_ok(path: str, where: str, name: str) -> bool:
    """Whether ``where`` in ``path`` uses ``name``, itself or through the functions of that file it calls."""
    tree = ast.parse((ROOT / path).read_text())
    local = {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
    todo, seen = [where], set()
    while todo:
        node = find(tree, todo.pop())
        if node is None or node in seen:
            continue
        seen.add(node)
        used = names_in(node)
        if name in used:
            return True
        todo += sorted(used & local)
    return False


@pytest.mark.parametrize("trail", TRAILS)
def test_every_hop_exists(trail: str) -> None:
    missing = [hop for hop in TRAILS[trail] if not hop_ok(*hop)]
    assert not missing, f"{trail}: hops not in the code: {missing}"


def test_hops_are_static_imports() -> None:
    """Each next file's function reaches the one before it by an import, not a name looked up at run time."""
    for path, name in [
        ("flock/cli/train.py", "run_train"),
        ("flock/pipeline/train.py", "train"),  # flock.learn.train, imported in run_train
        ("flock/learn/train.py", "run_online"),
        ("flock/config/load.py", "TD3Config"),
        ("flock/learn/algos/td3.py", "TD3Config"),
        ("flock/learn/algos/td3.py", "td3_bc_actor_loss"),
    ]:
        assert name in module_imports(ast.parse((ROOT / path).read_text())), (path, name)


def test_trails_are_the_documented_ones() -> None:
    """docs/architecture.md names every hop's file:function, and params.yaml holds td3.alpha."""
    doc = (ROOT / "docs/architecture.md").read_text()
    for path, where, _ in ONLINE_BATCH + TD3_ALPHA:
        assert f"`{path}:{where}`" in doc, f"docs/architecture.md does not name {path}:{where}"
    assert len({p for p, _, _ in ONLINE_BATCH}) <= 4 and len({p for p, _, _ in TD3_ALPHA}) <= 4
    assert "alpha" in yaml.safe_load((ROOT / "params.yaml").read_text())["td3"]


def test_a_missing_hop_fails() -> None:
    """The check can fail: a name the function does not use, or a function that is not there."""
    assert not hop_ok("flock/learn/losses.py", "td3_bc_actor_loss", "batch_size")
    assert not hop_ok("flock/learn/drivers.py", "no_such_function", "update")
