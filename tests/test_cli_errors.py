"""Bad input through the real CLI: one line per problem naming file, line and field; exit 2; no traceback."""

from __future__ import annotations

import pytest

from conftest import SPECS, hilma

CASES = {
    "malformed": ("name: x\nstages: [\n  {name: s, kind: stand\n", ":3: <yaml>: malformed YAML: a '{' opened on "
                  "this line is never closed with '}' (the file ends on line 4)"),
    "unknown_field": ("name: x\nstages:\n  - name: s\n    kind: stand\n    duraton_s: 3\n",
                      ":5: stages.s.duraton_s: unknown field (fields here: seed, kind, name, duration_s, num_envs); "
                      "did you mean duration_s?"),
    "out_of_range": ("name: x\nstages:\n  - name: s\n    kind: stand\n    num_envs: -4\n",
                     ":5: stages.s.num_envs: Input should be greater than 0"),
    "unknown_kind": ("name: x\nstages:\n  - name: s\n    kind: walk\n", ":4: stages.s.kind: unknown kind 'walk' "
                     "(kinds: stand, train_controller, train_planner, collect, motion_dataset, train_baseline, evaluate)"),
    "duplicate_key": ("name: x\nname: y\nstages: [{name: s, kind: stand}]\n", ":2: name: duplicate key"),
    "merge_key": ("name: x\nbase: &b {kind: stand}\nstages: [{<<: *b, name: s}]\n",
                  ":3: <yaml>: merge keys (`<<:`) are not supported"),
    "python_tag": ("name: !!python/object:os.system x\nstages: [{name: s, kind: stand}]\n",
                   ":1: <yaml>: could not determine a constructor for the tag"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_spec_exits_2_with_location(write, case):
    text, expected = CASES[case]
    path = write(f"{case}.yaml", text)
    out = hilma("validate", path, timeout=120)
    assert out.returncode == 2, out.stderr
    assert f"{path}{expected}" in out.stderr
    assert "Traceback" not in out.stderr + out.stdout


def test_bad_override_and_missing_file(tmp_path):
    out = hilma("compile", SPECS / "stand.yaml", "--set", "stages.stand.num_envs=zero")
    assert out.returncode == 2 and "--set: stages.stand.num_envs: Input should be a valid integer" in out.stderr
    out = hilma("compile", tmp_path / "nope.yaml")
    assert out.returncode == 2 and "nope.yaml: file not found" in out.stderr
    assert "Traceback" not in out.stderr


def test_missing_extends_base(write):
    path = write("child.yaml", "extends: missing_base.yaml\nname: x\n")
    out = hilma("validate", path)
    assert out.returncode == 2 and f"{path}:1: extends: base file missing_base.yaml not found" in out.stderr


def test_unbuilt_job_kind_fails_before_running(tmp_path, write):
    spec = write("b.yaml", "name: base\nstages:\n  - {name: c, kind: train_controller, eval_suite: null}\n"
                           "  - {name: b, kind: train_baseline, task: {kind: dribble},"
                           " algorithm: {kind: reward_shaping}}\n")
    out = hilma("run", spec, "--artifacts", tmp_path / "art")
    assert out.returncode == 2
    assert ("job 'b' (kind train_baseline): not implemented yet: the reward_shaping baseline on dribble (built for: "
            "navload)") in out.stderr
    assert not (tmp_path / "art" / "jobs").exists()  # nothing started


def test_unbuilt_planner_task_fails_before_running(tmp_path, write):
    spec = write("s.yaml", "name: stepostone\nstages:\n  - {name: c, kind: train_controller, eval_suite: null}\n"
                           "  - {name: p, kind: train_planner, controller: c, task: {kind: stepostone},"
                           " observation: {depth: {}}, algorithm: {kind: droq}}\n")
    out = hilma("run", spec, "--artifacts", tmp_path / "art", timeout=120)
    assert out.returncode == 2 and "not implemented yet: droq for stepostone (built: ppo)" in out.stderr
    assert not (tmp_path / "art" / "jobs").exists()
