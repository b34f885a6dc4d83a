"""The `hilma` command line: parse, call one function, print. User mistakes exit 2 with one line each."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Optional

import typer

from hilma.errors import USER_ERROR_EXIT_CODE, HilmaJobError, HilmaUserError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="HiLMa-Res experiments: validate, compile, run, evaluate, compare.")
bench_app = typer.Typer(no_args_is_help=True, help="Speed benchmarks (figures go to BENCHMARKS.md).")
app.add_typer(bench_app, name="bench")

DEFAULT_ARTIFACTS = Path("artifacts")
SetOpt = typer.Option(None, "--set", help="Override a field: a.b.c=value (list items by index or name).")
SMOKE_NOTE = "smoke run: budgets cut to the minimum; these numbers are not results"


def _version_line() -> str:
    """`hilma 0.1.0`, and the commit when hilma runs from a git checkout."""
    import subprocess
    from importlib import metadata

    try:
        version = metadata.version("hilma")
    except metadata.PackageNotFoundError:
        version = "unknown (not installed)"
    line = f"hilma {version}"
    root = Path(__file__).resolve().parents[1]
    if (root / ".git").exists():
        try:
            out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                                 text=True, timeout=5)
            dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=5).stdout.strip()
            if out.returncode == 0 and out.stdout.strip():
                line += f" (git {out.stdout.strip()}{', uncommitted changes' if dirty else ''})"
        except (OSError, subprocess.SubprocessError):
            pass
    return line


def _show_version(value: bool) -> None:
    if value:
        typer.echo(_version_line())
        raise typer.Exit(0)


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_show_version, is_eager=True,
                                       help="Print hilma's version (and git commit) and exit.")) -> None:
    """HiLMa-Res experiments: validate, compile, run, evaluate, compare."""


def _artifacts_root(path: Path, write: bool = True) -> Path:
    """Check an --artifacts root before anything else uses it: one line, not a traceback from deep inside
    (mkdir, sqlite, MLflow). A root that exists must be a folder, and no part of its path a file; one that
    is written to must be creatable and writable (tried, not guessed from permission bits)."""
    import errno
    import tempfile

    path = Path(path).expanduser()
    probe = path
    while not probe.exists() and not probe.is_symlink() and probe != probe.parent:
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        why = "is a file, not a folder" if probe == path else f"lies under {probe}, a file, not a folder"
        raise HilmaUserError(f"--artifacts {path}: {why}")
    if not write:
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=".hilma-write-check-", dir=path)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        why = exc.strerror or errno.errorcode.get(exc.errno or 0, str(exc))
        where = f" ({exc.filename})" if exc.filename and Path(exc.filename) != path else ""
        raise HilmaUserError(f"--artifacts {path}: cannot write there: {why}{where}") from None
    return path


SweepOpt = typer.Option(None, "--sweep", help="Sweep a field (repeatable; the grid is the product): "
                        "a.b.c=V1,V2,... or a.b.c=[V1, V2] (a YAML list, for list values: [[256, 256], [512, 512]]).")


def _spec_kind(path: Path) -> str:
    parts = {p.name for p in path.resolve().parents}
    if "runners" in parts:
        return "runner"
    if "suites" in parts:
        return "suite"
    return "experiment"


def _yaml_files(paths: list[Path]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            out += sorted(list(p.rglob("*.yaml")) + list(p.rglob("*.yml")))
        else:
            out.append(p)
    return out


@app.command()
def validate(paths: list[Path] = typer.Argument(..., help="Spec files or folders (specs/, runners/)."),
             overrides: Optional[list[str]] = SetOpt) -> None:
    """Validate spec, suite and runner files."""
    from hilma.spec.catalog import load_experiment, load_runner, load_suite
    from hilma.spec.sweep import load_sweep

    problems: list[str] = []
    files = _yaml_files(paths)
    for path in files:
        try:
            kind = _spec_kind(path)
            if kind == "runner":
                load_runner(str(path))
            elif kind == "suite":
                load_suite(str(path))
            else:
                load_experiment(path, overrides or [])
                load_sweep(path, overrides or [])  # every point of its sweep: section validates as a spec too
            typer.echo(f"ok  {path}")
        except HilmaUserError as exc:
            problems += exc.lines
    if problems:
        raise HilmaUserError(problems)


def _compile(spec: Path, overrides: list[str] | None, smoke: bool, sweeps: list[str] | None = None):
    from hilma.compile.sweep import compile_spec

    return compile_spec(spec, overrides or [], sweeps or [], smoke=smoke)


@app.command("compile")
def compile_cmd(spec: Path, overrides: Optional[list[str]] = SetOpt, sweeps: Optional[list[str]] = SweepOpt,
                smoke: bool = typer.Option(False, help="Compile with smoke budgets."),
                as_json: bool = typer.Option(False, "--json", help="Print jobs, graphs and the resolved spec.")) -> None:
    """Show the job graph (and env/learner graphs) a spec compiles to."""
    graph = _compile(spec, overrides, smoke, sweeps)
    if as_json:
        typer.echo(json.dumps(graph.to_json(), indent=2))
    else:
        typer.echo(graph.describe())


@app.command()
def run(spec: Path, overrides: Optional[list[str]] = SetOpt, sweeps: Optional[list[str]] = SweepOpt,
        smoke: bool = typer.Option(False, help="Least budgets that run every code path (minutes)."),
        artifacts: Path = typer.Option(DEFAULT_ARTIFACTS, help="Output root."),
        runner: Optional[str] = typer.Option(None, help="Runner profile: a name under runners/ or a file."),
        tracking_uri: Optional[str] = typer.Option(None, help="MLflow tracking URI (default: sqlite in artifacts)."),
        force: bool = typer.Option(False, help="Rerun every job even if its hash has a result (from scratch; "
                                   "a previous result is kept as jobs/HASH.replaced-TIME)."),
        rerun: Optional[list[str]] = typer.Option(None, help="Rerun this job (repeatable) and all downstream, "
                                                  "from scratch (previous results kept as with --force)."),
        only: Optional[list[str]] = typer.Option(None, help="Run only this job or stage (repeatable) and the "
                                                 "jobs it needs; the others are left for a later run.")) -> None:
    """Run an experiment: every job on Ray, logged to MLflow, cached by spec hash."""
    from hilma.spec.catalog import load_runner, locator, runner_path

    artifacts = _artifacts_root(artifacts)
    graph = _compile(spec, overrides, smoke, sweeps)
    profile = load_runner(runner)
    jobs = graph.topological()
    typer.echo(f"[run] {graph.experiment}: {len(jobs)} job{'s' if len(jobs) != 1 else ''} "
               f"({', '.join(j.name for j in jobs)}){', smoke budgets' if smoke else ''}, hash {graph.hash}")
    from hilma.run.scheduler import run_graph

    try:
        results = run_graph(graph, artifacts, profile, tracking_uri, force=force, rerun=tuple(rerun or ()),
                            only=tuple(only or ()),
                            spec_where=locator(spec, overrides or []),
                            runner_where=locator(runner_path(runner), default=f"runner {profile.name}"))
    except KeyboardInterrupt:  # Ctrl-C, SIGTERM or SIGHUP: 128 + the signal, as a shell says
        from hilma.run.scheduler import stop_signal

        raise typer.Exit(128 + stop_signal())
    for name, res in results.items():
        if res.summary:
            typer.echo(f"{name}: {res.summary}")
    if graph.sweep is not None:  # the sweep's table, aggregated over seeds (hilma/run/sweep.py)
        from hilma.run.sweep import report_path

        if report_path(artifacts, graph.experiment).exists():
            typer.echo("\n" + report_path(artifacts, graph.experiment).read_text())
    if smoke:
        typer.echo(SMOKE_NOTE)


@app.command()
def ls(artifacts: Path = typer.Option(DEFAULT_ARTIFACTS, help="Output root.")) -> None:
    """Experiments and jobs under an artifacts root, with status and cache state."""
    from hilma.run.lease import Lease
    from hilma.store import ArtifactStore
    from hilma.storage import read_json

    artifacts = _artifacts_root(artifacts, write=False)
    store = ArtifactStore(artifacts)

    def status(job_hash: str) -> str:
        holder = Lease.for_job(store.job_dir(job_hash)).holder()
        running = f", running ({holder.describe()})" if holder is not None and holder.alive() else ""
        return store.status(job_hash) + running

    exp_root = artifacts / "experiments"
    if not exp_root.is_dir():
        typer.echo(f"no experiments under {artifacts}")
        return
    for exp_dir in sorted(exp_root.iterdir()):
        record = read_json(exp_dir / "last_run.json")
        if not record:
            continue
        typer.echo(f"{record['experiment']}  hash {record['hash']}  last run: {record.get('status', 'running?')}"
                   f"{'  (smoke)' if record.get('smoke') else ''}")
        for j in record["jobs"]:
            typer.echo(f"  {j['name']:<16} {j['kind']:<17} {j['hash']}  {status(j['hash'])}")


@app.command()
def ui(artifacts: Path = typer.Option(DEFAULT_ARTIFACTS), port: int = 5000,
       host: str = typer.Option("127.0.0.1", help="Bind address (loopback unless told otherwise)."),
       tracking_uri: Optional[str] = None) -> None:
    """Start the MLflow UI over the same store, to compare runs."""
    import signal
    import subprocess

    from hilma.tracking import default_tracking_uri

    artifacts = _artifacts_root(artifacts)  # MLflow creates its database there
    uri = tracking_uri or default_tracking_uri(artifacts)
    base = f"http://{host}:{port}"
    typer.echo(f"MLflow UI on {base} over {uri}")
    _print_links(uri, base)
    cmd = [sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", uri, "--host", host,
           "--port", str(port), "--workers", "1"]
    # `mlflow ui` runs its web server and job consumers as children of its own: a signal to `hilma ui` alone left
    # them holding the port. So they get a session (process group) of their own, stopped as one when `hilma ui`
    # gets SIGTERM, SIGHUP (its terminal closed: the server, off that terminal now, would not get it) or Ctrl-C,
    # or when the server exits.
    def on_signal(signum, _frame):
        raise typer.Exit(128 + signum)

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGHUP)
                if signal.getsignal(sig) is not signal.SIG_IGN}  # under nohup, a hangup stays ignored
    proc = None
    try:
        proc = subprocess.Popen(cmd, start_new_session=True)
        code = proc.wait()  # Ctrl-C: KeyboardInterrupt from here
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if proc is not None:
            _stop_group(proc)
    raise typer.Exit(code if code >= 0 else 128 - code)  # killed by signal N: 128+N, as a shell says


def _print_links(uri: str, base: str) -> None:
    """The pages for the common questions (hilma/ui_links.py); the store unreadable: one line, the UI still starts."""
    from hilma.ui_links import common_links

    try:
        links = common_links(uri, base)
    except Exception as exc:  # noqa: BLE001 - the UI itself says more
        typer.echo(f"(no links: the store did not answer: {type(exc).__name__}: {str(exc)[:200]})")
        return
    typer.echo("Open (each link shows MLflow's runs view, not its GenAI pages; README.md, 'Comparing runs'):")
    for question, url in links:
        typer.echo(f"  {question}:\n    {url}")


def _stop_group(proc, grace_s: float = 10.0) -> None:
    """SIGTERM the process group `proc` leads; SIGKILL what is left of it after `grace_s`."""
    import signal
    import time

    try:
        os.killpg(proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline:
            proc.poll()  # reap the leader: a zombie still counts as a member of its group
            os.killpg(proc.pid, 0)  # ProcessLookupError once the whole group has exited
            time.sleep(0.1)
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


@app.command("eval")
def eval_cmd(suite: list[str] = typer.Option(..., help="Suite name (specs/suites/) or file; repeat it for several "
                                              "suites (one table each)."),
             policy: Optional[list[str]] = typer.Option(None, help="pretrained:NAME, a checkpoint, or a job dir."),
             artifacts: Path = typer.Option(DEFAULT_ARTIFACTS),
             as_json: bool = typer.Option(False, "--json", help="Print the result as JSON (a list of them for "
                                          "several suites)."),
             video: Optional[Path] = typer.Option(None, help="Write an MP4 here: every attempt of a NavLoad suite "
                                                  "in order (the goal drawn, a text line), a controller suite's first "
                                                  "episode (with several suites, NAME-SUITE.mp4 for each)."),
             video_attempt: Optional[int] = typer.Option(None, help="The one attempt (1-based) the --video of a "
                                                         "NavLoad suite shows."),
             plots: Optional[Path] = typer.Option(None, help="Write plots into this folder."),
             smoke: bool = typer.Option(False, help="Shrink the suite to one short episode."),
             tracking_uri: Optional[str] = typer.Option(None, help="MLflow tracking URI (default: sqlite in "
                                                        "artifacts)."),
             track: bool = typer.Option(True, help="Log results, videos and plots to MLflow (hilma-eval).")) -> None:
    """Evaluate policies on one suite or several."""
    from hilma.progress import status

    artifacts = _artifacts_root(artifacts, write=track)  # --track writes MLflow's database there
    from hilma.eval.cli_eval import EVAL_EXPERIMENT as EVAL_EXPERIMENT_NAME
    from hilma.eval.cli_eval import check_suites, evaluate_cli, per_suite_plots, per_suite_video, track_evaluation

    check_suites(suite, video, video_attempt, policy or [], artifacts)
    outs = []
    for name in suite:
        suite_plots = per_suite_plots(plots, name, len(suite) > 1)
        out = evaluate_cli(name, policy or [], artifacts, video=per_suite_video(video, name, len(suite) > 1),
                           plots=suite_plots, smoke=smoke, video_attempt=video_attempt)
        if track:
            status("[eval] logging to MLflow...")
            out["mlflow_run_id"] = track_evaluation(out, artifacts, tracking_uri, suite_plots)
        if not as_json:
            if len(suite) > 1:
                typer.echo(f"\n{out['suite']}:")
            typer.echo(out.get("table", json.dumps(out, indent=2)))
            if track:
                typer.echo(f"logged to MLflow (experiment {EVAL_EXPERIMENT_NAME}, run {out['mlflow_run_id']})")
        outs.append(out)
    if as_json:
        typer.echo(json.dumps(outs[0] if len(outs) == 1 else outs, indent=2))
    if smoke:
        status(SMOKE_NOTE)


@app.command()
def ship(job: str = typer.Argument(..., help="A job hash under ARTIFACTS/jobs, or a job directory."),
         name: str = typer.Option(..., help="Ship as pretrained:NAME."),
         spec: str = typer.Option(..., help="The shipped spec that produced it (for the retraining recipe)."),
         artifacts: Path = typer.Option(DEFAULT_ARTIFACTS),
         to: Optional[Path] = typer.Option(None, help="Pretrained root (default: artifacts/pretrained)."),
         note: str = typer.Option("", help="A paragraph for the report (provenance the record lacks).")) -> None:
    """Ship a completed job as pretrained:NAME (weights, spec, hash, reports)."""
    from hilma.run.ship import ship as do_ship

    from hilma.run.park import forget_parked
    from hilma.store import read_result

    shipped = do_ship(job, name, artifacts, spec, to, note)
    typer.echo(f"shipped to {shipped}")
    done = read_result(shipped)
    gone = forget_parked(done.hash) if done is not None else None
    if gone is not None:
        typer.echo(f"removed its parked copy {gone} (the job is complete)")


@app.command()
def park(jobs: Optional[list[str]] = typer.Argument(None, help="Job hashes under ARTIFACTS/jobs (default: every "
                                                                 "job with a checkpoint and no result)."),
         artifacts: Path = typer.Option(DEFAULT_ARTIFACTS),
         to: Optional[Path] = typer.Option(None, help="Parked root (default: artifacts/parked).")) -> None:
    """Park unfinished jobs in the repository (checkpoint, spec, progress, metric history) so that a `hilma run`
    on another machine resumes them: commit artifacts/parked/ with the code."""
    from hilma.run.park import park as do_park, unfinished_jobs
    from hilma.store import ArtifactStore

    store = ArtifactStore(_artifacts_root(artifacts, write=False))
    hashes = list(jobs or unfinished_jobs(store))
    if not hashes:
        typer.echo(f"no unfinished job with a checkpoint under {store.root / 'jobs'}: nothing to park")
        return
    for job_hash in hashes:
        typer.echo(do_park(store, job_hash, to).line())
    typer.echo("commit the parked folders; `hilma run` of the same spec on any machine resumes from them")


@bench_app.command("env")
def bench_env(num_envs: Optional[int] = typer.Option(None, min=1, help="Default: the controller spec's training envs."),
              threads: int = typer.Option(2, min=1), seconds: float = typer.Option(5.0, min=0.01),
              actions: str = typer.Option("policy", help="policy: the shipped controller walks; noise: an "
                                          "untrained PPO learner's random actions (robots fall and reset)."),
              as_json: bool = typer.Option(False, "--json")) -> None:
    """Physics speed: raw mj_step vs the controller env (all overhead), and policy steps/s."""
    from hilma.eval.bench import ACTION_SOURCES, bench_env as run

    if actions not in ACTION_SOURCES:
        raise HilmaUserError(f"--actions: must be one of {', '.join(ACTION_SOURCES)}, got {actions!r}")
    out = run(num_envs=num_envs, threads=threads, seconds=seconds, actions=actions)
    typer.echo(json.dumps(out, indent=2) if as_json else "\n".join(f"{k}: {v}" for k, v in out.items()))


@bench_app.command("learner")
def bench_learner(num_envs: int = 128, iterations: int = 5, as_json: bool = typer.Option(False, "--json")) -> None:
    """PPO samples per second with the controller env, collection and update apart."""
    from hilma.eval.bench import bench_learner as run

    out = run(num_envs=num_envs, iterations=iterations)
    typer.echo(json.dumps(out, indent=2) if as_json else "\n".join(f"{k}: {v}" for k, v in out.items()))


@bench_app.command("planner")
def bench_planner(seconds: float = 10.0, num_envs: int = 16,
                  task: str = typer.Option("navload", help="navload: DroQ updates, env steps/s, serial vs pipelined; "
                                           "dribble: its env against NavLoad's, and PPO samples/s."),
                  as_json: bool = typer.Option(False, "--json")) -> None:
    """A planner's speed: its env's steps/s and its learner's (NavLoad: DroQ; Dribble: PPO)."""
    from hilma.eval.bench import PLANNER_TASKS, bench_planner as run

    if task not in PLANNER_TASKS:
        raise HilmaUserError(f"--task: must be one of {', '.join(PLANNER_TASKS)}, got {task!r}")
    out = run(seconds=seconds, num_envs=num_envs, task=task)
    typer.echo(json.dumps(out, indent=2) if as_json else "\n".join(f"{k}: {v}" for k, v in out.items()))


@bench_app.command("depth")
def bench_depth(seconds: float = typer.Option(3.0, min=0.01), stones: int = typer.Option(20, min=0, max=1000),
                as_json: bool = typer.Option(False, "--json")) -> None:
    """StepOStone's depth frame: ray casting (mj_multiRay) against offscreen rendering, ms per frame."""
    from hilma.eval.bench import bench_depth as run

    out = run(seconds=seconds, num_stones=stones)
    typer.echo(json.dumps(out, indent=2) if as_json else "\n".join(f"{k}: {v}" for k, v in out.items()))


@bench_app.command("depth-update")
def bench_depth_update(num_envs: int = typer.Option(128, min=4, help="Envs of the rollout (4 minibatches of them)."),
                       steps: int = typer.Option(24, min=1), episode_steps: int = typer.Option(
                           80, min=1, help="An episode end every this many planner steps on average."),
                       repeats: int = typer.Option(3, min=1), threads: int = typer.Option(None, min=1),
                       as_json: bool = typer.Option(False, "--json")) -> None:
    """StepOStone's CNN + GRU update on one PPO minibatch of padded trajectories: as the model does it against
    every padded frame encoded in the default layout, seconds and the ratio."""
    from hilma.eval.bench import bench_depth_update as run

    out = run(num_envs=num_envs, steps=steps, episode_steps=episode_steps, repeats=repeats, threads=threads)
    typer.echo(json.dumps(out, indent=2) if as_json else "\n".join(f"{k}: {v}" for k, v in out.items()))


@bench_app.command("baseline")
def bench_baseline(method: str = typer.Option("amp", help="reward_shaping, amp or motion_tracking."),
                   num_envs: int = typer.Option(256, min=4), iterations: int = typer.Option(3, min=1),
                   update_threads: str = typer.Option("1,2", help="Comma-separated torch thread counts of the update."),
                   as_json: bool = typer.Option(False, "--json")) -> None:
    """A Table I baseline's iteration (specs/table1.yaml's stage): collection and update seconds at each update
    thread count, and the stage's whole budget in hours."""
    from hilma.eval.bench import BASELINE_METHODS, bench_baseline as run

    if method not in BASELINE_METHODS:
        raise HilmaUserError(f"--method: must be one of {', '.join(BASELINE_METHODS)}, got {method!r}")
    try:
        threads = tuple(int(t) for t in update_threads.split(","))
    except ValueError:
        raise HilmaUserError(f"--update-threads: comma-separated whole numbers, got {update_threads!r}") from None
    if not threads or min(threads) < 1:
        raise HilmaUserError(f"--update-threads: each count must be at least 1, got {update_threads!r}")
    out = run(method=method, num_envs=num_envs, iterations=iterations, update_threads=threads)
    typer.echo(json.dumps(out, indent=2) if as_json else "\n".join(f"{k}: {v}" for k, v in out.items()))


@bench_app.command("eval")
def bench_eval(suite: str = typer.Option("gazebo-like-24", help="A NavLoad suite."),
               policy: str = typer.Option("pretrained:navload_base", help="A NavLoad planner (pretrained:NAME, a job "
                                          "folder or its hash)."),
               artifacts: Path = typer.Option(Path("artifacts"), help="Where job hashes are looked up."),
               smoke: bool = typer.Option(False, "--smoke", help="Two attempts of 3 s: the code path, not a figure."),
               as_json: bool = typer.Option(False, "--json")) -> None:
    """A NavLoad evaluation on one thread run to its last attempt's end, against the suite's threads with ended
    attempts held: wall seconds and the ratio."""
    from hilma.eval.bench import bench_eval as run

    out = run(suite=suite, policy=policy, artifacts=artifacts, smoke=smoke)
    typer.echo(json.dumps(out, indent=2) if as_json else "\n".join(f"{k}: {v}" for k, v in out.items()))


def main() -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        code = app(standalone_mode=False)
        sys.exit(code if isinstance(code, int) else 0)
    except HilmaUserError as exc:
        for line in exc.lines:
            print(line, file=sys.stderr)
        sys.exit(USER_ERROR_EXIT_CODE)
    except HilmaJobError as exc:
        for line in exc.lines:
            print(line, file=sys.stderr)
        sys.exit(exc.exit_code)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        sys.exit(130)
    except Exception as exc:
        if hasattr(exc, "show") and hasattr(exc, "exit_code"):  # a usage error (typer's vendored click)
            exc.show()
            sys.exit(USER_ERROR_EXIT_CODE)
        raise
