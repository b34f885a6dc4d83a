"""`hilma eval`: load a suite by name, resolve each --policy REF, evaluate, and build the comparison table."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from hilma.errors import HilmaUserError
from hilma.eval.video.clip import VideoRequest
from hilma.progress import status
from hilma.registry import planner_task_for_suite
from hilma.store import ArtifactStore, JobResult
from hilma.storage import atomic_write_json, read_json

EVAL_EXPERIMENT = "hilma-eval"  # the MLflow experiment that holds every `hilma eval`


def _file_tag(name: str) -> str:
    """A policy's name as part of a file name (pretrained:navload_base -> pretrained_navload_base)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def per_suite_video(path: Path | None, suite: str, many: bool) -> Path | None:
    """One video file per suite when `hilma eval` runs several (u.mp4 -> u-dribble-uturn.mp4)."""
    if path is None or not many:
        return path
    path = Path(path)
    return path.with_name(f"{path.stem}-{_file_tag(Path(suite).stem)}{path.suffix}")


def per_suite_plots(path: Path | None, suite: str, many: bool) -> Path | None:
    """One plots folder per suite when `hilma eval` runs several (DIR -> DIR/dribble-uturn)."""
    if path is None or not many:
        return path
    return Path(path) / _file_tag(Path(suite).stem)


def check_suites(suites: list[str], video: Path | None, video_attempt: int | None,
                 policies: list[str] = (), artifacts: Path = Path("artifacts")) -> None:
    """Every suite of a `hilma eval` loads and takes the options and the policies given, before any is evaluated (a
    bad second suite, or a Dribble planner on a NavLoad suite, is not found after the first one's minutes), and no
    two are the same suite (their files would clash)."""
    from hilma.eval.policy_ref import resolve_planner_ref, resolve_policy_ref
    from hilma.spec.catalog import load_suite

    store = ArtifactStore(artifacts)
    seen: dict[str, str] = {}
    for name in suites:
        spec = load_suite(name)
        if spec.name in seen:
            raise HilmaUserError(f"--suite: {name!r} is suite {spec.name}, given already as {seen[spec.name]!r}")
        seen[spec.name] = name
        _check_video_options(spec, video, video_attempt)
        task = planner_task_for_suite(spec.kind)
        for ref in policies:
            if task is not None:
                resolve_planner_ref(ref, store, _policy_kinds(task), task.kind, spec.name)
            else:  # a controller suite
                resolve_policy_ref(ref, artifacts)


def _policy_kinds(task) -> tuple[str, ...]:
    """The job kinds a suite of planner task `task` evaluates: its planners, and the baselines built for it."""
    from hilma.eval.baseline import NAVLOAD_POLICY_KINDS
    from hilma.registry import BASELINES

    return NAVLOAD_POLICY_KINDS if any(task.kind in b.tasks for b in BASELINES.values()) else ("train_planner",)


def _check_video_options(spec, video: Path | None, video_attempt: int | None) -> None:
    if video_attempt is not None and video is None:
        raise HilmaUserError("--video-attempt chooses the attempt of a video: pass --video FILE too")
    if video_attempt is not None and planner_task_for_suite(spec.kind) is None:
        raise HilmaUserError(f"--video-attempt: suite {spec.name} has episodes, not attempts; its video shows the "
                             "first episode")


def _per_policy(path: Path | None, index: int, res, many: bool, folder: bool) -> Path | None:
    """One video file / plots folder per policy when several are evaluated."""
    if path is None or not many:
        return path
    tag = f"{index}-{res.job_dir.name}" + ("" if res.weights.name == "actor.pt" else f"-{res.weights.stem}")
    tag = _file_tag(tag)
    path = Path(path)
    return path / tag if folder else path.with_name(f"{path.stem}-{tag}{path.suffix}")


def evaluate_cli(suite: str, policies: list[str], artifacts: Path, video: Path | None = None,
                 plots: Path | None = None, smoke: bool = False, video_attempt: int | None = None) -> dict[str, Any]:
    """`video_attempt`: the one attempt (1-based) a NavLoad suite's video shows; None = every attempt in order."""
    from hilma.learn.threads import using_torch_threads
    from hilma.spec.catalog import load_runner

    # The torch threads of an evaluate job on the local runner: the same numbers as the job's table.
    with using_torch_threads(load_runner(None).torch_threads_for("evaluate")):
        return _evaluate(suite, policies, artifacts, video, plots, smoke, video_attempt)


def _evaluate(suite: str, policies: list[str], artifacts: Path, video: Path | None, plots: Path | None,
              smoke: bool, video_attempt: int | None) -> dict[str, Any]:
    from hilma.spec.catalog import load_suite

    spec = load_suite(suite)
    _check_video_options(spec, video, video_attempt)
    if planner_task_for_suite(spec.kind) is not None:
        return _evaluate_planners(spec, policies, Path(artifacts), video, plots, smoke, video_attempt)
    if not policies:
        raise HilmaUserError(f"suite {spec.name}: pass --policy (pretrained:NAME, a job directory, or a checkpoint)")

    from hilma.eval.controller import evaluate_controller, markdown_table
    from hilma.eval.policy_ref import identity_of_job_dir, load_policy, resolve_policy_ref

    resolved = [resolve_policy_ref(ref, Path(artifacts)) for ref in policies]  # fail fast on any bad REF
    many = len(resolved) > 1
    results = []
    run = spec.smoke() if smoke else spec
    for i, res in enumerate(resolved):
        status(f"[eval] {res.ref} on {spec.name}: loading the policy and building {min(run.num_envs, run.episodes)} "
               f"envs for {run.episodes} episodes of {run.episode_length_s:g} s...")
        policy, _ = load_policy(res)
        out = evaluate_controller(policy, res.spec, spec, smoke=smoke,
                                  video_path=_per_policy(video, i, res, many, False),
                                  plots_dir=_per_policy(plots, i, res, many, True))
        out["job_dir"] = str(res.job_dir)
        out["weights"] = str(res.weights)
        out["identity"] = identity_of_job_dir(res.ref, res.job_dir)
        results.append(out)
    return {"suite": spec.name, "smoke": smoke, "results": results, "table": markdown_table(results)}


def _planner_refs_of_latest_run(store: ArtifactStore, kinds: tuple[str, ...] = ("train_planner",),
                                task: str | None = None) -> list[tuple[str, JobResult]]:
    """(job name, result) of every completed planner (or job of `kinds`) of the most recent `hilma run` with one
    under this root (of planners of `task`, where given)."""
    from hilma.eval.policy_ref import planner_task_of

    records = [r for r in (read_json(p) for p in store.root.glob("experiments/*/last_run.json")) if r]
    records = [r for r in records if any(j["kind"] in kinds for j in r["jobs"])]
    if task is not None:  # runs with a planner of that task (a job spec names the task)
        records = [r for r in records if any(
            j["kind"] in kinds and (res := store.result(j["hash"])) is not None and planner_task_of(res) == task
            for j in r["jobs"])]
    if not records:
        raise HilmaUserError(f"no hilma run with {task + ' ' if task else ''}planners under {store.root}; pass "
                             "--policy")
    latest = max(records, key=lambda r: r.get("started", 0))
    out = []
    for j in latest["jobs"]:
        if j["kind"] in kinds:
            res = store.result(j["hash"])
            if res is not None and (task is None or planner_task_of(res) == task):
                out.append((j["name"], res))
    if not out:
        raise HilmaUserError(f"the latest run ({latest['experiment']}) has no completed planner yet")
    return out


def _evaluate_planners(suite, policies: list[str], artifacts: Path, video, plots, smoke: bool,
                       video_attempt: int | None) -> dict[str, Any]:
    from hilma.eval.policy_ref import policy_identity, resolve_planner_ref
    from hilma.store import read_job_spec

    store = ArtifactStore(artifacts)
    task = planner_task_for_suite(suite.kind)
    kinds = _policy_kinds(task)
    if kinds != ("train_planner",):  # the suite's protocol also runs the baselines
        from hilma.eval.baseline import evaluate_navload_policy

        evaluate = evaluate_navload_policy
    else:
        evaluate = task.evaluate()
    suite = suite.smoke() if smoke else suite
    attempts = suite.attempt_count()
    if video_attempt is not None and not 1 <= video_attempt <= attempts:  # before any policy is looked up
        raise HilmaUserError(f"--video-attempt {video_attempt}: suite {suite.name}{' (--smoke)' if smoke else ''} "
                             f"has {attempts} attempt{'s' if attempts != 1 else ''}; choose 1-{attempts}")
    refs = ([(r, resolve_planner_ref(r, store, kinds, task.kind, suite.name)) for r in policies] if policies
            else _planner_refs_of_latest_run(store, kinds, task.kind))
    # a suite that names its physics evaluates there; a NavLoad suite is its own domain
    domain = suite.domain_name() if hasattr(suite, "domain_name") else suite.name
    results = []
    for name, res in refs:
        status(f"[eval] {name} on {suite.name}: loading the planner and its controller, building the envs "
               f"({suite.protocol_line()})...")
        vid = None if video is None else VideoRequest(
            Path(video) if len(refs) == 1 else Path(video).with_name(f"{Path(video).stem}-{_file_tag(name)}"
                                                                     f"{Path(video).suffix}"), video_attempt)
        out = evaluate(res, store, suite, domain, name, vid)
        out["identity"] = policy_identity(name, res.hash, read_job_spec(res.path, name))
        if res.checkpoint is not None:
            out["checkpoint"] = str(res.checkpoint)
        if plots is not None:
            png = Path(plots) / f"{_file_tag(name)}_{suite.name}.png"
            task.plot_result()(out, png, suite)
            out["plots"] = [str(png)]
        results.append(out)
    return {"suite": suite.name, "smoke": smoke, "results": results, "table": task.report_table()(results)}


def track_evaluation(out: dict[str, Any], artifacts: Path, tracking_uri: str | None,
                     plots: Path | None = None) -> str:
    """Log one `hilma eval` as an MLflow run of experiment `hilma-eval` (tag `hilma.kind = eval`: the suite, the
    policies, every plot, eval.json) with one child run per policy (hilma.tracking.log_evaluation: the metric and
    param names of every evaluation, an evaluate job's included). Returns the parent run's id."""
    import tempfile

    from hilma import tracking

    uri = tracking_uri or tracking.default_tracking_uri(artifacts)
    methods = [r["identity"]["method"] for r in out["results"]]
    suite, smoke = out["suite"], bool(out.get("smoke", False))
    name = f"eval {', '.join(methods)} on {suite}"
    run = tracking.Run.create(uri, EVAL_EXPERIMENT, Path(artifacts), name if len(name) <= 250 else name[:247] + "...",
                              {tracking.KIND_TAG: "eval", "hilma.job_kind": "eval", "hilma.suite": suite,
                               "hilma.policies": ", ".join(methods)[:5000], "hilma.smoke": str(smoke),
                               "hilma.git_commit": tracking.git_commit()})
    try:
        run.log_params({"suite": suite, "policies": ", ".join(methods)[:tracking.MAX_PARAM_LEN],
                        "smoke": str(smoke)})
        for res in out["results"]:
            files = [(p, "plots") for p in res.get("plots") or []]
            if res.get("video"):
                files.append((res["video"], "video"))
            child = tracking.log_evaluation(run, {k: v for k, v in res.items() if k != "identity"}, res["identity"],
                                            suite=suite, domain=str(res.get("domain") or suite),
                                            evaluated_by="hilma eval", smoke=smoke, files=files)
            res["mlflow_run_id"] = child.run_id
        if plots is not None:
            run.artifact(plots, "plots")
        with tempfile.TemporaryDirectory() as tmp:
            atomic_write_json(Path(tmp) / "eval.json", out)
            run.artifact(Path(tmp) / "eval.json")
        run.end()
    except BaseException:
        run.end("FAILED")
        raise
    return run.run_id
