"""A cluster that is a cluster: two Ray nodes of one CPU each on this machine (a loopback head and a second node
joined with `ray start --address`, each with its own temp dir), an MLflow tracking server (sqlite behind it,
artifacts proxied) and an S3-compatible object store (moto's server, tests/s3_server.py) as the artifact store,
all on 127.0.0.1.

A controller training prefers the second node (a soft node affinity, `resources.train_controller.prefer`); once
its first checkpoint is in the store the second node dies (every process of it, as when its machine goes). Ray
retries the job on the head, where it resumes from the store's checkpoint, and the run says so; the job has one
MLflow run with one point per iteration; a second `hilma run` from a fresh folder finds everything in the store.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import psutil
import pytest

from conftest import ROOT, SPECS
from hilma.compile import compile_experiment
from hilma.spec.catalog import load_experiment
from test_loopback import _exposed, _listeners

pytestmark = pytest.mark.slow

SPEC = SPECS / "controller" / "go1_trot.yaml"
ITERATIONS = 12
SMALL_JOB = ["--set", "stages.controller.budget.num_envs=8",
             "--set", "stages.controller.algorithm.num_steps_per_env=16",
             "--set", "stages.controller.eval_suite=null", "--set", "stages.controller.budget.checkpoint_every=2",
             "--set", f"stages.controller.budget.iterations={ITERATIONS}"]
BUCKET = "hilma-cluster"
CREDENTIALS = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing", "AWS_DEFAULT_REGION": "us-east-1"}
# The head's GCS calls a node dead after 3 missed health checks 1 s apart (Ray's default: 5, 3 s apart).
FAST_NODE_DEATH = {"RAY_health_check_initial_delay_ms": "1000", "RAY_health_check_period_ms": "1000",
                   "RAY_health_check_timeout_ms": "1000", "RAY_health_check_failure_threshold": "3"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for(predicate, timeout: float, what: str, proc: subprocess.Popen | None = None, log: Path | None = None):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.3)
    tail = log.read_text()[-3000:] if log is not None and log.exists() else ""
    raise AssertionError(f"timed out waiting for {what}\n{tail}")


def _port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(1)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _tree(pid: int) -> list[psutil.Process]:
    try:
        root = psutil.Process(pid)
        return [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _kill_tree(procs: list[psutil.Process]) -> None:
    for p in procs:
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()
    psutil.wait_procs(procs, timeout=30)


@contextlib.contextmanager
def _service(name: str, cmd: list[str], env: dict, logs: Path):
    """A server started in a session of its own, killed at the end with every process it started (its tree,
    gathered before the kill: Ray's workers are in process groups of their own). Nothing it keeps outlives the
    test, so no graceful stop (`ray start --block` takes half a minute to stop on SIGTERM)."""
    log = logs / f"{name}.log"
    with open(log, "w") as f:
        proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT, start_new_session=True)
    proc.log = log
    try:
        yield proc
    finally:
        procs = _tree(proc.pid)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        _kill_tree(procs)
        proc.wait(timeout=30)


def _clean(output: str) -> list[str]:
    """Output lines without Ray's `(task pid=..., ip=...)` prefix and colour codes."""
    return [re.sub(r"^(\x1b\[[\d;]*m)?\([^)]*pid=\d+[^)]*\)(\x1b\[0m)? ", "", ln) for ln in output.splitlines()]


def test_two_node_cluster_loses_the_node_running_a_job_and_nothing_is_lost():
    import boto3
    from mlflow.tracking import MlflowClient

    t0 = time.time()
    exp, suites = load_experiment(SPEC, [a for a in SMALL_JOB if a != "--set"])
    h = compile_experiment(exp, suites).job("controller").hash
    # short: Ray's socket paths live in its temp dirs, and a Unix socket's path has at most 107 characters
    base = Path(tempfile.mkdtemp(prefix="hilma-2n-", dir="/tmp"))
    s3_port, ml_port, gcs_port = _free_port(), _free_port(), _free_port()
    env = {**os.environ, **CREDENTIALS, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1", "RAY_DEDUP_LOGS": "0",
           "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "HILMA_PROGRESS": "off", "OMP_NUM_THREADS": "1"}
    ray_bin = str(Path(sys.executable).with_name("ray"))
    ray_common = ["--block", "--node-ip-address=127.0.0.1", "--num-cpus=1", "--disable-usage-stats",
                  f"--object-store-memory={200 * 2**20}"]
    runner = base / "two_nodes.yaml"
    runner.write_text(f"""name: two_nodes
address: 127.0.0.1:{gcs_port}
tracking_uri: http://127.0.0.1:{ml_port}
max_retries: 2
artifact_store:
  url: s3://{BUCKET}/runs
  endpoint_url: http://127.0.0.1:{s3_port}
  staging: {base / "staging"}
resources:
  train_controller: {{num_cpus: 1, prefer: node2}}
""")
    try:
        with contextlib.ExitStack() as stack:
            moto = stack.enter_context(_service("moto", [sys.executable, str(ROOT / "tests" / "s3_server.py"),
                                                         str(s3_port)], env, base))
            mlflow = stack.enter_context(_service("mlflow", [
                sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(ml_port),
                "--workers", "1", "--backend-store-uri", f"sqlite:///{base / 'mlflow.db'}", "--serve-artifacts",
                "--artifacts-destination", str(base / "mlartifacts")], env, base))
            head = stack.enter_context(_service("head", [
                ray_bin, "start", "--head", f"--port={gcs_port}", "--include-dashboard=false",
                f"--ray-client-server-port={_free_port()}", f"--dashboard-agent-listen-port={_free_port()}",
                f"--temp-dir={base / 'ray-head'}", *ray_common], {**env, **FAST_NODE_DEATH}, base))
            _wait_for(lambda: _port_open(s3_port), 60, "the S3 server", moto, moto.log)
            s3 = boto3.client("s3", endpoint_url=f"http://127.0.0.1:{s3_port}", region_name="us-east-1",
                              aws_access_key_id="testing", aws_secret_access_key="testing")
            s3.create_bucket(Bucket=BUCKET)
            _wait_for(lambda: _port_open(gcs_port), 120, "the Ray head", head, head.log)
            node2 = stack.enter_context(_service("node2", [
                sys.executable, str(ROOT / "tests" / "ray_loopback_node.py"), "start",
                f"--address=127.0.0.1:{gcs_port}", '--resources={"node2": 1}', f"--dashboard-agent-listen-port={_free_port()}",
                f"--temp-dir={base / 'ray-node2'}", *ray_common], env, base))

            def mlflow_up():
                try:
                    with urllib.request.urlopen(f"http://127.0.0.1:{ml_port}/health", timeout=2) as r:
                        return r.status == 200
                except OSError:
                    return False

            _wait_for(mlflow_up, 120, "the MLflow server", mlflow, mlflow.log)

            def joined():
                out = subprocess.run([ray_bin, "status", f"--address=127.0.0.1:{gcs_port}"], env=env,
                                     capture_output=True, text=True, timeout=60).stdout
                return re.search(r"/1\.0 node2", out) is not None and out.count(" node_") >= 2

            _wait_for(joined, 120, "the second node to join", node2, node2.log)
            started = time.time() - t0

            # the run: the job goes to the second node, which dies once a checkpoint is in the store
            driver_log = base / "run.log"
            with open(driver_log, "w") as f:
                run = subprocess.Popen([sys.executable, "-m", "hilma", "run", str(SPEC), *SMALL_JOB, "--artifacts",
                                        str(base / "driver"), "--runner", str(runner)], cwd=ROOT, env=env, stdout=f,
                                       stderr=subprocess.STDOUT, start_new_session=True)
            stack.callback(lambda: _kill_tree(_tree(run.pid)))
            prefix = f"runs/jobs/{h}/"

            def stored_checkpoint():
                keys = [o["Key"] for o in s3.list_objects_v2(Bucket=BUCKET, Prefix=prefix + "checkpoints/")
                        .get("Contents", [])]
                steps = [int(k.rsplit("model_", 1)[1][:-3]) for k in keys if re.search(r"model_\d+\.pt$", k)]
                return max(steps) + 1 if steps else None  # iterations done in the latest one

            done_before_kill = _wait_for(stored_checkpoint, 400, "a checkpoint in the store", run, driver_log)
            attempts = s3.get_object(Bucket=BUCKET, Key=prefix + "attempts.log")["Body"].read().decode().splitlines()
            first = dict(p.split("=", 1) for p in attempts[0].split()[1:])
            node2_procs = _tree(node2.pid)
            assert int(first["pid"]) in {p.pid for p in node2_procs}, "the job did not go to the second node"
            assert int(first["pid"]) not in {p.pid for p in _tree(head.pid)}
            seen = set()
            for p in node2_procs[:1]:
                seen |= _listeners(p)
            assert not _exposed(seen), f"the second node listens beyond loopback: {_exposed(seen)}"
            _kill_tree(node2_procs)  # the node's machine is gone: raylet, agents, the job's worker
            killed_at = time.time() - t0

            run.wait(timeout=500)
            output = driver_log.read_text()
            assert run.returncode == 0, output[-5000:]
            lines = _clean(output)
            took = time.time() - t0

            # it completed on the head, resumed from the store's checkpoint: no iteration done twice
            attempts = s3.get_object(Bucket=BUCKET, Key=prefix + "attempts.log")["Body"].read().decode().splitlines()
            assert len(attempts) == 2, attempts
            second = dict(p.split("=", 1) for p in attempts[1].split()[1:])
            assert second["node"] != first["node"]
            resumed = [ln for ln in lines if ln.startswith("[controller] resuming from model_")]
            assert len(resumed) == 1, output[-5000:]
            at = int(re.search(r"at iteration (\d+)", resumed[0]).group(1))
            assert done_before_kill <= at < ITERATIONS, (done_before_kill, resumed)
            result = json.loads(s3.get_object(Bucket=BUCKET, Key=prefix + "result.json")["Body"].read())
            assert result["status"] == "completed" and result["iterations"] == ITERATIONS and result["attempt"] == 2
            assert not (base / "driver" / "jobs" / h).exists()  # the job's folder is in the store, not here

            # the run says what happened: the node lost, the job retried, where it resumed
            assert any(ln.startswith("[run] lost Ray node ") and "node2 1" in ln for ln in lines), output[-5000:]
            assert any(ln.startswith("[run] controller: its attempt 1 ran on that node; Ray retries it")
                       for ln in lines)
            assert any(ln.startswith("[controller] attempt 2 (node ") and "ended without a result" in ln
                       for ln in lines)
            assert any(ln.startswith("[controller] took over from host ") for ln in lines)
            assert any(ln.startswith("[done] controller in ") and "(attempt 2: it resumed" in ln
                       and f"s3://{BUCKET}/{prefix[:-1]}" in ln for ln in lines)

            # one MLflow run on the server for the job, one point per iteration
            client = MlflowClient(f"http://127.0.0.1:{ml_port}")
            exps = [e.experiment_id for e in client.search_experiments()]
            runs = [r for r in client.search_runs(exps, f"tags.`hilma.spec_hash` = '{h}'")
                    if r.data.tags.get("hilma.kind") == "job"]
            assert len(runs) == 1 and runs[0].info.status == "FINISHED", [(r.info.run_id, r.info.status) for r in runs]
            assert runs[0].info.run_id == result["mlflow_run_id"]
            assert runs[0].data.tags["hilma.job_dir"] == f"s3://{BUCKET}/{prefix[:-1]}"
            steps = sorted(m.step for m in client.get_metric_history(runs[0].info.run_id, "Loss/value"))
            assert steps == list(range(ITERATIONS)), steps

            # a second run from a fresh folder: every job found in the store
            again = subprocess.run([sys.executable, "-m", "hilma", "run", str(SPEC), *SMALL_JOB, "--artifacts",
                                    str(base / "driver2"), "--runner", str(runner)], cwd=ROOT, env=env,
                                   capture_output=True, text=True, timeout=300)
            assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
            assert f"[cache] controller: hash {h} already completed (s3://{BUCKET}/{prefix[:-1]})" in again.stdout
            assert "[run] every job was cached" in again.stdout
            runs = [r for r in client.search_runs(exps, f"tags.`hilma.spec_hash` = '{h}'")
                    if r.data.tags.get("hilma.kind") == "job"]
            assert len(runs) == 1  # its own run stands for it: no cached run logged beside it
            print("\n".join(ln for ln in lines if ln.startswith(("[run]", "[done]", "[controller] attempt",
                                                                  "[controller] took over", "[controller] resuming"))))
            print(f"cluster up in {started:.0f} s, node killed at {killed_at:.0f} s, run done at {took:.0f} s, "
                  f"all in {time.time() - t0:.0f} s")
    finally:
        shutil.rmtree(base, ignore_errors=True)
