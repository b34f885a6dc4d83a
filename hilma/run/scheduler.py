"""Runs a JobGraph on Ray: one task per job, started when its inputs finish; cache, retries, MLflow runs."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import time
import traceback
from pathlib import Path
from typing import Any

from hilma.compile.graph import Job, JobGraph
from hilma import progress
from hilma.errors import HilmaJobError, HilmaUserError, choices
from hilma import tracking
from hilma.run.capacity import Where, check_capacity, local_machine, ray_machine
from hilma.run.executors import check_buildable, executor_for
from hilma.run import cached_runs, park
from hilma.run import sweep as sweep_runs
from hilma.mirror import open_store, staging_root
from hilma.run.lease import EXPIRY_S, Heartbeat, Lease, LeaseStore, acquire_waiting, lease_store
from hilma.store import RESULT_FILE, ArtifactStore, JobResult
from hilma.storage import atomic_write_json, read_json
from hilma.spec.runner import ArtifactStoreSpec, RunnerSpec, threads_for


ERROR_LOG = "error.log"  # a failed attempt's traceback, next to attempts.log
ATTEMPTS_LOG = "attempts.log"  # one line per attempt: `TIME host=HOST node=RAY_NODE pid=PID`
MLFLOW_RUN_FILE = "mlflow_run.json"  # the job's one MLflow run: a resumed job goes on logging into it


def _job_tags(job: Job, experiment: str, commit: str, job_url: str) -> dict[str, str]:
    return {tracking.KIND_TAG: "job", "hilma.spec_hash": job.hash, "hilma.job_kind": job.kind, "hilma.job": job.name,
            "hilma.experiment": experiment, "hilma.git_commit": commit, "hilma.smoke": str(job.spec.smoke),
            "hilma.job_dir": job_url, **sweep_runs.job_tags(job)}


class LeaseLost(RuntimeError):
    """This job's lease was taken over while it ran (it stalled past the lease's expiry): its result is not
    written, the process that took it over writes its own."""


def _checkpoint_progress(store: ArtifactStore, job_hash: str) -> str:
    """What a waiter can say of the job it waits for: its latest checkpoint and how old it is."""
    found = store.latest_checkpoint(job_hash)
    if found is None:
        return "; no checkpoint yet"
    return f"; its latest checkpoint: {found[0]}, {found[1]:.0f} s old"


def _open_run(job: Job, job_dir: Path, store: ArtifactStore, tracking_uri: str, experiment: str,
              parent_run_id: str | None, commit: str, say) -> "tracking.Run":
    """The job's one MLflow run: the one recorded in its folder (a resumed job), RUNNING again, or a new one,
    recorded there before the job computes anything."""
    record = read_json(job_dir / MLFLOW_RUN_FILE)
    tags = _job_tags(job, experiment, commit, store.job_url(job.hash))
    if isinstance(record, dict) and record.get("tracking_uri") == tracking_uri and record.get("run_id"):
        run = tracking.Run.reopen(tracking_uri, str(record["run_id"]), parent_run_id)
        if run is not None:
            run.set_tags(tags)  # this attempt's commit and experiment
            say(f"continuing its MLflow run {run.run_id}")
            park.adopt_parked_metrics(run, job_dir, say)
            return run
    run = tracking.Run.create(tracking_uri, experiment, store.root, cached_runs.job_run_name(job), tags,
                              parent_run_id)
    atomic_write_json(job_dir / MLFLOW_RUN_FILE, {"run_id": run.run_id, "tracking_uri": tracking_uri,
                                                  "experiment": experiment, "created": time.time()})
    park.adopt_parked_metrics(run, job_dir, say)
    return run


def job_store(store_root: str, artifact_store: ArtifactStoreSpec | None) -> ArtifactStore:
    """Where a job works: with an object store, this node's staging folder mirrored to it; else `store_root`
    (the run's artifacts folder, or the shared folder a profile names)."""
    if artifact_store is not None and artifact_store.is_object_store:
        return open_store(artifact_store, staging_root(artifact_store))
    return ArtifactStore(store_root)


def _node_id() -> str:
    try:
        import ray

        if ray.is_initialized():
            return ray.get_runtime_context().get_node_id()
    except Exception:  # noqa: BLE001 - outside Ray: no node
        pass
    return "-"


def execute_job(job: Job, store_root: str, tracking_uri: str, experiment: str, parent_run_id: str | None,
                num_cpus: float, torch_threads: int, *input_results: JobResult,
                artifact_store: ArtifactStoreSpec | None = None) -> JobResult:
    """Body of one job (runs inside a Ray worker, or inline). One writer per job: it first takes the job's lease
    (hilma/run/lease.py), waiting while another live process holds it; if that process completed the job
    meanwhile, its result is this one's. With an object store (`artifact_store`) it works in this node's staging
    folder: the store's copy of its folder first (its checkpoints: where it resumes), its inputs pulled by hash,
    each checkpoint pushed as it is written (hilma/mirror.py)."""
    store = job_store(store_root, artifact_store)
    job_dir = store.job_dir(job.hash)
    job_dir.mkdir(parents=True, exist_ok=True)

    def say(message: str) -> None:
        print(f"[{job.name}] {message}", flush=True)

    lease = Lease.for_store_job(store, job.hash, what=f"job {job.name} {job.hash} of experiment {experiment}")
    got = acquire_waiting(lease, say, progress=lambda: _checkpoint_progress(store, job.hash))
    try:
        done = store.completed(job.hash)
        if done is not None:
            if got.waited_on is not None:
                say(f"completed by {got.waited_on.describe()} while this run waited ({got.waited_s:.0f} s): using "
                    "its result")
            else:  # e.g. a Ray retry of an attempt that died after writing it
                say("already completed by an earlier attempt: using its result")
            return done
        if got.holder is not None:
            say(f"took over from {got.holder.describe()} ({got.dead_because}); resuming from its checkpoints")
        store.stage_job(job.hash)
        inputs = [store.fetch(r) for r in input_results]
        with Heartbeat(lease, say) as beat, store.syncing(job.hash):
            return _run_job(job, store, job_dir, tracking_uri, experiment, parent_run_id, num_cpus,
                            torch_threads, inputs, beat, say)
    finally:
        lease.release()


def _record_attempt(store: ArtifactStore, job_dir: Path, say) -> int:
    """Append this attempt to attempts.log (in the store at once), and say which earlier attempt it follows;
    its number."""
    path = job_dir / ATTEMPTS_LOG
    earlier = path.read_text().splitlines() if path.exists() else []
    node = _node_id()
    with open(path, "a") as f:  # one line per attempt: Ray retries show up here
        f.write(f"{time.time():.3f} host={socket.gethostname()} node={node} pid={os.getpid()}\n")
    store.push_file(path)
    if earlier:
        last = _attempt_fields(earlier[-1])
        say(f"attempt {len(earlier) + 1} (node {node[:12]}, pid {os.getpid()}): attempt {len(earlier)} (host "
            f"{last.get('host', '?')}, node {last.get('node', '?')[:12]}, pid {last.get('pid', '?')}) ended "
            "without a result")
    return len(earlier) + 1


def _attempt_fields(line: str) -> dict[str, str]:
    return dict(part.split("=", 1) for part in line.split()[1:] if "=" in part)


def _run_job(job: Job, store: ArtifactStore, job_dir: Path, tracking_uri: str, experiment: str,
             parent_run_id: str | None, num_cpus: float, torch_threads: int, input_results, beat: Heartbeat,
             say) -> JobResult:
    import torch

    from hilma.run.context import JobContext

    torch.set_num_threads(threads_for(torch_threads, num_cpus))
    atomic_write_json(job_dir / "spec.json", job.spec.dump())
    park.unpark(job_dir, job.hash, say)  # a job parked on another machine goes on from its parked checkpoint
    attempt = _record_attempt(store, job_dir, say)
    commit = tracking.git_commit()
    run = _open_run(job, job_dir, store, tracking_uri, experiment, parent_run_id, commit, say)
    run.log_params(cached_runs.job_params(job))
    run.artifact(job_dir / "spec.json")
    ctx = JobContext(job=job, dir=job_dir, inputs=dict(zip(job.input_names, input_results)), run=run,
                     num_cpus=num_cpus, artifact_store=store)
    started = time.time()
    try:
        result = executor_for(job)(ctx)
        if not beat.renew():
            raise LeaseLost(f"job {job.name} ({job.hash}): its lease was taken over while it ran; its result is "
                            "left to the process that took it over")
    except LeaseLost:
        raise  # the run is the new holder's now: leave it alone
    except BaseException as exc:
        if not isinstance(exc, HilmaUserError):
            with open(job_dir / ERROR_LOG, "a") as f:
                f.write(f"--- {time.strftime('%Y-%m-%dT%H:%M:%S%z')} pid={os.getpid()}\n{traceback.format_exc()}")
            with contextlib.suppress(OSError):  # the store may be what failed
                store.push_file(job_dir / ERROR_LOG)
        run.end("FAILED")
        raise
    result = JobResult.model_validate({
        **result, "job": job.name, "kind": job.kind, "hash": job.hash, "status": "completed",
        "wall_s": round(time.time() - started, 3), "git_commit": commit,
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "mlflow_run_id": run.run_id, "attempt": attempt})
    store.write_result(result)  # with an object store: the folder pushed, result.json last
    run.artifact(job_dir / "result.json")
    for name in [*result.artifacts, "checkpoints"]:
        run.artifact(job_dir / name, name if (job_dir / name).is_dir() else None)
    run.end()
    return result.model_copy(update={"dir": str(job_dir), "url": store.job_url(job.hash) if store.mirror else None})


# Ray 2.61 binds its gRPC servers (GCS, raylet, workers, agents), agent HTTP and metrics ports to loopback only
# when the node IP is loopback; otherwise to every interface or the machine's address. And it turns a loopback
# node IP (`_node_ip_address="127.0.0.1"`, `ray start --node-ip-address=127.0.0.1`, an address 127.0.0.1:PORT)
# into the machine's address, except where this flag is off, as it is on macOS and Windows
# (ray/_private/services.py: get_node_ip_address, resolve_ip_for_localhost). Its only other effect is to refuse
# `ray start --address` (a worker node joining), which a machine-local Ray never does.
_RAY_CLUSTER_FLAG = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


@contextlib.contextmanager
def _loopback_ray():
    """While Ray starts (or connects to a loopback head): node IP 127.0.0.1, so every listener is loopback."""
    from ray._private import ray_constants

    saved_env, saved_flag = os.environ.get(_RAY_CLUSTER_FLAG), ray_constants.ENABLE_RAY_CLUSTER
    os.environ[_RAY_CLUSTER_FLAG] = "0"  # Ray's processes read it when they import ray
    ray_constants.ENABLE_RAY_CLUSTER = False  # this process read it already
    try:
        yield
    finally:  # put back: a later ray.init in this process may be for a remote cluster
        ray_constants.ENABLE_RAY_CLUSTER = saved_flag
        if saved_env is None:
            os.environ.pop(_RAY_CLUSTER_FLAG, None)
        else:
            os.environ[_RAY_CLUSTER_FLAG] = saved_env


def _is_loopback(address: str) -> bool:
    import ipaddress

    host = address.split("://")[-1].rpartition(":")[0].strip("[]")
    try:
        return host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _init_ray(runner: RunnerSpec) -> None:
    import ray

    if ray.is_initialized():
        return
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    if runner.address:
        print(f"[run] connecting to Ray at {runner.address}...", flush=True)
        _check_reachable(runner)
        try:
            # A loopback head listens on loopback only; without this Ray would dial the external IP instead.
            with _loopback_ray() if _is_loopback(runner.address) else contextlib.nullcontext():
                ray.init(address=runner.address, log_to_driver=True)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise HilmaUserError(f"runner {runner.name}: cannot connect to Ray at {runner.address}: {exc}") from None
    else:
        # address="local": a fresh instance even where `ray start` left a cluster record (ray.init() would join
        # that cluster, or fail on a stale record, as a killed head leaves one). Loopback only, as Ray runs
        # without authentication (tests/test_loopback.py checks every listener).
        progress.share_with_workers()  # bars in the workers iff this terminal shows them
        t0 = time.time()
        print(f"[run] starting Ray (local, {runner.num_cpus or _machine_cpus()} CPUs)...", flush=True)
        with _loopback_ray():
            ray.init(address="local", num_cpus=runner.num_cpus, include_dashboard=False, log_to_driver=True,
                     object_store_memory=runner.object_store_memory_mb * 1024 * 1024)
        print(f"[run] Ray started in {time.time() - t0:.1f} s", flush=True)
    _stop_on_sigterm()


_STOP_SIGNAL = [int(signal.SIGINT)]  # what interrupted this run: SIGINT unless _stop_on_sigterm saw another


def stop_signal() -> int:
    """The signal that interrupted `hilma run` (its exit code is 128 + it, as a shell's)."""
    return _STOP_SIGNAL[0]


def _stop_on_sigterm() -> None:
    """SIGTERM (or SIGHUP) to `hilma run` stops it as Ctrl-C does: the experiment's run marked KILLED, one line,
    completed jobs and checkpoints kept. Ray's driver turns SIGTERM into sys.exit, which skipped that path and
    printed Ray's shutdown errors: replace its handler (after ray.init, which installs it). A signal the parent
    ignores (SIGHUP under nohup) stays ignored. The interrupt Ray's wait raises is its own (the signal number is
    kept aside)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return

    def on_signal(signum, _frame):
        _STOP_SIGNAL[0] = signum
        raise KeyboardInterrupt

    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, on_signal)


def _machine_cpus() -> int:
    try:  # what Ray itself will count (cgroup limits included)
        from ray._private.utils import get_num_cpus

        return int(get_num_cpus())
    except Exception:  # noqa: BLE001 - a private helper: fall back on the OS's count
        return os.cpu_count() or 1


def _publish_tables(results: dict[str, JobResult], store: ArtifactStore, exp_dir: Path, parent: "tracking.Run") -> None:
    """Copy each evaluation job's table next to the experiment record and onto the parent MLflow run."""
    for name, res in results.items():
        if res.table and store.mirror is not None:
            res = store.fetch(res)  # made on another node: its folder from the store
        for fname in ("table.md", "table.csv"):
            src = res.path / fname
            if res.table and src.exists():
                dst = exp_dir / (fname if name == "evaluate" else f"{name}_{fname}")
                dst.write_bytes(src.read_bytes())
                parent.artifact(dst)


def _check_reachable(runner: RunnerSpec) -> None:
    """Ray retries an unreachable address for minutes; say so at once instead."""
    import socket

    address = runner.address.split("://")[-1]
    if address == "auto":
        return
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=5):
            pass
    except (OSError, ValueError) as exc:
        raise HilmaUserError(f"runner {runner.name}: cannot connect to Ray at {runner.address}: {exc}") from None


def _cause(exc: BaseException) -> BaseException:
    return getattr(exc, "cause", None) or exc


def _named_jobs(option: str, wanted: tuple[str, ...], jobs: list[Job]) -> set[str]:
    """The jobs `wanted` names (a job, or a stage: its every sweep point); an unknown name is a user error."""
    names = [j.name for j in jobs]
    unknown = [r for r in wanted if r not in names and r not in {j.stage_name for j in jobs}]
    if unknown:
        raise HilmaUserError(f"{option}: no job named {', '.join(unknown)}" + choices(unknown[0], names, "jobs"))
    return {j.name for j in jobs if j.name in wanted or j.stage_name in wanted}


def plan(jobs: list[Job], store: ArtifactStore, force: bool = False, rerun: tuple[str, ...] = (),
         only: tuple[str, ...] = ()) -> tuple[dict[str, JobResult], list[Job], list[Job]]:
    """(cached results, jobs to run, jobs skipped: only cached jobs, or jobs `only` leaves out, need them).

    `rerun` names jobs to run again even if cached, and with them everything downstream. `only` names the
    jobs wanted (with what they need); by default every job that ends the graph is wanted.
    """
    again = _named_jobs("--rerun", rerun, jobs)
    targets = _named_jobs("--only", only, jobs) if only else None
    for j in jobs:
        if any(n in again for n in j.needs):
            again.add(j.name)
    cached: dict[str, JobResult] = {}
    for j in jobs:
        res = None if force or j.name in again else store.result(j.hash)
        if res is not None:
            cached[j.name] = res
    must_run: set[str] = set()
    for j in reversed(jobs):
        dependents = [d for d in jobs if j.name in d.needs]
        if targets is not None:
            wanted = j.name in targets or any(d.name in must_run for d in dependents)
        else:
            wanted = not dependents or any(d.name in must_run for d in dependents)
        if wanted and j.name not in cached:
            must_run.add(j.name)
    to_run = [j for j in jobs if j.name in must_run]
    skipped = [j for j in jobs if j.name not in cached and j.name not in must_run]
    return cached, to_run, skipped


def _set_aside_unreadable_results(jobs: list[Job], store: ArtifactStore, log) -> None:
    for job in jobs:
        moved = store.set_aside_unreadable_result(job.hash)
        if moved is not None:
            name = str(moved).rsplit("/", 1)[-1]
            log(f"{store.job_url(job.hash)}/{RESULT_FILE}: not readable JSON, kept as {name}; job {job.name} counts "
                "as not completed and runs again, resuming from its checkpoints")


def _check_fits(to_run: list[Job], jobs: list[Job], runner: RunnerSpec, experiment: str,
                spec_where: Where | None, runner_where: Where | None) -> None:
    """Each job fits where it runs, before anything starts: this machine (an embedded Ray, before starting
    it), then what the started Ray reports (its CPUs and GPUs; a cluster's memory)."""
    import ray

    known = {j.name: j for j in jobs}
    spec_where = spec_where or (lambda path: f"experiment {experiment}")
    if not runner.address:
        check_capacity(to_run, runner, local_machine(runner), known, spec_where, runner_where)
    _init_ray(runner)
    check_capacity(to_run, runner, ray_machine(ray, with_memory=bool(runner.address)), known, spec_where,
                   runner_where)


def run_graph(graph: JobGraph, artifacts: Path, runner: RunnerSpec, tracking_uri: str | None = None,
              force: bool = False, rerun: tuple[str, ...] = (), log=print, spec_where: Where | None = None,
              runner_where: Where | None = None, only: tuple[str, ...] = ()) -> dict[str, JobResult]:
    """Run every job of `graph` not already completed (by hash), in dependency order, on Ray.
    spec_where / runner_where: field path -> "FILE:LINE" of the experiment / runner profile, for error lines.
    With an object store in the runner profile (`artifact_store`), `artifacts` holds this run's records and its
    staged copies of the store's job folders."""
    runner_where = runner_where or (lambda path: f"runner {runner.name}")
    store = open_store(runner.artifact_store, artifacts)
    tracking_uri = _tracking_uri(tracking_uri, runner, artifacts, runner_where)
    if store.mirror is not None:
        store.mirror.objects.check(runner_where)
        if runner.address and not tracking.is_server(tracking_uri):
            log(f"[run] the MLflow store {tracking_uri} is local to this machine: jobs on other machines cannot "
                "log to it; give the runner profile a tracking_uri (an MLflow server) for a cluster of machines")
    artifacts.mkdir(parents=True, exist_ok=True)
    jobs = graph.topological()
    _set_aside_unreadable_results(jobs, store, log)
    cached, to_run, skipped = plan(jobs, store, force, rerun, only)
    check_buildable(to_run)
    if to_run:
        _check_fits(to_run, jobs, runner, graph.experiment, spec_where, runner_where)

    commit = tracking.git_commit()
    root = store.url
    log(f"[run] opening the MLflow store ({tracking_uri})")
    parent = tracking.Run.create(tracking_uri, graph.experiment, artifacts,
                                 f"{graph.experiment} @{graph.hash[:6]}" + (" smoke" if graph.smoke else ""),
                                 {tracking.KIND_TAG: "experiment", "hilma.spec_hash": graph.hash,
                                  "hilma.git_commit": commit,
                                  "hilma.smoke": str(graph.smoke), "hilma.job_kind": "experiment",
                                  "hilma.artifacts": root})
    points = sweep_runs.start_point_runs(graph, tracking_uri, artifacts, parent)  # {} outside a sweep
    exp_dir = store.experiment_dir(graph.experiment)
    # The parent run's lease: another `hilma run` marks a RUNNING parent KILLED only once this lease is dead.
    driver = Lease(_driver_lease(store, exp_dir, parent.run_id), what=f"hilma run of experiment {graph.experiment}")
    driver.acquire()
    try:
        with Heartbeat(driver, lambda m: log(f"[run] {m}")):
            _mark_stale_runs(tracking_uri, jobs, store, exp_dir, root, parent.run_id, log)
            return _run_jobs(graph, jobs, store, root, exp_dir, runner, tracking_uri, parent, points, commit,
                             cached, to_run, skipped, log)
    finally:
        driver.release()


def _tracking_uri(given: str | None, runner: RunnerSpec, artifacts: Path, runner_where: Where) -> str:
    """The MLflow store: --tracking-uri, else the profile's, else sqlite in the artifacts folder. A server that
    does not answer is one line naming where its URI came from."""
    uri = given or runner.tracking_uri or tracking.default_tracking_uri(artifacts)
    if tracking.is_server(uri):
        problem = tracking.server_problem(uri)
        if problem is not None:
            where = "--tracking-uri" if given else f"{runner_where(('tracking_uri',))}: tracking_uri"
            raise HilmaUserError(f"{where}: {uri}: {problem}")
    return uri


DRIVER_LEASES = "runs"  # <artifacts>/experiments/<name>/runs/<parent run id>.lease.json


def _driver_lease_path(exp_dir: Path, run_id: str) -> Path:
    return exp_dir / DRIVER_LEASES / f"{run_id}.lease.json"


def _driver_lease(store: ArtifactStore, exp_dir: Path, run_id: str) -> LeaseStore:
    """A parent run's lease: beside the job leases (with an object store, in it: a `hilma run` on another machine
    sharing the store and the tracking server sees it)."""
    return lease_store(store, f"experiments/{exp_dir.name}/{DRIVER_LEASES}/{run_id}.lease.json")


def _mark_stale_runs(tracking_uri: str, jobs: list[Job], store: ArtifactStore, exp_dir: Path, root: str,
                     own_parent: str, log) -> None:
    """Mark KILLED the runs a killed `hilma run` left RUNNING: its jobs' runs whose job lease no live process
    holds, and this experiment's parent runs whose driver lease is dead."""
    by_hash = {j.hash: j for j in jobs}
    try:
        running = tracking.running_runs(tracking_uri)
        own_experiment = tracking.client(tracking_uri).get_run(own_parent).info.experiment_id
    except Exception as exc:  # the store answers but not this: say so, go on
        log(f"[run] could not look for stale MLflow runs: {type(exc).__name__}: {exc}")
        return
    for r in running:
        run_id, tags = r.info.run_id, r.data.tags
        if run_id == own_parent:
            continue
        if tags.get("hilma.job_kind") == "experiment":
            if r.info.experiment_id != own_experiment or tags.get("hilma.artifacts", root) != root:
                continue
            lease = Lease(_driver_lease(store, exp_dir, run_id))
            holder = lease.holder()
            if holder is None and time.time() - r.info.start_time / 1000 < EXPIRY_S:
                continue  # just created by a run that is writing its lease now
            what = f"parent run {run_id} of experiment {r.info.run_name}"
        elif tags.get("hilma.spec_hash") in by_hash:
            job = by_hash[tags["hilma.spec_hash"]]
            job_url = store.job_url(job.hash)
            if tags.get("hilma.job_dir", job_url) != job_url:
                continue  # a job folder of another artifacts root sharing this tracking store
            lease = Lease.for_store_job(store, job.hash)
            holder = lease.holder()
            what = f"run {run_id} of job {job.name} ({job.hash})"
        elif tags.get(tracking.KIND_TAG) == tracking.EVALUATION:  # logged in one go: left RUNNING by a kill
            try:
                if tracking.client(tracking_uri).get_run(tags.get("mlflow.parentRunId", "")).info.status == "RUNNING":
                    continue  # what evaluates it is still at it
            except Exception:  # noqa: BLE001 - its parent is gone: it is stale too
                pass
            tracking.mark_killed(tracking_uri, run_id, "stale: its evaluating run had ended")
            log(f"[run] MLflow evaluation run {run_id} ({r.info.run_name}) was left RUNNING: marked KILLED")
            continue
        else:
            continue
        why = "no lease" if holder is None else holder.dead_because()
        if why is None:
            continue  # a live process runs it
        tracking.mark_killed(tracking_uri, run_id, f"stale: {why}")
        if tags.get("hilma.job_kind") == "experiment" and holder is not None:
            state = lease.store.read()
            if state is not None:
                lease.store.delete(state.version)
        by = "" if holder is None else f" by {holder.describe()}"
        log(f"[run] MLflow {what} was left RUNNING{by} ({why}): marked KILLED")


def _run_jobs(graph: JobGraph, jobs: list[Job], store: ArtifactStore, root: str, exp_dir: Path, runner: RunnerSpec,
              tracking_uri: str, parent: "tracking.Run", points: dict, commit: str, cached: dict[str, JobResult],
              to_run: list[Job], skipped: list[Job], log) -> dict[str, JobResult]:
    import ray

    results: dict[str, JobResult] = dict(cached)
    status = "FAILED"
    record = {"experiment": graph.experiment, "hash": graph.hash, "smoke": graph.smoke,
              "mlflow_parent_run_id": parent.run_id, "tracking_uri": tracking_uri, "started": time.time(),
              "jobs": [{"name": j.name, "kind": j.kind, "hash": j.hash, "needs": list(j.needs)} for j in jobs]}
    try:
        parent.log_params(tracking.flatten(graph.resolved))
        atomic_write_json(exp_dir / "last_run.json", record)
        atomic_write_json(exp_dir / "graph.json", graph.to_json())
        parent.artifact(exp_dir / "graph.json")

        for name, res in cached.items():
            log(f"[cache] {name}: hash {res.hash} already completed ({res.where}); not run again")
        cached_run_ids = cached_runs.log_cached_jobs(
            graph, cached, tracking_uri, lambda job: sweep_runs.parent_run_id(job, parent, points), commit, log)
        if cached_run_ids:
            parent.set_tags({"hilma.cached_runs": ", ".join(f"{k}={v}" for k, v in cached_run_ids.items())})
        for job in skipped:
            log(f"[skip] {job.name}: not needed by the jobs asked for")
        for job in to_run:  # --rerun / --force of a completed job: keep its old folder, start afresh
            holder = Lease.for_store_job(store, job.hash).holder()
            if holder is not None and holder.alive() and store.result(job.hash) is not None:
                raise HilmaUserError(f"--rerun/--force {job.name}: its job {job.hash} is being written by another "
                                     f"process ({holder.describe()}); run again once that one ends")
            moved = store.set_aside(job.hash)
            if moved is not None:
                log(f"[rerun] {job.name}: its previous result is kept in {moved}")
        if not to_run:
            status = "FINISHED"
            log("[run] every job was cached")
            return results

        largest_node = max((n["Resources"].get("CPU", 0.0) for n in ray.nodes() if n.get("Alive")), default=1.0)
        remote = ray.remote(execute_job)
        # with an object store the workers stage in folders of their own; else they share the store's root
        object_store = runner.artifact_store if store.mirror is not None else None
        store_root = str(store.root.resolve())
        refs: dict[str, Any] = {}
        pending: dict[Any, Job] = {}
        for job in to_run:
            res = runner.resources.get(job.kind)
            cpus = min(res.num_cpus if res else 1.0, largest_node)  # never ask for more than one node has
            placement, where = _placement(res.prefer if res else None)
            args = [refs[n] if n in refs else results[n] for n in job.needs]
            ref = remote.options(num_cpus=cpus, max_retries=runner.max_retries, retry_exceptions=False,
                                 name=f"hilma:{job.name}", **placement).remote(
                job, store_root, tracking_uri, graph.experiment, sweep_runs.parent_run_id(job, parent, points), cpus,
                runner.torch_threads, *args, artifact_store=object_store)
            refs[job.name] = ref
            pending[ref] = job
            log(f"[run] {job.name} ({job.kind}) scheduled, hash {job.hash}, {cpus:g} CPU{where}")
        started, reported = time.time(), time.time()
        nodes = NodeWatch(ray)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
            for line in nodes.losses(list(pending.values()), store, runner.max_retries):
                log(line)
            if not done:
                if time.time() - reported >= REPORT_S:
                    reported = time.time()
                    running = ", ".join(j.name for j in pending.values())
                    log(f"[run] {time.time() - started:6.0f} s  waiting on: {running}")
                continue
            job = pending.pop(done[0])
            try:
                results[job.name] = ray.get(done[0])
            except Exception as exc:
                cause = _cause(exc)
                if isinstance(cause, HilmaUserError):
                    raise cause from None
                what = (str(cause).strip().splitlines() or [""])[0][:300]
                log_file = store.job_dir(job.hash) / ERROR_LOG
                where = f" (traceback: {log_file})" if log_file.exists() else ""
                raise HilmaJobError(f"[failed] {job.name}: {type(cause).__name__}: {what}{where}; completed "
                                    "jobs and checkpoints are kept, run again to resume") from None
            res = results[job.name]
            attempt = res.extra("attempt") or 1
            again = (f" (attempt {attempt}: it resumed from the checkpoints its earlier attempts left in the store)"
                     if attempt > 1 else "")
            log(f"[done] {job.name} in {res.wall_s:.1f} s{again} -> {res.where}")
        status = "FINISHED"
    except KeyboardInterrupt:
        status = "KILLED"
        log("[run] interrupted: completed jobs and checkpoints are kept; run again to resume")
        raise
    finally:
        record["finished"] = time.time()
        record["status"] = status
        atomic_write_json(exp_dir / "last_run.json", record)
        _publish_tables(results, store, exp_dir, parent)
        sweep_runs.finish_sweep(graph, results, exp_dir, parent, points, status, log)
        parent.set_tags({"hilma.cached_jobs": ",".join(cached)})
        parent.end(status)
    return results


POLL_S = 5.0  # how often the driver looks at its jobs and the cluster's nodes
REPORT_S = 30.0  # how often it says which jobs it waits on


def _placement(prefer: str | None) -> tuple[dict, str]:
    """Ray task options for a job kind's soft preference (`resources.KIND.prefer`: a custom resource), and what
    the scheduling line says of it. [choice] Node affinity with soft=True to the first live node offering the
    resource (by node id): Ray places the job there while that node lives and fits it, elsewhere otherwise,
    and a retry after the node died goes to another node. Asking for the resource itself would make it a
    requirement: a job whose node died would wait for one that offers it."""
    if prefer is None:
        return {}, ""
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    offering = [n for n in ray.nodes() if n.get("Alive") and n["Resources"].get(prefer, 0) > 0]
    if not offering:
        return {}, f", no live node offers {prefer!r}: anywhere"
    node = offering[0]["NodeID"]
    return ({"scheduling_strategy": NodeAffinitySchedulingStrategy(node, soft=True)},
            f", preferring node {node[:12]} ({prefer})")


class NodeWatch:
    """Says when a Ray node dies, and which pending jobs last ran there (their attempts.log in the store)."""

    def __init__(self, ray):
        self.ray = ray
        self.alive: dict[str, dict] = {}
        self.alive = self._alive()

    def _alive(self) -> dict[str, dict]:
        try:
            return {n["NodeID"]: n for n in self.ray.nodes() if n.get("Alive")}
        except Exception:  # noqa: BLE001 - the GCS busy: look again at the next poll
            return self.alive

    def losses(self, pending: list[Job], store: ArtifactStore, retries: int) -> list[str]:
        now = self._alive()
        lost = [node for node_id, node in self.alive.items() if node_id not in now]
        self.alive = now
        lines = []
        for node in lost:
            node_id = node["NodeID"]
            offers = ", ".join(f"{k} {v:g}" for k, v in sorted(node["Resources"].items())
                               if not k.startswith(("node:", "memory", "object_store_memory")))
            lines.append(f"[run] lost Ray node {node_id[:12]} ({node.get('NodeManagerAddress', '?')}; {offers})")
            for job in pending:
                attempts = (store.read_job_file(job.hash, ATTEMPTS_LOG) or "").splitlines()
                # by the time the loss is seen, Ray may have started the next attempt: look at every attempt
                on_node = [k + 1 for k, line in enumerate(attempts) if _attempt_fields(line).get("node") == node_id]
                if on_node:
                    lines.append(f"[run] {job.name}: its attempt {on_node[-1]} ran on that node; Ray retries it "
                                 f"elsewhere (at most {retries} retries), resuming from its last checkpoint in "
                                 f"{store.job_url(job.hash)}")
        return lines
