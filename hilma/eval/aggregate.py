"""A sweep's evaluations aggregated per method: each seed's row, and the mean with a 95% interval over seeds.

Input: the evaluate jobs' result dicts (`results`: one dict per policy and domain, with `policy`, `domain`,
`success_rate`, `attempts` and other numbers), each with the jobs it evaluated and their sweep values.

- A *run* is one (policy job, domain) row. The same policy job evaluated by several points' evaluate jobs (a
  base planner every point shares) is one run, counted once.
- A *method* is the policy's stage with the values of the non-seed axes its job depends on
  (`rlpd_planner[bc_weight=0.4]`); its runs differ in the seed axes only (an axis whose path ends in `seed`).
- The interval [choice]: Student-t over the per-seed rates, mean +- t(0.975, n - 1) * s / sqrt(n) with s the
  sample standard deviation (n - 1), clipped to [0, 1]. It treats each seed's rate as one draw of the method's
  success rate, so it covers the spread between seeds (training noise, which dominates with 8-24 attempts
  per seed) rather than only the attempts' binomial noise (each run's own Wilson interval, shown on its row).
  With 3 seeds t(0.975, 2) = 4.303: wide, as 3 seeds are. n = 1: no interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from hilma.spec.sweep import label_of

METRIC = "success_rate"
RATE_PREFIX = "success_rate"  # success_rate and success_rate_r{N}cm: rates in [0, 1]
SKIP_SUFFIXES = ("_successes", "_ci_low", "_ci_high")
CONFIDENCE = 0.95

# t(0.975, df) for df = 1..30 (scipy.stats.t.ppf(0.975, df), 9 digits); larger df by a Cornish-Fisher series.
T975 = (12.706204736, 4.30265273, 3.182446305, 2.776445105, 2.570581836, 2.446911851, 2.364624252,
        2.306004135, 2.262157163, 2.228138852, 2.20098516, 2.17881283, 2.160368656, 2.144786688, 2.131449546,
        2.119905299, 2.109815578, 2.10092204, 2.093024054, 2.085963447, 2.079613845, 2.073873068, 2.06865761,
        2.063898562, 2.059538553, 2.055529439, 2.051830516, 2.048407142, 2.045229642, 2.042272456)
Z975 = 1.959963984540054


def t975(df: int) -> float:
    """The 97.5% quantile of Student's t with `df` degrees of freedom (two-sided 95%)."""
    if df < 1:
        raise ValueError("df must be at least 1")
    if df <= len(T975):
        return T975[df - 1]
    z = Z975  # Cornish-Fisher expansion in 1/df: under 2e-6 off for df > 30
    return (z + (z ** 3 + z) / (4 * df) + (5 * z ** 5 + 16 * z ** 3 + 3 * z) / (96 * df ** 2)
            + (3 * z ** 7 + 19 * z ** 5 + 17 * z ** 3 - 15 * z) / (384 * df ** 3))


@dataclass(frozen=True)
class Interval:
    mean: float
    low: float | None  # None: one value, no interval
    high: float | None
    n: int
    std: float | None


def t_interval(values: list[float], clip: tuple[float, float] | None = (0.0, 1.0)) -> Interval:
    """Mean and Student-t 95% interval of `values` (clipped to `clip`; None for unbounded numbers)."""
    n = len(values)
    if n == 0:
        raise ValueError("no values")
    mean = sum(values) / n
    if n == 1:
        return Interval(mean, None, None, 1, None)
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = t975(n - 1) * std / math.sqrt(n)
    low, high = mean - half, mean + half
    if clip is not None:
        low, high = max(clip[0], low), min(clip[1], high)
    return Interval(mean, low, high, n, std)


@dataclass(frozen=True)
class PolicyJob:
    """The job an evaluate job evaluated for one of its policies, and its sweep values (axis label, value)."""

    job: str
    variant: tuple[tuple[str, Any], ...] = ()


@dataclass(frozen=True)
class SweepEvaluation:
    """One evaluate job of a sweep: its result dict, the job behind each policy it names, and the values of
    axes that address the evaluate stage's own fields (a method differs by those too)."""

    result: Mapping[str, Any]
    policies: Mapping[str, PolicyJob]
    own: tuple[tuple[str, Any], ...] = ()


@dataclass
class SeedRun:
    method: str
    policy: str
    domain: str
    seed: str  # "seed=1", or "" where the policy job has no seed axis (one run)
    job: str
    row: dict[str, Any]


@dataclass
class MethodResult:
    method: str
    policy: str
    domain: str
    runs: list[SeedRun] = field(default_factory=list)
    stats: dict[str, Interval] = field(default_factory=dict)

    @property
    def attempts(self) -> int:
        return int(sum(r.row.get("attempts", 0) or 0 for r in self.runs))


def _numeric(row: Mapping[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in row.items() if isinstance(v, (int, float)) and not isinstance(v, bool)
            and not k.endswith(SKIP_SUFFIXES) and k != "attempts"}


def seed_runs(evaluations: list[SweepEvaluation], seed_axes: tuple[str, ...] | list[str]) -> list[SeedRun]:
    """Every distinct (policy job, domain) row, with its method and seed labels."""
    seeds = set(seed_axes)
    seen: set[tuple] = set()
    runs: list[SeedRun] = []
    for ev in evaluations:
        own_other = tuple((k, v) for k, v in ev.own if k not in seeds)
        for row in ev.result.get("results", []) or []:
            policy = row["policy"]
            ref = ev.policies.get(policy, PolicyJob(policy))
            mine = dict(ref.variant)  # the policy job's axes, then the evaluation's own
            variant = tuple(ref.variant) + tuple((k, v) for k, v in ev.own if k not in mine)
            key = (ref.job, row["domain"], label_of(own_other))
            if key in seen:
                continue
            seen.add(key)
            other = tuple((k, v) for k, v in variant if k not in seeds)
            seed = tuple((k, v) for k, v in ref.variant if k in seeds)
            method = f"{policy}[{label_of(other)}]" if other else policy
            runs.append(SeedRun(method, policy, row["domain"], label_of(seed), ref.job, dict(row)))
    return runs


def aggregate(evaluations: list[SweepEvaluation], seed_axes: tuple[str, ...] | list[str]) -> list[MethodResult]:
    """Per method and domain: its runs (one per seed) and, for every number of the rows, the mean with its
    Student-t 95% interval over them (rates clipped to [0, 1])."""
    groups: dict[tuple[str, str], MethodResult] = {}
    for run in seed_runs(evaluations, seed_axes):
        g = groups.setdefault((run.method, run.domain), MethodResult(run.method, run.policy, run.domain))
        g.runs.append(run)
    for g in groups.values():
        keys = list(dict.fromkeys(k for r in g.runs for k in _numeric(r.row)))
        for k in keys:
            values = [_numeric(r.row)[k] for r in g.runs if k in _numeric(r.row)]
            if len(values) == len(g.runs):  # a number every run has (avg_time_s is None without a success)
                g.stats[k] = t_interval(values, (0.0, 1.0) if k.startswith(RATE_PREFIX) else None)
    return list(groups.values())


# ---------------------------------------------------------------- report


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def _wilson(row: Mapping[str, Any], key: str) -> str:
    lo, hi = row.get(f"{key}_ci_low"), row.get(f"{key}_ci_high")
    return "-" if lo is None or hi is None else f"{100 * lo:.1f}-{100 * hi:.1f}% (Wilson)"


def _t(iv: Interval | None) -> str:
    if iv is None:
        return "-"
    return "n/a (1 run)" if iv.low is None else f"{100 * iv.low:.1f}-{100 * iv.high:.1f}% (t, n={iv.n})"


def sweep_markdown(results: list[MethodResult], title: str = "") -> str:
    """One table: per domain and method, a row per seed (its rate with the attempts' Wilson interval), then the
    mean over seeds with the Student-t 95% interval; at-rest rates as means."""
    rate_keys = sorted({k for g in results for k in g.stats if k.startswith(RATE_PREFIX) and k != METRIC},
                       key=lambda k: -int("".join(c for c in k if c.isdigit()) or 0))
    head = ["method", "domain", "run", "success", "95% interval", "attempts"] + [
        k.replace("success_rate_r", "at rest @ ").replace("cm", " cm") for k in rate_keys]
    lines = []
    if title:
        lines += [f"## {title}", ""]
    lines += ["Mean over seeds with a 95% Student-t interval (mean +- t(0.975, n-1) s / sqrt(n), clipped to "
              "[0, 100%]); each run's own interval is Wilson's over its attempts.", "",
              "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    domains = list(dict.fromkeys(g.domain for g in results))
    for d in domains:
        for g in [g for g in results if g.domain == d]:
            for r in g.runs:
                cells = [g.method, d, r.seed or "one run", _pct(r.row.get(METRIC)), _wilson(r.row, METRIC),
                         str(r.row.get("attempts", "-"))] + [_pct(r.row.get(k)) for k in rate_keys]
                lines.append("| " + " | ".join(cells) + " |")
            if len(g.runs) > 1:
                iv = g.stats.get(METRIC)
                cells = [g.method, d, f"**mean of {len(g.runs)}**", f"**{_pct(iv.mean if iv else None)}**", _t(iv),
                         str(g.attempts)] + [_pct(g.stats[k].mean) if k in g.stats else "-" for k in rate_keys]
                lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def sweep_json(results: list[MethodResult]) -> list[dict[str, Any]]:
    return [{"method": g.method, "policy": g.policy, "domain": g.domain,
             "runs": [{"seed": r.seed, "job": r.job, **_numeric(r.row), "attempts": r.row.get("attempts")}
                      for r in g.runs],
             "stats": {k: {"mean": iv.mean, "low": iv.low, "high": iv.high, "n": iv.n, "std": iv.std}
                       for k, iv in g.stats.items()}}
            for g in results]
