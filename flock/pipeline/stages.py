"""flock's pipeline as a plan: which training stage starts from which, written once.

The main pipeline (``dvc.yaml``), the seed study (``studies/dvc.yaml``, its ``seeds_*`` stages) and
``flock sweep --stage pipeline`` all run these chains. A chain is a dataset, then training stages,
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
        TrainStep("td3", "online", algo="td3", init="td3bc", data="generate_continuous"),
    ),
)
#: The main pipeline's chains; after them every policy is evaluated, then the report is written.
CHAINS = (DISCRETE, CONTINUOUS)
EVALUATE = "evaluate"
REPORT = "report"
#: ``flock sweep --stage pipeline``: the discrete chain's stages that start from one another.
SWEEP_PIPELINE = tuple(s.stage for s in DISCRETE.steps if s.init or s.data)
#: Where each dataset stage writes.
DATASET_OUT = {"generate": "data/dataset", "generate_continuous": "data/dataset_continuous"}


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


def _train_problems(where: str, spec: dict, step: TrainStep, folder: str, init_path: str | None) -> list[str]:
    """What a DVC stage does differently from ``step`` (its outputs under ``folder``)."""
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
