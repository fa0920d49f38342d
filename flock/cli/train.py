"""The typer commands of flock.pipeline.train: parse, validate, call the library."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from flock.cli.common import ParamsOpt, SetOpt, guarded
from flock.config.seeds import seed_folder
from flock.errors import FlockError
from flock.pipeline.common import parse_seeds, resolve_config, write_result
from flock.pipeline.evaluate import portable, score_and_write
from flock.pipeline.train import (
    OutputFolders,
    Stage,
    _open_recorder,
    option_overrides,
    run_train,
)

# -- the options of flock train, in the order its help lists them -------------------------------

StageOpt = Annotated[
    Stage,
    typer.Option(
        "--stage",
        help="bc: clone a* from a dataset (cbc: a*_c; rbc: recurrent); dagger: DAgger, rounds of cloning on "
        "the states the policy visits, labelled by a* (--algo bc, cbc or rbc; the dagger section); offline: RL on a dataset (Double DQN backing up all nine actions, or +CQL; drqn; td3bc: TD3+BC); online: RL in the env, from scratch or fine-tuning --init (Double DQN; dqn, drqn; td3, ddpg: continuous velocities)",
    ),
]
TrainOutOpt = Annotated[
    Path,
    typer.Option("--out", help="output folder (model.pt, checkpoint.pt, metrics.json, curve.csv/png)"),
]
DataOpt = Annotated[
    list[Path] | None,
    typer.Option("--data", help="dataset files or folders (bc, offline; optional replay seed for online)"),
]
InitOpt = Annotated[
    Path | None,
    typer.Option(
        "--init",
        help="start from this checkpoint (offline, online; of the same action kind: td3 fine-tunes td3bc)",
    ),
]
StepsOpt = Annotated[int | None, typer.Option("--steps", min=1, help="override offline.steps / online.steps")]
CqlAlphaOpt = Annotated[
    float | None, typer.Option("--cql-alpha", min=0.0, help="offline: CQL weight (0 = plain Double DQN)")
]
AllActionsOpt = Annotated[
    bool | None,
    typer.Option(
        "--all-actions/--dataset-actions",
        help="offline: back up all nine actions of every stored state (default: the algorithm's offline_all_actions, ddqn.offline_all_actions)",
    ),
]
TrainDeviceOpt = Annotated[str, typer.Option("--device", help="torch device: cpu, cuda, cuda:1 ...")]
ResumeOpt = Annotated[
    bool, typer.Option("--resume", help="continue exactly from OUT/checkpoint.pt (every stage)")
]
AlgoOpt = Annotated[
    str | None,
    typer.Option(
        "--algo",
        help="algorithm (default per stage: bc -> bc, offline/online -> ddqn): bc, ddqn, dqn; recurrent: rbc (bc), drqn (offline, online); continuous actions: cbc (bc), td3bc (offline), td3 and ddpg (online)",
    ),
]
ProgressOpt = Annotated[bool, typer.Option("--progress/--no-progress", help="progress bar on stderr")]
TrainRrdOpt = Annotated[
    Path | None,
    typer.Option("--rrd", help="record evaluation rollouts and curves here (default OUT/run.rrd)"),
]
TrainRecordOpt = Annotated[bool, typer.Option("--record/--no-record", help="write the Rerun recording")]
SeedsOpt = Annotated[
    str | None,
    typer.Option(
        "--seeds",
        help="train several seeds at once, one ensemble (a count 5, a range 10-14 or a list 0,3,7): "
        "OUT/seed_<k>/ each, with its evaluation.json; --init may name each seed's checkpoint with {seed}",
    ),
]

# -- the options of flock evaluate, in the order its help lists them ----------------------------

PolicyOpt = Annotated[
    str | None,
    typer.Option(
        "--policy",
        help="random, expert (the default), or a checkpoint path; boids: every member a boid "
        "(the flock metrics only)",
    ),
]
EachOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--each",
        help="NAME=POLICY, repeatable: score several policies in one command into --out/NAME.json "
        "and NAME.rrd, over --workers processes (POLICY: a checkpoint, random, expert, "
        "random:continuous or expert:continuous)",
    ),
]
EachOutOpt = Annotated[
    Path | None, typer.Option("--out", help="with --each: the folder for the results and recordings")
]
WorkersOpt = Annotated[
    int | None,
    typer.Option(
        "--workers",
        min=1,
        help="with --each: processes side by side (default: the cores, at most one per policy)",
    ),
]
EachRecordOpt = Annotated[bool, typer.Option("--record/--no-record", help="with --each: also write NAME.rrd")]
LearnersOpt = Annotated[
    int | None,
    typer.Option(
        "--learners",
        help="the policy acts for members 0..k-1, the rest are boids (default env.learners): the score "
        "over learners (k random 0, k a* 1) and the flock metrics (docs/many_learners.md)",
    ),
]
ActionsOpt = Annotated[
    str | None,
    typer.Option(
        "--actions",
        help="discrete or continuous, for random and expert: uniform indices / a*, or uniform "
        "velocities / a*_c (docs/spec.md, section 7); scores stay on the discrete scale (random 0, a* 1)",
    ),
]
EpisodesOpt = Annotated[
    int | None, typer.Option("--episodes", min=1, help="evaluation episodes (default evaluate.episodes)")
]
SeedOpt = Annotated[
    int | None, typer.Option("--seed", min=0, help="first evaluation seed (default evaluate.seed)")
]
JsonOpt = Annotated[Path | None, typer.Option("--json", help="also write the results as JSON here")]
EvalRrdOpt = Annotated[Path | None, typer.Option("--rrd", help="record the evaluation rollouts to this .rrd")]
EvalDeviceOpt = Annotated[str, typer.Option("--device", help="torch device for checkpoints")]
RadiiGridOpt = Annotated[
    bool,
    typer.Option(
        "--radii-grid",
        help="score on every cell of inner {2,3,4} x outer {6,10,14} (docs/spec.md, section 8), each cell normalized "
        "by its own random and a*; --json gets the grid, a heatmap goes beside it (.png)",
    ),
]


# -- flock train ---------------------------------------------------------------------------------


def _train_recorded(
    stage: Stage, cfg: Any, out: Path, rrd: Path | None, record: bool, seeds: list[int] | None, **kwargs: Any
) -> Any:
    """Run the stage into ``out``, its recording (unless ``--no-record``) beside; the folders go if it fails."""
    rrd_path = rrd or out / "run.rrd"
    folders = [(f"--out {out}", out)] + ([(f"--rrd {rrd_path}", rrd_path.parent)] if record else [])
    with OutputFolders(*folders):  # made and tried now; removed again if the run fails
        recorder = _open_recorder(record, rrd_path, cfg, f"train-{stage.value}")
        ok = False
        try:
            metrics = run_train(
                stage, cfg, out, on_eval=recorder.on_eval if recorder else None, seeds=seeds, **kwargs
            )
            if recorder and seeds is None:
                recorder.add_curve(out / "curve.csv")
            ok = True
        finally:
            if recorder:
                recorder.close(ok)
    return metrics


def _echo_trained(stage: Stage, out: Path, metrics: Any, seeds: list[int] | None) -> None:
    """The closing lines of ``flock train``: the final score, or each seed's and where to sum them up."""
    if seeds is None:
        final = metrics["final"]
        typer.echo(
            f"{stage.value}: mean reward {final['mean_reward']:.1f}, normalized score "
            f"{final['normalized_score']:.3f} -> {out / 'model.pt'}"
        )
        return
    for seed, m in zip(seeds, metrics):
        ev = m["evaluation"]
        typer.echo(
            f"{stage.value} seed {seed}: normalized score {ev['normalized_score']:.3f} on {ev['episodes']} "
            f"evaluation worlds -> {seed_folder(out, seed) / 'model.pt'}"
        )
    typer.echo(f"summary over seeds: flock aggregate {out}")


@guarded
def train_cmd(
    stage: StageOpt,
    out: TrainOutOpt,
    data: DataOpt = None,
    init: InitOpt = None,
    steps: StepsOpt = None,
    cql_alpha: CqlAlphaOpt = None,
    all_actions: AllActionsOpt = None,
    device: TrainDeviceOpt = "cpu",
    resume: ResumeOpt = False,
    algo: AlgoOpt = None,
    progress: ProgressOpt = True,
    rrd: TrainRrdOpt = None,
    record: TrainRecordOpt = True,
    seeds: SeedsOpt = None,
    params: ParamsOpt = None,
    set_: SetOpt = None,
) -> None:
    """Train a policy, one seed or several at once: behaviour cloning, offline RL on a dataset, or online RL (from scratch or fine-tuning a checkpoint); discrete, continuous or recurrent (--algo)."""
    seed_list = parse_seeds(seeds) if seeds is not None else None
    if stage is Stage.dagger:
        if rrd is not None:
            raise FlockError("--rrd: --stage dagger keeps each round's episodes as a dataset; view one with flock view")
        record = False
    overrides = [*(set_ or []), *option_overrides(stage, algo, init, steps, cql_alpha, all_actions)]
    cfg = resolve_config(params, overrides)
    metrics = _train_recorded(
        stage, cfg, out, rrd, record, seed_list,
        data=data, init=init, device=device, resume=resume, progress=progress, algo=algo,
    )  # fmt: skip
    _echo_trained(stage, out, metrics, seed_list)


# -- flock evaluate ------------------------------------------------------------------------------


def _print_metrics(title: str, result: dict, keys: tuple[str, ...]) -> None:
    """One table of ``result``'s ``keys``, four significant digits each."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key in keys:
        table.add_row(key, f"{result[key]:.4g}")
    Console().print(table)


def _check_each_alone(
    policy: str | None, json_out: Path | None, rrd: Path | None, actions: str | None, learners: int | None,
    radii_grid: bool,
) -> None:  # fmt: skip
    """``--each`` names every policy and its outputs: the one-policy options are an error beside it."""
    given = [name for name, v in (("--policy", policy), ("--json", json_out), ("--rrd", rrd),
             ("--actions", actions), ("--learners", learners)) if v is not None]  # fmt: skip
    if radii_grid:
        given.append("--radii-grid")
    if given:
        raise FlockError(f"--each names every policy and its outputs; leave out {', '.join(given)}")


def _evaluate_each(
    each: list[str],
    out: Path | None,
    workers: int | None,
    record: bool,
    cfg: Any,
    episodes: int | None,
    seed: int | None,
    device: str,
) -> None:
    """``flock evaluate --each``: every named policy into ``out``, a line as each one finishes."""
    from flock.pipeline.evaluate import evaluate_many, parse_entry

    if out is None:
        raise FlockError("--each: give --out, the folder for <name>.json and <name>.rrd")
    entries = [parse_entry(text) for text in each]

    def done(entry: Any, result: dict) -> None:
        typer.echo(
            f"{entry.name}: normalized score {result['normalized_score']:.4f} "
            f"on {result['episodes']} worlds -> {out / (entry.name + '.json')}"
        )

    evaluate_many(
        entries,
        cfg,
        out,
        episodes=episodes,
        seed=seed,
        device=device,
        record=record,
        workers=workers,
        on_done=done,
    )


def _check_learners(policy: str, learners: int | None, k: int, radii_grid: bool) -> None:
    """Several learners, or the all-boids flock: what cannot go with them."""
    if policy == "boids" and learners is not None:
        raise FlockError("--policy boids: every member is a boid; leave out --learners")
    if radii_grid:
        what = "--policy boids" if policy == "boids" else f"several learners yet (--learners {k})"
        raise FlockError(f"--radii-grid cannot take {what}: score the grid with one learner")


def _evaluate_learners(
    policy: str, cfg: Any, k: int, episodes: int | None, seed: int | None, device: str, actions: str | None,
    json_out: Path | None, rrd: Path | None,
) -> None:  # fmt: skip
    """``flock evaluate`` with ``k`` learners among boids (or every member a boid): results, recording, table."""
    from flock.evaluate import FLOCK_METRIC_KEYS, LEARNERS_RESULT_KEYS
    from flock.pipeline.train import run_evaluate_learners

    result, roll = run_evaluate_learners(
        policy, cfg, k, episodes=episodes, seed=seed, device=device, actions=actions
    )
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        result = write_result(json_out, policy, result)
    if rrd is not None:
        from flock.viz.recorder import record_learners_rollout

        rrd.parent.mkdir(parents=True, exist_ok=True)
        who = "every member a boid" if policy == "boids" else f"{k} learners"
        record_learners_rollout(
            roll, rrd, cfg, name=f"evaluate-{Path(policy).stem}-learners-{0 if policy == 'boids' else k}",
            label=f"evaluate {portable(policy)}, {who}",
        )  # fmt: skip
    boids = policy == "boids"
    keys = FLOCK_METRIC_KEYS if boids else (*LEARNERS_RESULT_KEYS, "random_reward", "expert_reward")
    title = "the all-Reynolds flock" if boids else f"evaluation of {policy} as {k} learners"
    _print_metrics(f"{title} on {result['episodes']} worlds", result, keys)


def _radii_grid(
    policy: str, cfg: Any, episodes: int | None, seed: int | None, device: str, actions: str | None,
    json_out: Path | None,
) -> None:  # fmt: skip
    """``flock evaluate --radii-grid``: the score on every cell of the grid, as a table and a line."""
    from rich.console import Console
    from rich.table import Table

    from flock.pipeline.train import run_radii_grid

    grid = run_radii_grid(
        policy, cfg, episodes=episodes, seed=seed, device=device, actions=actions, out=json_out
    )
    table = Table(title=f"{policy} on the radii grid, {grid['episodes']} episodes a cell (normalized score)")
    table.add_column("R_i \\ R_o")
    for ro in grid["outer"]:
        table.add_column(f"{ro:g}", justify="right")
    for i, ri in enumerate(grid["inner"]):
        row = grid["cells"][i * len(grid["outer"]) : (i + 1) * len(grid["outer"])]
        table.add_row(f"{ri:g}", *(f"{c['normalized_score']:.3f}" for c in row))
    Console().print(table)
    typer.echo(
        f"grid mean {grid['grid_mean']:.3f}, worst {grid['grid_worst']:.3f} at {tuple(grid['worst_cell'])}, "
        f"paper's cell (3, 10) {grid['paper_cell']:.3f}"
    )


def _evaluate_one(
    policy: str, cfg: Any, episodes: int | None, seed: int | None, device: str, actions: str | None,
    json_out: Path | None, rrd: Path | None,
) -> None:  # fmt: skip
    """``flock evaluate`` of one policy as the single learner: results, recording, table."""
    from flock.evaluate import RESULT_KEYS

    result = score_and_write(
        policy, cfg, actions=actions, json_out=json_out, rrd=rrd, episodes=episodes, seed=seed, device=device
    )
    keys = (*RESULT_KEYS, "random_reward", "expert_reward")
    _print_metrics(f"evaluation of {policy} on {result['episodes']} worlds", result, keys)


@guarded
def evaluate_cmd(
    policy: PolicyOpt = None,
    each: EachOpt = None,
    out: EachOutOpt = None,
    workers: WorkersOpt = None,
    record: EachRecordOpt = True,
    learners: LearnersOpt = None,
    actions: ActionsOpt = None,
    episodes: EpisodesOpt = None,
    seed: SeedOpt = None,
    json_out: JsonOpt = None,
    rrd: EvalRrdOpt = None,
    device: EvalDeviceOpt = "cpu",
    radii_grid: RadiiGridOpt = False,
    params: ParamsOpt = None,
    set_: SetOpt = None,
) -> None:
    """Score a policy, or several at once (--each), on the fixed evaluation worlds: reward, normalized score, flocking metrics."""
    cfg = resolve_config(params, set_)
    if each:
        _check_each_alone(policy, json_out, rrd, actions, learners, radii_grid)
        _evaluate_each(each, out, workers, record, cfg, episodes, seed, device)
        return
    if out is not None or workers is not None:
        raise FlockError("--out and --workers go with --each; one policy takes --json and --rrd")
    policy = "expert" if policy is None else policy
    k = cfg.env.learners if learners is None else learners
    if learners is not None or k != 1 or policy == "boids":
        _check_learners(policy, learners, k, radii_grid)
        _evaluate_learners(policy, cfg, k, episodes, seed, device, actions, json_out, rrd)
    elif radii_grid:
        if rrd is not None:
            raise FlockError("--radii-grid: record the paper's cell without --radii-grid (--rrd)")
        _radii_grid(policy, cfg, episodes, seed, device, actions, json_out)
    else:
        _evaluate_one(policy, cfg, episodes, seed, device, actions, json_out, rrd)


def register(app: typer.Typer) -> None:
    """Add ``train`` and ``evaluate`` to the CLI."""
    app.command("train")(train_cmd)
    app.command("evaluate")(evaluate_cmd)
