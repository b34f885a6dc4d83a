"""Interval estimates for evaluation figures, and the CSV of several evaluations' numbers."""

from __future__ import annotations

import math
from typing import Any

Z95 = 1.959963984540054  # the standard normal's 97.5% quantile


def wilson_interval(successes: int, attempts: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a success rate (Wilson 1927): well behaved at 0% and 100% and for few
    attempts, where the normal approximation's p +- z sqrt(p(1-p)/n) collapses to a point."""
    if attempts <= 0:
        return (0.0, 1.0)
    if not 0 <= successes <= attempts:
        raise ValueError(f"successes must be in [0, {attempts}], got {successes}")
    p = successes / attempts
    z2 = z * z
    centre = (p + z2 / (2 * attempts)) / (1 + z2 / attempts)
    half = z * math.sqrt(p * (1 - p) / attempts + z2 / (4 * attempts * attempts)) / (1 + z2 / attempts)
    return (max(0.0, centre - half), min(1.0, centre + half))


def rate_fields(key: str, hits) -> dict[str, float | int]:
    """A success rate as an evaluation reports it: `key` (the rate; 0 with no attempts), `key_successes` and the
    95% Wilson interval `key_ci_low`, `key_ci_high`, from one bool per attempt."""
    hits = [bool(h) for h in hits]
    k, n = sum(hits), len(hits)
    lo, hi = wilson_interval(k, n)
    return {key: k / n if n else 0.0, f"{key}_successes": k, f"{key}_ci_low": lo, f"{key}_ci_high": hi}


def rate_cell(r: dict[str, Any], key: str) -> str:
    """A rate of a result as a table cell: `k/n (rate%, low-high)` with its 95% Wilson interval; `-` if absent."""
    if key not in r:
        return "-"
    return (f"{r[f'{key}_successes']}/{r['attempts']} ({100 * r[key]:.0f}%, "
            f"{100 * r[f'{key}_ci_low']:.0f}-{100 * r[f'{key}_ci_high']:.0f})")


def results_csv(results: list[dict[str, Any]]) -> str:
    """One CSV row per (policy, suite): every number of the result (the same keys as its MLflow run's metrics)."""
    keys = sorted({k for r in results for k, v in r.items()
                   if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "seed"})
    lines = [",".join(["method", "suite", "domain", *keys])]
    for r in results:
        lines.append(",".join([r["policy"], r["suite"], r["domain"]]
                              + ["" if r.get(k) is None else f"{r[k]:.6g}" for k in keys]))
    return "\n".join(lines) + "\n"
