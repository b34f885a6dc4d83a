"""Table I as the paper lays it out (Sec. VI-A1, VI-A3): sim-to-sim rows, every method zero-shot (trained in the
training sim, evaluated on the gazebo-like suites), then target-domain rows (the paper's real-world ones: the base
planner zero-shot and RLPD, each in the domain RLPD was trained in). One row per (method, domain), each with the
method's training-sim success beside it and the paper's figures for that method and setting."""

from __future__ import annotations

from typing import Any

from hilma.eval.navload import radius_key
from hilma.eval.stats import rate_cell
from hilma.spec.experiment import TRAIN_DOMAIN

# docs/paper.md ("Table I" and the target-domain line under it): success rate, average time to success (s)
PAPER_SIM_TO_SIM = {"droq": (1.0, 23.2), "reward_shaping": (0.25, 1.9), "amp": (0.0, None),
                    "motion_tracking": (0.625, 40.94)}
PAPER_TARGET = {"droq": (0.8, 57.75), "rlpd": (1.0, 47.6)}
METHOD_NAMES = {"droq": "HiLMa-Res", "rlpd": "HiLMa-Res + RLPD", "reward_shaping": "Reward Shaping", "amp": "AMP",
                "motion_tracking": "Motion Tracking"}


def target_domains(results: list[dict[str, Any]]) -> list[str]:
    """The domains a policy was trained in other than the training sim (RLPD's): Table I's target-domain rows."""
    return list(dict.fromkeys(r["trained_in"] for r in results if r.get("trained_in", TRAIN_DOMAIN) != TRAIN_DOMAIN))


def _algorithm(r: dict[str, Any]) -> str:
    return str((r.get("identity") or {}).get("algorithm", r.get("algorithm", "?")))


def _paper(figures: tuple[float, float | None] | None) -> str:
    if figures is None:
        return "-"
    rate, time_s = figures
    return f"{100 * rate:g}%" + (f" / {time_s:g} s" if time_s is not None else " / -")


def table1_markdown(results: list[dict[str, Any]]) -> str:
    """Markdown of Table I from an evaluate job's result rows (policy, domain, identity, trained_in, rates)."""
    targets = target_domains(results)
    train = {r["policy"]: r for r in results if r["domain"] == TRAIN_DOMAIN}
    radii = sorted({x for r in results for x in r.get("precision_radii_m", [])}, reverse=True)
    rest = radii[:1]  # the widest precision disc (0.3 m): the bar; every radius is in the precision table
    head = (["method", "evaluated on", "training-sim success", "success (entered the goal disc; 95% Wilson)",
             "avg time to success (s)", "falls"] + [f"at rest @ {x:g} m" for x in rest]
            + ["final distance median / p90 (m)", "paper: success / avg time"])
    rule = "|" + "---|" * len(head)

    def row(r: dict[str, Any], paper: dict) -> str:
        own = train.get(r["policy"])
        cells = [f"{METHOD_NAMES.get(_algorithm(r), r['policy'])} (`{r['policy']}`)", r["domain"],
                 rate_cell(own, "success_rate") if own is not None else "-", rate_cell(r, "success_rate"),
                 "-" if r.get("avg_time_s") is None else f"{r['avg_time_s']:.1f}", str(r.get("falls", "-"))]
        cells += [rate_cell(r, radius_key(x)) for x in rest]
        cells += ["-" if r.get("final_dist_median_m") is None else
                  f"{r['final_dist_median_m']:.2f} / {r['final_dist_p90_m']:.2f}", _paper(paper.get(_algorithm(r)))]
        return "| " + " | ".join(cells) + " |"

    sim_to_sim = [r for r in results if r["domain"] not in (TRAIN_DOMAIN, *targets)
                  and r.get("trained_in", TRAIN_DOMAIN) == TRAIN_DOMAIN]
    out = ["### Sim-to-sim: every method trained in the training sim, evaluated zero-shot", "",
           "| " + " | ".join(head) + " |", rule] + [row(r, PAPER_SIM_TO_SIM) for r in sim_to_sim]
    for domain in targets:
        rows = [r for r in results if r["domain"] == domain]
        out += ["", f"### Target domain `{domain}` (the paper's real-world rows): the base zero-shot, RLPD trained "
                "there", "", "| " + " | ".join(head) + " |", rule] + [row(r, PAPER_TARGET) for r in rows]
    n_train = {r["attempts"] for r in train.values()}
    out += ["", f"Training-sim success: {', '.join(map(str, sorted(n_train))) or 'no'} attempts in the training sim "
            "with the sim-to-sim protocol. Paper: Table I (Gazebo, 8 attempts) and its target-domain line (the real "
            "robot); the paper reports no intervals."]
    return "\n".join(out) + "\n"
