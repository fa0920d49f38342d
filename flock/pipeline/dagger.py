"""``flock train --stage dagger``: DAgger with the on-demand expert (docs/spec.md, section 12; docs/dagger.md).

Behaviour cloning learns on the states of its dataset only; DAgger (Ross, Gordon & Bagnell 2011)
asks the expert to label the states the learner itself visits. flock's expert a* (a*_c) labels
any state for the cost of one batched kernel call, so every round is cheap:

- round 0 rolls out a* on ``dagger.episodes`` fresh worlds and clones it;
- round r rolls out the mixture that acts with a* with probability ``dagger.beta(r)`` and with
  round r-1's policy otherwise (:class:`flock.rollout.MixturePolicy`), on worlds no earlier round
  used; every visited state is labelled with a* by ``flock generate``'s writer;
- after each round the policy clones on all rounds so far, with the ``bc`` driver's settings,
  from scratch or (``dagger.warm_start``) from the last round's weights.

The run folder::

    OUT/dagger.json          the run's config and algorithm (``--resume`` checks them)
    OUT/round_<rr>/dataset/  the round's episodes, a flock dataset (its metadata names the round,
                             beta and the policy that rolled it out)
    OUT/round_<rr>/bc/       the policy trained on rounds 0..r (model.pt, metrics.json, ...)
    OUT/round_<rr>/rollouts.rrd  the round's first ``dagger.record_episodes`` episodes for Rerun, the
                             states where round r-1's policy would not act as a* marked
    OUT/curve.csv, curve.png score against expert labels, round by round
    OUT/model.pt             the last round's policy; OUT/evaluation.json its score on the
                             evaluation worlds; OUT/metrics.json every round's figures

A killed run resumes with ``--resume``: finished rounds are kept, an interrupted round's dataset is
repaired shard by shard as ``flock generate --resume`` does, and its cloning resumes from its checkpoint.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from flock.config import Config, apply_overrides
from flock.errors import FlockError
from flock.files import replacing, save_figure, write_atomic

#: The format of ``dagger.json``; another one is refused by ``--resume``.
FORMAT = 1
PLAN_FILE = "dagger.json"


def round_folder(out: str | Path, r: int) -> Path:
    """Round ``r``'s folder: its dataset and the policy trained after it."""
    return Path(out) / f"round_{r:02d}"


def round_config(cfg: Config, r: int, actions: str) -> Config:
    """The generation settings of round ``r``: ``dagger.episodes`` episodes in one shard, no epsilon.

    Round r holds episodes ``r * episodes`` to ``(r + 1) * episodes - 1`` of the worlds seeded from
    ``world_seed`` (:func:`first_episode`): fresh worlds, and episode numbers no other round has, so
    the stored worlds of all rounds together match their rows.
    """
    d = cfg.dagger
    return apply_overrides(
        cfg,
        [
            f"generate.seed={d.world_seed}", f"generate.episodes={d.episodes}",
            f"generate.shard_episodes={d.episodes}", "generate.epsilon=0.0", "generate.policy=expert",
            f"generate.actions={actions}",
        ],
    )  # fmt: skip


def first_episode(cfg: Config, r: int) -> int:
    """The number of round ``r``'s first episode (and its world seed, less ``dagger.world_seed``)."""
    return r * cfg.dagger.episodes


def _plan(cfg: Config, algo: str) -> dict[str, Any]:
    # What the rounds depend on: every section but the offline and online drivers' (and the recordings).
    keep = ("env", "generate", "evaluate", "bc", "cloning", "dagger", "ddqn", "drqn", "td3")
    config = {k: v for k, v in cfg.to_dict().items() if k in keep}
    config["dagger"].pop("record_episodes")
    return {"format": FORMAT, "algo": algo, "config": config}


def _check_folder(out: Path, plan: dict[str, Any], resume: bool) -> None:
    stored = out / PLAN_FILE
    if not resume:
        if out.exists() and any(out.iterdir()):
            raise FlockError(f"{out}: not empty; use --resume to continue this DAgger run or another --out")
        return
    if not stored.is_file():
        if out.exists() and any(out.iterdir()):
            raise FlockError(f"--resume {out}: not a DAgger run folder (no {PLAN_FILE})")
        return
    try:
        theirs = json.loads(stored.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise FlockError(f"{stored}: not valid JSON; delete the folder to start again") from None
    if theirs.get("format") != FORMAT:
        raise FlockError(f"{stored}: format {theirs.get('format')}, this flock reads {FORMAT}")
    if theirs.get("algo") != plan["algo"]:
        raise FlockError(f"--resume {out}: a DAgger run of --algo {theirs.get('algo')}, not {plan['algo']}")
    mine, old = plan["config"], theirs.get("config") or {}
    diff = [
        f"{s}.{k}" for s in mine for k in mine[s] if (old.get(s) or {}).get(k, object()) != mine[s][k]
    ]
    if diff:
        shown = ", ".join(diff[:3]) + (" ..." if len(diff) > 3 else "")
        raise FlockError(f"--resume {out}: a DAgger run of another configuration ({shown} differ); use another --out")


def _behaviour(r: int, beta: float, out: Path, previous: Path | None, action: str, device: str) -> Any:
    """Round ``r``'s behaviour policy, named by its checkpoint's path inside the run folder (which may move)."""
    from flock.data.dataset import file_sha256
    from flock.learn.algos import load_policy
    from flock.pipeline.generate import Behaviour
    from flock.rollout import MixturePolicy, builtin_policy

    name = previous.relative_to(out).as_posix() if previous is not None else "expert"
    record = {"dagger": {"round": r, "beta": beta, "policy": name}}
    if previous is None:
        return Behaviour(builtin_policy("expert", action), "expert", "", record)
    policy = MixturePolicy(load_policy(previous, device), beta, salt=r)
    return Behaviour(policy, f"dagger round {r}: a* with probability {beta:g}, else {name}",
                     file_sha256(previous), record)  # fmt: skip


def learner_actions(policy: Any, rollout: Any) -> np.ndarray:
    """The discrete action (T, E) ``policy`` itself would take at every state of ``rollout``, episode by episode.

    A continuous policy's velocity counts as its nearest discrete action, the one a* is compared with.
    """
    from flock.records import nearest_discrete

    obs = np.asarray(rollout.obs)
    steps, worlds = obs.shape[0] - 1, obs.shape[1]
    policy.reset(np.ones(worlds, dtype=bool))  # a recurrent learner starts each episode afresh
    own = [np.asarray(policy.act(obs[t], {})) for t in range(steps)]
    return np.stack([nearest_discrete(a) if a.ndim == 2 else a for a in own]).astype(np.int64)


def record_round(cfg: Config, folder: Path, r: int, beta: float, previous: Path | None, device: str) -> None:
    """Round ``r``'s first ``dagger.record_episodes`` episodes as ``folder/rollouts.rrd`` (kept when there).

    From round 1 on, the states where the learner that rolled the round out (round r-1's policy)
    would itself take another action than a* are marked, whether or not the mixture let it act.
    """
    from flock.data.loader import load_rollout
    from flock.learn.algos import load_policy
    from flock.viz.recorder import Recorder

    n = min(cfg.dagger.record_episodes, cfg.dagger.episodes)
    path = folder / "rollouts.rrd"
    if n == 0 or path.is_file():
        return
    first = first_episode(cfg, r)
    rollout = load_rollout(folder / "dataset", episodes=range(first, first + n))
    marks = None
    if previous is not None:
        marks = learner_actions(load_policy(previous, device), rollout) != np.asarray(rollout.expert_actions)
    with Recorder(path, cfg, name=f"dagger round {r}") as rec:  # written under a temporary name, then renamed
        rec.add_rollout(rollout, label=f"dagger round {r}, beta {beta:g}", episode_ids=np.arange(first, first + n),
                        marks=marks, mark_label="learner's action is not a*")  # fmt: skip


def _round_row(cfg: Config, r: int, beta: float, folder: Path, device: str) -> dict[str, Any]:
    """Round ``r``'s figures: labels so far and the new policy's score on ``dagger.eval_episodes`` worlds."""
    from flock.evaluate import evaluate
    from flock.learn.algos import load_policy

    done = folder / "round.json"
    if done.is_file():
        return json.loads(done.read_text())
    labels = (r + 1) * cfg.dagger.episodes * cfg.env.episode_steps
    result, _ = evaluate(load_policy(folder / "bc" / "model.pt", device), cfg, episodes=cfg.dagger.eval_episodes)
    row = {"round": r, "beta": beta, "labels": labels, "normalized_score": result["normalized_score"],
           "mean_reward": result["mean_reward"]}  # fmt: skip
    write_atomic(done, json.dumps(row, indent=2) + "\n")
    return row


def run_dagger(
    cfg: Config,
    out: str | Path,
    *,
    algo: str = "bc",
    device: str = "cpu",
    resume: bool = False,
    progress: bool = True,
    log: Any = None,
) -> dict[str, Any]:
    """Run DAgger's ``dagger.rounds`` rounds into ``out`` (module docstring); returns its metrics."""
    from flock.learn import algos
    from flock.pipeline.generate import generate
    from flock.pipeline.train import clone

    cloning = [name for name, cls in algos.ALGORITHMS.items() if "bc" in cls.stages]
    if algo not in cloning:
        raise FlockError(f"--stage dagger --algo {algo}: DAgger clones with {', '.join(cloning)}")
    action = algos.ALGORITHMS[algo].action
    out = Path(out)
    plan = _plan(cfg, algo)
    _check_folder(out, plan, resume)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / PLAN_FILE, json.dumps(plan, indent=2) + "\n")
    note = log or (lambda _msg: None)
    d, data, rows, previous = cfg.dagger, [], [], None
    for r in range(d.rounds):
        folder, beta = round_folder(out, r), d.beta(r)
        behaviour = _behaviour(r, beta, out, previous, action, device)
        data.append(folder / "dataset")
        generate(round_config(cfg, r, action), data[-1], resume=True, progress=False,
                 dataset_id=f"flock-dagger-round{r:02d}-v0", behaviour=behaviour,
                 first_episode=first_episode(cfg, r))  # fmt: skip
        record_round(cfg, folder, r, beta, previous, device)
        bc = folder / "bc"
        if not (bc / "metrics.json").is_file():
            init = previous if d.warm_start else None
            clone(cfg, data, bc, algo=algo, init=init, device=device, progress=progress,
                  resume=(bc / "checkpoint.pt").is_file())  # fmt: skip
        rows.append(_round_row(cfg, r, beta, folder, device))
        note(f"dagger round {r}: beta {beta:g}, {rows[-1]['labels']} labels, "
             f"normalized score {rows[-1]['normalized_score']:.3f} on {d.eval_episodes} episodes")  # fmt: skip
        previous = bc / "model.pt"
    return _finish(cfg, out, rows, previous, device)


def _finish(cfg: Config, out: Path, rows: list[dict], last: Path, device: str) -> dict:
    """The last round's policy as the run's model, its score, the curve over rounds and the metrics."""
    from flock.pipeline.common import write_evaluation

    with replacing(out / "model.pt") as tmp:
        shutil.copyfile(last, tmp)
    evaluation = write_evaluation(out, cfg, device)
    header = list(rows[0])
    lines = [",".join(header)] + [",".join(str(row[k]) for k in header) for row in rows]
    write_atomic(out / "curve.csv", "\n".join(lines) + "\n")
    plot_labels_curve(rows, out / "curve.png")
    final = {k: evaluation[k] for k in ("mean_reward", "normalized_score")}
    scores = {k: v for k, v in evaluation.items() if k != "policy"}  # evaluation.json names the model's path
    metrics = {"stage": "dagger", "final": final, "labels": rows[-1]["labels"], "rounds": rows,
               "evaluation": scores}  # fmt: skip
    write_atomic(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    return metrics


def plot_labels_curve(rows: list[dict[str, Any]], path: Path) -> None:
    """Score against expert labels, one point a round (one seed: the title says so)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    ax.plot([r["labels"] for r in rows], [r["normalized_score"] for r in rows], marker="o", ms=3)
    ax.set_xlabel("expert labels")
    ax.set_ylabel("normalized score")
    ax.set_title("DAgger, one seed: score after each round")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
