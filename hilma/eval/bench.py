"""Speed benchmarks: the controller env against bare MuJoCo on its own model, and PPO learning on that env."""

from __future__ import annotations

import contextlib
import io
import itertools
import os
import statistics
import tempfile
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch
from mujoco import rollout as mj_rollout

from hilma.envs.controller import ControllerEnv, ControllerEnvConfig
from hilma.errors import HilmaUserError
from hilma.learn.ppo import HilmaOnPolicyRunner, train_config
from hilma.learn.threads import using_torch_threads
from hilma.tracking import MlflowLogWriter
from hilma.sim.batch import CTRL, BatchedSim
from hilma.spec.catalog import PROJECT_ROOT
from hilma.spec.experiment import ControllerStage, Experiment
from hilma.spec.job import JobSpec

CONTROLLER_SPEC = PROJECT_ROOT / "specs" / "controller" / "go1_trot.yaml"
WARMUP_S = 1.0  # simulated seconds of walking before anything is timed (two gait periods)


# ------------------------------------------------------------------ shared helpers


def machine_info() -> dict[str, Any]:
    """CPU model (from /proc/cpuinfo where there is one) and the cores this process may use."""
    cpu = "unknown"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    return {"cpu": cpu, "cores": cores}


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MiB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _now() -> str:
    return datetime.now().astimezone().isoformat(timespec="seconds")


def controller_spec(overrides: list[str] | None = None) -> JobSpec:
    """The controller job of the shipped controller experiment (specs/controller/go1_trot.yaml) as the compiler
    makes it; the code defaults if the specs folder is not there (an installed package)."""
    from hilma.compile.compiler import compile_experiment

    if CONTROLLER_SPEC.exists():
        from hilma.spec.catalog import load_experiment

        exp, suites = load_experiment(CONTROLLER_SPEC, overrides)
    else:
        exp = Experiment(name="go1_trot", stages=(ControllerStage(name="controller", eval_suite=None),))
        suites = {}
        if overrides:
            raise ValueError(f"{CONTROLLER_SPEC} not found: cannot apply {overrides}")
    graph = compile_experiment(exp, suites)
    return next(j.spec for j in graph.jobs if j.kind == "train_controller")


def make_controller_env(num_envs: int | None, threads: int | None = None) -> tuple[ControllerEnv, JobSpec]:
    """A ControllerEnv built from the shipped spec as the train_controller job builds it (threads overridden;
    num_envs None = the spec's training budget)."""
    spec = controller_spec([f"sim.threads={int(threads)}"] if threads is not None else None)
    n = spec.stage.budget.num_envs if num_envs is None else int(num_envs)
    return ControllerEnv(ControllerEnvConfig.for_job(spec, n)), spec


def _action_bank(env: ControllerEnv, std: float, size: int = 64, seed: int = 0) -> list[torch.Tensor]:
    """Seeded Gaussian actions (what an untrained PPO policy samples), drawn up front so that drawing them
    is not timed; the env cycles through them."""
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(env.num_envs, env.num_actions, generator=g) * std for _ in range(size)]


# ------------------------------------------------------------------ env vs raw physics


class _RawReplay:
    """Bare mujoco.rollout over the env's own models (per-env randomised copies included), same thread
    count, nsub physics steps per call: the physics ceiling of one ControllerEnv.step.

    replay(start, controls) simulates again what one env step simulated: from the mjSTATE_FULLPHYSICS rows
    that step started from, with the controls it applied (BatchedSim.step_controls), so the contact load is
    exactly the env's; the last state is copied out, as BatchedSim does. Nothing else (no divergence check, no
    readout)."""

    def __init__(self, env: ControllerEnv):
        sim = env.sim
        if type(sim) is not BatchedSim:
            raise ValueError(f"raw replay needs the env's physics to be a plain BatchedSim, not {type(sim).__name__}")
        self.models = sim.models
        self.nsub = env.cfg.sim.substeps
        self.chunk_size = sim.chunk_size
        n = sim.num_envs
        self.datas = [mujoco.MjData(self.models[0]) for _ in range(sim.threads)]
        self.out = np.empty((n, self.nsub, sim.nstate))
        self.sens = np.empty((n, self.nsub, sim.nsensordata))
        self.last = np.empty((n, sim.nstate))
        self._rollout = mj_rollout.Rollout(nthread=sim.threads if sim.threads > 1 else 0)

    def replay(self, start: np.ndarray, controls: np.ndarray) -> None:
        self._rollout.rollout(
            self.models, self.datas, start, controls, control_spec=CTRL, skip_checks=True,
            nstep=self.nsub, initial_warmstart=None, state=self.out, sensordata=self.sens,
            chunk_size=self.chunk_size)
        np.copyto(self.last, self.out[:, -1])

    def close(self) -> None:
        if self._rollout is not None and self._rollout.rollout_ is not None:
            self._rollout.close()
        self._rollout = None


def _timed_calls(fn, seconds: float) -> tuple[int, float]:
    """fn(i) for i = 0, 1, ... until `seconds` have passed (at least once); (calls, elapsed seconds)."""
    n, t0 = 0, time.perf_counter()
    while True:
        fn(n)
        n += 1
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n, dt


ACTION_SOURCES = ("policy", "noise")


def _action_source(env: ControllerEnv, kind: str, std: float, seed: int):
    """next_action(obs) -> actions. "policy": the shipped controller (pretrained:go1_trot) walking, the states
    most of a training run sees; "noise": seeded N(0, std) actions, an untrained PPO learner's (robots fall
    and reset almost every step)."""
    if kind == "noise":
        bank = itertools.cycle(_action_bank(env, std, seed=seed))
        return lambda _obs: next(bank)
    if kind != "policy":
        raise ValueError(f"actions must be one of {ACTION_SOURCES}, got {kind!r}")
    from hilma.eval.policy_ref import load_policy

    policy, _ = load_policy("pretrained:go1_trot")

    def walk(obs):
        return policy(obs["policy"])

    return walk


def bench_env(num_envs: int | None = None, threads: int = 2, seconds: float = 5.0, actions: str = "policy",
              action_std: float | None = None) -> dict[str, Any]:
    """Physics steps/s of the ControllerEnv (all its overhead) against bare mujoco.rollout on the same models.

    The controller spec's env (num_envs: its training budget's unless given; threads) walks for WARMUP_S
    driven by `actions` (see _action_source; "noise" uses N(0, action_std), default the PPO init_noise_std).
    Then paired rounds until the env has been timed for `seconds`. Each round chooses the env's next action
    (not timed) and times, in alternating order from round to round,
    - env: one ControllerEnv.step (action -> targets, IK, physics, readout, rewards, terminations, resets,
      observation tensors);
    - raw: the same physics again through a bare rollout (see _RawReplay): from the state that env step
      started from, with the controls it applied; when raw goes first it replays the previous round's step.
      An env that reset during that step has its new episode's model parameters by then (dynamics
      randomisation), so its replay is the same contact situation with slightly different gains, friction
      and mass: rare when walking, most envs with noise actions.
    Pairs, because the load on this shared machine moves either figure by 10% within seconds: both sides of
    a pair see the same load and the same contacts. env_over_raw is the median over pairs of raw time / env
    time; the steps/s figures are medians over pairs.
    """
    env, spec = make_controller_env(num_envs, threads)
    stage = spec.stage
    num_envs = env.num_envs
    raw = None
    # Policy inference on one torch thread, as training jobs run it (runners: torch_threads 1): idle OpenMP
    # workers spin for a while after each op and would steal the cores the physics threads need.
    try:
        with using_torch_threads(1):
            std = stage.algorithm.init_noise_std if action_std is None else action_std
            next_action = _action_source(env, actions, std, spec.seed)
            nsub = env.cfg.sim.substeps
            obs = env.get_observations()
            for _ in range(max(1, round(WARMUP_S / env.dt))):
                obs = env.step(next_action(obs))[0]
            raw = _RawReplay(env)

            def env_step() -> tuple[float, np.ndarray, np.ndarray]:
                nonlocal obs
                a = next_action(obs)
                start = env.sim.state.copy()
                t0 = time.perf_counter()
                obs = env.step(a)[0]
                spent = time.perf_counter() - t0
                return spent, start, env.sim.step_controls.copy()

            def raw_step(start: np.ndarray, controls: np.ndarray) -> float:
                t0 = time.perf_counter()
                raw.replay(start, controls)
                return time.perf_counter() - t0

            _, start, controls = env_step()
            for _ in range(3):  # warm the rollout's threads and caches
                raw_step(start, controls)
            env_times, raw_times = [], []
            while sum(env_times) < seconds or not env_times:
                if len(env_times) % 2 == 0:
                    spent, start, controls = env_step()
                    env_times.append(spent)
                    raw_times.append(raw_step(start, controls))
                else:
                    raw_times.append(raw_step(start, controls))  # the previous round's env step
                    spent, start, controls = env_step()
                    env_times.append(spent)
            per_call = num_envs * nsub
            env_phys = per_call / statistics.median(env_times)
            return {
                "raw_physics_steps_per_s": round(per_call / statistics.median(raw_times), 1),
                "env_physics_steps_per_s": round(env_phys, 1),
                "policy_steps_per_s": round(env_phys / nsub, 1),
                "env_over_raw": round(statistics.median(r / e for r, e in zip(raw_times, env_times)), 4),
                "pairs": len(env_times),
                "num_envs": num_envs,
                "actions": actions,
                "threads": env.sim.threads,
                "substeps": nsub,
                "machine": machine_info(), "peak_rss_mb": peak_rss_mb(),
                "date": _now(),
                "mujoco": mujoco.__version__,
            }
    finally:
        if raw is not None:
            raw.close()
        env.sim.close()


# ------------------------------------------------------------------ PPO learner


class _PerfRecorder(MlflowLogWriter):
    """The job's log writer with no MLflow run, keeping every Perf/* scalar rsl-rl logs (its `last` keeps
    only the latest iteration's)."""

    def __init__(self, log_dir: str | None = None, **_: Any):
        super().__init__(log_dir, tracking_uri="", run_id="")
        self.perf: dict[int, dict[str, float]] = {}

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        super().add_scalar(tag, scalar_value, global_step)
        if tag.startswith("Perf/"):
            self.perf.setdefault(int(global_step), {})[tag] = float(scalar_value)


def bench_learner(num_envs: int = 128, iterations: int = 5, threads: int | None = None,
                  torch_threads: int | None = None) -> dict[str, Any]:
    """PPO samples/s on the ControllerEnv: rsl-rl-lib's OnPolicyRunner (HilmaOnPolicyRunner), configured
    by train_config from the default controller spec exactly as the train_controller job does.

    runner.learn(1 + iterations) runs once; the first iteration (torch and cache warm-up) is dropped.
    Times are the runner's own Perf/collection_time (env steps + acting + storage + episode bookkeeping)
    and Perf/learning_time (returns + PPO epochs), summed over the timed iterations; each iteration
    collects num_steps_per_env x num_envs samples. Logs go to a temp dir, the console output to nowhere,
    and no MLflow run is used; checkpoints go to the temp dir too (outside the timed parts).
    threads: MuJoCo threads (None = the spec's); torch_threads: torch intra-op threads for this call
    (None = as set). Torch with 2 threads on 2 busy cores can be many times slower than with 1.
    """
    iterations = max(1, int(iterations))
    env, spec = make_controller_env(num_envs, threads)
    stage = spec.stage
    try:
        with using_torch_threads(torch_threads):
            torch.manual_seed(spec.seed)
            alg = stage.algorithm
            cfg = train_config(alg, iterations + 2, stage.observation.privileged_critic, tracking_uri="", run_id="",
                               seed=spec.seed)
            cfg["logger"] = {"class_name": _PerfRecorder}
            with tempfile.TemporaryDirectory(prefix="hilma-bench-") as tmp, \
                    contextlib.redirect_stdout(io.StringIO()):
                runner = HilmaOnPolicyRunner(env, cfg, log_dir=tmp, device="cpu")
                runner.learn(1 + iterations, init_at_random_ep_len=True)
            perf = runner.logger.writer.perf
            steps = sorted(perf)[1:]
            collect = sum(perf[s]["Perf/collection_time"] for s in steps)
            learn = sum(perf[s]["Perf/learning_time"] for s in steps)
            samples = len(steps) * alg.num_steps_per_env * num_envs
            return {
                "collection_samples_per_s": round(samples / collect, 1),
                "update_samples_per_s": round(samples / learn, 1),
                "total_samples_per_s": round(samples / (collect + learn), 1),
                "collection_fraction": round(collect / (collect + learn), 4),
                "num_envs": num_envs,
                "num_steps_per_env": alg.num_steps_per_env,
                "iterations": len(steps),
                "threads": env.sim.threads,
                "torch_threads": torch.get_num_threads(),
                "machine": machine_info(), "peak_rss_mb": peak_rss_mb(),
                "date": _now(),
                "torch": torch.__version__,
            }
    finally:
        env.sim.close()


def _zero_controller(obs: torch.Tensor) -> torch.Tensor:
    return torch.zeros(obs.shape[0], 12)


def _planner_env(env_class, domain_class, task, num_envs: int, sim_threads: int | None, privileged_critic: bool):
    """A planner env of the shipped controller spec (training sim) over a zero-action controller."""
    from hilma.spec.observation import ObservationSpec

    spec = controller_spec()
    sim = spec.sim if sim_threads is None else spec.sim.model_copy(update={"threads": sim_threads})
    return env_class(robot=spec.robot, gait=spec.gait, residual=spec.residual, task=task,
                     observation=ObservationSpec(history_steps=0, privileged_critic=privileged_critic),
                     controller=spec, controller_policy=_zero_controller, domain=domain_class.training(sim, task),
                     num_envs=num_envs)


def bench_navload_env(num_envs: int, sim_threads: int | None = None):
    """The NavLoad planner env (top-level, so that a SubprocEnv child can build it)."""
    from hilma.envs.navload import NavLoadDomain, NavLoadEnv
    from hilma.spec.tasks.navload import NavLoadTask

    return _planner_env(NavLoadEnv, NavLoadDomain, NavLoadTask(), num_envs, sim_threads, False)


def bench_dribble_env(num_envs: int, sim_threads: int | None = None):
    """The Dribble planner env (DribbleBot's perturbations, the ball's drag at every physics step)."""
    from hilma.envs.dribble import DribbleDomain, DribbleEnv
    from hilma.spec.tasks.dribble import DribbleTask

    return _planner_env(DribbleEnv, DribbleDomain, DribbleTask(), num_envs, sim_threads, True)


PLANNER_TASKS = ("navload", "dribble")


def bench_planner(seconds: float = 10.0, num_envs: int = 16, torch_threads: int = 1,
                  task: str = "navload") -> dict[str, Any]:
    """A planner's learner and env speed; `task` navload (below) or dribble (bench_dribble_planner)."""
    if task == "dribble":
        return bench_dribble_planner(seconds, num_envs, torch_threads)
    if task != "navload":
        raise ValueError(f"task must be one of {PLANNER_TASKS}, got {task!r}")
    return bench_navload_planner(seconds, num_envs, torch_threads)


def bench_dribble_planner(seconds: float = 10.0, num_envs: int = 16, torch_threads: int = 1) -> dict[str, Any]:
    """The Dribble planner against NavLoad's, in one process (a zero-action controller, training sim, `num_envs`
    envs, one swing phase per step, the spec's MuJoCo threads), each timing a third of `seconds`:
    - dribble_env_steps_per_s / navload_env_steps_per_s: env steps x num_envs per second (the whole batch
      through the controller in one batched call per controller step; Dribble's drag makes one rollout call
      per physics step);
    - ppo_samples_per_s: rsl-rl PPO on the Dribble env as the train_planner job configures it (train_config of the
      default PPOSpec, privileged critic), planner steps per second over collection and update (the first
      iteration, warm-up, dropped), and its collection share."""
    from hilma.spec.algorithm import PPOSpec

    part = seconds / 3
    with using_torch_threads(torch_threads):
        rates = {}
        for name, make in (("dribble", bench_dribble_env), ("navload", bench_navload_env)):
            env = make(num_envs)
            zero = np.zeros((num_envs, 17))
            step = env.advance if name == "dribble" else env.step
            step(zero)
            steps, elapsed = _timed_calls(lambda _: step(zero), part)
            rates[name] = steps * num_envs / elapsed
            env.close()
        env = bench_dribble_env(num_envs)
        alg = PPOSpec()
        cfg = train_config(alg, 10_000, True, tracking_uri="", run_id="", seed=0)
        cfg["logger"] = {"class_name": _PerfRecorder}
        # iterations for about a third of `seconds` at the env's rate (at least 2: the first is dropped)
        iterations = max(2, 1 + int(part * rates["dribble"] / (alg.num_steps_per_env * num_envs)))
        with tempfile.TemporaryDirectory(prefix="hilma-bench-") as tmp, contextlib.redirect_stdout(io.StringIO()):
            runner = HilmaOnPolicyRunner(env, cfg, log_dir=tmp, device="cpu")
            runner.learn(iterations, init_at_random_ep_len=True)
        env.close()
        perf = runner.logger.writer.perf
        timed = sorted(perf)[1:]
        collect = sum(perf[s]["Perf/collection_time"] for s in timed)
        learn = sum(perf[s]["Perf/learning_time"] for s in timed)
        samples = len(timed) * alg.num_steps_per_env * num_envs
    return {"dribble_env_steps_per_s": rates["dribble"], "navload_env_steps_per_s": rates["navload"],
            "dribble_over_navload": rates["dribble"] / rates["navload"],
            "ppo_samples_per_s": samples / (collect + learn), "ppo_collection_fraction": collect / (collect + learn),
            "ppo_iterations": len(timed), "num_steps_per_env": alg.num_steps_per_env, "num_envs": num_envs,
            "task": "dribble", "torch_threads": torch_threads, "machine": machine_info(), "peak_rss_mb": peak_rss_mb(),
            "date": _now(), "mujoco": mujoco.__version__, "torch": torch.__version__}


def bench_navload_planner(seconds: float = 10.0, num_envs: int = 16, torch_threads: int = 1) -> dict[str, Any]:
    """DroQ with the paper's NavLoad sizes (act 17, critic [256, 128] x 2, batch 256, UTD 20) and the NavLoad
    planner env (training sim, `num_envs` envs, one swing phase per step, a zero-action controller):
    - droq_updates_per_s: whole updates (UTD critic steps + actor + temperature) on random data;
    - planner_env_steps_per_s: env.step calls x num_envs per second, in process (the spec's MuJoCo threads);
    - serial vs pipelined: one env step + one update per round, in process one after the other, or with
      the env in a SubprocEnv child (one thread) stepping while the update runs (what train_planner does
      with two cores); planner steps/s = rounds/s x num_envs.
    Each of the four timings gets a quarter of `seconds`."""
    from hilma.envs.subproc import SubprocEnv
    from hilma.learn.droq import DroQ
    from hilma.learn.replay import ReplayBuffer
    from hilma.spec.algorithm import DroQSpec

    part = seconds / 4
    with using_torch_threads(torch_threads):
        spec = DroQSpec()
        env = bench_navload_env(num_envs)
        obs_dim, act_dim = env.obs_dim, env.act_dim
        agent = DroQ(obs_dim, act_dim, spec, seed=0)
        buf = ReplayBuffer(10_000, obs_dim, act_dim)
        g = torch.Generator().manual_seed(0)
        buf.add(torch.randn(10_000, obs_dim, generator=g), torch.rand(10_000, act_dim, generator=g) * 2 - 1,
                torch.randn(10_000, generator=g), torch.randn(10_000, obs_dim, generator=g), torch.zeros(10_000))
        update = lambda *_: agent.update(lambda n: buf.sample(n, g))  # noqa: E731
        update()  # warm-up
        calls, elapsed = _timed_calls(update, part)
        zero = np.zeros((num_envs, act_dim))
        env.step(zero)
        steps, env_elapsed = _timed_calls(lambda _: env.step(zero), part)
        serial_rounds, serial_elapsed = _timed_calls(lambda _: (env.step(zero), update()), part)
        env.close()
        with SubprocEnv(bench_navload_env, num_envs=num_envs, sim_threads=1) as child:
            child.step(zero)

            def pipelined_round(_):
                child.step_async(zero)
                update()
                child.step_wait()

            pipe_rounds, pipe_elapsed = _timed_calls(pipelined_round, part)
    updates_per_s = calls / elapsed
    serial = serial_rounds * num_envs / serial_elapsed
    pipelined = pipe_rounds * num_envs / pipe_elapsed
    return {"droq_updates_per_s": updates_per_s, "droq_critic_steps_per_s": updates_per_s * spec.utd_ratio,
            "utd_ratio": spec.utd_ratio, "batch_size": spec.batch_size, "num_envs": num_envs,
            "planner_env_steps_per_s": steps * num_envs / env_elapsed,
            "serial_planner_steps_per_s": serial, "pipelined_planner_steps_per_s": pipelined,
            "pipelined_over_serial": pipelined / serial,
            "task": "navload", "torch_threads": torch_threads, "machine": machine_info(), "peak_rss_mb": peak_rss_mb(),
            "date": _now(), "mujoco": mujoco.__version__, "torch": torch.__version__}


def _stone_course(num: int, seed: int = 0):
    """Stones as StepOStone scatters them (0.03-0.05 m wide, 0.05-0.10 m tall) ahead of a standing Go1."""
    from hilma.sim.scene import SceneObject

    rng = np.random.default_rng(seed)
    return [SceneObject(name=f"stone{k}", shape="box", free=False,
                        size=(rng.uniform(0.015, 0.025), rng.uniform(0.1, 0.25), h / 2),  # across the path
                        pos=(rng.uniform(0.3, 2.5), rng.uniform(-0.6, 0.6), h / 2))
            for k, h in enumerate(rng.uniform(0.05, 0.10, num))]


def bench_depth(seconds: float = 3.0, num_stones: int = 20) -> dict[str, Any]:
    """Cost of one depth frame of StepOStone's camera: ray casting (one mj_multiRay) against rendering a depth
    buffer of the same size offscreen (MuJoCo Renderer; needs MUJOCO_GL=egl or osmesa), same scene and state."""
    from hilma.sim.depth import DepthCamera
    from hilma.sim.scene import build_scene
    from hilma.spec.sensors import DepthCameraSpec

    spec = controller_spec()
    model = build_scene(spec.robot, spec.sim, _stone_course(num_stones))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_kinematics(model, data)
    cam_spec = DepthCameraSpec()
    camera = DepthCamera(model, cam_spec)
    frames, elapsed = _timed_calls(lambda _: camera.image(data), seconds)
    out: dict[str, Any] = {"image": f"{cam_spec.width}x{cam_spec.height}", "stones": num_stones,
                           "raycast_ms_per_frame": round(1e3 * elapsed / frames, 3),
                           "raycast_frames_per_s": round(frames / elapsed, 1)}
    try:
        renderer = mujoco.Renderer(model, cam_spec.height, cam_spec.width)
    except Exception as exc:
        out["render"] = f"unavailable ({type(exc).__name__}); set MUJOCO_GL=egl"
    else:
        renderer.enable_depth_rendering()
        scene_cam = mujoco.MjvCamera()
        scene_cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        origin, rot = camera.pose(data)
        scene_cam.lookat[:] = origin + rot @ np.array([0.0, 0.0, -1.0])
        scene_cam.distance = 1.0

        def render(_):
            renderer.update_scene(data, camera=scene_cam)
            return renderer.render()

        rendered, r_elapsed = _timed_calls(render, seconds)
        renderer.close()
        out.update(render_ms_per_frame=round(1e3 * r_elapsed / rendered, 3),
                   render_frames_per_s=round(rendered / r_elapsed, 1),
                   render_over_raycast=round((r_elapsed / rendered) / (elapsed / frames), 1))
    out.update(machine=machine_info(), date=_now())
    return out


def bench_depth_update(num_envs: int = 128, steps: int = 24, num_mini_batches: int = 4, episode_steps: int = 80,
                       repeats: int = 3, threads: int | None = None) -> dict[str, Any]:
    """The StepOStone depth planner's update cost: forward and backward of its CNN + GRU actor over one PPO
    minibatch of rsl-rl's padded trajectories (`steps` per env, an episode end every `episode_steps` on average),
    as the model does it (only the valid steps encoded, channels_last convolutions) against every padded frame
    encoded in the default layout (the model's earlier way), the same weights and inputs; checks that both give the
    same latents."""
    import copy

    from rsl_rl.models.mlp_model import MLPModel
    from rsl_rl.utils import split_and_pad_trajectories, unpad_trajectories
    from tensordict import TensorDict

    from hilma.learn.depth_gru import DepthGRUModel

    with using_torch_threads(threads):
        gen = torch.Generator().manual_seed(0)
        envs = num_envs // num_mini_batches
        obs = TensorDict({"policy": torch.randn(steps, envs, 40, generator=gen),
                          "depth": torch.rand(steps, envs, 1, 29, 43, generator=gen)}, batch_size=[steps, envs])
        dones = (torch.rand(steps, envs, 1, generator=gen) < 1.0 / episode_steps).float()
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            model = DepthGRUModel(obs[0], {"actor": ["policy", "depth"]}, "actor", 12)
        padded, masks = split_and_pad_trajectories(obs, dones)
        h0 = torch.zeros(1, masks.shape[1], model.gru_hidden_dim)
        reference_encoder = copy.deepcopy(model.encoder).to(memory_format=torch.contiguous_format)

        def every_padded_frame():
            image = padded["depth"]
            features = reference_encoder(image.reshape(-1, *image.shape[2:])).reshape(*image.shape[:2], -1)
            memory = model.rnn(features, masks, h0)
            return torch.cat([unpad_trajectories(MLPModel.get_latent(model, padded), masks), memory], dim=-1)

        def as_the_model_does():
            return model.get_latent(padded, masks, h0)

        out: dict[str, Any] = {"minibatch": f"{envs} envs x {steps} steps", "trajectories": int(masks.shape[1]),
                               "valid_frames": int(masks.sum()), "padded_frames": int(masks.numel()),
                               "torch_threads": torch.get_num_threads()}
        same = torch.allclose(every_padded_frame(), as_the_model_does(), atol=1e-5, rtol=1e-5)
        for name, fn in (("every_padded_frame_nchw", every_padded_frame),
                         ("valid_frames_channels_last", as_the_model_does)):
            fn().sum().backward()  # warm-up
            t0 = time.perf_counter()
            for _ in range(repeats):
                fn().sum().backward()
            out[f"{name}_s"] = round((time.perf_counter() - t0) / repeats, 4)
        out.update(speedup=round(out["every_padded_frame_nchw_s"] / out["valid_frames_channels_last_s"], 2),
                   same_latents=bool(same), machine=machine_info(), date=_now())
        return out


TABLE1_SPEC = PROJECT_ROOT / "specs" / "table1.yaml"
BASELINE_METHODS = ("reward_shaping", "amp", "motion_tracking")


def bench_baseline(method: str = "amp", num_envs: int = 256, iterations: int = 3,
                   update_threads: tuple[int, ...] = (1, 2)) -> dict[str, Any]:
    """A Table I baseline's iteration as specs/table1.yaml's `method` stage trains it (its env, rsl-rl runner and
    algorithm; for AMP, 40 CPG + IK clips written to a temp dir stand in for the motion_dataset job's 400), once per
    `update_threads` value (PPOSpec.update_threads): collection and update seconds per iteration from rsl-rl's
    Perf/* (the first iteration dropped), and the stage's whole budget in hours. The rollout runs on one torch
    thread."""
    from hilma.compile import spaces
    from hilma.compile.compiler import compile_experiment
    from hilma.envs.baseline_navload import make_baseline_env
    from hilma.learn.amp import amp_algorithm_cfg, trot_clips, write_motions
    from hilma.spec.catalog import load_experiment

    if method not in BASELINE_METHODS:
        raise ValueError(f"method must be one of {BASELINE_METHODS}, got {method!r}")
    if not TABLE1_SPEC.exists():
        raise HilmaUserError(f"{TABLE1_SPEC} not found: the baseline bench times that spec's stages")
    exp, suites = load_experiment(TABLE1_SPEC)
    spec = next((j.spec for j in compile_experiment(exp, suites).jobs
                 if j.kind == "train_baseline" and j.spec.stage.algorithm.kind == method), None)
    if spec is None:
        raise HilmaUserError(f"{TABLE1_SPEC}: no {method} stage to time")
    stage = spec.stage
    rows = []
    with tempfile.TemporaryDirectory(prefix="hilma-bench-") as tmp, using_torch_threads(1):
        motions = Path(tmp) / "motions.npz"
        if method == "amp":
            clips = trot_clips(spec.gait, spec.robot, spec.sim.policy_dt_s, clips=40, clip_s=2.0,
                               zero_command_prob=0.0, seed=0)
            write_motions(motions, clips, spec.sim.policy_dt_s, spaces.amp_state_layout(spec.robot).names())
        for threads in update_threads:
            alg = stage.algorithm.model_copy(update={"update_threads": threads})
            env = make_baseline_env(spec, num_envs=num_envs)
            try:
                torch.manual_seed(spec.seed)
                cfg = train_config(alg, 10_000, stage.observation.privileged_critic, seed=spec.seed)
                cfg["logger"] = {"class_name": _PerfRecorder}
                if method == "amp":
                    samples = alg.num_steps_per_env * num_envs * (iterations + 1)
                    cfg["algorithm"].update(amp_algorithm_cfg(alg, motions, env.amp_layout.size, samples))
                with contextlib.redirect_stdout(io.StringIO()):
                    runner = HilmaOnPolicyRunner(env, cfg, log_dir=str(Path(tmp) / f"t{threads}"), device="cpu")
                    runner.learn(1 + iterations, init_at_random_ep_len=True)
            finally:
                env.close()
            perf = runner.logger.writer.perf
            timed = sorted(perf)[1:]
            collect = sum(perf[s]["Perf/collection_time"] for s in timed) / len(timed)
            learn = sum(perf[s]["Perf/learning_time"] for s in timed) / len(timed)
            rows.append({"update_threads": threads, "collection_s_per_it": round(collect, 3),
                         "update_s_per_it": round(learn, 3), "s_per_it": round(collect + learn, 3),
                         "budget_hours": round((collect + learn) * (stage.budget.iterations or 1) / 3600, 2)})
    return {"method": method, "rows": rows,
            "update_speedup": round(rows[0]["update_s_per_it"] / rows[-1]["update_s_per_it"], 3),
            "iteration_speedup": round(rows[0]["s_per_it"] / rows[-1]["s_per_it"], 3),
            "num_envs": num_envs, "iterations_timed": iterations, "budget_iterations": stage.budget.iterations,
            "machine": machine_info(), "peak_rss_mb": peak_rss_mb(), "date": _now(), "torch": torch.__version__}


def bench_eval(suite: str = "gazebo-like-24", policy: str = "pretrained:navload_base",
               artifacts: Path = Path("artifacts"), smoke: bool = False) -> dict[str, Any]:
    """One NavLoad evaluation two ways, back to back: every env on one thread and simulated to the last attempt's
    end (how evaluations ran before), and the suite's own threads with ended attempts held. Wall seconds of each,
    their ratio, and whether the two gave the same attempts (they must: only the scheduling differs)."""
    from hilma.eval.navload import evaluate_planner
    from hilma.eval.policy_ref import resolve_planner_ref
    from hilma.spec.catalog import load_suite
    from hilma.store import ArtifactStore

    store = ArtifactStore(artifacts)
    planner = resolve_planner_ref(policy, store)
    navload = load_suite(suite)
    if navload.kind != "navload":
        raise HilmaUserError(f"--suite {suite}: a {navload.kind} suite; `hilma bench eval` times NavLoad suites")
    if smoke:  # two attempts of 3 s: the code path, not a figure
        navload = navload.model_copy(update={"goals_relative_to_load_m": navload.goals_relative_to_load_m[:2],
                                             "attempts_per_goal": 1, "timeout_s": 3.0})
    runs = {}
    for label, threads, hold in (("one_thread_run_to_the_end", 1, False),
                                 ("suite_threads_ended_held", navload.sim.threads, True)):
        t0 = time.perf_counter()
        res = evaluate_planner(planner, store, navload, suite, policy, sim_threads=threads, hold_ended=hold)
        runs[label] = (time.perf_counter() - t0, res)
    (old_s, old), (new_s, new) = runs.values()
    same = old["episodes"] == new["episodes"]  # every attempt's outcome and its whole robot and load path
    return {"suite": suite, "policy": policy, "attempts": new["attempts"], "threads": navload.sim.threads,
            "one_thread_run_to_the_end_s": round(old_s, 1), "suite_threads_ended_held_s": round(new_s, 1),
            "speedup": round(old_s / new_s, 2), "same_attempts": same, "machine": machine_info(), "date": _now()}
