"""Controller tracking evaluation: swing-foot and base-command errors and falls on a TrackingSuite, plus job reports."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from hilma.envs.controller import ControllerEnv, ControllerEnvConfig
from hilma.eval.video.clip import Decorations, Frame
from hilma.learn.controller_policy import controller_stage
from hilma.progress import Progress
from hilma.spec.job import JobSpec
from hilma.spec.suite import TrackingSuite
from hilma.storage import atomic_write_bytes, atomic_write_json

TRANSIENT_S = 0.5  # velocity errors in the first 0.5 s after every goal change (and episode start) are not counted
METRIC_KEYS = ("ee_rms_m", "ee_rms_stance_m", "vx_rmse", "vy_rmse", "yaw_rate_rmse")
DEFINITIONS = {
    "ee_rms_m": "RMS over all policy steps and swing legs of ||foot_fp - target_fp|| (footprint frame, m); "
                "target = CPG + Bezier swing reference",
    "ee_rms_stance_m": "the same over stance legs; target = the point where the foot touched down (foot slip)",
    "vx_rmse": "RMSE of the base x velocity in the yaw frame vs the commanded vx (m/s)",
    "vy_rmse": "RMSE of the base y velocity in the yaw frame vs the commanded vy (m/s)",
    "yaw_rate_rmse": "RMSE of the base-frame z angular velocity (IMU gyro) vs the commanded yaw rate (rad/s)",
    "falls": "episodes that ended before the time limit (any termination or simulator divergence, not time-out)",
    "steps": "policy steps summed over all episodes; measured_steps leaves out the step on which an episode "
             "ends (the env has already reset that robot when its state can be read)",
}
GOAL_SAMPLING = ("goals (Bezier points of both diagonal pairs + CPG command) uniform over the residual/gait "
                 "ranges; zero_residual_prob = zero_command_prob = 0 (training's plain-CPG/in-place goals are off)")


def eval_env_config(job_spec: JobSpec, suite: TrackingSuite, num_envs: int) -> ControllerEnvConfig:
    """The training env of the job, with the suite's episode length, resample interval, seed, sim, dynamics."""
    stage = controller_stage(job_spec)
    rnd = stage.randomization
    randomization = rnd.model_copy(update={
        "task": rnd.task.model_copy(update={"resample_interval_s": suite.resample_interval_s,
                                            "zero_residual_prob": 0.0, "zero_command_prob": 0.0}),
        "dynamics": rnd.dynamics.model_copy(update={"enabled": suite.dynamics_randomization}),
    })
    return ControllerEnvConfig.for_job(
        job_spec, num_envs, sim=suite.sim if suite.sim is not None else job_spec.sim,
        task=stage.task.model_copy(update={"episode_length_s": suite.episode_length_s}),
        randomization=randomization, seed=suite.seed)  # observation noise as in training


class _Sums:
    """Per-env sums of squared errors and sample counts for one batch of episodes."""

    def __init__(self, n: int):
        self.swing_sq, self.swing_n = np.zeros(n), np.zeros(n)
        self.stance_sq, self.stance_n = np.zeros(n), np.zeros(n)
        self.vel_sq, self.vel_n = np.zeros((n, 3)), np.zeros(n)


VIDEO_SECONDS = 10.0  # the controller video shows the first episode's beginning


class _EpisodeDecorations(Decorations):
    """A floor grid (the tracking camera would otherwise show the robot walking on the spot) and a text line."""

    text_lines = 1

    def __init__(self, title: str, floor: tuple):
        self.title, self.floor = title, floor

    def geoms(self, frame: Frame) -> tuple:
        return self.floor

    def text(self, frame: Frame) -> tuple[str]:
        return (f"{self.title}   t {frame.time_s:4.1f} s",)


def write_episode_video(model, qpos: np.ndarray, path: Path, *, dt_s: float, title: str, body: str) -> Path:
    """An episode from a camera tracking `body` (the robot's base), a text line over it."""
    from hilma.eval.video import Clip, TrackingCamera, write_clips
    from hilma.eval.video.geoms import floor_grid

    qpos = np.asarray(qpos)
    floor = tuple(floor_grid(tuple(qpos[:, :2].min(axis=0) - 3.0), tuple(qpos[:, :2].max(axis=0) + 3.0), 0.5))

    # [choice] Behind and to the side of the trunk, 30 degrees down: the legs' swing shows, and the view stays
    # below the horizon (no sky, which MuJoCo draws black without a skybox).
    camera = TrackingCamera(body, distance=1.6, azimuth_deg=135.0, elevation_deg=-30.0)
    return write_clips(model, [Clip(qpos, dt_s, camera, _EpisodeDecorations(title, floor))], path).path


def _rms(sq: float, n: float) -> float | None:
    return float(math.sqrt(sq / n)) if n > 0 else None


def _run_batch(env: ControllerEnv, policy: Callable, active: int, transient_steps: int,
               trace_steps: int, video_steps: int, bar: Progress | None = None
               ) -> tuple[_Sums, np.ndarray, np.ndarray, dict]:
    """One episode per env; envs >= `active` run along but are not counted. Returns sums, fell, lengths, trace."""
    n = env.num_envs
    sums = _Sums(n)
    alive = np.arange(n) < active
    fell = np.zeros(n, dtype=bool)
    length = np.zeros(n, dtype=np.int64)
    since_goal = np.zeros(n, dtype=np.int64)
    trace: dict[str, list] = {"foot_fp": [], "target_fp": [], "is_swing": [], "goal_change_step": [],
                              "qpos": [env.sim.qpos[0].copy()]}
    obs = env.get_observations()
    for step in range(env.max_episode_length):
        cmd = env.command.copy()  # the goal this step is driven by (the env may resample at the end of step)
        timer = env.resample_timer.copy()
        obs, _, dones, extras = env.step(policy(obs))
        done = dones.numpy().astype(bool)
        time_out = extras["time_outs"].numpy().astype(bool)
        since_goal += 1
        measure = alive & ~done
        err = np.linalg.norm(env.foot_fp - env.target_fp, axis=-1)  # (n, legs)
        sq = err ** 2
        swing = env.is_swing & measure[:, None]
        stance = ~env.is_swing & measure[:, None]
        sums.swing_sq += np.where(swing, sq, 0.0).sum(1)
        sums.swing_n += swing.sum(1)
        sums.stance_sq += np.where(stance, sq, 0.0).sum(1)
        sums.stance_n += stance.sum(1)
        vel_ok = measure & (since_goal > transient_steps)
        vel_err = np.stack([env.lin_vel_yaw[:, 0] - cmd[:, 0], env.lin_vel_yaw[:, 1] - cmd[:, 1],
                            env.ang_vel[:, 2] - cmd[:, 2]], axis=1)
        sums.vel_sq += np.where(vel_ok[:, None], vel_err ** 2, 0.0)
        sums.vel_n += vel_ok
        if measure[0] and step < trace_steps:
            trace["foot_fp"].append(env.foot_fp[0].copy())
            trace["target_fp"].append(env.target_fp[0].copy())
            trace["is_swing"].append(env.is_swing[0].copy())
        if measure[0] and step < video_steps:
            trace["qpos"].append(env.sim.qpos[0].copy())
        length += alive
        fell |= alive & done & ~time_out
        alive &= ~done
        resampled = env.resample_timer > timer
        since_goal[resampled] = 0
        if resampled[0] and measure[0]:
            trace["goal_change_step"].append(step + 1)
        if bar is not None:
            bar.update(1)
        if not alive.any():
            if bar is not None:  # every episode of the batch ended early (falls): its steps are done
                bar.update(env.max_episode_length - step - 1)
            break
    return sums, fell, length, {k: np.asarray(v) for k, v in trace.items()}


def evaluate_controller(policy: Callable, job_spec: JobSpec, suite: TrackingSuite, *, smoke: bool = False,
                        video_path: Path | None = None, plots_dir: Path | None = None,
                        name: str | None = None) -> dict[str, Any]:
    """Run `suite` with `policy` (obs TensorDict -> deterministic actions) on the job's env; metrics + rows."""
    if smoke:
        suite = suite.smoke()
    name = name or getattr(policy, "name", "policy")
    t0 = time.time()
    n = min(suite.num_envs, suite.episodes)
    env = ControllerEnv(eval_env_config(job_spec, suite, n))
    dt = env.dt
    transient_steps = int(round(TRANSIENT_S / dt))
    trace_steps = env.max_episode_length if plots_dir is not None else 0
    video_steps = 0
    if video_path is not None:
        video_steps = int(round(min(VIDEO_SECONDS, suite.episode_length_s) / dt))
    rows: list[dict[str, Any]] = []
    total = {"swing_sq": 0.0, "swing_n": 0.0, "stance_sq": 0.0, "stance_n": 0.0,
             "vel_sq": np.zeros(3), "vel_n": 0.0}
    first_trace = None
    batches = math.ceil(suite.episodes / n)
    bar = Progress(batches * env.max_episode_length, f"[eval] {name} on {suite.name}", "steps")
    try:
        for b in range(batches):
            if b:
                env.reset_all()
            active = min(n, suite.episodes - b * n)
            bar.update(0, f"{b * n}/{suite.episodes} episodes finished")
            sums, fell, length, trace = _run_batch(env, policy, active, transient_steps,
                                                   trace_steps if b == 0 else 0, video_steps if b == 0 else 0, bar)
            if b == 0:
                first_trace = trace
            for i in range(active):
                v = [_rms(sums.vel_sq[i, j], sums.vel_n[i]) for j in range(3)]
                rows.append({"episode": b * n + i, "fell": bool(fell[i]), "length_s": round(float(length[i]) * dt, 3),
                             "ee_rms_m": _rms(sums.swing_sq[i], sums.swing_n[i]),
                             "ee_rms_stance_m": _rms(sums.stance_sq[i], sums.stance_n[i]),
                             "vx_rmse": v[0], "vy_rmse": v[1], "yaw_rate_rmse": v[2]})
            sl = slice(0, active)
            total["swing_sq"] += sums.swing_sq[sl].sum()
            total["swing_n"] += sums.swing_n[sl].sum()
            total["stance_sq"] += sums.stance_sq[sl].sum()
            total["stance_n"] += sums.stance_n[sl].sum()
            total["vel_sq"] += sums.vel_sq[sl].sum(0)
            total["vel_n"] += sums.vel_n[sl].sum()
        steps = int(sum(round(r["length_s"] / dt) for r in rows))
        measured = int(total["swing_n"] + total["stance_n"]) // len(env.cfg.robot.legs)
        out: dict[str, Any] = {
            "policy": name, "suite": suite.name,
            "ee_rms_m": _rms(total["swing_sq"], total["swing_n"]),
            "ee_rms_stance_m": _rms(total["stance_sq"], total["stance_n"]),
            "vx_rmse": _rms(total["vel_sq"][0], total["vel_n"]),
            "vy_rmse": _rms(total["vel_sq"][1], total["vel_n"]),
            "yaw_rate_rmse": _rms(total["vel_sq"][2], total["vel_n"]),
            "falls": int(sum(r["fell"] for r in rows)), "episodes": len(rows), "steps": steps,
            "measured_steps": measured, "transient_excluded_s": TRANSIENT_S,
            "episode_length_s": suite.episode_length_s, "resample_interval_s": suite.resample_interval_s,
            "seed": suite.seed, "num_envs": n, "smoke": smoke,
            "sim": "suite" if suite.sim is not None else "training",
            "dynamics_randomization": suite.dynamics_randomization,
            "observation_noise": "as in training", "actions": "deterministic (distribution mean)",
            "goal_sampling": GOAL_SAMPLING, "definitions": DEFINITIONS, "rows": rows,
        }
        if plots_dir is not None and first_trace is not None and len(first_trace["foot_fp"]):
            from hilma.eval.plots import plot_foot_tracking

            path = plot_foot_tracking(first_trace, Path(plots_dir) / "foot_tracking.png", dt=dt,
                                      period_s=env.cfg.gait.period_s, leg_names=env.cfg.robot.legs,
                                      title=f"{name} on {suite.name}, episode 0")
            out["plots"] = [str(path)]
        if video_path is not None and first_trace is not None:
            out["video"] = str(write_episode_video(env.model, first_trace["qpos"], Path(video_path), dt_s=dt,
                                                   title=f"{name} on {suite.name}, episode 1 of {suite.episodes}",
                                                   body=env.cfg.robot.base_body))
    finally:
        bar.close(f"{len(rows)}/{suite.episodes} episodes finished")
        env.sim.close()
    out["wall_s"] = round(time.time() - t0, 2)
    out["summary"] = summary_line(out)
    return out


def _fmt(v: float | None, scale: float = 1.0, digits: int = 2) -> str:
    return "n/a" if v is None else f"{v * scale:.{digits}f}"


def summary_line(out: dict[str, Any]) -> str:
    return (f"{out['policy']} on {out['suite']}: swing-foot RMS {_fmt(out['ee_rms_m'], 100, 1)} cm "
            f"(stance {_fmt(out['ee_rms_stance_m'], 100, 1)} cm), vx/vy RMSE {_fmt(out['vx_rmse'])}/"
            f"{_fmt(out['vy_rmse'])} m/s, yaw-rate RMSE {_fmt(out['yaw_rate_rmse'])} rad/s, "
            f"{out['falls']}/{out['episodes']} falls")


TABLE_COLUMNS = (("policy", "policy", None), ("ee_rms_m", "swing foot RMS (cm)", 100.0),
                 ("ee_rms_stance_m", "stance foot RMS (cm)", 100.0), ("vx_rmse", "vx RMSE (m/s)", 1.0),
                 ("vy_rmse", "vy RMSE (m/s)", 1.0), ("yaw_rate_rmse", "yaw rate RMSE (rad/s)", 1.0),
                 ("falls", "falls", None), ("episodes", "episodes", None))


def markdown_table(results: list[dict[str, Any]]) -> str:
    head = "| " + " | ".join(c[1] for c in TABLE_COLUMNS) + " |"
    sep = "|" + "|".join(" --- " for _ in TABLE_COLUMNS) + "|"
    lines = [head, sep]
    for r in results:
        cells = [str(r[k]) if scale is None else _fmt(r[k], scale, 1 if scale == 100.0 else 3)
                 for k, _, scale in TABLE_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report_markdown(out: dict[str, Any]) -> str:
    lines = [f"# Tracking evaluation: {out['policy']} on {out['suite']}", "", out["summary"], "",
             markdown_table([out]), "",
             f"{out['episodes']} episodes of {out['episode_length_s']} s, goals resampled every "
             f"{out['resample_interval_s']} s, seed {out['seed']}, {out['sim']} simulator, dynamics randomization "
             f"{'on' if out['dynamics_randomization'] else 'off'}, observation noise {out['observation_noise']}, "
             f"actions {out['actions']}. Velocity errors exclude the first {out['transient_excluded_s']} s after "
             f"each goal change.", "", f"Goal sampling: {out['goal_sampling']}.", "", "## Metrics", ""]
    lines += [f"- `{k}`: {v}" for k, v in out["definitions"].items()]
    lines += ["", "## Episodes", "", "| episode | fell | length (s) | swing RMS (cm) | vx RMSE | vy RMSE | "
              "yaw rate RMSE |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in out["rows"]:
        lines.append(f"| {r['episode']} | {'yes' if r['fell'] else 'no'} | {r['length_s']} | "
                     f"{_fmt(r['ee_rms_m'], 100, 1)} | {_fmt(r['vx_rmse'], 1, 3)} | {_fmt(r['vy_rmse'], 1, 3)} | "
                     f"{_fmt(r['yaw_rate_rmse'], 1, 3)} |")
    for p in out.get("plots", []):
        lines += ["", f"![foot tracking]({Path(p).name})"]
    return "\n".join(lines) + "\n"


def write_report(out: dict[str, Any], eval_dir: Path) -> None:
    """eval/report.json and eval/report.md of a controller evaluation."""
    atomic_write_json(eval_dir / "report.json", out)
    atomic_write_bytes(eval_dir / "report.md", report_markdown(out).encode())
