"""Hostile or broken input files: each ends in one line naming the file (and line), exit 2, no traceback,
and fast; sizes a machine cannot hold fail before any job starts."""

from __future__ import annotations

import pytest

from conftest import SPECS, hilma
from hilma.compile import compile_experiment
from hilma.errors import HilmaUserError
from hilma.run.capacity import Machine, check_capacity
from hilma.spec.experiment import Experiment
from hilma.spec.catalog import load_experiment, locator
from hilma.spec.load import load_spec
from hilma.spec.runner import RunnerSpec


def _bomb(levels: int = 9, width: int = 9) -> str:
    """`levels` lists of `width` aliases of the list before: width**levels leaves (9**9 = 387 million)."""
    lines = ["name: bomb", "l0: &l0 [" + ", ".join(["lol"] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\nstages: [{name: s, kind: stand}]\n"


def _one_line_exit_2(out) -> str:
    assert out.returncode == 2, out.stderr[-2000:]
    assert "Traceback" not in out.stderr + out.stdout
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    return lines[0]


# ---------------------------------------------------------------- 1. alias bombs


@pytest.mark.timeout(10)
def test_alias_bomb_is_rejected_before_it_expands(write):
    path = write("bomb.yaml", _bomb())
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    # l5 (9**6 leaves, on line 7) is the innermost value past 100,000 nodes: the line of its anchor
    assert err.value.lines == [f"{path}:7: <yaml>: this value expands to more than 100,000 values (aliases of "
                               "aliases?): not a spec"]


@pytest.mark.timeout(120)
def test_alias_bomb_through_the_cli(write):
    path = write("bomb.yaml", _bomb())
    assert _one_line_exit_2(hilma("validate", path, timeout=100)).startswith(f"{path}:7: <yaml>: this value expands")


@pytest.mark.timeout(10)
@pytest.mark.parametrize("text, expected", [
    ("name: &a [x, *a]\n", ":1: <yaml>: an alias refers to a value that contains it"),
    ("name: " + "[" * 150 + "]" * 150 + "\n", ":1: <yaml>: nested deeper than 100 levels"),
    ("name: " + "[" * 20000 + "]" * 20000 + "\n", ":1: <yaml>: nested deeper than 100 levels"),
], ids=["recursive", "deep", "deeper-than-pyyaml"])
def test_recursive_and_deep_yaml(write, text, expected):
    path = write("r.yaml", text)
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert err.value.lines == [f"{path}{expected}"]


@pytest.mark.timeout(10)
def test_alias_bomb_in_a_set_value(write):
    path = write("ok.yaml", "name: x\nstages: [{name: s, kind: stand}]\n")
    value = "[&a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]" + "".join(  # &f: 10**6 values
        f", &{c} [" + ", ".join([f"*{p}"] * 10) + "]" for p, c in zip("abcde", "bcdef")) + "]"
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path, [f"description={value}"])
    assert err.value.lines == ["--set: description: this value expands to more than 100,000 values (aliases of "
                               "aliases?): not a spec"]


def test_file_larger_than_a_spec(write):
    path = write("big.yaml", "name: x\n# " + "x" * (1 << 20) + "\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert err.value.lines == [f"{path}: larger than 1 MiB: not a spec file"]


# ---------------------------------------------------------------- 2. not UTF-8 text


BINARY = {"latin1": "name: caf\xe9\n".encode("latin-1"), "nul": b"name: x\x00\nstages: []\n",
          "zip": b"PK\x03\x04\x14\x00\x00\x00\x08\x00\xff\xfe\x00\x01"}


@pytest.mark.parametrize("kind", ["spec", "suites", "runners"])
@pytest.mark.parametrize("content", sorted(BINARY))
def test_binary_file_is_one_line(tmp_path, kind, content):
    folder = tmp_path / kind if kind != "spec" else tmp_path
    folder.mkdir(exist_ok=True)
    path = folder / "bad.yaml"
    path.write_bytes(BINARY[content])
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert err.value.lines[0].startswith(f"{path}: not a UTF-8 YAML text")
    if content == "latin1":  # one of each through the real CLI (validate picks the loader by folder)
        line = _one_line_exit_2(hilma("validate", path, timeout=100))
        assert line.startswith(f"{path}: not a UTF-8 YAML text")


def test_binary_runner_profile_given_to_run(tmp_path):
    runner = tmp_path / "r.yaml"
    runner.write_bytes(BINARY["nul"])
    line = _one_line_exit_2(hilma("run", SPECS / "stand.yaml", "--runner", runner, "--artifacts", tmp_path / "a",
                                  timeout=100))
    assert line == f"{runner}: not a UTF-8 YAML text (it holds NUL bytes: a binary file?)"
    assert not (tmp_path / "a" / "jobs").exists()


# ---------------------------------------------------------------- 3. empty files, a root that is no mapping


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n  # and another\n"])
def test_empty_spec_and_runner_profile(tmp_path, text):
    (tmp_path / "runners").mkdir()
    spec, runner = tmp_path / "empty.yaml", tmp_path / "runners" / "empty.yaml"
    spec.write_text(text)
    runner.write_text(text)
    for path in (spec, runner):
        line = _one_line_exit_2(hilma("validate", path, timeout=100))
        assert line == f"{path}:1: <root>: the file is empty (only blank lines or comments)"
    line = _one_line_exit_2(hilma("run", SPECS / "stand.yaml", "--runner", runner, "--artifacts", tmp_path / "a",
                                  timeout=100))
    assert line == f"{runner}:1: <root>: the file is empty (only blank lines or comments)"


@pytest.mark.parametrize("text, what", [("# a list\n- name: x\n", "a list"), ("just words\n", "a str"),
                                        ("~\n", "empty (null)"), ("42\n", "a int")])
def test_root_that_is_not_a_mapping(write, text, what):
    path = write("root.yaml", text)
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    line = 2 if text.startswith("#") else 1
    assert err.value.lines == [f"{path}:{line}: <root>: a spec file must be a mapping of fields (`name: value` "
                               f"lines), this one is {what}"]


# ---------------------------------------------------------------- 4. sizes


PLANNER = "name: x\nstages:\n  - {name: c, kind: train_controller}\n  - name: p\n    kind: train_planner\n" \
          "    controller: c\n"


@pytest.mark.parametrize("text, expected", [
    ("name: x\nstages:\n  - name: s\n    kind: stand\n    num_envs: 1000000000000\n",
     ":5: stages.s.num_envs: Input should be less than or equal to 16384"),
    ("name: x\nstages:\n  - name: c\n    kind: train_controller\n    budget: {num_envs: 100000}\n",
     ":5: stages.c.budget.num_envs: Input should be less than or equal to 16384"),
    (PLANNER + "    algorithm: {kind: droq, buffer_size: 100000000000}\n",
     ":7: stages.p.algorithm.buffer_size: Input should be less than or equal to 10000000"),
    (PLANNER + "    algorithm: {kind: droq, critic_hidden: [1000000, 1000000]}\n",
     ":7: stages.p.algorithm.critic_hidden[0]: Input should be less than or equal to 8192"),
    (PLANNER + "    algorithm: {kind: droq}\n    budget: {env_steps: 10000000000000}\n",
     ":8: stages.p.budget.env_steps: Input should be less than or equal to 100000000"),
], ids=["stand-num-envs", "budget-num-envs", "buffer-size", "layer-width", "env-steps"])
def test_sizes_past_any_machine_fail_validation(write, text, expected):
    path = write("big.yaml", text)
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert f"{path}{expected}" in err.value.lines


def test_collect_transitions_and_suite_attempts_are_bounded(write):
    path = write("c.yaml", "name: x\nstages:\n  - {name: c, kind: train_controller}\n"
                           "  - {name: p, kind: train_planner, controller: c, algorithm: {kind: droq}}\n"
                           "  - {name: k, kind: collect, policy: p, transitions: 1000000000}\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert err.value.lines == [f"{path}:5: stages.k.transitions: Input should be less than or equal to 10000000"]
    suite = write("suites/s.yaml", "kind: navload\nname: s\nattempts_per_goal: 1000000\n")
    line = _one_line_exit_2(hilma("validate", suite, timeout=100))
    assert line == f"{suite}:3: attempts_per_goal: Input should be less than or equal to 10000"


def test_memory_a_job_needs_is_checked_against_the_machine(write):
    path = write("m.yaml", "name: m\nstages:\n  - {name: c, kind: train_controller}\n  - name: p\n"
                           "    kind: train_planner\n    controller: c\n"
                           "    algorithm: {kind: droq, buffer_size: 10000000}\n"
                           "    budget: {num_envs: 64, env_steps: 1000000}\n")
    exp, suites = load_experiment(path)
    graph = compile_experiment(exp, suites)
    with pytest.raises(HilmaUserError) as err:
        check_capacity([graph.job("p")], RunnerSpec(), Machine(cpus=2, memory_bytes=2 * 2**30), None, locator(path))
    assert len(err.value.lines) == 1
    line = err.value.lines[0]
    assert line.startswith(f"{path}:7: stages.p.algorithm.buffer_size: job 'p' needs about ")
    assert "replay buffer of 10,000,000 transitions" in line and "more than the 2.0 GiB" in line
    check_capacity([graph.job("c")], RunnerSpec(), Machine(cpus=2, memory_bytes=2 * 2**30))  # fits


def test_shipped_specs_fit_a_small_machine():
    for spec in ("stand.yaml", "navload_rlpd.yaml", "controller/go1_trot.yaml"):
        if not (SPECS / spec).exists():
            continue
        exp, suites = load_experiment(SPECS / spec)
        graph = compile_experiment(exp, suites)
        check_capacity(list(graph.jobs), RunnerSpec(), Machine(cpus=2, memory_bytes=4 * 2**30))


def test_job_asking_more_cpus_than_the_runner_has_fails_before_starting(tmp_path, write):
    runner = write("small.yaml", "name: small\nnum_cpus: 1\nresources:\n  stand: {num_cpus: 2}\n")
    art = tmp_path / "art"
    line = _one_line_exit_2(hilma("run", SPECS / "stand.yaml", "--smoke", "--runner", runner, "--artifacts", art,
                                  timeout=100))
    assert line == f"{runner}:4: resources.stand.num_cpus: job 'stand' asks for 2 CPUs, runner small (num_cpus) has 1"
    assert not (art / "jobs").exists() and not (art / "mlflow.db").exists()  # nothing started
