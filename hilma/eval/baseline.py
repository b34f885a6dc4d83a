"""Table I's protocol for the end-to-end baselines, and the one dispatch from a NavLoad policy's job kind to its
evaluation (planners: hilma.eval.navload.evaluate_planner; baselines: evaluate_baseline)."""

from __future__ import annotations

import time
from functools import partial
from typing import Any

from hilma.envs.baseline_navload import make_baseline_protocol_env
from hilma.envs.navload import NavLoadDomain
from hilma.errors import NotImplementedInHilma
from hilma.eval.navload import evaluate_planner, run_protocol
from hilma.eval.video.clip import VideoRequest
from hilma.learn.baseline_policy import load_baseline
from hilma.spec.experiment import TRAIN_DOMAIN
from hilma.spec.suite import NavLoadSuite
from hilma.store import ArtifactStore, JobResult, read_job_spec

NAVLOAD_POLICY_KINDS = ("train_planner", "train_baseline")


def evaluate_baseline(baseline: JobResult, store: ArtifactStore, suite: NavLoadSuite, domain: str, name: str,
                      video: VideoRequest | None = None) -> dict[str, Any]:
    """Table I's protocol for one baseline in one domain ('train' = its training physics, fixed; else `suite`'s).
    The same attempts, timeout, success and rest rules as a planner's (run_protocol), one policy step per step."""
    spec = read_job_spec(baseline.path)
    act = load_baseline(baseline.path, spec, ref=name, weights=baseline.checkpoint)
    task = spec.stage.task
    dom = NavLoadDomain.named(domain, spec, task, suite if domain != TRAIN_DOMAIN else None)
    make_env = partial(make_baseline_protocol_env, spec, dom)
    out = run_protocol(make_env, act, suite, name, domain, video)
    out["method"] = spec.stage.algorithm.kind
    return out


def evaluate_navload_policy(result: JobResult, store: ArtifactStore, suite: NavLoadSuite, domain: str, name: str,
                            video: VideoRequest | None = None) -> dict[str, Any]:
    """A NavLoad policy of any kind built (a planner or a baseline) through Table I's protocol in `domain`. What
    hilma.run.jobs.navload.run_evaluate_job and `hilma eval` call for each policy."""
    t0 = time.time()
    if result.kind == "train_planner":
        out = evaluate_planner(result, store, suite, domain, name, video)
    elif result.kind == "train_baseline":
        out = evaluate_baseline(result, store, suite, domain, name, video)
    else:
        out = None
    if out is not None:
        out["wall_s"] = round(time.time() - t0, 2)  # what the evaluation took (its MLflow run's duration)
        return out
    raise NotImplementedInHilma(f"evaluating {result.kind} jobs ({name}) on NavLoad is not implemented (planners "
                                "and baselines only)")
