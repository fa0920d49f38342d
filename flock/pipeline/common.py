"""What every stage shares: the config in effect and the errors that bad input can cause."""

from __future__ import annotations

from pathlib import Path

from flock.config import Config, ConfigError, load_config
from flock.config.seeds import check_seeds
from flock.errors import FlockError
from flock.rollout import Policy

#: Errors that bad input can cause: one line on stderr and exit 1, never a traceback.
USER_ERRORS = (FlockError, ConfigError, ValueError, OSError)


def resolve_config(params: Path | None, overrides: list[str] | None) -> Config:
    """The config in effect: ``--params`` (or ./params.yaml when present), then ``--set`` overrides."""
    if params is None and Path("params.yaml").is_file():
        params = Path("params.yaml")
    return load_config(params, overrides or [])


def make_policy(
    spec: str, seed: int | None = None, device: str = "cpu", actions: str | None = None
) -> Policy:
    """A policy from its name on the command line: ``expert``, ``random`` or a checkpoint path.

    ``actions``: ``discrete`` (a*, uniform indices) or ``continuous`` (a*_c, uniform
    velocities) for the built-in policies (default discrete); a checkpoint's policy
    has its own kind, and naming the other one is an error.
    """
    from flock.rollout import builtin_policy

    if spec in ("expert", "random"):
        return builtin_policy(spec, actions or "discrete", seed)
    path = Path(spec)
    if not path.exists():
        raise FlockError(f"{spec}: not a policy (expert, random) nor an existing checkpoint")
    from flock.learn.algos import load_policy  # torch: only when a checkpoint is asked for

    policy = load_policy(path, device=device)
    kind = getattr(policy, "action_kind", "discrete")
    if actions is not None and kind != actions:
        raise FlockError(f"{spec}: a policy of {kind} actions, not {actions} (use --actions {kind})")
    return policy


def parse_seeds(text: str) -> list[int]:
    """``--seeds``: a count ``5`` (seeds 0 to 4), a range ``10-14`` or a list ``0,3,7``; one clear error otherwise."""
    text = text.strip()
    try:
        if "," in text:
            seeds = [int(t) for t in text.split(",") if t.strip()]
        elif "-" in text[1:]:
            lo, _, hi = text.partition("-")
            seeds = list(range(int(lo), int(hi) + 1))
        else:
            seeds = list(range(int(text)))
    except ValueError:
        raise FlockError(f"--seeds {text}: give a count (5), a range (10-14) or a list (0,3,7)") from None
    if not seeds:
        raise FlockError(f"--seeds {text}: no seeds (give at least one)")
    return check_seeds(seeds, f"--seeds {text}")


#: The file a seeded run folder holds its final score in: ``flock evaluate --json`` of its model.pt.
EVALUATION_FILE = "evaluation.json"


def write_evaluation(run_folder: Path, cfg: Config, device: str = "cpu") -> dict:
    """Score ``run_folder/model.pt`` on the evaluation worlds (``cfg.evaluate``) into ``evaluation.json``.

    The JSON is the one ``flock evaluate --json`` writes, so results over seeds are read
    from the same 1000 evaluation episodes as the single-seed table (docs/spec.md, section 10).
    """
    from flock.evaluate import evaluate

    model = Path(run_folder) / "model.pt"
    result, _ = evaluate(make_policy(str(model), seed=cfg.evaluate.seed, device=device), cfg)
    return write_result(Path(run_folder) / EVALUATION_FILE, str(model), result)


def write_result(path: Path, policy: str, result: dict) -> dict:
    """An evaluation's result as JSON (the policy first), written atomically; returns what was written."""
    import json

    from flock.files import write_atomic

    result = {"policy": policy, **result}
    write_atomic(path, json.dumps(result, indent=2) + "\n")
    return result
