"""An object store as the artifact store (runner profile `artifact_store: {url: s3://...}`), against moto's S3
server on 127.0.0.1 (tests/s3_server.py): conditional requests and the check before a run, the job lease over
them, a job's files pushed as they are written and its result last, staged copies pulled by hash, shipped jobs
found in the store, a job run in one node's staging folder and found (or resumed) from another's, one-line
errors for an unreachable store or MLflow server, and a shared folder as the store."""

from __future__ import annotations

import json
import multiprocessing
import os
import socket
import subprocess
import sys
import time

import pytest
import torch

from conftest import ROOT, SPECS, hilma
from hilma.compile import compile_experiment
from hilma.errors import HilmaUserError
from hilma.mirror import PULLED_FILE, open_store
from hilma.objstore import ObjectStore, ObjectStoreError
from hilma.run.lease import Lease, ObjectLeaseStore, job_lease_key
from hilma.spec.catalog import load_experiment
from hilma.spec.runner import ArtifactStoreSpec
from hilma.storage import atomic_torch_save, atomic_write_json, load_latest_checkpoint, remove_file
from hilma.store import JobResult
from hilma.tracking import default_tracking_uri

BUCKET = "hilma-test"
CREDENTIALS = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing", "AWS_DEFAULT_REGION": "us-east-1"}
TINY_STAND = "name: tiny_stand\nseed: 0\nstages:\n  - {name: stand, kind: stand, duration_s: 1.0, num_envs: 2}\n"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def s3_endpoint():
    """moto's S3 server on a free loopback port (one request at a time: tests/s3_server.py), with the test bucket;
    credentials in the environment."""
    saved = {k: os.environ.get(k) for k in CREDENTIALS}
    os.environ.update(CREDENTIALS)
    port = _free_port()
    proc = subprocess.Popen([sys.executable, str(ROOT / "tests" / "s3_server.py"), str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 60
        while True:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert time.time() < deadline and proc.poll() is None, "moto's server did not start"
            time.sleep(0.2)
        import boto3

        boto3.client("s3", endpoint_url=f"http://127.0.0.1:{port}").create_bucket(Bucket=BUCKET)
        yield f"http://127.0.0.1:{port}"
    finally:
        proc.kill()
        proc.wait()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture
def spec(s3_endpoint, tmp_path, request):
    """An artifact store of its own per test: a prefix named after it."""
    return ArtifactStoreSpec(url=f"s3://{BUCKET}/{request.node.name[:60]}", endpoint_url=s3_endpoint,
                             staging=str(tmp_path / "staging"))


def test_conditional_requests_and_the_check(spec):
    objects = ObjectStore(spec)
    objects.check()
    first = objects.put("k", b"1", if_none_match=True)
    assert first is not None and objects.put("k", b"2", if_none_match=True) is None
    assert objects.put("k", b"3", if_match='"stale"') is None
    second = objects.put("k", b"4", if_match=first)
    assert second is not None and objects.get("k").data == b"4"
    assert not objects.delete("k", if_match=first) and objects.delete("k", if_match=second)
    assert objects.get("k") is None and objects.list(".hilma/") == []  # the check's probe cleaned up


def test_an_unusable_store_is_one_line_naming_the_field(spec, s3_endpoint):
    closed = spec.model_copy(update={"endpoint_url": f"http://127.0.0.1:{_free_port()}"})
    with pytest.raises(HilmaUserError) as exc:
        ObjectStore(closed).check(lambda field: "runners/x.yaml:4")
    assert exc.value.lines == [f"runners/x.yaml:4: artifact_store.endpoint_url: cannot reach the object store at "
                               f"{closed.endpoint_url}: EndpointConnectionError"]
    with pytest.raises(HilmaUserError, match=r"artifact_store.url: no bucket 'no-such-bucket' at http"):
        ObjectStore(spec.model_copy(update={"url": "s3://no-such-bucket/x"})).check()
    for url, why in (("s3://Bad_Bucket/x", "not a valid S3 bucket name"), ("gs://b/x", "s3://BUCKET/PREFIX")):
        with pytest.raises(ValueError, match=why):
            ArtifactStoreSpec(url=url)


# ---------------------------------------------------------------- the lease over conditional requests


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_a_lease_in_the_store_is_held_renewed_released_and_taken_from_the_dead(spec):
    objects = ObjectStore(spec)
    key = job_lease_key("abc")
    mine = Lease(ObjectLeaseStore(objects, key), what="job stand abc")
    assert mine.acquire().acquired and json.loads(objects.get(key).data)["lease_id"] == mine.lease_id
    other = Lease(ObjectLeaseStore(objects, key))
    got = other.acquire()
    assert not got.acquired and got.holder.lease_id == mine.lease_id  # a live holder: this very process
    assert mine.renew()
    mine.release()
    assert objects.get(key) is None
    # a holder on this machine whose pid is gone is taken over at once
    dead = _dead_pid()
    record = json.loads(json.dumps({**Lease(ObjectLeaseStore(objects, key))._record(), "pid": dead,
                                    "lease_id": "theirs"}))
    objects.put(key, json.dumps(record).encode())
    got = other.acquire()
    assert got.acquired and got.dead_because == f"pid {dead} is gone"
    # a stalled holder whose lease was taken over learns it at its next renewal
    stalled = Lease(ObjectLeaseStore(objects, key), expiry_s=0.2)
    other.release()
    assert stalled.acquire().acquired
    time.sleep(0.3)
    taker = Lease(ObjectLeaseStore(objects, key))
    assert taker.acquire().acquired and not stalled.renew()
    stalled.release()  # releases nothing of the taker's
    assert json.loads(objects.get(key).data)["lease_id"] == taker.lease_id


def _race(spec_json: str, barrier, out, answered) -> None:
    objects = ObjectStore(ArtifactStoreSpec.model_validate_json(spec_json))
    objects.client  # made before the start, so that the racers' requests go out together
    barrier.wait()
    out.put(Lease(ObjectLeaseStore(objects, job_lease_key("race"))).acquire().acquired)
    answered.wait(120)  # the winner lives until every racer has tried (a dead winner's lease is taken over)


def test_of_many_processes_racing_for_a_lease_in_the_store_one_wins(spec):
    ctx = multiprocessing.get_context("fork")  # each child makes its own boto3 client, after the fork
    barrier, out, answered = ctx.Barrier(6), ctx.Queue(), ctx.Event()
    procs = [ctx.Process(target=_race, args=(spec.model_dump_json(), barrier, out, answered)) for _ in range(6)]
    for p in procs:
        p.start()
    try:
        won = [out.get(timeout=120) for _ in procs]
    finally:
        answered.set()
        for p in procs:
            p.join(timeout=60)
    assert sorted(won) == [False] * 5 + [True]


# ---------------------------------------------------------------- a job's folder in the store


def _stored(objects: ObjectStore, key: str) -> dict:
    import io

    return torch.load(io.BytesIO(objects.get(key).data), weights_only=True)


def test_a_jobs_files_reach_the_store_as_written_and_its_result_last(spec, tmp_path):
    node_a = open_store(spec, tmp_path / "a")
    objects = node_a.mirror.objects
    node_a.stage_job("h1")
    job_dir = node_a.job_dir("h1")
    keys = lambda: sorted(o.key for o in objects.list("jobs/h1/"))  # noqa: E731
    with node_a.syncing("h1"):
        atomic_torch_save({"step": 1}, job_dir / "checkpoints" / "c.pt")
        atomic_torch_save({"step": 2}, job_dir / "checkpoints" / "c.pt")
        atomic_torch_save({"step": 0}, job_dir / "checkpoints" / "model_0.pt")
        remove_file(job_dir / "checkpoints" / "model_0.pt")  # rsl-rl's rotation
        atomic_write_json(job_dir / "spec.json", {"kind": "stand"})
        (job_dir / "policy").mkdir()
        (job_dir / "policy" / "actor.pt").write_bytes(b"weights")  # not through hilma.storage: pushed at the end
        assert keys() == ["jobs/h1/checkpoints/c.pt", "jobs/h1/checkpoints/c.pt.prev", "jobs/h1/spec.json"]
        assert _stored(objects, "jobs/h1/checkpoints/c.pt")["step"] == 2
        assert node_a.latest_checkpoint("h1")[0] == "c.pt" and node_a.status("h1") == "partial (checkpoint)"
        # a push that fails leaves the store's latest checkpoint as it was (and fails the write's caller)
        real = objects.upload
        objects.upload = lambda path, key: (_ for _ in ()).throw(ObjectStoreError("the store went away"))
        with pytest.raises(ObjectStoreError):
            atomic_torch_save({"step": 3}, job_dir / "checkpoints" / "c.pt")
        objects.upload = real
        assert _stored(objects, "jobs/h1/checkpoints/c.pt")["step"] == 2
        node_a.write_result(JobResult(job="stand", kind="stand", hash="h1", status="completed"))
    assert keys() == ["jobs/h1/checkpoints/c.pt", "jobs/h1/checkpoints/c.pt.prev", "jobs/h1/policy/actor.pt",
                      "jobs/h1/result.json", "jobs/h1/spec.json"]
    # another node finds it by hash: pulled without its checkpoints, once
    node_b = open_store(spec, tmp_path / "b")
    res = node_b.result("h1")
    assert res.url == f"{spec.url}/jobs/h1" and res.where == res.url and res.path == tmp_path / "b" / "jobs" / "h1"
    assert (res.path / "policy" / "actor.pt").read_bytes() == b"weights" and not (res.path / "checkpoints").exists()
    pulled = []
    node_b.mirror.objects.download = lambda key, path: pulled.append(key)
    assert node_b.result("h1") is not None and pulled == []  # staged and unchanged: nothing moves
    assert json.loads((res.path / PULLED_FILE).read_text())["result.json"]
    # the job about to run again (--rerun) finds its folder set aside in the store
    moved = node_b.set_aside("h1")
    assert moved.startswith(f"{spec.url}/jobs/h1.replaced-") and node_b.result("h1") is None


def test_a_staged_job_resumes_from_the_stores_checkpoint_even_where_a_stale_copy_was_left(spec, tmp_path):
    node = open_store(spec, tmp_path / "a")
    node.stage_job("h2")
    with node.syncing("h2"):
        atomic_torch_save({"step": 5}, node.job_dir("h2") / "checkpoints" / "c.pt")
    other = open_store(spec, tmp_path / "b")
    (other.job_dir("h2") / "checkpoints").mkdir(parents=True)
    atomic_torch_save({"step": 1}, other.job_dir("h2") / "checkpoints" / "c.pt")  # an older attempt's copy
    other.stage_job("h2")
    assert load_latest_checkpoint(other.job_dir("h2") / "checkpoints" / "c.pt")["step"] == 5


def test_a_shipped_job_in_the_store_stands_in_for_its_hash(spec, tmp_path, monkeypatch):
    monkeypatch.setenv("HILMA_PRETRAINED_ROOT", str(tmp_path / "no-zoo"))
    objects = ObjectStore(spec)
    objects.put("pretrained/zoo_stand/result.json", json.dumps(
        {"job": "stand", "kind": "stand", "hash": "feed01", "status": "completed", "summary": "shipped"}).encode())
    objects.put("pretrained/zoo_stand/policy/actor.pt", b"w")
    store = open_store(spec, tmp_path / "node")
    res = store.result("feed01")
    assert res.pretrained == "zoo_stand" and res.where == "pretrained:zoo_stand" and res.summary == "shipped"
    assert (res.path / "policy" / "actor.pt").read_bytes() == b"w"
    assert store.fetch(JobResult(job="stand", kind="stand", hash="feed01", status="completed", dir="/elsewhere")
                       ).path == res.path  # an input named by a folder on another node: found by hash
    assert store.result("feed02") is None


# ---------------------------------------------------------------- execute_job on two nodes' staging folders


def _tiny_job(write):
    exp, suites = load_experiment(write("tiny_stand.yaml", TINY_STAND))
    return compile_experiment(exp, suites).job("stand")


def test_a_job_run_on_one_node_is_found_or_resumed_on_another(spec, tmp_path, write, capsys):
    from hilma.run.scheduler import execute_job

    threads = torch.get_num_threads()
    job = _tiny_job(write)
    uri = default_tracking_uri(tmp_path / "art")
    node_a = spec.model_copy(update={"staging": str(tmp_path / "a")})
    node_b = spec.model_copy(update={"staging": str(tmp_path / "b")})
    try:
        first = execute_job(job, "/nowhere", uri, "tiny_stand", None, 1.0, 1, artifact_store=node_a)
        objects = ObjectStore(spec)
        assert first.where == f"{spec.url}/jobs/{job.hash}" and first.extra("attempt") == 1
        assert objects.get(f"jobs/{job.hash}/lease.json") is None  # released
        cached = execute_job(job, "/nowhere", uri, "tiny_stand", None, 1.0, 1, artifact_store=node_b)
        assert cached.mlflow_run_id == first.mlflow_run_id
        assert "[stand] already completed by an earlier attempt: using its result" in capsys.readouterr().out
        # an attempt that died after its last checkpoint: the store has no result, the next node resumes
        objects.delete(f"jobs/{job.hash}/result.json")
        again = execute_job(job, "/nowhere", uri, "tiny_stand", None, 1.0, 1,
                            artifact_store=node_b.model_copy(update={"staging": str(tmp_path / "c")}))
    finally:
        torch.set_num_threads(threads)
    out = capsys.readouterr().out
    assert "[stand] resuming from checkpoint at t = 1.00 s" in out
    assert "[stand] attempt 2 (node -" in out and "ended without a result" in out
    assert again.extra("attempt") == 2 and again.mlflow_run_id == first.mlflow_run_id
    attempts = objects.get(f"jobs/{job.hash}/attempts.log").data.decode().splitlines()
    assert len(attempts) == 2 and all(f" pid={os.getpid()}" in ln for ln in attempts)


# ---------------------------------------------------------------- one line, exit 2


def test_an_unreachable_object_store_or_mlflow_server_is_one_line(tmp_path, write):
    closed = f"http://127.0.0.1:{_free_port()}"
    runner = write("runners/s3.yaml", f"name: s3\nartifact_store:\n  url: s3://{BUCKET}/x\n  endpoint_url: {closed}\n")
    out = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", tmp_path / "art", "--runner", runner,
                env=CREDENTIALS)
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr[-3000:]
    assert out.stderr.strip().splitlines()[-1] == (f"{runner}:4: artifact_store.endpoint_url: cannot reach the object "
                                                   f"store at {closed}: EndpointConnectionError")
    runner = write("runners/server.yaml", f"name: server\ntracking_uri: {closed}\n")
    out = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", tmp_path / "art", "--runner", runner)
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr[-3000:]
    line = out.stderr.strip().splitlines()[-1]
    assert line.startswith(f"{runner}:2: tracking_uri: {closed}: cannot reach the MLflow server ("), line


def test_a_shared_folder_as_the_artifact_store(tmp_path, write):
    """`artifact_store: {url: /PATH}`: a folder every node mounts; jobs (and the run's records) live there, the
    run's --artifacts keeps its MLflow store."""
    shared = tmp_path / "shared"
    runner = write("runners/shared.yaml", f"name: shared\nartifact_store: {{url: {shared}}}\n")
    out = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", tmp_path / "art", "--runner", runner)
    assert out.returncode == 0, out.stderr[-3000:]
    (job_dir,) = (shared / "jobs").iterdir()
    assert (job_dir / "result.json").exists() and not (tmp_path / "art" / "jobs").exists()
    assert "[done] stand in " in out.stdout and f"-> {job_dir}" in out.stdout
