"""The CLI as a researcher meets it: unusable --artifacts roots, unknown names with the valid ones and a
suggestion, stage paths by name, YAML syntax errors at the line of the mistake, --version, progress lines,
and smoke runs that say their numbers are not results."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT, SPECS, hilma
from hilma.errors import HilmaUserError
from hilma.spec.experiment import Experiment
from hilma.spec.load import load_spec

SMOKE_NOTE = "smoke run: budgets cut to the minimum; these numbers are not results"


def _one_line_exit_2(out: subprocess.CompletedProcess) -> str:
    assert out.returncode == 2, (out.returncode, out.stdout[-2000:], out.stderr[-2000:])
    assert "Traceback" not in out.stderr + out.stdout
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    return lines[0]


# ---------------------------------------------------------------- 1. --artifacts that cannot be used


ARTIFACT_COMMANDS = {
    "run": lambda art: ["run", SPECS / "stand.yaml", "--smoke", "--artifacts", art],
    "eval": lambda art: ["eval", "--suite", "gazebo-like", "--policy", "pretrained:navload_base", "--smoke",
                         "--artifacts", art],
    "eval-no-track": lambda art: ["eval", "--suite", "gazebo-like", "--policy", "pretrained:navload_base",
                                  "--smoke", "--no-track", "--artifacts", art],
    "ls": lambda art: ["ls", "--artifacts", art],
    "ui": lambda art: ["ui", "--artifacts", art, "--port", "5999"],
}


@pytest.mark.parametrize("command", sorted(ARTIFACT_COMMANDS))
def test_artifacts_under_a_file_is_one_line(tmp_path, command):
    (tmp_path / "a_file").write_text("not a folder\n")
    art = tmp_path / "a_file" / "art"
    line = _one_line_exit_2(hilma(*ARTIFACT_COMMANDS[command](art), timeout=120))
    assert line == f"--artifacts {art}: lies under {tmp_path / 'a_file'}, a file, not a folder"


def test_artifacts_that_is_a_file_is_one_line(tmp_path):
    (tmp_path / "a_file").write_text("x\n")
    line = _one_line_exit_2(hilma("ls", "--artifacts", tmp_path / "a_file"))
    assert line == f"--artifacts {tmp_path / 'a_file'}: is a file, not a folder"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
@pytest.mark.parametrize("command", ["run", "eval", "ui"])
def test_artifacts_in_a_read_only_folder_is_one_line(tmp_path, command):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        line = _one_line_exit_2(hilma(*ARTIFACT_COMMANDS[command](ro / "art"), timeout=120))
    finally:
        ro.chmod(0o700)
    assert line.startswith(f"--artifacts {ro / 'art'}: cannot write there: Permission denied")


@pytest.mark.skipif(not Path("/sys/kernel").is_dir(), reason="needs Linux's read-only /sys")
def test_artifacts_on_a_read_only_filesystem_is_one_line():
    art = Path("/sys/hilma-artifacts-test")
    line = _one_line_exit_2(hilma("run", SPECS / "stand.yaml", "--artifacts", art))
    assert line.startswith(f"--artifacts {art}: cannot write there: ")
    assert not art.exists()


def test_ls_of_a_root_not_made_yet_is_not_an_error(tmp_path):
    out = hilma("ls", "--artifacts", tmp_path / "nothing_yet")
    assert out.returncode == 0 and "no experiments under" in out.stdout
    assert not (tmp_path / "nothing_yet").exists()  # ls only reads


# ---------------------------------------------------------------- 2. unknown names: the valid ones, a suggestion


def test_unknown_suite_lists_suites_and_suggests():
    line = _one_line_exit_2(hilma("eval", "--suite", "gazebo", "--policy", "pretrained:navload_base", "--no-track"))
    assert line.startswith("suite 'gazebo' not found in ")
    listed = line.split("(suites: ", 1)[1].split(")", 1)[0].split(", ")
    assert {"controller-tracking", "gazebo-like", "gazebo-like-24", "gazebo-like-wide", "real-like"} <= set(listed)
    assert listed == sorted(listed) and line.endswith("; did you mean gazebo-like?")


@pytest.mark.parametrize("ref, expected", [
    ("pretrained:navload_bas", "pretrained:navload_bas: no such pretrained policy (shipped: "),
    ("navload_base", "navload_base: no such file, directory or job hash; did you mean pretrained:navload_base?"),
])
def test_unknown_pretrained_name_lists_shipped_and_suggests(ref, expected):
    line = _one_line_exit_2(hilma("eval", "--suite", "gazebo-like", "--policy", ref, "--no-track"))
    assert line.startswith(expected)
    if ref.startswith("pretrained:"):
        assert "navload_base" in line.split("shipped: ")[1] and line.endswith("did you mean pretrained:navload_base?")


@pytest.mark.parametrize("suite", ["gazebo-like", "controller-tracking"])
def test_missing_policy_path_is_no_such_file(tmp_path, suite):
    ref = tmp_path / "no" / "such_job"
    line = _one_line_exit_2(hilma("eval", "--suite", suite, "--policy", ref, "--no-track"))
    assert line.startswith(f"{ref}: no such file or directory (a --policy is pretrained:NAME, a job directory")


def test_unknown_rerun_job_lists_jobs_and_suggests(tmp_path):
    line = _one_line_exit_2(hilma("run", SPECS / "stand.yaml", "--rerun", "stnd", "--artifacts", tmp_path / "a"))
    assert line == "--rerun: no job named stnd (jobs: stand); did you mean stand?"


def test_unknown_runner_lists_profiles_and_suggests():
    line = _one_line_exit_2(hilma("run", SPECS / "stand.yaml", "--runner", "loca"))
    assert line.startswith("runner profile 'loca' not found under ") and line.endswith("did you mean local?")
    assert "cluster" in line and "local" in line


@pytest.mark.parametrize("override, expected", [
    ("stages.base_planner.budget.num_env=2",
     "--set: stages.base_planner.budget.num_env: unknown field (fields here: num_envs, iterations, env_steps, "
     "checkpoint_every, max_wall_s, eval_episodes); did you mean num_envs?"),
    ("stages.base_planer.budget.num_envs=2",
     "--set: stages.base_planer.budget.num_envs: no list item 'base_planer' in stages (names: controller, "
     "base_planner, collect, rlpd_planner, evaluate); did you mean base_planner?"),
    ("sim.timestep=0.01", "--set: sim.timestep: unknown field (fields here: timestep_s, "),
    ("stages.base_planner.kind=train_planer",
     "--set: stages.base_planner.kind: unknown kind 'train_planer' (kinds: stand, train_controller, train_planner, "
     "collect, motion_dataset, train_baseline, evaluate); did you mean train_planner?"),
    ("stages.base_planner.task.kind=navlod",
     "--set: stages.base_planner.task.kind: unknown kind 'navlod' (kinds: navload, dribble, stepostone); "
     "did you mean navload?"),
    ("stages.base_planner.algorithm.kind=droqq",
     "--set: stages.base_planner.algorithm.kind: unknown kind 'droqq' (kinds: ppo, droq, rlpd); did you mean droq?"),
])
def test_set_on_unknown_names_lists_the_valid_ones(override, expected):
    line = _one_line_exit_2(hilma("compile", SPECS / "navload_rlpd.yaml", "--set", override))
    assert line.startswith(expected), line
    if override.startswith("sim."):
        assert line.endswith("did you mean timestep_s?")


@pytest.mark.parametrize("text, expected", [
    ("name: x\nstages:\n  - name: s\n    kind: stand\n    num_env: 3\n",
     ":5: stages.s.num_env: unknown field (fields here: seed, kind, name, duration_s, num_envs); did you mean "
     "num_envs?"),
    ("name: x\nstages:\n  - name: c\n    kind: train_controller\n    algorithm: {kind: ppo, learning_rat: 1}\n",
     ":5: stages.c.algorithm.learning_rat: unknown field (fields here: kind, "),
    ("name: x\nstages:\n  - name: c\n    kind: train_controler\n",
     ":4: stages.c.kind: unknown kind 'train_controler' (kinds: stand, train_controller, "),
    ("name: x\nstages:\n  - {name: c, kind: train_controller}\n  - {name: p, kind: train_planner, controller: cc,"
     " algorithm: {kind: droq}}\n", ":4: stages.p.controller: 'cc' is not an earlier stage (known: c)"),
    ("name: x\nseeed: 1\nstages:\n  - {name: s, kind: stand}\n", ":2: seeed: unknown field (fields here: "),
])
def test_unknown_fields_and_kinds_in_yaml_suggest(write, text, expected):
    path = write("s.yaml", text)
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert len(err.value.lines) == 1 and err.value.lines[0].startswith(f"{path}{expected}"), err.value.lines
    if "learning_rat" in text:
        assert err.value.lines[0].endswith("did you mean learning_rate?")
    if "seeed" in text:
        assert err.value.lines[0].endswith("did you mean seed?")


def test_unknown_reward_term_suggests(write):
    path = write("r.yaml", "name: x\nstages:\n  - name: c\n    kind: train_controller\n    task:\n"
                           "      rewards: {foot_trackin: {weight: 1}}\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert "foot_trackin: unknown reward term (known: " in err.value.lines[0]
    assert "did you mean foot_tracking?" in err.value.lines[0]


# ---------------------------------------------------------------- 3. stage paths by name, after extends


def test_stage_paths_name_the_stage_not_the_merged_index(write):
    base = write("base.yaml", "name: base\nstages:\n  - name: first\n    kind: stand\n  - name: second\n"
                              "    kind: stand\n")
    # The child writes `second` as its first list item; merged, it is stages[1]: neither index is the user's.
    child = write("child.yaml", "extends: base.yaml\nname: child\nstages:\n  - name: second\n    num_envs: -1\n")
    line = _one_line_exit_2(hilma("validate", child))
    assert line == f"{child}:5: stages.second.num_envs: Input should be greater than 0"
    assert base.exists()
    line = _one_line_exit_2(hilma("compile", child, "--set", "stages.second.num_envs=2", "--set",
                                  "stages.first.num_envs=0"))
    assert line == "--set: stages.first.num_envs: Input should be greater than 0"


# ---------------------------------------------------------------- 4. YAML syntax errors at the real line


YAML_CASES = {
    # an unclosed quote: PyYAML gives up at the end of the file, 7 lines below
    "unclosed-double-quote": ('name: x\ndescription: "a stand\nseed: 0\nstages:\n  - name: s\n    kind: stand\n'
                              "    duration_s: 2.0\n    num_envs: 4\n", 2, "a quoted string starts on this line"),
    "unclosed-single-quote": ("name: x\ndescription: 'a stand\nseed: 0\nstages:\n  - name: s\n    kind: stand\n",
                              2, "a quoted string starts on this line and is never closed"),
    "unclosed-bracket": ("name: x\nstages: [\n  {name: s, kind: stand},\nseed: 0\nfoo: 1\nbar: 2\n", 2,
                         "a '[' opened on this line is never closed with ']'"),
    "unclosed-brace": ("name: x\nstages:\n  - name: s\n    kind: stand\n    budget: {num_envs: 32, env_steps: 1\n"
                       "    algorithm: {kind: droq}\n  - name: t\n    kind: stand\n", 5,
                       "a '{' opened on this line is never closed with '}'"),
    "missing-colon": ("name: x\nseed 0\nstages: []\n", 2, "could not find expected ':' on this line"),
    "bad-indent": ("name: x\nstages:\n  - name: s\n    kind: stand\n   duration_s: 2.0\n    num_envs: 4\n", 5,
                   "indentation does not match"),
    "tab-indent": ("name: x\nstages:\n  - name: s\n\tkind: stand\n", 4, "a tab character"),
    "colon-in-value": ("name: x\ndescription: a: b\nstages: []\n", 2, "mapping values are not allowed here"),
    "list-in-mapping": ("name: x\nseed: 0\n- stand\n", 3, "expected <block end>"),
}


@pytest.mark.parametrize("case", sorted(YAML_CASES))
def test_yaml_syntax_errors_point_at_the_mistake(write, case):
    text, line, words = YAML_CASES[case]
    path = write(f"{case}.yaml", text)
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert len(err.value.lines) == 1
    assert err.value.lines[0].startswith(f"{path}:{line}: <yaml>: malformed YAML: "), err.value.lines[0]
    assert words in err.value.lines[0]


def test_yaml_syntax_error_through_the_cli(write):
    text, line, words = YAML_CASES["unclosed-double-quote"]
    path = write("q.yaml", text)
    got = _one_line_exit_2(hilma("validate", path))
    assert got.startswith(f"{path}:{line}: <yaml>: malformed YAML: {words}") and "the file ends on line 9" in got


# ---------------------------------------------------------------- 5. --version


def test_version():
    out = hilma("--version")
    assert out.returncode == 0 and out.stderr == ""
    assert re.fullmatch(r"hilma \d+\.\d+\.\d+\S*( \(git [0-9a-f]{7,}(, uncommitted changes)?\))?\n", out.stdout)
    if (ROOT / ".git").exists():
        assert "(git " in out.stdout


# ---------------------------------------------------------------- 6. progress, smoke notes


def test_progress_lines_when_stderr_is_not_a_terminal(monkeypatch, capsys):
    from hilma.progress import Progress

    monkeypatch.delenv("HILMA_PROGRESS", raising=False)
    bar = Progress(10, "[t] counting", "things", every_s=0.0)
    for i in range(10):
        bar.update(1, f"{i + 1} done")
    bar.close()
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "[t] counting: 0/10 things, 0 s elapsed"
    assert re.fullmatch(r"\[t\] counting: 5/10 things \(5 done\), \d+ s elapsed, ETA \d+ s", err[5])
    assert err[-1].startswith("[t] counting: 10/10 things (10 done), ") and "ETA" not in err[-1]


def test_progress_modes(monkeypatch, capsys):
    from hilma import progress

    monkeypatch.setenv("HILMA_PROGRESS", "off")
    progress.Progress(3, "[t]", "x").close()
    assert capsys.readouterr().err == ""
    monkeypatch.delenv("HILMA_PROGRESS")
    assert progress.mode() == "lines"  # pytest's stderr is no terminal
    progress.share_with_workers()
    assert os.environ["HILMA_PROGRESS"] == "lines"


def test_no_reward_yet_says_why():
    from hilma.run.jobs.controller import _train_stats

    assert _train_stats({}, 2) == "reward n/a (no episode finished in 2 iterations)"
    assert _train_stats({"Train/mean_reward": float("nan")}, 2).startswith("reward n/a")
    assert _train_stats({"Train/mean_reward": 1.5, "Train/mean_episode_length": 20.0}, 5) == \
        "reward 1.50  ep_len 20  foot_tracking n/a"


def test_eval_shows_what_it_loads_and_its_progress():
    out = hilma("eval", "--suite", "gazebo-like", "--policy", "pretrained:navload_base", "--smoke", "--no-track",
                timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    err = out.stderr.splitlines()
    assert any(x.startswith("[eval] pretrained:navload_base on gazebo-like: loading the planner") for x in err)
    steps = [x for x in err if re.match(r"\[eval\] pretrained:navload_base on gazebo-like: \d+/\d+ planner steps", x)]
    assert steps and "(1/1 attempts finished)" in steps[-1], err
    assert err[-1] == SMOKE_NOTE
    assert "| pretrained:navload_base |" in out.stdout and "Traceback" not in out.stderr


def test_eval_runs_every_suite_it_is_given():
    """A repeated --suite evaluates each (it is not the last one silently): one table each, a JSON list."""
    out = hilma("eval", "--suite", "gazebo-like", "--suite", "real-like", "--policy", "pretrained:navload_base",
                "--smoke", "--no-track", "--json", timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    results = json.loads(out.stdout)
    assert [r["suite"] for r in results] == ["gazebo-like", "real-like"]
    assert all(r["results"][0]["policy"] == "pretrained:navload_base" for r in results)
    text = hilma("eval", "--suite", "gazebo-like", "--suite", "real-like", "--policy", "pretrained:navload_base",
                 "--smoke", "--no-track", timeout=600)
    assert text.returncode == 0 and "\ngazebo-like:\n" in text.stdout and "\nreal-like:\n" in text.stdout


def test_eval_checks_every_suite_before_evaluating_any(tmp_path):
    """A bad second --suite, the same suite twice, --video-attempt on an episodes suite or a policy of another task
    than a suite's is one line and exit 2 before the first suite runs (no plots written); several suites' plots go
    to a folder per suite."""
    plots = tmp_path / "plots"
    for extra, says in ((["--suite", "gazebo-lik"], "gazebo-lik"), (["--suite", "gazebo-like"], "given already"),
                        (["--suite", "controller-tracking", "--video", str(tmp_path / "v.mp4"), "--video-attempt", "1"],
                         "not attempts"),
                        (["--suite", "dribble-tracking"],
                         "pretrained:navload_base: a navload policy, and suite dribble-tracking evaluates dribble"),
                        (["--suite", "controller-tracking"], "is not a controller (train_controller) job")):
        bad = hilma("eval", "--suite", "gazebo-like", *extra, "--policy", "pretrained:navload_base", "--smoke",
                    "--no-track", "--plots", plots, timeout=120)
        assert bad.returncode == 2 and says in bad.stderr and "Traceback" not in bad.stderr, bad.stderr[-2000:]
        assert not plots.exists()
    ok = hilma("eval", "--suite", "gazebo-like", "--suite", "real-like", "--policy", "pretrained:navload_base",
               "--smoke", "--no-track", "--plots", plots, timeout=600)
    assert ok.returncode == 0, ok.stderr[-3000:]
    assert sorted(p.name for p in plots.iterdir()) == ["gazebo-like", "real-like"]
    assert all(any(p.iterdir()) for p in plots.iterdir())


def test_progress_bar_of_a_job_in_a_ray_worker_reaches_the_driver(tmp_path):
    """A job's bar in a Ray worker goes through Ray's tqdm_ray (its state printed to the worker's own stdout,
    even while the job has sys.stdout redirected as rsl-rl's loop has), and the driver draws it."""
    script = tmp_path / "bar.py"
    script.write_text(
        "import contextlib, io, os, sys\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "os.environ['HILMA_PROGRESS'] = 'bar'\n"
        "import ray\n"
        "from hilma import progress\n"
        "progress.share_with_workers()\n"
        "ray.init(address='local', num_cpus=1, include_dashboard=False, log_to_driver=True)\n"
        "@ray.remote\n"
        "def job():\n"
        "    from hilma.progress import Progress\n"
        "    with contextlib.redirect_stdout(io.StringIO()):\n"
        "        bar = Progress(5, '[job] training', 'it', lines=False)\n"
        "        for _ in range(5):\n"
        "            bar.update(1, 'going')\n"
        "        bar.close()\n"
        "    return bar._ray\n"
        "print('ray bar:', ray.get(job.remote()))\n"
        "import time; time.sleep(3)\n"
        "ray.shutdown()\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "RAY_DEDUP_LOGS": "0"})
    assert out.returncode == 0, out.stderr[-3000:]
    assert "ray bar: True" in out.stdout
    drawn = out.stderr.replace("\r", "\n")
    assert re.search(r"\[job\] training \(going\): 100%\|.*\| 5(\.0+)?/5(\.0+)? ", drawn), drawn[-2000:]
    assert "__ray_tqdm_magic_token__" not in out.stdout + out.stderr  # the driver drew it, not printed it


def test_run_smoke_says_ray_is_starting_and_that_numbers_are_not_results(tmp_path):
    out = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", tmp_path / "art", timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    assert lines[0].startswith("[run] stand: 1 job (stand), smoke budgets, hash ")
    assert re.fullmatch(r"\[run\] starting Ray \(local, \d+ CPUs\)\.\.\.", lines[1])
    assert re.fullmatch(r"\[run\] Ray started in \d+\.\d s", lines[2])
    # after the results (a Ray worker's own log lines may still arrive after it: they travel separately)
    summary = next(i for i, line in enumerate(lines) if line.startswith("stand: "))
    assert SMOKE_NOTE in lines[summary + 1:]


def test_progress_lines_do_not_repeat_the_last_one(monkeypatch, capsys):
    from hilma.progress import Progress

    monkeypatch.delenv("HILMA_PROGRESS", raising=False)
    bar = Progress(2, "[t] x", "steps", every_s=0.0)
    bar.set(2, "all done")
    bar.close()
    assert [x.split(",")[0] for x in capsys.readouterr().err.splitlines()] == ["[t] x: 0/2 steps",
                                                                              "[t] x: 2/2 steps (all done)"]
