"""`flock sweep`: grids of overrides x seeds on Ray Tune, on a real local Ray cluster; kill and resume."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import torch
import yaml
from typer.testing import CliRunner

pytest.importorskip("ray", reason="flock sweep needs Ray Tune: pip install 'flock[sweep]'")

from flock.cli import app  # noqa: E402
from flock.errors import FlockError  # noqa: E402
from flock.pipeline import sweep as sw  # noqa: E402

runner = CliRunner()
#: A tiny online run (about 10 s in a fresh process here): long enough to be killed between checkpoints.
TINY = [
    "online.steps=800", "online.num_envs=4", "online.learning_starts=100", "online.checkpoint_every=100",
    "online.eval_every=400", "bc.eval_episodes=4", "offline.eval_episodes=4", "online.eval_episodes=4", "online.buffer_size=2000", "evaluate.episodes=20",
]  # fmt: skip
TINY_SET = [a for item in TINY for a in ("--set", item)]
#: The test cluster and its drivers: a Ray node that binds only to 127.0.0.1 (Ray's single-machine
#: mode), with token authentication on a token of its own (not ~/.ray/auth_token), no usage stats.
CLUSTER_ENV = {
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_AUTH_MODE": "token",
    "RAY_USAGE_STATS_ENABLED": "0",
}


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def assert_one_line_error(result, text):
    assert result.exit_code != 0, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and text in lines[0], result.output
    assert "Traceback" not in result.output


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- the grid and the folder layout -------------------------------------------------------


def test_grid_values_groups_and_seed_fields():
    grid = sw.parse_grid(["ddqn.offline_lr=1e-3,1e-4", "ddqn.hidden=[64, 32],[32, 16]"])
    assert grid == [("ddqn.offline_lr", ["1e-3", "1e-4"]), ("ddqn.hidden", ["[64, 32]", "[32, 16]"])]
    groups = sw.expand_grid(grid)
    assert list(groups)[0] == "ddqn.offline_lr=1e-3,ddqn.hidden=[64,32]"
    assert groups["ddqn.offline_lr=1e-4,ddqn.hidden=[32,16]"] == ["ddqn.offline_lr=1e-4", "ddqn.hidden=[32, 16]"]
    assert sw.expand_grid([]) == {"default": []}
    assert all("/" not in name for name in groups)
    assert sw.group_name(["generate.policy=runs/a b.pt"]) == "generate.policy=runs_ab.pt"
    long = sw.group_name([f"ddqn.hidden=[{','.join(['64'] * 60)}]"])
    assert len(long) <= 120
    plan = sw.plan_sweep(Path("unused"), stage="pipeline", grid=["ddqn.lr=0.01,0.001"], seeds=3)
    cfg = plan.trial_config("ddqn.lr=0.01", 2)
    assert (cfg.bc.seed, cfg.offline.seed, cfg.online.seed, cfg.ddqn.lr) == (2, 2, 2, 0.01)
    assert cfg.generate.seed == plan.trial_config("ddqn.lr=0.01", 0).generate.seed  # the dataset's stays
    assert plan.run_folder("ddqn.lr=0.01", 2) == Path("unused").resolve() / "ddqn.lr=0.01" / "seed_2"
    for text, bad in [("ddqn.offline_lr", "expected section.key"), ("ddqn.offline_lr=1,,2", "empty value"),
                      ("ddqn.offline_lr=1,1", "given twice")]:  # fmt: skip
        with pytest.raises(FlockError, match=bad):
            sw.parse_grid([text])


def test_bad_input_gets_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "sweep"
    base = ["sweep", "--stage", "online", "--out", out, *TINY_SET]
    assert_one_line_error(invoke(*base, "--grid", "offline.lrr=1,2"), "offline.lrr: unknown setting")
    assert_one_line_error(invoke(*base, "--grid", "nosuch.lr=1"), "nosuch: unknown section")
    assert_one_line_error(invoke(*base, "--grid", "online.steps=ten"), "online.steps")
    assert_one_line_error(invoke(*base, "--seeds", "0"), "--seeds 0: a sweep needs at least one seed")
    assert_one_line_error(invoke(*base, "--seeds", "-2"), "--seeds -2")
    assert_one_line_error(invoke(*base, "--grid", "online.seed=1,2"), "from --seeds")
    assert_one_line_error(invoke("sweep", "--stage", "bc", "--out", out), "needs --data")
    assert_one_line_error(invoke("sweep", "--stage", "foo", "--out", out), "'foo' is not one of")
    assert_one_line_error(invoke("sweep", "--out", out), "--stage")
    assert_one_line_error(invoke(*base, "--algo", "bc"), "--algo bc")
    assert_one_line_error(invoke(*base, "--init", tmp_path / "none.pt"), "no such checkpoint")
    assert_one_line_error(invoke("sweep", "--resume", "--out", out), "not a sweep folder")
    assert_one_line_error(
        invoke(*base, "--max-failures", "-1"), "--max-failures: -1 is not in the range x>=0"
    )
    start = time.perf_counter()
    closed = free_port()
    assert_one_line_error(invoke(*base, "--address", f"127.0.0.1:{closed}"), "no Ray cluster answers")
    # A hang guard, not a speed test: ray.init alone would retry for minutes on a closed port.
    assert time.perf_counter() - start < 120
    assert_one_line_error(invoke(*base, "--address", "nohost"), "expected host:port")
    assert not out.exists()


def test_a_sweep_folder_of_another_version_is_refused(tmp_path):
    out = tmp_path / "sweep"
    plan = sw.plan_sweep(out, stage="online", grid=["ddqn.lr=0.01,0.001"], seeds=2, overrides=TINY)
    sw.write_sweep(plan)
    stored = sw.read_sweep(out)
    assert stored.to_json() == plan.to_json()
    assert_one_line_error(invoke("sweep", "--stage", "online", "--out", out), "already holds a sweep")
    assert_one_line_error(invoke("sweep", "--resume", "--out", out, "--seeds", "3"), "--seeds")
    assert_one_line_error(
        invoke("sweep", "--resume", "--out", out, "--set", "ddqn.lr=0.5"), "other parameters"
    )
    data = json.loads((out / "sweep.json").read_text())
    for key, value, text in [
        ("flock_version", "0.0.1", "written by flock 0.0.1"),
        ("format", 99, "format 99"),
    ]:
        (out / "sweep.json").write_text(json.dumps({**data, key: value}))
        assert_one_line_error(invoke("sweep", "--resume", "--out", out), text)
    (out / "sweep.json").write_text("{not json")
    assert_one_line_error(invoke("sweep", "--resume", "--out", out), "not valid JSON")
    other = tmp_path / "other"
    other.mkdir()
    (other / "file").write_text("x")
    assert_one_line_error(invoke("sweep", "--stage", "online", "--out", other), "not empty")


def test_a_failed_trials_error_is_one_short_line():
    class RayActorError(Exception):  # stands for Ray's: its name is what counts
        pass

    class ActorDiedError(RayActorError):
        pass

    class Wrapped(Exception):
        def __init__(self, cause):
            super().__init__(f"Traceback ...\n  File x\n{cause}")
            self.cause = cause

    died = ActorDiedError(
        "The actor died unexpectedly.\n\tclass_name: ImplicitFunc\n\tpid: 4711\n\tip: 1.2.3.4\nlong"
    )
    assert sw.error_line(died) == "its Ray worker died, pid 4711"
    no_start = ActorDiedError(
        "The actor died because of an error raised in its creation task, ...\nImportError: x"
    )
    assert sw.error_line(no_start) == "its Ray worker failed: ImportError: x"
    assert sw.error_line(Wrapped(FlockError("x.json: not valid JSON"))) == "x.json: not valid JSON"
    assert sw.error_line(RuntimeError("first\n\n  last  \n")) == "last"
    assert sw.error_line(None) == "no error recorded"
    plan = sw.plan_sweep(Path("a b"), stage="online", seeds=1, overrides=TINY)
    assert sw.resume_command(plan) == f"flock sweep --resume --out '{Path('a b').resolve()}'"
    assert sw.resume_command(plan, "127.0.0.1:6379").endswith("--address 127.0.0.1:6379")


def test_a_trial_keeps_a_finished_run_and_resumes_an_interrupted_one(tmp_path):
    """run_trial without Ray: a run folder's checkpoint.pt is resumed, its evaluation.json kept."""
    plan = sw.plan_sweep(tmp_path / "s", stage="online", seeds=1, overrides=[*TINY, "online.steps=200"])
    folder = plan.run_folder("default", 0)
    assert sw.trial_status(plan, "default", 0) == "new"
    reports = []
    first = sw.run_trial(plan, "default", 0, lambda **m: reports.append(m))
    assert first["how"] == "new" and reports[0] == {"stage": "online", "step": 0, "total": 200}
    assert [r["step"] for r in reports[1:]] == [200]
    evaluation = json.loads((folder / "evaluation.json").read_text())
    assert first["normalized_score"] == evaluation["normalized_score"]
    assert sw.trial_status(plan, "default", 0) == "kept"
    assert sw.run_trial(plan, "default", 0)["how"] == "kept"
    (folder / "evaluation.json").unlink()  # as if killed after the last checkpoint, before evaluating
    assert sw.trial_status(plan, "default", 0) == "resumes"
    again = sw.run_trial(plan, "default", 0)
    assert again["how"] == "resumed" and again["normalized_score"] == first["normalized_score"]


def test_a_pipeline_trial_runs_every_stage_into_its_seed_folder(tmp_path):
    """run_trial without Ray, for --stage pipeline: dataset, bc, offline, online, as dvc.yaml runs them."""
    tiny = [
        "generate.episodes=8", "generate.shard_episodes=4", "bc.epochs=2", "offline.steps=40",
        "offline.eval_every=20", "online.finetune_steps=100", "online.num_envs=4", "online.learning_starts=20",
        "online.checkpoint_every=50", "online.eval_every=50", "bc.eval_episodes=4", "offline.eval_episodes=4", "online.eval_episodes=4", "online.buffer_size=2000",
        "evaluate.episodes=20",
    ]  # fmt: skip
    plan = sw.plan_sweep(tmp_path / "s", stage="pipeline", seeds=[3], overrides=tiny)
    reports = []
    result = sw.run_trial(plan, "default", 3, lambda **m: reports.append(m))
    folder = plan.run_folder("default", 3)
    assert [r["stage"] for r in reports if r["step"] == 0] == ["generate", "bc", "offline", "online"]
    assert result["how"] == "new"
    for stage in ("bc", "offline", "online"):
        ev = json.loads((folder / stage / "evaluation.json").read_text())
        cfg = yaml.safe_load((folder / stage / "config.yaml").read_text())
        assert cfg[stage]["seed"] == 3 and cfg["generate"]["seed"] == 0
    assert json.loads((folder / "evaluation.json").read_text())["normalized_score"] == ev["normalized_score"]
    assert result["normalized_score"] == ev["normalized_score"]
    assert len(list((folder / "dataset").glob("*.mcap"))) == 2
    assert torch.load(folder / "online" / "model.pt", weights_only=True)["config"]["online"]["seed"] == 3
    (folder / "evaluation.json").unlink()  # killed during online fine-tuning, after a checkpoint
    (folder / "online" / "evaluation.json").unlink()
    assert sw.trial_status(plan, "default", 3) == "resumes"
    again = sw.run_trial(plan, "default", 3)
    assert again["how"] == "resumed" and again["normalized_score"] == result["normalized_score"]


# -- a real Ray cluster ---------------------------------------------------------------------


def _cluster_processes(cluster: dict) -> list:
    """The processes of the test cluster: ``ray start`` and all its descendants (Ray puts its
    workers in sessions of their own, so they leave the cluster's process group)."""
    import psutil

    try:
        head = psutil.Process(cluster["pid"])
        return [head, *head.children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


@pytest.fixture(scope="module")
def ray_cluster():
    """``ray start --head`` on 127.0.0.1 only, in its own process group; stopped (that group) afterwards."""
    ray_bin = Path(sys.executable).with_name("ray")
    if not ray_bin.exists():
        pytest.skip("the ray command is not installed beside this Python")
    temp_dir = tempfile.mkdtemp(prefix="flock-ray-", dir="/tmp")  # short: Ray's socket paths must fit
    port = free_port()
    env = {**os.environ, **CLUSTER_ENV, "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    log = open(Path(temp_dir) / "ray-start.log", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        [str(ray_bin), "start", "--head", "--block", "--node-ip-address=127.0.0.1", f"--port={port}",
         "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp_dir}"],
        stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True,
    )  # fmt: skip
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while "Ray runtime started" not in (Path(temp_dir) / "ray-start.log").read_text():
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail("ray start failed:\n" + (Path(temp_dir) / "ray-start.log").read_text()[-3000:])
            time.sleep(0.5)
        yield {"address": address, "env": env, "pid": proc.pid}
    finally:
        started = _cluster_processes({"pid": proc.pid})
        for sig in (signal.SIGTERM, signal.SIGKILL):  # the cluster's own process group
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, sig)
            try:
                proc.wait(timeout=5)
                break
            except subprocess.TimeoutExpired:
                continue
        for p in started:  # its workers, in sessions of their own
            with contextlib.suppress(Exception):
                p.kill()
        log.close()
        shutil.rmtree(temp_dir, ignore_errors=True)


def _early(checkpoint: Path) -> bool:
    """A trial checkpointed in its first half: far enough from its end that the cluster stops it first
    (a trial that ran beside the first finished one is as far along, and may end before it is stopped)."""
    try:
        return torch.load(checkpoint, weights_only=False)["step"] <= 400
    except (FileNotFoundError, EOFError, RuntimeError, KeyError):
        return False


def _trials_running(cluster: dict) -> list[str]:
    """The cluster's processes that run a trial (Ray names a trial's worker ``ray::ImplicitFunc``)."""
    import psutil

    running = []
    for p in _cluster_processes(cluster):
        try:
            title = " ".join(p.cmdline())
        except psutil.NoSuchProcess:
            continue
        if "ImplicitFunc" in title:
            running.append(title)
    return running


def _folders(out: Path) -> dict[str, Path]:
    return {f"{g.name}/{s.name}": s for g in sorted(out.iterdir()) if g.is_dir() and g.name != ".ray"
            for s in sorted(g.iterdir()) if s.name.startswith("seed_")}  # fmt: skip


def test_sweep_on_a_ray_cluster_killed_and_resumed(tmp_path, ray_cluster):
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "flock.cli", "sweep", "--stage", "online", "--out", str(out),
           "--grid", "ddqn.lr=0.001,0.0005", "--seeds", "2", *TINY_SET]  # fmt: skip
    first_log = open(tmp_path / "first.log", "w")  # noqa: SIM115
    start = time.perf_counter()
    proc = subprocess.Popen(
        [*cmd, "--address", ray_cluster["address"]], stdout=first_log, stderr=subprocess.STDOUT,
        env=ray_cluster["env"], start_new_session=True, cwd=tmp_path,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 150
        while True:  # kill it once one trial has finished and another is early between checkpoints
            runs = _folders(out) if out.is_dir() else {}
            done = [k for k, f in runs.items() if (f / "evaluation.json").is_file()]
            midway = [k for k, f in runs.items() if k not in done and _early(f / "checkpoint.pt")]
            if done and midway:
                break
            assert proc.poll() is None, (tmp_path / "first.log").read_text()
            assert time.monotonic() < deadline, (tmp_path / "first.log").read_text()
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep's own process group
        proc.wait()
        first_log.close()
    killed_after = time.perf_counter() - start
    waited = time.perf_counter()
    deadline = time.monotonic() + 60
    while _trials_running(ray_cluster):  # the cluster ends a dead driver's trials by itself
        assert time.monotonic() < deadline, "the killed sweep's trials still run"
        time.sleep(0.5)
    waited = time.perf_counter() - waited
    runs = _folders(out)
    finished = {
        k: (f / "evaluation.json").read_bytes() for k, f in runs.items() if (f / "evaluation.json").is_file()
    }
    interrupted = [k for k, f in runs.items() if (f / "checkpoint.pt").is_file() and k not in finished]
    assert finished and interrupted, runs
    mtimes = {k: (runs[k] / "evaluation.json").stat().st_mtime_ns for k in finished}
    stored = json.loads((out / "sweep.json").read_text())
    assert (stored["format"], stored["stage"], stored["seeds"]) == (sw.FORMAT, "online", [0, 1])
    assert stored["grid"] == [["ddqn.lr", ["0.001", "0.0005"]]]

    # resume through RAY_ADDRESS this time: the same cluster
    start = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-m", "flock.cli", "sweep", "--resume", "--out", str(out)], capture_output=True,
        text=True, env={**ray_cluster["env"], "RAY_ADDRESS": ray_cluster["address"]}, cwd=tmp_path, timeout=240,
    )  # fmt: skip
    resumed_in = time.perf_counter() - start
    output = res.stdout + res.stderr
    assert res.returncode == 0, output
    assert "Traceback" not in output
    assert f"{len(finished)} finished (kept), {len(interrupted)} resume from their checkpoints" in output
    for k in interrupted:
        assert f"trial {k} finished (resumed from its checkpoint)" in output, output
    runs = _folders(out)
    assert sorted(runs) == sorted(f"ddqn.lr={lr}/seed_{s}" for lr in ("0.001", "0.0005") for s in (0, 1))
    for k in finished:  # kept, not trained again
        assert (runs[k] / "evaluation.json").read_bytes() == finished[k]
        assert (runs[k] / "evaluation.json").stat().st_mtime_ns == mtimes[k]
    own = {k: json.loads((f / "evaluation.json").read_text())["normalized_score"] for k, f in runs.items()}
    for f in runs.values():
        assert {"model.pt", "metrics.json", "curve.csv", "config.yaml"} <= {p.name for p in f.iterdir()}

    from flock.pipeline.aggregate import aggregate

    agg = aggregate(out)
    assert set(agg) == {"ddqn.lr=0.001", "ddqn.lr=0.0005"}
    for group, entry in agg.items():
        assert entry["seeds"] == [0, 1]
        assert entry["scores"] == [own[f"{group}/seed_{s}"] for s in (0, 1)]
        assert entry["summary"]["mean"] == pytest.approx(sum(entry["scores"]) / 2)
        assert f"{group} " in res.stdout and f"{entry['summary']['mean']:.3f}" in res.stdout
    print(
        f"sweep of 4 tiny trials: killed after {killed_after:.0f} s, its trials ended {waited:.1f} s later, "
        f"resumed and finished in {resumed_in:.0f} s"
    )


# -- a trial whose worker dies runs again by itself ---------------------------------------


def _trial_worker(sweep_pid: int, dirname: str):
    """The Ray worker (``ray::ImplicitFunc``) under the sweep process that runs the trial whose Tune
    folder is ``dirname``: Tune runs each trial in a working folder of that name."""
    import psutil

    try:
        procs = psutil.Process(sweep_pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return None
    for p in procs:
        try:
            if "ImplicitFunc" in " ".join(p.cmdline()) and Path(p.cwd()).name == dirname:
                return p
        except psutil.Error:
            continue
    return None


def _stop(proc: subprocess.Popen) -> None:
    """A sweep started in a session of its own, and every process under it (Ray's workers leave its group)."""
    import psutil

    with contextlib.suppress(psutil.Error):
        below = psutil.Process(proc.pid).children(recursive=True)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        for p in below:
            with contextlib.suppress(psutil.Error):
                p.kill()
    proc.wait()


def same_run(a: Path, b: Path) -> None:
    """Two run folders hold the same training: weights exactly, metrics.json and curve.csv byte for byte,
    the same evaluation (but for the policy's path)."""
    wa = torch.load(a / "model.pt", weights_only=True)["model"]
    wb = torch.load(b / "model.pt", weights_only=True)["model"]
    assert wa.keys() == wb.keys()
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], rtol=0, atol=0, msg=k)
    for name in ("metrics.json", "curve.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), f"{a.name}/{name}"
    ea, eb = (json.loads((f / "evaluation.json").read_text()) for f in (a, b))
    assert {**ea, "policy": None} == {**eb, "policy": None}


def test_a_trial_whose_worker_is_killed_runs_again_by_itself_and_matches_an_uninterrupted_sweep(tmp_path):
    """On a local Ray instance (``flock sweep`` without --address): kill -9 of a trial's worker once its
    run has a checkpoint. Tune runs the trial again, it resumes from that checkpoint, the sweep ends
    with exit 0, and every seed's outputs equal an uninterrupted sweep's."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"} | {"RAY_USAGE_STATS_ENABLED": "0"}

    def sweep_cmd(out: Path) -> list[str]:
        return [sys.executable, "-m", "flock.cli", "sweep", "--stage", "online", "--out", str(out),
                "--seeds", "2", *TINY_SET]  # fmt: skip

    start = time.perf_counter()
    straight = subprocess.run(
        sweep_cmd(tmp_path / "straight"), capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600
    )
    assert straight.returncode == 0, straight.stdout + straight.stderr
    straight_s = time.perf_counter() - start

    out = tmp_path / "killed"
    log = open(tmp_path / "killed.log", "w")  # noqa: SIM115
    start = time.perf_counter()
    proc = subprocess.Popen(
        sweep_cmd(out), stdout=log, stderr=subprocess.STDOUT, env=env, cwd=tmp_path, start_new_session=True
    )
    killed = None
    try:
        deadline = time.monotonic() + 600
        while killed is None:  # a trial with a checkpoint and no final score: kill its worker
            assert proc.poll() is None, (
                "the sweep ended before a worker was killed:\n" + (tmp_path / "killed.log").read_text()
            )
            assert time.monotonic() < deadline, (tmp_path / "killed.log").read_text()
            for seed in (0, 1):
                run = out / "default" / f"seed_{seed}"
                if (run / "checkpoint.pt").is_file() and not (run / "evaluation.json").is_file():
                    worker = _trial_worker(proc.pid, f"default-seed_{seed}")
                    if worker is not None:
                        worker.kill()  # SIGKILL
                        killed = (seed, worker.pid, time.perf_counter() - start)
                        break
            time.sleep(0.2)
        rc = proc.wait(timeout=600)
    finally:
        if proc.poll() is None:
            _stop(proc)
        log.close()
    total_s = time.perf_counter() - start
    output = (tmp_path / "killed.log").read_text()
    assert rc == 0, output
    seed, pid, killed_after = killed
    other = 1 - seed
    assert f"trial default/seed_{seed} failed (its Ray worker died, pid {pid}); retry 1 of 2" in output, (
        output
    )
    assert f"trial default/seed_{seed} started again (retry 1 of 2)" in output, output
    assert f"trial default/seed_{seed} finished (resumed from its checkpoint)" in output, output
    assert f"trial default/seed_{other} finished (trained)" in output, output
    assert output.count("retry 1 of 2") == 2 and "retry 2" not in output, output  # one retry, of one trial
    for ray_text in ("Traceback", "raylet", "ActorDiedError", "WARNING", "ERROR"):
        assert ray_text not in output, output  # Ray's own output is in ray.log
    ray_log = (out / "ray.log").read_text()
    assert "ActorDiedError" in ray_log and "Trial task failed for trial default/seed_" in ray_log
    for k in (0, 1):
        same_run(tmp_path / "straight" / "default" / f"seed_{k}", out / "default" / f"seed_{k}")
    print(
        f"sweep of 2 tiny trials on a local Ray instance: uninterrupted {straight_s:.0f} s; seed_{seed}'s "
        f"worker killed after {killed_after:.0f} s, 1 retry, the sweep done in {total_s:.0f} s"
    )


def test_a_trial_that_still_fails_is_one_line_with_the_command_that_finishes_it(tmp_path, ray_cluster):
    """Both trials raise each time they run (a damaged evaluation.json): each runs --max-failures more
    times, then gets one line naming it and the --resume command; exit 1; Ray's tracebacks in ray.log."""
    plan = sw.plan_sweep(tmp_path / "sweep", stage="online", seeds=2, overrides=TINY)
    sw.write_sweep(plan)
    for seed in plan.seeds:
        plan.run_folder("default", seed).mkdir(parents=True)
        (plan.run_folder("default", seed) / "evaluation.json").write_text("{not json")
    address = ray_cluster["address"]
    command = f"flock sweep --resume --out {plan.root} --address {address}"
    for attempt in (1, 2):  # the second run restores Tune's errored trials: a new budget of retries
        res = subprocess.run(
            [sys.executable, "-m", "flock.cli", "sweep", "--resume", "--out", str(plan.root), "--max-failures",
             "1", "--address", address], capture_output=True, text=True, env=ray_cluster["env"],
            cwd=tmp_path, timeout=300,
        )  # fmt: skip
        output = res.stdout + res.stderr
        assert res.returncode == 1, output
        errors = sorted(line for line in output.splitlines() if line.startswith("flock: error:"))
        assert errors == [
            f"flock: error: trial default/seed_{seed} failed after 2 tries ({plan.run_folder('default', seed)}"
            f"/evaluation.json: not valid JSON; delete it to evaluate the run again); finish it with {command}"
            for seed in plan.seeds
        ], output
        for seed in plan.seeds:
            assert f"trial default/seed_{seed} started again (retry 1 of 1)" in output, output
        assert "Traceback" not in output and "Trial task failed" not in output, output
        ray_log = (plan.root / "ray.log").read_text()
        assert ray_log.count("Trial task failed for trial default/seed_0") == 2 * attempt, ray_log


def test_a_sweep_over_the_number_of_learners_trains_each_flock(tmp_path):
    """A grid over env.learners: each group's trials train and score with that many learners."""
    plan = sw.plan_sweep(
        tmp_path / "s", stage="online", grid=["env.learners=1,3"], seeds=1, overrides=[*TINY, "online.steps=120"]
    )
    for group, k in (("env.learners=1", 1), ("env.learners=3", 3)):
        sw.run_trial(plan, group, 0)
        evaluation = json.loads((plan.run_folder(group, 0) / "evaluation.json").read_text())
        assert evaluation.get("learners", 1) == k
        assert ("flock_polarization" in evaluation) == (k > 1)
