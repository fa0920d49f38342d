"""The typer commands of flock.pipeline.train: parse, validate, call the library."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from flock.cli.common import ParamsOpt, SetOpt, guarded
from flock.errors import FlockError
from flock.pipeline.common import parse_seeds, resolve_config, write_result
from flock.pipeline.evaluate import portable
from flock.pipeline.train import (
    OutputFolders,
    Stage,
    _open_recorder,
    option_overrides,
    run_evaluate,
    run_train,
)

_portable = portable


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
        entries, cfg, out, episodes=episodes, seed=seed, device=device, record=record, workers=workers, on_done=done
    )


def register(app: typer.Typer) -> None:
    """Add ``train`` and ``evaluate`` to the CLI."""

    @app.command("train")
    @guarded
    def train_cmd(
        stage: Annotated[
            Stage,
            typer.Option(
                "--stage",
                help="bc: clone a* from a dataset (cbc: a*_c; rbc: recurrent); offline: RL on a dataset (Double DQN backing up all nine actions, or +CQL; drqn; td3bc: TD3+BC); online: RL in the env, from scratch or fine-tuning --init (Double DQN; dqn, drqn; td3, ddpg: continuous velocities)",
            ),
        ],
        out: Annotated[
            Path,
            typer.Option(
                "--out", help="output folder (model.pt, checkpoint.pt, metrics.json, curve.csv/png)"
            ),
        ],
        data: Annotated[
            list[Path] | None,
            typer.Option(
                "--data", help="dataset files or folders (bc, offline; optional replay seed for online)"
            ),
        ] = None,
        init: Annotated[
            Path | None,
            typer.Option(
                "--init",
                help="start from this checkpoint (offline, online; of the same action kind: td3 fine-tunes td3bc)",
            ),
        ] = None,
        steps: Annotated[
            int | None, typer.Option("--steps", min=1, help="override offline.steps / online.steps")
        ] = None,
        cql_alpha: Annotated[
            float | None,
            typer.Option("--cql-alpha", min=0.0, help="offline: CQL weight (0 = plain Double DQN)"),
        ] = None,
        all_actions: Annotated[
            bool | None,
            typer.Option(
                "--all-actions/--dataset-actions",
                help="offline: back up all nine actions of every stored state (default: the algorithm's offline_all_actions, ddqn.offline_all_actions)",
            ),
        ] = None,
        device: Annotated[str, typer.Option("--device", help="torch device: cpu, cuda, cuda:1 ...")] = "cpu",
        resume: Annotated[
            bool, typer.Option("--resume", help="continue exactly from OUT/checkpoint.pt (every stage)")
        ] = False,
        algo: Annotated[
            str | None,
            typer.Option(
                "--algo",
                help="algorithm (default per stage: bc -> bc, offline/online -> ddqn): bc, ddqn, dqn; recurrent: rbc (bc), drqn (offline, online); continuous actions: cbc (bc), td3bc (offline), td3 and ddpg (online)",
            ),
        ] = None,
        progress: Annotated[
            bool, typer.Option("--progress/--no-progress", help="progress bar on stderr")
        ] = True,
        rrd: Annotated[
            Path | None,
            typer.Option("--rrd", help="record evaluation rollouts and curves here (default OUT/run.rrd)"),
        ] = None,
        record: Annotated[
            bool, typer.Option("--record/--no-record", help="write the Rerun recording")
        ] = True,
        seeds: Annotated[
            str | None,
            typer.Option(
                "--seeds",
                help="train several seeds at once, one ensemble (a count 5, a range 10-14 or a list 0,3,7): "
                "OUT/seed_<k>/ each, with its evaluation.json; --init may name each seed's checkpoint with {seed}",
            ),
        ] = None,
        params: ParamsOpt = None,
        set_: SetOpt = None,
    ) -> None:
        """Train a policy, one seed or several at once: behaviour cloning, offline RL on a dataset, or online RL (from scratch or fine-tuning a checkpoint); discrete, continuous or recurrent (--algo)."""
        seed_list = parse_seeds(seeds) if seeds is not None else None
        overrides = [*(set_ or []), *option_overrides(stage, algo, init, steps, cql_alpha, all_actions)]
        cfg = resolve_config(params, overrides)
        rrd_path = rrd or out / "run.rrd"
        folders = [(f"--out {out}", out)] + ([(f"--rrd {rrd_path}", rrd_path.parent)] if record else [])
        with OutputFolders(*folders):  # made and tried now; removed again if the run fails
            recorder = _open_recorder(record, rrd_path, cfg, f"train-{stage.value}")
            ok = False
            try:
                metrics = run_train(
                    stage, cfg, out, data=data, init=init, device=device, resume=resume, progress=progress,
                    algo=algo, on_eval=recorder.on_eval if recorder else None, seeds=seed_list,
                )  # fmt: skip
                if recorder and seed_list is None:
                    recorder.add_curve(out / "curve.csv")
                ok = True
            finally:
                if recorder:
                    recorder.close(ok)
        if seed_list is None:
            final = metrics["final"]
            typer.echo(
                f"{stage.value}: mean reward {final['mean_reward']:.1f}, normalized score "
                f"{final['normalized_score']:.3f} -> {out / 'model.pt'}"
            )
            return
        for seed, m in zip(seed_list, metrics):
            ev = m["evaluation"]
            typer.echo(
                f"{stage.value} seed {seed}: normalized score {ev['normalized_score']:.3f} on {ev['episodes']} "
                f"evaluation worlds -> {out / f'seed_{seed}' / 'model.pt'}"
            )
        typer.echo(f"summary over seeds: flock aggregate {out}")

    def _radii_grid(
        policy: str, cfg: Any, episodes: int | None, seed: int | None, device: str, actions: str | None,
        json_out: Path | None,
    ) -> None:  # fmt: skip
        from rich.console import Console
        from rich.table import Table

        from flock.pipeline.train import run_radii_grid

        grid = run_radii_grid(policy, cfg, episodes=episodes, seed=seed, device=device, actions=actions, out=json_out)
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

    @app.command("evaluate")
    @guarded
    def evaluate_cmd(
        policy: Annotated[
            str | None,
            typer.Option(
                "--policy",
                help="random, expert (the default), or a checkpoint path; boids: every member a boid "
                "(the flock metrics only)",
            ),
        ] = None,
        each: Annotated[
            list[str] | None,
            typer.Option(
                "--each",
                help="NAME=POLICY, repeatable: score several policies in one command into --out/NAME.json "
                "and NAME.rrd, over --workers processes (POLICY: a checkpoint, random, expert, "
                "random:continuous or expert:continuous)",
            ),
        ] = None,
        out: Annotated[
            Path | None, typer.Option("--out", help="with --each: the folder for the results and recordings")
        ] = None,
        workers: Annotated[
            int | None,
            typer.Option(
                "--workers", min=1, help="with --each: processes side by side (default: the cores, at most one per policy)"
            ),
        ] = None,
        record: Annotated[
            bool, typer.Option("--record/--no-record", help="with --each: also write NAME.rrd")
        ] = True,
        learners: Annotated[
            int | None,
            typer.Option(
                "--learners",
                help="the policy acts for members 0..k-1, the rest are boids (default env.learners): the score "
                "over learners (k random 0, k a* 1) and the flock metrics (docs/many_learners.md)",
            ),
        ] = None,
        actions: Annotated[
            str | None,
            typer.Option(
                "--actions",
                help="discrete or continuous, for random and expert: uniform indices / a*, or uniform "
                "velocities / a*_c (docs/spec.md, section 7); scores stay on the discrete scale (random 0, a* 1)",
            ),
        ] = None,
        episodes: Annotated[
            int | None,
            typer.Option("--episodes", min=1, help="evaluation episodes (default evaluate.episodes)"),
        ] = None,
        seed: Annotated[
            int | None, typer.Option("--seed", min=0, help="first evaluation seed (default evaluate.seed)")
        ] = None,
        json_out: Annotated[
            Path | None, typer.Option("--json", help="also write the results as JSON here")
        ] = None,
        rrd: Annotated[
            Path | None, typer.Option("--rrd", help="record the evaluation rollouts to this .rrd")
        ] = None,
        device: Annotated[str, typer.Option("--device", help="torch device for checkpoints")] = "cpu",
        radii_grid: Annotated[
            bool,
            typer.Option(
                "--radii-grid",
                help="score on every cell of inner {2,3,4} x outer {6,10,14} (docs/spec.md, section 8), each cell normalized "
                "by its own random and a*; --json gets the grid, a heatmap goes beside it (.png)",
            ),
        ] = False,
        params: ParamsOpt = None,
        set_: SetOpt = None,
    ) -> None:
        """Score a policy on the fixed evaluation worlds: reward, normalized score, flocking metrics."""
        from rich.console import Console
        from rich.table import Table

        from flock.evaluate import RESULT_KEYS

        cfg = resolve_config(params, set_)
        if each:
            given = [name for name, v in (("--policy", policy), ("--json", json_out), ("--rrd", rrd),
                     ("--actions", actions), ("--learners", learners)) if v is not None]  # fmt: skip
            if radii_grid:
                given.append("--radii-grid")
            if given:
                raise FlockError(f"--each names every policy and its outputs; leave out {', '.join(given)}")
            _evaluate_each(each, out, workers, record, cfg, episodes, seed, device)
            return
        if out is not None or workers is not None:
            raise FlockError("--out and --workers go with --each; one policy takes --json and --rrd")
        policy = "expert" if policy is None else policy
        k = cfg.env.learners if learners is None else learners
        if learners is not None or k != 1 or policy == "boids":
            if policy == "boids" and learners is not None:
                raise FlockError("--policy boids: every member is a boid; leave out --learners")
            if radii_grid:
                what = "--policy boids" if policy == "boids" else f"several learners yet (--learners {k})"
                raise FlockError(f"--radii-grid cannot take {what}: score the grid with one learner")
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
                    label=f"evaluate {_portable(policy)}, {who}",
                )  # fmt: skip
            boids = policy == "boids"
            keys = FLOCK_METRIC_KEYS if boids else (*LEARNERS_RESULT_KEYS, "random_reward", "expert_reward")
            title = "the all-Reynolds flock" if boids else f"evaluation of {policy} as {k} learners"
            table = Table(title=f"{title} on {result['episodes']} worlds")
            table.add_column("metric")
            table.add_column("value", justify="right")
            for key in keys:
                table.add_row(key, f"{result[key]:.4g}")
            Console().print(table)
            return
        if radii_grid:
            if rrd is not None:
                raise FlockError("--radii-grid: record the paper's cell without --radii-grid (--rrd)")
            _radii_grid(policy, cfg, episodes, seed, device, actions, json_out)
            return
        result, roll = run_evaluate(policy, cfg, episodes=episodes, seed=seed, device=device, actions=actions)
        if json_out is not None:
            json_out.parent.mkdir(parents=True, exist_ok=True)
            result = write_result(json_out, policy, result)
        else:
            result = {"policy": policy, **result}
        if rrd is not None:
            from flock.viz.recorder import record_rollout

            rrd.parent.mkdir(parents=True, exist_ok=True)
            record_rollout(
                roll, rrd, cfg, name=f"evaluate-{Path(policy).stem}", label=f"evaluate {_portable(policy)}"
            )
        table = Table(title=f"evaluation of {policy} on {result['episodes']} worlds")
        table.add_column("metric")
        table.add_column("value", justify="right")
        for key in (*RESULT_KEYS, "random_reward", "expert_reward"):
            table.add_row(key, f"{result[key]:.4g}")
        Console().print(table)
