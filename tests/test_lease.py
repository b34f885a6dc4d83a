"""One writer per job (hilma/run/lease.py) and one MLflow run per job (hilma/tracking.py Run.reopen / resumed_at):
the lease's record, takeover and races on real files and processes; execute_job waiting for, using and taking
over another process's job; a reopened run's metrics; two concurrent `hilma run`s; a kill -9 drill."""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from mlflow.tracking import MlflowClient

from conftest import ROOT, SPECS
from hilma.compile import compile_experiment
from hilma.run import lease as lease_mod
from hilma.run.lease import EXPIRY_S, LEASE_FILE, FileLeaseStore, Heartbeat, Lease, this_machine
from hilma.spec.catalog import load_experiment
from hilma.tracking import Run, default_tracking_uri, delete_metrics_after

TINY_STAND = "name: tiny_stand\nseed: 0\nstages:\n  - {name: stand, kind: stand, duration_s: 0.5, num_envs: 2}\n"


def _record(pid: int, *, host: str | None = None, expires_in: float = 30.0, started: float | None = None,
            lease_id: str = "theirs") -> dict:
    """A lease record as another process writes it: by default on this machine, live for `expires_in` s."""
    me = this_machine()
    if host is not None:
        me = {"host": host, "boot_id": "another-boot", "pid_ns": "pid:[1]"}
    now = time.time()
    if started is None:
        try:
            started = psutil.Process(pid).create_time()
        except psutil.NoSuchProcess:
            started = now - 100
    return {**me, "lease_id": lease_id, "pid": pid, "pid_started": started, "acquired_at": now - 5,
            "renewed_at": now, "expires_at": now + expires_in, "what": "job elsewhere"}


def _plant(job_dir: Path, record: dict) -> None:
    job_dir.mkdir(parents=True, exist_ok=True)
    (job_dir / LEASE_FILE).write_text(json.dumps(record))


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


@pytest.fixture
def live_process():
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    yield p
    p.kill()
    p.wait()


# ---------------------------------------------------------------- the lease


def test_acquire_renew_release_and_what_the_record_holds(tmp_path):
    lease = Lease.for_job(tmp_path, what="job stand abc")
    got = lease.acquire()
    assert got.acquired and got.holder is None and lease.held
    rec = json.loads((tmp_path / LEASE_FILE).read_text())
    assert rec["host"] == socket.gethostname() and rec["pid"] == os.getpid() and rec["lease_id"] == lease.lease_id
    assert rec["pid_started"] == pytest.approx(psutil.Process().create_time())
    assert rec["expires_at"] - rec["renewed_at"] == pytest.approx(EXPIRY_S) and rec["what"] == "job stand abc"
    time.sleep(0.05)
    assert lease.renew()
    again = json.loads((tmp_path / LEASE_FILE).read_text())
    assert again["expires_at"] > rec["expires_at"] and again["acquired_at"] == rec["acquired_at"]
    lease.release()
    assert not (tmp_path / LEASE_FILE).exists() and not lease.held
    assert not [p for p in tmp_path.iterdir()]  # no temporary files left behind


def test_a_live_holder_on_this_machine_keeps_it_until_its_pid_dies(tmp_path, live_process):
    _plant(tmp_path, _record(live_process.pid))
    mine = Lease.for_job(tmp_path)
    got = mine.acquire()
    assert not got.acquired and got.holder.pid == live_process.pid
    assert got.holder.describe() == f"host {socket.gethostname()} pid {live_process.pid}"
    live_process.kill()
    live_process.wait()
    got = mine.acquire()  # its lease has not expired, but its pid is gone: taken over at once
    assert got.acquired and got.holder.pid == live_process.pid and got.dead_because == f"pid {live_process.pid} is gone"
    assert json.loads((tmp_path / LEASE_FILE).read_text())["lease_id"] == mine.lease_id


def test_a_reused_pid_is_not_the_holder(tmp_path, live_process):
    _plant(tmp_path, _record(live_process.pid, started=psutil.Process(live_process.pid).create_time() - 50))
    got = Lease.for_job(tmp_path).acquire()
    assert got.acquired and got.dead_because == f"pid {live_process.pid} is another process now"


def test_another_machines_lease_lives_until_it_expires(tmp_path):
    dead = _dead_pid()  # a pid that means nothing here: on another machine only the expiry tells
    _plant(tmp_path, _record(dead, host="elsewhere", expires_in=30))
    got = Lease.for_job(tmp_path).acquire()
    assert not got.acquired and got.holder.describe() == f"host elsewhere pid {dead}"
    _plant(tmp_path, _record(dead, host="elsewhere", expires_in=-5))
    got = Lease.for_job(tmp_path).acquire()
    assert got.acquired and got.dead_because.startswith("its lease expired 5 s ago")


def test_same_host_name_on_another_boot_or_pid_namespace_is_another_machine(tmp_path):
    rec = _record(_dead_pid())
    for field, value in (("boot_id", "other-boot"), ("pid_ns", "pid:[42]")):
        _plant(tmp_path, {**rec, field: value})
        assert not Lease.for_job(tmp_path).acquire().acquired  # its pid cannot be checked from here


def test_a_damaged_lease_counts_as_held_until_it_is_old(tmp_path):
    (tmp_path / LEASE_FILE).write_text("{not json")
    assert not Lease.for_job(tmp_path).acquire().acquired
    old = time.time() - EXPIRY_S - 1
    os.utime(tmp_path / LEASE_FILE, (old, old))
    got = Lease.for_job(tmp_path).acquire()
    assert got.acquired and got.dead_because.startswith("its lease expired")


def test_a_lease_taken_over_is_lost_to_its_old_holder(tmp_path):
    stalled = Lease(FileLeaseStore(tmp_path / LEASE_FILE), expiry_s=0.2)
    assert stalled.acquire().acquired
    time.sleep(0.3)  # it did not renew in time
    taker = Lease.for_job(tmp_path)
    got = taker.acquire()
    assert got.acquired and got.dead_because.startswith("its lease expired")
    said = []
    beat = Heartbeat(stalled, said.append)
    assert not beat.renew() and beat.lost and not stalled.held
    assert said == [f"lease lost: taken over by host {socket.gethostname()} pid {os.getpid()} after it expired "
                    f"(this process stalled for over {EXPIRY_S:.0f} s)"]
    stalled.release()  # releases nothing of the taker's
    assert json.loads((tmp_path / LEASE_FILE).read_text())["lease_id"] == taker.lease_id
    assert taker.renew()


def test_the_heartbeat_renews_the_lease(tmp_path):
    lease = Lease.for_job(tmp_path)
    lease.acquire()
    first = json.loads((tmp_path / LEASE_FILE).read_text())["renewed_at"]
    with Heartbeat(lease, every_s=0.1) as beat:
        time.sleep(0.45)
    assert not beat.lost
    assert json.loads((tmp_path / LEASE_FILE).read_text())["renewed_at"] > first + 0.2


def _race(job_dir: str, barrier, out) -> None:
    barrier.wait()
    got = Lease.for_job(Path(job_dir)).acquire()
    out.put(got.acquired)
    time.sleep(1.0)  # hold it (alive) while the others look


@pytest.mark.parametrize("planted", ["none", "stale"])
def test_of_many_processes_racing_for_a_lease_one_wins(tmp_path, planted):
    if planted == "stale":
        _plant(tmp_path, _record(_dead_pid()))
    ctx = multiprocessing.get_context("fork")
    barrier, out = ctx.Barrier(6), ctx.Queue()
    procs = [ctx.Process(target=_race, args=(str(tmp_path), barrier, out)) for _ in range(6)]
    for p in procs:
        p.start()
    won = [out.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    assert sorted(won) == [False] * 5 + [True]


# ---------------------------------------------------------------- execute_job: wait, use, take over


@pytest.fixture
def tiny_job(tmp_path, write):
    import torch

    exp, suites = load_experiment(write("tiny_stand.yaml", TINY_STAND))
    job = compile_experiment(exp, suites).job("stand")
    art = tmp_path / "art"
    threads = torch.get_num_threads()
    yield job, art, art / "jobs" / job.hash, default_tracking_uri(art)
    torch.set_num_threads(threads)  # execute_job sets them for its job


def _execute(job, art, uri):
    from hilma.run.scheduler import execute_job

    return execute_job(job, str(art), uri, "tiny_stand", None, 1.0, 1)


def _job_runs(uri: str, job_hash: str) -> list:
    c = MlflowClient(uri)
    exps = [e.experiment_id for e in c.search_experiments()]
    return [r for r in c.search_runs(exps) if r.data.tags.get("hilma.spec_hash") == job_hash
            and r.data.tags.get("hilma.job_kind") != "experiment"]


def test_execute_job_takes_over_a_dead_pids_lease_at_once(tiny_job, capsys):
    job, art, job_dir, uri = tiny_job
    dead = _dead_pid()
    _plant(job_dir, _record(dead, expires_in=50))
    started = time.time()
    res = _execute(job, art, uri)
    out = capsys.readouterr().out
    assert time.time() - started < 30 and res.status == "completed"
    assert f"[stand] took over from host {socket.gethostname()} pid {dead} (pid {dead} is gone); resuming" in out
    assert "waiting" not in out
    assert not (job_dir / LEASE_FILE).exists()  # released once the job completed
    assert len((job_dir / "attempts.log").read_text().splitlines()) == 1


def test_execute_job_waits_for_another_machines_lease_then_takes_it_over(tiny_job, capsys, monkeypatch):
    job, art, job_dir, uri = tiny_job
    monkeypatch.setattr(lease_mod, "WAIT_POLL_S", 0.2)
    monkeypatch.setattr(lease_mod, "WAIT_REPORT_S", 1.0)
    _plant(job_dir, _record(4242, host="elsewhere", expires_in=3.0))
    started = time.time()
    res = _execute(job, art, uri)
    out = capsys.readouterr().out
    assert time.time() - started >= 3.0 and res.status == "completed"
    lines = out.splitlines()
    waiting = [ln for ln in lines if "waiting: another process runs this job" in ln]
    assert len(waiting) == 1 and "(host elsewhere pid 4242, since " in waiting[0]
    assert any(ln.startswith("[stand] still waiting for host elsewhere pid 4242: ") and "no checkpoint yet" in ln
               for ln in lines)
    assert "[stand] took over from host elsewhere pid 4242 (its lease expired " in out


def test_execute_job_uses_the_result_of_the_process_it_waited_for(tiny_job, capsys, monkeypatch):
    job, art, job_dir, uri = tiny_job
    monkeypatch.setattr(lease_mod, "WAIT_POLL_S", 0.2)
    job_dir.mkdir(parents=True)
    result = {"job": "stand", "kind": "stand", "hash": job.hash, "status": "completed", "summary": "by the other"}
    other = subprocess.Popen([sys.executable, "-c", f"""
import json, sys, time
from pathlib import Path
from hilma.run.lease import Lease
lease = Lease.for_job(Path({str(job_dir)!r}))
assert lease.acquire().acquired
print("held", flush=True)
time.sleep(2.0)
Path({str(job_dir / "result.json")!r}).write_text(json.dumps({result!r}))
lease.release()
"""], stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert other.stdout.readline().strip() == "held"
        res = _execute(job, art, uri)
    finally:
        other.wait(timeout=60)
    out = capsys.readouterr().out
    assert res.summary == "by the other" and res.dir == str(job_dir)
    assert f"(host {socket.gethostname()} pid {other.pid}, since " in out
    assert f"[stand] completed by host {socket.gethostname()} pid {other.pid} while this run waited" in out
    assert not (job_dir / "attempts.log").exists() and _job_runs(uri, job.hash) == []  # nothing ran here


def test_stale_runs_are_marked_killed_and_live_ones_are_left(tiny_job, live_process):
    from hilma.run.scheduler import _driver_lease_path, _mark_stale_runs
    from hilma.store import ArtifactStore

    job, art, job_dir, uri = tiny_job
    root = str(art.resolve())
    exp_dir = art / "experiments" / "tiny_stand"
    own = Run.create(uri, "tiny_stand", art, "tiny_stand", {"hilma.job_kind": "experiment", "hilma.artifacts": root})
    job_tags = {"hilma.spec_hash": job.hash, "hilma.job_kind": "stand", "hilma.job_dir": str(art.resolve() / "jobs" /
                                                                                               job.hash)}
    held = Run.create(uri, "tiny_stand", art, "stand", job_tags)
    elsewhere = Run.create(uri, "tiny_stand", art, "stand", {**job_tags, "hilma.job_dir": "/other/root/jobs/x"})
    dead_parent = Run.create(uri, "tiny_stand", art, "tiny_stand", {"hilma.job_kind": "experiment",
                                                                   "hilma.artifacts": root})
    live_parent = Run.create(uri, "tiny_stand", art, "tiny_stand", {"hilma.job_kind": "experiment",
                                                                   "hilma.artifacts": root})
    young_parent = Run.create(uri, "tiny_stand", art, "tiny_stand", {"hilma.job_kind": "experiment",
                                                                    "hilma.artifacts": root})
    _plant(job_dir, _record(live_process.pid))
    dead = _dead_pid()
    for run, pid in ((dead_parent, dead), (live_parent, live_process.pid)):
        path = _driver_lease_path(exp_dir, run.run_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(_record(pid)))
    said = []

    def mark():
        _mark_stale_runs(uri, [job], ArtifactStore(root), exp_dir, root, own.run_id, said.append)
        return {r: MlflowClient(uri).get_run(r.run_id).info.status
                for r in (own, held, elsewhere, dead_parent, live_parent, young_parent)}

    status = mark()
    assert status[dead_parent] == "KILLED" and not _driver_lease_path(exp_dir, dead_parent.run_id).exists()
    assert all(status[r] == "RUNNING" for r in (own, held, elsewhere, live_parent, young_parent))
    assert said == [f"[run] MLflow parent run {dead_parent.run_id} of experiment tiny_stand was left RUNNING by host "
                    f"{socket.gethostname()} pid {dead} (pid {dead} is gone): marked KILLED"]
    live_process.kill()
    live_process.wait()
    status = mark()
    assert status[held] == "KILLED" and status[live_parent] == "KILLED"
    assert all(status[r] == "RUNNING" for r in (own, elsewhere, young_parent))
    tags = MlflowClient(uri).get_run(held.run_id).data.tags
    assert tags["hilma.killed_because"] == f"stale: pid {live_process.pid} is gone"


# ---------------------------------------------------------------- one MLflow run per job


def _history(uri: str, run_id: str, key: str) -> list[tuple[int, float]]:
    return sorted((m.step, m.value) for m in MlflowClient(uri).get_metric_history(run_id, key))


def test_a_reopened_run_drops_what_a_killed_attempt_logged_past_the_checkpoint(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    parent = Run.create(uri, "e", tmp_path, "parent", {})
    killed = Run.create(uri, "e", tmp_path, "job", {}, parent.run_id)
    for step in range(10):  # the killed attempt got to iteration 9; its checkpoint holds 0..4
        killed.metric("Loss/value", step, step)
    for seconds in (0, 3, 6, 9):  # rsl-rl's time axis: step = seconds trained
        killed.metric("Train/mean_reward/time", seconds, seconds)
    killed.flush()
    new_parent = Run.create(uri, "e", tmp_path, "parent", {})
    run = Run.reopen(uri, killed.run_id, new_parent.run_id)
    c = MlflowClient(uri)
    info = c.get_run(killed.run_id)
    assert info.info.status == "RUNNING" and info.data.tags["mlflow.parentRunId"] == new_parent.run_id
    assert info.data.tags["hilma.earlier_parent_run_ids"] == parent.run_id and info.data.tags["hilma.resumed"] == "1"
    run.resumed_at(4, time_s=5.5)
    assert _history(uri, run.run_id, "Loss/value") == [(s, float(s)) for s in range(5)]
    assert _history(uri, run.run_id, "Train/mean_reward/time") == [(0, 0.0), (3, 3.0)]
    assert c.get_run(run.run_id).data.metrics["Loss/value"] == 4.0  # latest_metrics recomputed
    for step in range(5, 8):
        run.metric("Loss/value", 100 + step, step)
    run.end()
    assert _history(uri, run.run_id, "Loss/value") == [(s, float(s)) for s in range(5)] + [(5, 105.0), (6, 106.0),
                                                                                           (7, 107.0)]
    info = c.get_run(run.run_id)
    assert info.info.status == "FINISHED" and info.data.metrics["Loss/value"] == 107.0


def test_a_reopened_run_that_restarts_from_scratch_keeps_nothing_and_a_failed_one_keeps_all(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    first = Run.create(uri, "e", tmp_path, "job", {})
    for step in range(4):
        first.metric("stand/trunk_height_m", 0.3, step)
    first.flush()
    failed = Run.reopen(uri, first.run_id)
    failed.end("FAILED")  # failed before saying where it resumes: the next attempt decides
    assert len(_history(uri, first.run_id, "stand/trunk_height_m")) == 4
    again = Run.reopen(uri, first.run_id)  # never says where it resumes: from scratch
    again.metric("stand/trunk_height_m", 0.25, 0)
    again.end()
    assert _history(uri, first.run_id, "stand/trunk_height_m") == [(0, 0.25)]
    assert delete_metrics_after(uri, first.run_id, 0) == 0


def test_a_store_that_cannot_delete_metric_points_keeps_one_point_per_step_and_says_so(tmp_path, monkeypatch,
                                                                                      capsys):
    """An MLflow server or a file store has no way to delete points: the killed attempt's points past the
    checkpoint stay, and the resumed attempt (which computes the same values again) sends only later steps."""
    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    uri = (tmp_path / "mlruns").as_uri()
    first = Run.create(uri, "e", tmp_path, "job", {})
    first.metric("Loss/value", 1.0, 0)
    first.metric("Loss/value", 2.0, 1)
    first.flush()
    assert delete_metrics_after(uri, first.run_id, 0) is None
    run = Run.reopen(uri, first.run_id)
    run.resumed_at(0)
    run.metric("Loss/value", 2.0, 1)  # the checkpoint held step 0: step 1 again, then a new one
    run.metric("Loss/value", 4.0, 2)
    run.end()
    assert _history(uri, first.run_id, "Loss/value") == [(0, 1.0), (1, 2.0), (2, 4.0)]
    assert MlflowClient(uri).get_run(first.run_id).data.tags["hilma.metrics_of_killed_attempt_after_step"] == "0"
    out = capsys.readouterr().out
    assert "metric points cannot be deleted" in out and "only past them (up to step 1)" in out


# ---------------------------------------------------------------- real `hilma run`s


def _hilma_popen(*args, env=None, **kw) -> subprocess.Popen:
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT), **(env or {})}
    return subprocess.Popen([sys.executable, "-m", "hilma", *map(str, args)], cwd=ROOT, env=full_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


def _clean(output: str) -> list[str]:
    """Output lines without Ray's worker prefix and colour codes."""
    import re

    return [re.sub(r"^(\x1b\[\d+m)?\([^)]*pid=\d+\)(\x1b\[0m)? ", "", ln) for ln in output.splitlines()]


# ~15 s of stepping: the two runs start together, and the second must find the first still at it
CONCURRENT_STAND = "name: busy_stand\nseed: 0\nstages:\n  - {name: stand, kind: stand, duration_s: 50.0, num_envs: 32}\n"


@pytest.mark.slow  # run by .ci/run after the default tests
def test_two_concurrent_runs_of_one_spec_train_its_job_once(tmp_path, write):
    spec = write("busy_stand.yaml", CONCURRENT_STAND)
    art = tmp_path / "art"
    exp, suites = load_experiment(spec)
    h = compile_experiment(exp, suites).job("stand").hash
    procs = [_hilma_popen("run", spec, "--artifacts", art) for _ in range(2)]
    outs = []
    try:
        for p in procs:
            outs.append(p.communicate(timeout=500)[0])
    finally:
        for p in procs:
            p.kill()
    assert [p.returncode for p in procs] == [0, 0], "\n=====\n".join(o[-3000:] for o in outs)
    attempts = (art / "jobs" / h / "attempts.log").read_text().splitlines()
    assert len(attempts) == 1, attempts  # trained once
    trainer = int(attempts[0].split("pid=")[1])
    lines = [_clean(o) for o in outs]
    waiters = [i for i, ls in enumerate(lines) if any("waiting: another process runs this job" in ln for ln in ls)]
    assert len(waiters) == 1, "the second run did not arrive while the first trained:\n" + "\n=====\n".join(outs)
    waiter = lines[waiters[0]]
    host = socket.gethostname()
    assert any(ln.startswith(f"[stand] waiting: another process runs this job (host {host} pid {trainer}, since ")
               for ln in waiter)
    # (its last line, "completed by ... while this run waited", may still be on its way from Ray's log monitor
    # when the driver exits: test_execute_job_uses_the_result_of_the_process_it_waited_for checks it)
    # both report the one result: the same [done] line and the same summary
    done = [[ln for ln in ls if ln.startswith(("[done] stand", "stand: trunk height"))] for ls in lines]
    assert len(done[0]) == 2 and done[0] == done[1], done
    runs = _job_runs(default_tracking_uri(art), h)
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"
    result = json.loads((art / "jobs" / h / "result.json").read_text())
    assert result["mlflow_run_id"] == runs[0].info.run_id
    assert not (art / "jobs" / h / LEASE_FILE).exists()


KILL_DRILL = ["--set", "stages.controller.budget.num_envs=16", "--set", "stages.controller.algorithm.num_steps_per_env=24",
              "--set", "stages.controller.eval_suite=null", "--set", "stages.controller.budget.checkpoint_every=5",
              "--set", "stages.controller.budget.iterations=30"]
EVERY_ITERATION = ("Loss/value", "Loss/surrogate", "Loss/entropy", "Loss/learning_rate", "Policy/mean_std",
                   "Perf/total_fps")


def _max_step(db: Path, key: str) -> int:
    if not db.exists():
        return -1
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30) as c:
        try:
            row = c.execute("SELECT max(step) FROM metrics WHERE key = ?", (key,)).fetchone()
        except sqlite3.OperationalError:  # tables not created yet
            return -1
    return -1 if row[0] is None else int(row[0])


def kill_hilma_run(proc: subprocess.Popen, job_dir: Path) -> tuple[int, str]:
    """SIGKILL a `hilma run` (started with start_new_session): its process group (driver, Ray), and the Ray worker
    running the job (Ray starts workers in a group of their own: it would go on training until it notices that Ray
    is gone); waits for the worker to be gone. Returns (the worker's pid or -1, the run's output)."""
    os.killpg(proc.pid, signal.SIGKILL)
    attempts = job_dir / "attempts.log"
    worker = int(attempts.read_text().split("pid=")[1].split()[0]) if attempts.exists() else -1
    with contextlib.suppress(ProcessLookupError):
        if worker > 0:
            os.kill(worker, signal.SIGKILL)
    output = proc.communicate()[0]
    if worker > 0:
        with contextlib.suppress(psutil.NoSuchProcess):
            psutil.Process(worker).wait(timeout=30)
    return worker, output


def _latest_checkpoint_step(ckpt_dir: Path) -> int:
    steps = [int(p.stem.split("_")[1]) for p in ckpt_dir.glob("model_*.pt")] if ckpt_dir.is_dir() else []
    return max(steps, default=-1)


@pytest.mark.slow  # run by .ci/run after the default tests
def test_kill_9_mid_training_then_the_same_command_continues_one_mlflow_run(tmp_path):
    spec = SPECS / "controller" / "go1_trot.yaml"
    art = tmp_path / "art"
    exp, suites = load_experiment(spec, [a for a in KILL_DRILL if a != "--set"])
    h = compile_experiment(exp, suites).job("controller").hash
    job_dir, db = art / "jobs" / h, art / "mlflow.db"
    env = {"HILMA_MLFLOW_FLUSH_S": "0.5"}  # the killed attempt logs past its checkpoint before it dies
    proc = _hilma_popen("run", spec, *KILL_DRILL, "--artifacts", art, env=env, start_new_session=True)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None:
            ck = _latest_checkpoint_step(job_dir / "checkpoints")
            if ck >= 0 and _max_step(db, "Loss/value") > ck:
                break
            time.sleep(0.05)
    finally:
        worker, killed_output = kill_hilma_run(proc, job_dir)
    assert worker > 0, killed_output[-3000:]
    assert not (job_dir / "result.json").exists(), killed_output[-3000:]
    ck = _latest_checkpoint_step(job_dir / "checkpoints")
    logged = _max_step(db, "Loss/value")
    assert 0 <= ck < logged < 29, (ck, logged)  # the killed attempt logged iterations its checkpoint does not hold
    run_id = json.loads((job_dir / "mlflow_run.json").read_text())["run_id"]

    again = _hilma_popen("run", spec, *KILL_DRILL, "--artifacts", art, env=env)
    out = again.communicate(timeout=500)[0]
    assert again.returncode == 0, out[-3000:]
    lines = _clean(out)
    assert f"[controller] resuming from model_{ck}.pt at iteration {ck + 1}" in lines, out
    assert f"[controller] continuing its MLflow run {run_id}" in lines
    assert any(ln.startswith(f"[run] MLflow run {run_id} of job controller ({h}) was left RUNNING by host ")
               and ln.endswith(f"pid {worker} (pid {worker} is gone): marked KILLED") for ln in lines), out[-3000:]
    assert any(ln.startswith("[run] MLflow parent run ") and ln.endswith("marked KILLED") for ln in lines)

    uri = default_tracking_uri(art)
    runs = _job_runs(uri, h)
    assert [r.info.run_id for r in runs] == [run_id] and runs[0].info.status == "FINISHED"
    assert json.loads((job_dir / "result.json").read_text())["mlflow_run_id"] == run_id
    c = MlflowClient(uri)
    for key in EVERY_ITERATION:  # one value per iteration 0..29: continuous, no duplicates
        hist = c.get_metric_history(run_id, key)
        assert sorted(m.step for m in hist) == list(range(30)), (key, sorted(m.step for m in hist))
        last = max(hist, key=lambda m: m.step)
        assert runs[0].data.metrics[key] == last.value  # the run's latest values are the resumed ones
    for key in [k for k in runs[0].data.metrics if k.endswith("/time")]:  # rsl-rl's time axis goes on, too
        steps = [m.step for m in sorted(c.get_metric_history(run_id, key), key=lambda m: m.timestamp)]
        assert steps == sorted(steps), (key, steps)
    exps = [e.experiment_id for e in c.search_experiments()]
    assert [r.info.run_id for r in c.search_runs(exps) if r.info.status == "RUNNING"] == []
    parents = [r for r in c.search_runs(exps) if r.data.tags.get("hilma.job_kind") == "experiment"]
    assert sorted(r.info.status for r in parents) == ["FINISHED", "KILLED"]
    assert runs[0].data.tags["mlflow.parentRunId"] == [r for r in parents if r.info.status == "FINISHED"][0].info.run_id


@pytest.mark.slow  # run by .ci/run after the default tests
def test_sigterm_stops_a_run_in_one_line_and_the_next_run_resumes(tmp_path):
    """`kill PID` (SIGTERM) to a `hilma run`: the interrupted-run line, the experiment's MLflow run KILLED, exit 143,
    no traceback (Ray's own handler made it a sys.exit with Ray's shutdown errors); the job resumes after."""
    spec = SPECS / "controller" / "go1_trot.yaml"
    art = tmp_path / "art"
    exp, suites = load_experiment(spec, [a for a in KILL_DRILL if a != "--set"])
    job_dir = art / "jobs" / compile_experiment(exp, suites).job("controller").hash
    proc = _hilma_popen("run", spec, *KILL_DRILL, "--artifacts", art, start_new_session=True)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None and _latest_checkpoint_step(job_dir / "checkpoints") < 0:
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)  # the driver only, as `kill PID` does
        out = proc.communicate(timeout=120)[0]
    finally:
        if proc.poll() is None:
            kill_hilma_run(proc, job_dir)
    assert proc.returncode == 128 + signal.SIGTERM, out[-3000:]
    lines = _clean(out)
    assert "[run] interrupted: completed jobs and checkpoints are kept; run again to resume" in lines, out[-3000:]
    assert "Traceback" not in out, out[-3000:]
    c = MlflowClient(default_tracking_uri(art))
    parents = [r for r in c.search_runs([e.experiment_id for e in c.search_experiments()])
               if r.data.tags.get("hilma.job_kind") == "experiment"]
    assert [r.info.status for r in parents] == ["KILLED"]
    ck = _latest_checkpoint_step(job_dir / "checkpoints")
    again = _hilma_popen("run", spec, *KILL_DRILL, "--artifacts", art)
    out = again.communicate(timeout=500)[0]
    assert again.returncode == 0, out[-3000:]
    assert f"[controller] resuming from model_{ck}.pt at iteration {ck + 1}" in _clean(out), out[-3000:]
