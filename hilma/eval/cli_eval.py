"""`hilma eval`: load a suite by name, resolve each --policy REF, evaluate, and build the comparison table."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from hilma.errors import HilmaUserError, NotImplementedInHilma


def _per_policy(path: Path | None, index: int, res, many: bool, folder: bool) -> Path | None:
    """One video file / plots folder per policy when several are evaluated."""
    if path is None or not many:
        return path
    tag = f"{index}-{res.job_dir.name}" + ("" if res.weights.name == "actor.pt" else f"-{res.weights.stem}")
    tag = re.sub(r"[^A-Za-z0-9_.-]+", "_", tag)
    path = Path(path)
    return path / tag if folder else path.with_name(f"{path.stem}-{tag}{path.suffix}")


def evaluate_cli(suite: str, policies: list[str], artifacts: Path, video: Path | None = None,
                 plots: Path | None = None, smoke: bool = False) -> dict[str, Any]:
    from hilma.spec.catalog import load_suite

    spec = load_suite(suite)
    if spec.kind == "navload":
        raise NotImplementedInHilma(f"suite {spec.name}: navload evaluation (the Table I sim-to-sim protocol) is "
                                    "not built yet; only tracking suites (e.g. controller-tracking) can be evaluated")
    if not policies:
        raise HilmaUserError(f"suite {spec.name}: pass --policy (pretrained:NAME, a job directory, or a checkpoint)")

    from hilma.eval.policy_ref import load_policy, resolve_policy_ref
    from hilma.eval.tracking import evaluate_controller, markdown_table

    resolved = [resolve_policy_ref(ref, Path(artifacts)) for ref in policies]  # fail fast on any bad REF
    many = len(resolved) > 1
    results = []
    for i, res in enumerate(resolved):
        policy, _ = load_policy(res)
        out = evaluate_controller(policy, res.spec, spec, smoke=smoke,
                                  video_path=_per_policy(video, i, res, many, False),
                                  plots_dir=_per_policy(plots, i, res, many, True))
        out["job_dir"] = str(res.job_dir)
        out["weights"] = str(res.weights)
        results.append(out)
    return {"suite": spec.name, "smoke": smoke, "results": results, "table": markdown_table(results)}
