"""``flock sweep``: a grid of overrides x training seeds for one stage or the whole pipeline, on Ray Tune.

Ray Tune is the engine (``pip install 'flock[sweep]'``): each (group, seed) is one Tune trial
(``tune.grid_search`` over the groups and over the seeds), run on a local Ray instance, or
on an existing cluster (``address``, else ``RAY_ADDRESS``), one CPU per trial. Tune keeps
the experiment state in ``SWEEP/.ray/`` and ``Tuner.restore`` resumes a killed sweep: its
finished trials are kept, the others run again. What a trial has done lives in its run folder,
so a trial that runs again skips a finished run (its ``evaluation.json`` is there) and resumes
an interrupted one exactly from its ``checkpoint.pt`` (``run_train(..., resume=True)``). A
trial whose worker dies, or whose training raises, runs again that way by itself, up to
``max_failures`` times (Tune's ``FailureConfig``); one that still fails is named at the end with
the ``flock sweep --resume`` command that finishes it.

A sweep folder::

    SWEEP/sweep.json                 format, flock version, stage, algo, grid, seeds, the config
    SWEEP/<group>/seed_<k>/          a usual run folder (model.pt, checkpoint.pt, metrics.json,
                                     curve.csv, config.yaml, timing.json) and evaluation.json
    SWEEP/<group>/seed_<k>/{dataset,bc,offline,online}/   for the whole pipeline: each stage's
                                     folder (with its evaluation.json); seed_<k>/evaluation.json
                                     is the pipeline's final policy's (its online stage's)
    SWEEP/.ray/                      Ray Tune's experiment state
    SWEEP/ray.log                    what Ray and Tune printed while the sweep ran (appended)

``<group>`` names one combination of the grid's values (``ddqn.offline_lr=0.001,offline.steps=200``;
``default`` for an empty grid); a seed ``k`` sets the stage's seed field (``bc.seed``,
``offline.seed``, ``online.seed``; all three for the pipeline, whose dataset keeps
``generate.seed``). :mod:`flock.pipeline.aggregate` reads the same layout.

Every trial reads its config from ``sweep.json`` (the parameters file and ``--set`` overrides
resolved when the sweep started), so a resumed sweep trains what the first run started. On a
cluster of several machines ``SWEEP`` must be a folder that all of them see at the same path
(a shared file system), as Tune's ``storage_path`` must be.

The parts: :mod:`~flock.pipeline.sweep.grid` (the grid and its groups' names),
:mod:`~flock.pipeline.sweep.plan` (the sweep's options and ``sweep.json``),
:mod:`~flock.pipeline.sweep.trial` (one trial, plain Python), :mod:`~flock.pipeline.sweep.cluster`
(joining Ray), :mod:`~flock.pipeline.sweep.progress` (the Tune callback that shows the trials) and
:mod:`~flock.pipeline.sweep.run` (the Tune run). Their public names are importable from here.
"""

from __future__ import annotations

from flock.pipeline.sweep.cluster import (
    CONNECT_TIMEOUT_S,
    check_reachable,
    ray_output,
    ray_session,
    resolve_address,
)
from flock.pipeline.sweep.grid import DEFAULT_GROUP, expand_grid, group_name, parse_grid
from flock.pipeline.sweep.plan import (
    FORMAT,
    PIPELINE_STAGES,
    SEED_FIELDS,
    STAGES,
    SWEEP_FILE,
    Sweep,
    check_new,
    check_same,
    plan_sweep,
    read_sweep,
    reopen_sweep,
    write_sweep,
)
from flock.pipeline.sweep.run import (
    EXPERIMENT,
    MAX_FAILURES,
    RAY_FOLDER,
    RAY_LOG,
    TrialsFailed,
    progress_callback,
    resume_command,
    run_sweep,
    summarize_sweep,
)
from flock.pipeline.sweep.trial import (
    HOW,
    Report,
    error_line,
    read_json,
    run_trial,
    train_run,
    trial_dirname,
    trial_name,
    trial_status,
)

__all__ = [
    "CONNECT_TIMEOUT_S", "DEFAULT_GROUP", "EXPERIMENT", "FORMAT", "HOW", "MAX_FAILURES", "PIPELINE_STAGES",
    "RAY_FOLDER", "RAY_LOG", "SEED_FIELDS", "STAGES", "SWEEP_FILE", "Report", "Sweep", "TrialsFailed",
    "check_new", "check_reachable", "check_same", "error_line", "expand_grid", "group_name", "parse_grid",
    "plan_sweep", "progress_callback", "ray_output", "ray_session", "read_json", "read_sweep", "reopen_sweep",
    "resolve_address", "resume_command", "run_sweep", "run_trial", "summarize_sweep", "train_run",
    "trial_dirname", "trial_name", "trial_status", "write_sweep",
]  # fmt: skip
