"""flock's pipeline as a plan: which training stage starts from which, written once.

The main pipeline (``dvc.yaml``), the seed study (``studies/dvc.yaml``, its ``seeds_*`` stages),
the radii study (its ``radii_*`` stages) and ``flock sweep --stage pipeline`` all run these chains. A chain is a dataset, then training stages,
each one starting from the weights of the stage before it (its ``--init``); a from-scratch stage
needs neither. A test holds both DVC files to this plan, so a stage added, removed or rewired in
one place and not the other fails the tests instead of drifting.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TrainStep:
    """One training stage of a chain: its name in the pipeline, ``flock train``'s stage and algorithm."""

    name: str
    stage: str  # bc | offline | online
    algo: str | None = None  # None: the stage's default algorithm
    init: str | None = None  # the step whose model.pt it starts from
    data: str | None = None  # the dataset stage it reads (None: it learns online from nothing)


@dataclass(frozen=True)
class Chain:
    """A dataset and the training steps that learn from it, in the order they run."""

    dataset: str  # the generate stage's name, its output data/<dataset name>
    steps: tuple[TrainStep, ...]

    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.steps)


DISCRETE = Chain(
    "generate",
    (
        TrainStep("bc", "bc", data="generate"),
        TrainStep("offline", "offline", init="bc", data="generate"),
        TrainStep("online", "online", init="offline", data="generate"),
        TrainStep("online_scratch", "online"),
    ),
)
CONTINUOUS = Chain(
    "generate_continuous",
    (
        TrainStep("cbc", "bc", algo="cbc", data="generate_continuous"),
        TrainStep("td3bc", "offline", algo="td3bc", init="cbc", data="generate_continuous"),
        TrainStep("td3", "online", algo="td3", init="td3bc"),  # a policy set (td3.finetune_method pex): no dataset
    ),
)
#: The main pipeline's chains; after them every policy is evaluated, then the report is written.
CHAINS = (DISCRETE, CONTINUOUS)
EVALUATE = "evaluate"
REPORT = "report"
#: ``flock sweep --stage pipeline``: the discrete chain's stages that start from one another.
SWEEP_PIPELINE = tuple(s.stage for s in DISCRETE.steps if s.init or s.data)
#: Where each dataset stage writes.
DATASET_OUT = {
    "generate": "data/dataset",
    "generate_continuous": "data/dataset_continuous",
    "radii_dataset": "data/radii/dataset",
}


@dataclass(frozen=True)
class RadiiVariant:
    """One policy kind of the radii study (docs/spec.md, sections 8 and 9): a discrete chain of its own."""

    prefix: str  # its steps are <prefix>bc, <prefix>offline, <prefix>online
    bc_algo: str
    rl_algo: str
    sets: tuple[str, ...] = ()  # the --set overrides of every stage of the variant, beyond RADII_SET
    seeded: bool = False  # also trained over RADII_SEEDS in the radii seed study

    def chain(self) -> Chain:
        p, data = self.prefix, "radii_dataset"
        return Chain(
            data,
            (
                TrainStep(f"{p}bc", "bc", algo=self.bc_algo, data=data),
                TrainStep(f"{p}offline", "offline", algo=self.rl_algo, init=f"{p}bc", data=data),
                TrainStep(f"{p}online", "online", algo=self.rl_algo, init=f"{p}offline", data=data),
            ),
        )


#: Every stage of the radii study trains and is scored on worlds whose radii are drawn per episode.
RADII_SET = "env.radii=per_episode"
RADII_VARIANTS = (
    RadiiVariant("", "bc", "ddqn", seeded=True),
    RadiiVariant("drqn_", "rbc", "drqn", seeded=True),
    RadiiVariant("gru_", "rbc", "drqn", ("drqn.cell=gru",)),
    RadiiVariant("observe_", "bc", "ddqn", ("env.observe_radii=true",)),
)
RADII_SEEDS = "0-2"


def steps() -> tuple[TrainStep, ...]:
    """Every training step of the main pipeline, chain by chain."""
    return tuple(s for c in CHAINS for s in c.steps)


def stage_names() -> tuple[str, ...]:
    """The main pipeline's stages in the order they run."""
    names: list[str] = []
    for c in CHAINS:
        names += [c.dataset, *c.names()]
    return (*names, EVALUATE, REPORT)


def _words(cmd: str) -> list[str]:
    import shlex

    return shlex.split(cmd)


def _option(words: list[str], flag: str) -> str | None:
    return words[words.index(flag) + 1] if flag in words else None


def _train_problems(
    where: str, spec: dict, step: TrainStep, folder: str, init_path: str | None,
    sets: tuple[str, ...] = (), seeds: str | None = None,
) -> list[str]:  # fmt: skip
    """What a DVC stage does differently from ``step`` (its outputs under ``folder``, its ``--set``
    overrides ``sets``, its ``--seeds``; ``seeds=None`` checks none)."""
    cmd = spec["cmd"][0] if isinstance(spec["cmd"], list) else spec["cmd"]
    words = _words(cmd)
    deps = [str(d) for d in spec.get("deps", [])]
    want = {
        "--stage": step.stage,
        "--algo": step.algo,
        "--data": DATASET_OUT[step.data] if step.data else None,
        "--init": init_path,
        "--out": folder,
    }
    problems = [
        f"{where}: {flag} {_option(words, flag)}, the plan says {value}"
        for flag, value in want.items()
        if _option(words, flag) != value
    ]
    given = [words[i + 1] for i, w in enumerate(words[:-1]) if w == "--set"]
    problems += [f"{where}: no --set {want}" for want in sets if want not in given]
    if seeds is not None and _option(words, "--seeds") != seeds:
        problems.append(f"{where}: --seeds {_option(words, '--seeds')}, the plan says {seeds}")
    if words[:2] != ["flock", "train"]:
        problems.append(f"{where}: runs {' '.join(words[:2])}, not flock train")
    for need in (DATASET_OUT[step.data] if step.data else None, init_path):
        if need is not None and not any(need == d or need.startswith(d.rstrip("/") + "/") for d in deps):
            problems.append(f"{where}: does not depend on {need}")
    return problems


def check_main(stages: dict[str, dict]) -> list[str]:
    """Where ``dvc.yaml``'s stages (its ``stages`` mapping) leave this plan; empty when they follow it."""
    problems = []
    if tuple(stages) != stage_names():
        problems.append(f"dvc.yaml: stages {list(stages)}, the plan runs {list(stage_names())}")
    for step in steps():
        if step.name not in stages:
            continue
        init = f"data/{step.init}/model.pt" if step.init else None
        problems += _train_problems(f"dvc.yaml:{step.name}", stages[step.name], step, f"data/{step.name}", init)
    evaluate = stages.get(EVALUATE)
    if evaluate is not None:
        words = _words(evaluate["cmd"] if isinstance(evaluate["cmd"], str) else " ".join(evaluate["cmd"]))
        for step in steps():
            if f"{step.name}=data/{step.name}/model.pt" not in words:
                problems.append(f"dvc.yaml:{EVALUATE}: does not evaluate {step.name}")
    return problems


def check_seed_study(stages: dict[str, dict]) -> list[str]:
    """Where the seed study's ``seeds_*`` stages leave this plan (seed k of a step starts from seed k)."""
    problems = []
    for step in steps():
        name = f"seeds_{step.name}"
        if name not in stages:
            problems.append(f"studies/dvc.yaml: no stage {name}")
            continue
        init = f"data/seeds/{step.init}/seed_{{seed}}/model.pt" if step.init else None
        problems += _train_problems(f"studies/dvc.yaml:{name}", stages[name], step, f"data/seeds/{step.name}", init)
    report = stages.get("seeds_report", {})
    for step in steps():
        if f"data/seeds/{step.name}" not in report.get("deps", []):
            problems.append(f"studies/dvc.yaml:seeds_report: does not depend on data/seeds/{step.name}")
    return problems


def _grid_problems(where: str, spec: dict | None, policies: dict[str, str]) -> list[str]:
    """Which of ``policies`` (name: model path) the evaluation stage ``spec`` leaves unevaluated."""
    if spec is None:
        return [f"{where}: no such stage"]
    cmds = spec["cmd"] if isinstance(spec["cmd"], list) else [spec["cmd"]]
    evaluated = {_option(_words(c), "--policy") for c in cmds if "--radii-grid" in _words(c)}
    deps = [str(d) for d in spec.get("deps", [])]
    problems = [f"{where}: does not score {name} on the radii grid" for name, m in policies.items() if m not in evaluated]
    # a step's folder: data/radii/<step>/model.pt, or data/radii_seeds/<step>/seed_<k>/model.pt
    folders = dict.fromkeys(m.rsplit("/", 2 if "/seed_" in m else 1)[0] for m in policies.values())
    return problems + [f"{where}: does not depend on {f}" for f in folders if f not in deps]


def check_radii_study(stages: dict[str, dict]) -> list[str]:
    """Where the radii study's ``radii_*`` stages leave this plan: each variant's chain, its seeds,
    and the grid stages that score every fine-tuned, offline and cloned policy."""
    problems: list[str] = []
    if "radii_dataset" not in stages:
        problems.append("studies/dvc.yaml: no stage radii_dataset")
    grid, seeds_grid = {}, {}
    for v in RADII_VARIANTS:
        sets = (RADII_SET, *v.sets)
        for step in v.chain().steps:
            name, init = f"radii_{step.name}", f"data/radii/{step.init}/model.pt" if step.init else None
            grid[step.name] = f"data/radii/{step.name}/model.pt"
            if name not in stages:
                problems.append(f"studies/dvc.yaml: no stage {name}")
            else:
                problems += _train_problems(
                    f"studies/dvc.yaml:{name}", stages[name], step, f"data/radii/{step.name}", init, sets
                )
            if not v.seeded:
                continue
            name = f"radii_seeds_{step.name}"
            init = f"data/radii_seeds/{step.init}/seed_{{seed}}/model.pt" if step.init else None
            if name not in stages:
                problems.append(f"studies/dvc.yaml: no stage {name}")
            else:
                problems += _train_problems(
                    f"studies/dvc.yaml:{name}", stages[name], step, f"data/radii_seeds/{step.name}", init,
                    sets, RADII_SEEDS,
                )  # fmt: skip
        if v.seeded:
            last = v.chain().steps[-1].name
            for k in range(int(RADII_SEEDS.split("-")[0]), int(RADII_SEEDS.split("-")[1]) + 1):
                seeds_grid[f"{last} seed {k}"] = f"data/radii_seeds/{last}/seed_{k}/model.pt"
    problems += _grid_problems("studies/dvc.yaml:radii_grid", stages.get("radii_grid"), grid)
    problems += _grid_problems("studies/dvc.yaml:radii_seeds_grid", stages.get("radii_seeds_grid"), seeds_grid)
    for report, needs in (("radii_report", "data/radii/grid"), ("radii_seeds_report", "data/radii_seeds/grid")):
        if needs not in stages.get(report, {}).get("deps", []):
            problems.append(f"studies/dvc.yaml:{report}: does not depend on {needs}")
    return problems
