"""Shipped policies: each is the result of its shipped spec (same hash), loads safely and carries its report."""

from __future__ import annotations

import json

import pytest
import torch

from conftest import ROOT, SPECS
from hilma.compile import compile_experiment
from hilma.eval.policy_ref import load_policy
from hilma.spec.catalog import load_experiment

PRETRAINED = ROOT / "artifacts" / "pretrained"
SHIPPED = {"go1_trot": ("controller/go1_trot.yaml", "controller"),
           "navload_base": ("navload_rlpd.yaml", "base_planner"),
           "navload_rlpd": ("navload_rlpd.yaml", "rlpd_planner"),
           "navload_rs": ("table1.yaml", "reward_shaping"),
           "dribble": ("dribble.yaml", "dribble_symmetric"),
           "dribble_steady": ("dribble_steady_tune.yaml", "dribble_steady"),
           "stepostone": ("stepostone.yaml", "stepostone_planner"),
           "stepostone_state_only": ("stepostone.yaml", "stepostone_state_only")}


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_policy_is_its_specs_job(name):
    folder = PRETRAINED / name
    if not folder.exists():
        pytest.skip(f"pretrained:{name} is not shipped in this checkout")
    spec_file, job = SHIPPED[name]
    exp, suites = load_experiment(SPECS / spec_file)
    compiled = compile_experiment(exp, suites).job(job)
    result = json.loads((folder / "result.json").read_text())
    assert result["hash"] == compiled.hash, f"specs/{spec_file} no longer compiles to the shipped {name}"
    assert json.loads((folder / "spec.json").read_text()) == compiled.spec.dump()
    report = (folder / "REPORT.md").read_text()
    assert f"hilma run specs/{spec_file}" in report and "seed:" in report and "samples:" in report


def test_pretrained_controller_acts():
    if not (PRETRAINED / "go1_trot").exists():
        pytest.skip("pretrained:go1_trot is not shipped in this checkout")
    policy, resolved = load_policy("pretrained:go1_trot")
    actions = policy(torch.zeros(3, policy.obs_dim))
    assert actions.shape == (3, 12) and torch.isfinite(actions).all()



def test_cli_evaluation_uses_the_evaluate_jobs_torch_threads(monkeypatch):
    """Policy outputs depend on torch's thread count (a matrix product sums in another order), and a NavLoad
    episode amplifies the last bit: `hilma eval` runs with an evaluate job's threads, so it reproduces the
    job's table (checked bit for bit on the dev machine, BENCHMARKS.md)."""
    if not (PRETRAINED / "navload_base").exists():
        pytest.skip("pretrained:navload_base is not shipped in this checkout")
    from hilma.eval.cli_eval import evaluate_cli

    class Seen(Exception):
        """Carries the torch thread count the protocol ran with."""

    def spy(*args, **kwargs):
        raise Seen(torch.get_num_threads())

    monkeypatch.setattr("hilma.eval.navload.run_protocol", spy)
    saved = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        with pytest.raises(Seen) as seen:
            evaluate_cli("gazebo-like", ["pretrained:navload_base"], ROOT / "artifacts")
        assert seen.value.args[0] == 1 and torch.get_num_threads() == 2  # the job's 1 thread, then restored
    finally:
        torch.set_num_threads(saved)
