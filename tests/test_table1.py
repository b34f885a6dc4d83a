"""Table I's layout (hilma/eval/table1.py) on hand-built evaluation rows, and the evaluate stage's per-policy
domains: sim-to-sim rows for every method trained in the training sim, target-domain rows for the domain RLPD
trained in, each row with its method's training-sim success and the paper's figures."""

from __future__ import annotations

import pytest

from conftest import SPECS
from hilma.errors import HilmaUserError
from hilma.eval.stats import rate_fields
from hilma.eval.table1 import table1_markdown, target_domains
from hilma.spec.catalog import load_experiment


def _row(policy: str, algorithm: str, domain: str, hits: list[bool], trained_in: str = "train",
         at_rest: list[bool] | None = None, time_s: float | None = 10.0) -> dict:
    return {"policy": policy, "domain": domain, "trained_in": trained_in, "identity": {"algorithm": algorithm},
            "attempts": len(hits), **rate_fields("success_rate", hits),
            **rate_fields("success_rate_r30cm", at_rest if at_rest is not None else [False] * len(hits)),
            "precision_radii_m": [0.3, 0.15], "avg_time_s": time_s if any(hits) else None, "falls": hits.count(False),
            "final_dist_median_m": 0.4, "final_dist_p90_m": 0.7}


def test_table1_puts_each_method_in_its_rows_with_training_success_and_the_paper():
    rows = [_row("base_planner", "droq", "train", [True] * 24),
            _row("base_planner", "droq", "gazebo-like", [True] * 7 + [False], at_rest=[True] * 2 + [False] * 6),
            _row("reward_shaping", "reward_shaping", "train", [True] * 18 + [False] * 6),
            _row("reward_shaping", "reward_shaping", "gazebo-like", [False] * 8),
            _row("base_planner", "droq", "real-like", [True] * 15 + [False] * 9),
            _row("rlpd_planner", "rlpd", "real-like", [True] * 21 + [False] * 3, trained_in="real-like")]
    assert target_domains(rows) == ["real-like"]
    md = table1_markdown(rows)
    sim, target = md.split("### Target domain `real-like`")
    lines = [ln for ln in sim.splitlines() if ln.startswith("| HiLMa") or ln.startswith("| Reward")]
    assert lines == [
        "| HiLMa-Res (`base_planner`) | gazebo-like | 24/24 (100%, 86-100) | 7/8 (88%, 53-98) | 10.0 | 1 | "
        "2/8 (25%, 7-59) | 0.40 / 0.70 | 100% / 23.2 s |",
        "| Reward Shaping (`reward_shaping`) | gazebo-like | 18/24 (75%, 55-88) | 0/8 (0%, 0-32) | - | 8 | "
        "0/8 (0%, 0-32) | 0.40 / 0.70 | 25% / 1.9 s |"]
    target_lines = [ln for ln in target.splitlines() if ln.startswith("| HiLMa")]
    assert [ln.split(" | ")[:4] for ln in target_lines] == [
        ["| HiLMa-Res (`base_planner`)", "real-like", "24/24 (100%, 86-100)", "15/24 (62%, 43-79)"],
        ["| HiLMa-Res + RLPD (`rlpd_planner`)", "real-like", "-", "21/24 (88%, 69-96)"]]
    assert target_lines[0].endswith("| 80% / 57.75 s |") and target_lines[1].endswith("| 100% / 47.6 s |")
    assert "real-like" not in sim.split("\n| method")[0]  # the target domain has no sim-to-sim row


def test_table1_spec_evaluates_rlpd_in_its_target_domain_only():
    exp, _ = load_experiment(SPECS / "table1.yaml")
    stage = next(s for s in exp.stages if s.name == "table1")
    assert stage.layout == "table1"
    assert stage.domains_of("rlpd_planner") == ("real-like",)
    assert stage.domains_of("base_planner") == ("train", "gazebo-like", "gazebo-like-24", "real-like")
    assert "real-like" not in stage.domains_of("amp")


@pytest.mark.parametrize("bad, message", [
    ("{nope: [train]}", "stages.table1.policy_domains.nope: not one of policies"),
    ("{amp: [real-like-x]}", "stages.table1.policy_domains.amp: 'real-like-x' is not one of domains")])
def test_policy_domains_name_the_evaluated_policies_and_domains(write, bad, message):
    path = write("t1.yaml", f"extends: {SPECS / 'table1.yaml'}\nstages:\n  - name: table1\n    policy_domains: {bad}\n")
    with pytest.raises(HilmaUserError) as err:
        load_experiment(path)
    assert message in str(err.value)
