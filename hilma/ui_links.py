"""The MLflow UI pages for a researcher's common questions, as links into `hilma ui` (MLflow 3.18's web app).

MLflow 3's UI opens on its GenAI flavour (traces, judges) unless told otherwise: its sidebar's workflow switch
(GenAI / Model training, kept in the browser's localStorage `mlflow.workflowType`, GenAI by default) decides
what an experiment page shows first, and the URL's `workflowType=machine_learning` sets it for that page. Every
link here carries it, and opens either on the runs table in a view hilma saved in the experiment (as MLflow's own
"Share" button saves one: an experiment tag `mlflow.sharedViewState.KEY` with the search, sort and columns,
opened by `viewStateShareKey=KEY`; hilma.tracking.shared_views), or on the compare page of a set of runs.
Flipping the switch to "Model training" once keeps a browser on the runs table for plain links too.
"""

from __future__ import annotations

import json
from urllib.parse import quote, urlencode

from hilma import tracking

WORKFLOW = {"workflowType": "machine_learning"}
EVALUATIONS = f"tags.`{tracking.KIND_TAG}` = '{tracking.EVALUATION}'"
JOBS = f"tags.`{tracking.KIND_TAG}` = 'job'"


def _query(**params: str) -> str:
    return urlencode({**WORKFLOW, **{k: v for k, v in params.items() if v}}, quote_via=quote)


def runs_url(base: str, experiment_id: str, view: str = "", mode: str = "") -> str:
    """An experiment's runs table (mode CHART: its charts), in one of hilma's saved views (tracking.shared_views:
    the search, sort and columns; MLflow ignores a saved view when the URL also has a search)."""
    return f"{base}/#/experiments/{experiment_id}/runs?" + _query(viewStateShareKey=view, compareRunsMode=mode)


def compare_url(base: str, run_ids: list[str], experiment_ids: list[str]) -> str:
    """MLflow's compare page of `run_ids`: a column per run, a row per param and metric."""
    return (f"{base}/#/compare-runs?runs={quote(json.dumps(run_ids))}"
            f"&experiments={quote(json.dumps(sorted(set(experiment_ids), key=int)))}&" + _query())


def latest_evaluations(tracking_uri: str) -> list[tuple[str, list]]:
    """(what evaluated them, their runs) for the newest evaluating run of each experiment: its evaluation child
    runs (one per policy and suite), oldest first."""
    from mlflow.entities import ViewType

    c = tracking.client(tracking_uri)
    out = []
    for exp in c.search_experiments(view_type=ViewType.ACTIVE_ONLY):
        runs = c.search_runs([exp.experiment_id], EVALUATIONS, max_results=1000,
                             order_by=["attributes.start_time DESC"])
        if not runs:
            continue
        parent = runs[0].data.tags.get("mlflow.parentRunId")
        group = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent]
        try:
            by = c.get_run(parent).info.run_name if parent else exp.name
        except Exception:  # noqa: BLE001 - a deleted parent
            by = runs[0].data.tags.get("hilma.evaluated_by", exp.name)
        out.append((f"{exp.name}: {by}", list(reversed(group))))
    return out


def common_links(tracking_uri: str, base: str) -> list[tuple[str, str]]:
    """(question, URL) for the store's experiments: what `hilma ui` prints."""
    from mlflow.entities import ViewType

    c = tracking.client(tracking_uri)
    exps = [e for e in c.search_experiments(view_type=ViewType.ACTIVE_ONLY)
            if c.search_runs([e.experiment_id], f"tags.`{tracking.KIND_TAG}` != ''", max_results=1)]
    for e in exps:
        tracking.ensure_experiment_tags(c, e)  # the saved views of a store logged before hilma made them
    links: list[tuple[str, str]] = [("Every experiment (runs table first)", f"{base}/#/experiments?" + _query())]
    for e in exps:
        if c.search_runs([e.experiment_id], EVALUATIONS, max_results=1):
            links.append((f"{e.name}: which policy does best on which suite? Every evaluation, one row per "
                          "(policy, suite), its params and metrics as columns, best success first",
                          runs_url(base, e.experiment_id, tracking.EVALUATIONS_VIEW)))
    for what, runs in latest_evaluations(tracking_uri):
        if len(runs) > 1:
            methods = ", ".join(dict.fromkeys(r.data.params.get("method", "?") for r in runs))
            links.append((f"Compare {methods} metric by metric (the latest evaluations of {what})",
                          compare_url(base, [r.info.run_id for r in runs], [r.info.experiment_id for r in runs])))
    for e in exps:
        if c.search_runs([e.experiment_id], JOBS, max_results=1):
            links.append((f"{e.name}: training curves of its jobs (cached and shipped ones too)",
                          runs_url(base, e.experiment_id, tracking.JOBS_VIEW, mode="CHART")))
            links.append((f"{e.name}: each `hilma run` with its jobs and evaluations nested",
                          runs_url(base, e.experiment_id)))
    return links
