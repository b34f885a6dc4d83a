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
           "navload_rlpd": ("navload_rlpd.yaml", "rlpd_planner")}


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
    assert json.loads((folder / "spec.json").read_text()) == compiled.spec
    report = (folder / "REPORT.md").read_text()
    assert f"hilma run specs/{spec_file}" in report and "seed:" in report and "samples:" in report


def test_pretrained_controller_acts():
    if not (PRETRAINED / "go1_trot").exists():
        pytest.skip("pretrained:go1_trot is not shipped in this checkout")
    policy, resolved = load_policy("pretrained:go1_trot")
    actions = policy(torch.zeros(3, policy.obs_dim))
    assert actions.shape == (3, 12) and torch.isfinite(actions).all()
