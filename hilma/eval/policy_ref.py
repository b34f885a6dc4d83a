"""Policy references (pretrained:NAME, a job folder, a job hash, a checkpoint) -> a typed job and its policy."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hilma.errors import HilmaUserError
from hilma.learn.controller_policy import ACTOR_FILE, ControllerPolicy, load_actor
from hilma.spec.job import JobSpec
from hilma.store import CHECKPOINT_DIR, RESULT_FILE, ArtifactStore, JobResult, read_job_spec, read_result


@dataclass(frozen=True)
class ResolvedPolicy:
    """Where a REF points: its job directory, the job's typed spec, and the file holding the weights."""

    ref: str
    job_dir: Path
    spec: JobSpec
    weights: Path  # policy/actor.pt, or the checkpoint the REF named (both hold "actor_state_dict")


def resolve_policy_ref(ref: str, artifacts: Path | None = None) -> ResolvedPolicy:
    """Resolve a --policy REF to a controller job. Every failure is a one-line HilmaUserError naming the REF."""
    job_dir, checkpoint = ArtifactStore(artifacts or Path("artifacts")).resolve(ref)
    if not (job_dir / "spec.json").exists() and not (job_dir / RESULT_FILE).exists():
        raise HilmaUserError(f"{ref}: {job_dir} is not a job directory (spec.json missing, no {RESULT_FILE})")
    spec = read_job_spec(job_dir, ref)
    if spec.kind != "train_controller":
        raise HilmaUserError(f"{ref}: job kind {spec.kind!r} is not a controller (train_controller) job")
    if checkpoint is None:
        weights = job_dir / ACTOR_FILE
        if not weights.exists():
            ckpts = sorted((job_dir / CHECKPOINT_DIR).glob("*.pt")) if (job_dir / CHECKPOINT_DIR).is_dir() else []
            hint = f"; pass a checkpoint instead: {ckpts[-1]}" if ckpts else ""
            raise HilmaUserError(f"{ref}: no exported policy ({ACTOR_FILE} missing; training unfinished?){hint}")
    else:
        weights = checkpoint
    return ResolvedPolicy(ref=ref, job_dir=job_dir.resolve(), spec=spec, weights=weights.resolve())


def load_policy(ref: str | ResolvedPolicy, artifacts: Path | None = None) -> tuple[ControllerPolicy, ResolvedPolicy]:
    """Resolve (if needed) and load a controller REF for evaluation."""
    resolved = ref if isinstance(ref, ResolvedPolicy) else resolve_policy_ref(ref, artifacts)
    actor = load_actor(resolved.spec, resolved.weights, resolved.ref)
    return ControllerPolicy(actor, resolved.ref, resolved.job_dir), resolved


def load_controller(job_dir: Path, name: str | None = None) -> tuple[ControllerPolicy, JobSpec]:
    """The exported controller of a completed controller job folder, and its typed spec."""
    policy, resolved = load_policy(str(job_dir))
    if name is not None:
        policy.name = name
    return policy, resolved.spec


def resolve_planner_ref(ref: str, store: ArtifactStore, kinds: tuple[str, ...] = ("train_planner",),
                        task: str | None = None, suite: str | None = None) -> JobResult:
    """A --policy REF to a completed planner job (pretrained:NAME, a job folder, or a job hash), or to one of a PPO
    planner's or baseline's checkpoints (a job still training, parked, or a finished one's earlier state: the result
    then has `checkpoint` set); `kinds`: the job kinds accepted (a NavLoad suite also takes end-to-end baselines,
    train_baseline); `task`: the task kind its planner must have been trained for (the task of `suite`, named in
    the error)."""
    job_dir, checkpoint = store.resolve(ref)
    noun = "a trained planner" if kinds == ("train_planner",) else "a trained planner or baseline"
    res = read_result(job_dir) if checkpoint is None else _checkpoint_result(ref, job_dir, checkpoint, kinds, noun)
    if res is None or res.kind not in kinds:
        from hilma.learn.ppo import latest_checkpoint

        what = f"a {res.kind} job" if res is not None else f"no completed job ({RESULT_FILE} missing or unfinished)"
        latest = latest_checkpoint(job_dir / CHECKPOINT_DIR) if res is None else None
        hint = f"; its latest checkpoint evaluates: {latest}" if latest is not None else ""
        raise HilmaUserError(f"{ref}: not {noun} ({what}; expected pretrained:NAME, a job folder, its hash, or a "
                             f"checkpoint file){hint}")
    if task is not None and (trained_for := planner_task_of(res)) != task:
        raise HilmaUserError(f"{ref}: a {trained_for} policy, and suite {suite or '?'} evaluates {task} policies")
    return res


def _checkpoint_result(ref: str, job_dir: Path, checkpoint: Path, kinds: tuple[str, ...], noun: str) -> JobResult:
    """The job a checkpoint REF belongs to, as a result whose policy is that checkpoint: the job's own result where
    it finished, else one made from its spec (no samples, wall time or report of its own)."""
    from hilma.spec.algorithm import PPOSpec
    from hilma.spec.hashing import job_hash

    spec = read_job_spec(job_dir, ref)  # a missing or unreadable spec.json is one line
    if spec.kind not in kinds:
        raise HilmaUserError(f"{ref}: not {noun} (a checkpoint of a {spec.kind} job)")
    algorithm = spec.stage.algorithm
    if spec.kind == "train_planner" and not isinstance(algorithm, PPOSpec):
        raise HilmaUserError(f"{ref}: evaluating a {algorithm.kind} planner's checkpoint is not implemented (it holds "
                             f"the learner's whole state); evaluate the finished job, {job_dir}")
    res = read_result(job_dir)
    if res is None:
        controller = getattr(spec.stage, "controller", None)
        res = JobResult(job=spec.stage.name, kind=spec.kind, hash=job_hash(spec), status="checkpoint",
                        controller_hash=spec.inputs.get(controller) if controller else None, dir=str(job_dir))
    return res.model_copy(update={"checkpoint": checkpoint.resolve()})


def planner_task_of(res: JobResult) -> str | None:
    """The task kind a planner or baseline job was trained for (its stage's task), None for a job with no task."""
    task = getattr(read_job_spec(res.path, res.job).stage, "task", None)
    return None if task is None else task.kind


def controller_of(planner: JobResult, store: ArtifactStore) -> Path:
    """The frozen controller's job folder of a planner, found by hash (a shipped planner travels without paths)."""
    res = store.result(planner.controller_hash or "")
    if res is None:
        raise HilmaUserError(f"controller {planner.controller_hash} of planner {planner.job} not found under "
                             f"{store.root} or pretrained/")
    return res.path


def policy_identity(method: str, job_hash: str, spec: JobSpec) -> dict[str, str]:
    """What names an evaluated policy in its evaluation run (hilma.tracking.log_evaluation): `method` (the stage
    or the --policy REF), the hash of the job that trained it, that job's kind, algorithm, stage name and seed."""
    algorithm = getattr(getattr(spec.stage, "algorithm", None), "kind", None)
    return {"method": method, "policy_hash": job_hash, "policy_kind": spec.kind, "algorithm": algorithm or "none",
            "policy_job": spec.stage.name, "seed": str(spec.seed)}


def identity_of_job_dir(method: str, job_dir: Path) -> dict[str, str]:
    """policy_identity of a job folder: its result's hash, else (a job still training) its spec's."""
    from hilma.spec.hashing import job_hash

    spec = read_job_spec(job_dir)
    res = read_result(job_dir)
    return policy_identity(method, res.hash if res is not None else job_hash(spec), spec)
