"""Dribble evaluation: command tracking (dribble-tracking) and Fig. 5's U-turn (dribble-uturn) in the training sim or
a gazebo-like domain; their measures, tables and Fig. 5-style plots."""

from __future__ import annotations

import math
import time
from functools import partial
from pathlib import Path
from typing import Any, Callable

import numpy as np

from hilma.envs.dribble import DribbleDomain, DribbleEnv, DribbleEpisode, Schedule, make_dribble_env
from hilma.envs.dribble_terms import direction_error, moving
from hilma.envs.frames import quat_to_rpy, wrap_angle
from hilma.envs.recording import AttemptRecorder
from hilma.errors import HilmaUserError
from hilma.eval.plots import save_figure
from hilma.eval.policy_ref import controller_of, load_controller
from hilma.eval.stats import rate_cell, rate_fields
from hilma.eval.video.clip import VideoRequest
from hilma.learn.planner_policy import load_planner
from hilma.progress import Progress
from hilma.spec.suite import DribbleSuiteBase, DribbleTrackingSuite, DribbleUTurnSuite
from hilma.spec.tasks.dribble import DribbleTask
from hilma.store import ArtifactStore, JobResult, read_job_spec

PATH_EVERY = 5  # controller steps between the path points an episode's row keeps (10 Hz)

# ---------------------------------------------------------------- the protocols' episodes


def _ball_of(suite: DribbleSuiteBase, task: DribbleTask, rng: np.random.Generator) -> tuple[float, float]:
    """(mass, drag) of one episode: the suite's physics', or drawn from the task's training ranges."""
    if suite.physics is not None:
        return suite.physics.ball_mass_kg, suite.physics.ball_drag_coefficient
    return (task.ball_mass_kg * rng.uniform(task.ball_mass_scale.low, task.ball_mass_scale.high),
            float(rng.uniform(task.drag_coefficient.low, task.drag_coefficient.high)))


def protocol_episodes(suite: DribbleSuiteBase, task: DribbleTask) -> list[DribbleEpisode]:
    """The suite's fixed starts (its seed): tracking starts as training's (any heading, the ball ahead); the
    U-turn's robot faces 0 degrees with the ball ahead, both a little perturbed."""
    rng = np.random.default_rng(suite.seed)
    out = []
    for _ in range(suite.episodes):
        if isinstance(suite, DribbleUTurnSuite):
            yaw = float(rng.uniform(-suite.robot_yaw_jitter_rad, suite.robot_yaw_jitter_rad))
            ball = tuple(float(x) for x in np.asarray(suite.ball_start_m) + rng.uniform(
                -suite.ball_jitter_m, suite.ball_jitter_m, size=2))
        else:
            yaw = float(rng.uniform(-np.pi, np.pi))
            ball = (float(rng.uniform(task.ball_start_ahead_m.low, task.ball_start_ahead_m.high)),
                    float(rng.uniform(-task.ball_start_lateral_m, task.ball_start_lateral_m)))
        out.append(DribbleEpisode(yaw, ball, *_ball_of(suite, task, rng)))
    return out


def uturn_schedule(suite: DribbleUTurnSuite) -> Schedule:
    return tuple((float(t), suite.speed_m_s, math.radians(a)) for t, a in suite.segments)


# ---------------------------------------------------------------- one run of a protocol


def run_protocol(make_env: Callable[..., DribbleEnv], act: Callable[[np.ndarray], np.ndarray],
                 suite: DribbleSuiteBase, task: DribbleTask, policy_name: str,
                 video: VideoRequest | None = None, video_optional: bool = False) -> dict[str, Any]:
    """Every episode side by side (one env each) to the suite's length or a fall; their measures, summarised.
    `video`: the episodes it asks for (hilma.eval.dribble_video); where offscreen rendering is unavailable that is
    a one-line HilmaUserError, or with `video_optional` a `video_error` line in the result."""
    episodes = protocol_episodes(suite, task)
    uturn = isinstance(suite, DribbleUTurnSuite)
    env = make_env(num_envs=len(episodes), episodes=episodes, training=False,
                   schedule=uturn_schedule(suite) if uturn else None, episode_length_s=suite.episode_length_s,
                   seed=suite.seed)
    obs = env.reset()
    env.trace = [(env.robot_xy(), env.ball_xy(), np.ones(env.num_envs, dtype=bool))]
    filmed = video.attempt_indices(len(episodes)) if video is not None else []
    recorder = env.recorder = AttemptRecorder(env.ctrl.sim.qpos, filmed, env.command) if filmed else None
    n = env.num_envs
    active = np.ones(n, dtype=bool)
    samples: list[list[dict]] = [[] for _ in range(n)]
    rows: list[dict | None] = [None] * n
    bar = Progress(env.max_episode_length, f"[eval] {policy_name} on {suite.name}", "planner steps")
    yaw_before = quat_to_rpy(env.ctrl.sim.qpos[:, 3:7])[:, 2]  # then each step's end heading, the next one's start
    while active.any():
        _, terminated, truncated, info = env.advance(act(obs))
        obs = env.observe()
        # the heading halfway through the step, which the step's mean velocity is compared with (in a turn the
        # heading at the step's end runs ahead of it)
        yaw_mid = wrap_angle(yaw_before + wrap_angle(info["robot_yaw"] - yaw_before) / 2)
        yaw_before = info["robot_yaw"]
        for i in np.nonzero(active)[0]:
            if not info["fell"][i]:  # the step a robot fell on is not measured (the env reset it within it)
                samples[i].append({"t_s": float(info["elapsed_s"][i]), "step_s": float(info["step_s"][i]),
                                   "vel": info["ball_vel"][i].tolist(), "robot_vel": info["robot_vel"][i].tolist(),
                                   "yaw_mid": float(yaw_mid[i]),
                                   "command": info["command"][i].tolist(),
                                   "command_age_s": float(info["command_age_s"][i]),
                                   "yaw": float(info["robot_yaw"][i]), "dist_m": float(info["robot_ball_dist"][i])})
            if terminated[i] or truncated[i]:
                rows[i] = _episode_row(suite, episodes[i], samples[i], env.trace, i, bool(info["fell"][i]),
                                       float(info["max_ball_dist"][i]), env.dt_ctrl)
                active[i] = False
                if recorder is not None:
                    recorder.end(i)
        bar.update(1, f"{int((~active).sum())}/{n} episodes finished")
    bar.close()
    video_file = video_error = None
    if recorder is not None:
        from hilma.eval.dribble_video import FilmedEpisode, write_dribble_video

        films = [FilmedEpisode(index=i, qpos=recorder.qpos(i), command=recorder.extra(i),
                               outcome=_outcome(rows[i], suite)) for i in filmed]
        try:
            video_file = str(write_dribble_video(env.ctrl.model, films, len(episodes), policy_name, suite.name,
                                                 video.path, dt_s=env.dt_ctrl).path)
        except HilmaUserError as exc:
            if not video_optional:
                env.close()
                raise
            video_error = exc.lines[0]
    env.close()
    rows = [r for r in rows if r is not None]
    out = summarize_uturn(suite, rows) if uturn else summarize_tracking(suite, rows)
    return {"policy": policy_name, "task": "dribble", "suite": suite.name, "protocol": suite.kind,
            "domain": suite.domain_name(), "seed": suite.seed, "episode_length_s": suite.episode_length_s,
            **out, **({"video": video_file} if video_file else {}),
            **({"video_error": video_error} if video_error else {})}


def _outcome(row: dict[str, Any], suite: DribbleSuiteBase) -> str:
    """How an episode ended, in the protocol's terms (the video's last text line)."""
    if row["fell"]:
        return "fell"
    if "passed" in row:
        failed = [what for what, key in (("width", "width_ok"), ("direction", "direction_ok"),
                                         ("latency", "latency_ok"), ("ball kept", "ball_kept")) if not row[key]]
        return f"U-turn passed (ball's width {row['width_m']:.2f} m)" if row["passed"] else \
            f"U-turn failed: {', '.join(failed)} (ball's width {row['width_m']:.2f} m)"
    return ("ball lost" if row["ball_lost"] else "ball kept") + f", at most {row['max_ball_dist_m']:.2f} m away"


def _episode_row(suite: DribbleSuiteBase, ep: DribbleEpisode, samples: list[dict], trace: list, i: int, fell: bool,
                 max_dist: float, dt_ctrl: float) -> dict[str, Any]:
    """One episode's samples (planner rate), its robot and ball paths (from the controller rate, up to a fall:
    `trace` holds the start and every controller step) and measures."""
    live = [k for k, (_, _, alive) in enumerate(trace) if alive[i]]
    robot = np.array([trace[k][0][i] for k in live])
    ball = np.array([trace[k][1][i] for k in live])
    row: dict[str, Any] = {"fell": fell, "max_ball_dist_m": round(max_dist, 3), "ball_mass_kg": ep.ball_mass_kg,
                           "drag_coefficient": ep.drag_coefficient, "samples": samples,
                           "robot_path": robot[::PATH_EVERY].round(4).tolist(),
                           "ball_path": ball[::PATH_EVERY].round(4).tolist(), "path_dt_s": PATH_EVERY * dt_ctrl}
    t_mid = np.array([s["t_s"] - s["step_s"] / 2 for s in samples])
    vel = np.array([s["vel"] for s in samples]).reshape(-1, 2)
    yaw = np.array([s["yaw"] for s in samples])
    command = np.array([s["command"] for s in samples]).reshape(-1, 2)
    if isinstance(suite, DribbleUTurnSuite):
        steady = segment_second_halves(suite, t_mid)
    else:
        steady = np.array([s["command_age_s"] for s in samples]) >= suite.settle_s
    row.update(walk_offset(suite, np.array([s["robot_vel"] for s in samples]).reshape(-1, 2), command,
                           np.array([s["yaw_mid"] for s in samples]), steady))
    if isinstance(suite, DribbleUTurnSuite):
        row.update(uturn_measures(suite, t_mid, vel, robot, ball, max_dist, fell, yaw=yaw))
    else:
        row.update(tracking_measures(suite, np.array([s["command"] for s in samples]).reshape(-1, 2),
                                     np.array([s["command_age_s"] for s in samples]), vel, max_dist, fell, yaw=yaw))
        row["robot_ball_dist_mean_m"] = float(np.mean([s["dist_m"] for s in samples])) if samples else None
    return row


# ---------------------------------------------------------------- measures (plain functions of one episode)


def heading_error_deg(yaw: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """|wrap(robot heading - commanded ball direction)| in degrees: 0 for a robot facing where it dribbles, ~90 for
    one that pushes the ball with its side (a way of dribbling the ball's own measures do not see). The heading is
    the one at a planner step's end, the ball's velocity that step's mean: near a turn it lags by half a step."""
    return np.degrees(np.abs(wrap_angle(yaw - angle)))


def command_velocity(command: np.ndarray) -> np.ndarray:
    """(N, 2) the commanded ball velocity of (speed, world direction) commands (N, 2)."""
    return command[:, :1] * np.stack([np.cos(command[:, 1]), np.sin(command[:, 1])], axis=1)


def segment_second_halves(suite: DribbleUTurnSuite, t_mid: np.ndarray) -> np.ndarray:
    """Which samples lie in the second half of a U-turn segment (where its direction error is measured)."""
    starts = [t for t, _ in suite.segments]
    ends = starts[1:] + [suite.end_s]
    return np.any([(t_mid >= (a + b) / 2) & (t_mid < b) for a, b in zip(starts, ends)], axis=0)


def walk_offset(suite: DribbleSuiteBase, robot_vel: np.ndarray, command: np.ndarray, yaw_mid: np.ndarray,
                steady: np.ndarray) -> dict[str, Any]:
    """The signed angle of the robot's velocity (its displacement over each planner step) from its heading halfway
    through the step, in degrees (negative: it walks to the right of where it faces), summed over the `steady`
    samples (those whose direction errors count: a settled command, a U-turn segment's second half) where the robot
    and the commanded ball both move (|v_x| + |v_y| >= moving_l1_m_s): a robot that crabs sideways sends the ball
    that way whatever its heading."""
    walking = steady & moving(robot_vel, suite.moving_l1_m_s) & moving(command_velocity(command), suite.moving_l1_m_s)
    offset = np.degrees(wrap_angle(np.arctan2(robot_vel[walking, 1], robot_vel[walking, 0]) - yaw_mid[walking]))
    return {"walk_offset_deg_sum": float(offset.sum()), "walk_samples": int(offset.size)}


def pooled_walk_offset(rows: list[dict[str, Any]]) -> float | None:
    """The mean signed walk offset over every episode's samples (None without a walking sample)."""
    n = sum(r.get("walk_samples", 0) for r in rows)
    return sum(r["walk_offset_deg_sum"] for r in rows if "walk_samples" in r) / n if n else None


def tracking_measures(suite: DribbleTrackingSuite, command: np.ndarray, command_age_s: np.ndarray, vel: np.ndarray,
                      max_dist: float, fell: bool, yaw: np.ndarray | None = None) -> dict[str, Any]:
    """One tracking episode's sums: squared ball-velocity errors from settle_s after each command on, direction
    errors where both the ball and the commanded velocity move (|v_x| + |v_y| >= moving_l1_m_s), ball lost; with
    the robot's heading `yaw` (per sample), its error from the command over the direction's samples."""
    cmd_vel = command_velocity(command)
    settled = command_age_s >= suite.settle_s
    sq = np.sum(np.square(vel - cmd_vel), axis=1)[settled]
    dirs = settled & moving(vel, suite.moving_l1_m_s) & moving(cmd_vel, suite.moving_l1_m_s)
    err = np.degrees(direction_error(vel[dirs], command[dirs, 1]))
    out = {"vel_sq_sum": float(sq.sum()), "vel_samples": int(sq.size), "direction_err_deg_sum": float(err.sum()),
           "direction_samples": int(err.size), "ball_lost": bool(max_dist > suite.lost_ball_m)}
    if yaw is not None:
        out["heading_err_deg_sum"] = float(heading_error_deg(yaw[dirs], command[dirs, 1]).sum())
    return out


def uturn_measures(suite: DribbleUTurnSuite, t_mid: np.ndarray, vel: np.ndarray, robot_xy: np.ndarray,
                   ball_xy: np.ndarray, max_dist: float, fell: bool, yaw: np.ndarray | None = None) -> dict[str, Any]:
    """Fig. 5's measures of one U-turn: the width of the ball's path along the second segment's direction (and of
    the robot's and ball's paths together, beside it); per segment the mean ball direction error over
    its second half; per turn the latency until the direction stays within max_direction_error_deg; the ball
    kept; no fall. The direction counts only while the ball moves (|v_x| + |v_y| >= moving_l1_m_s); t_mid: each
    velocity sample's time (the middle of its planner step). With the robot's heading `yaw` (per sample), its mean
    error from each segment's command over the samples of the direction errors."""
    starts = [t for t, _ in suite.segments]
    ends = starts[1:] + [suite.end_s]
    angles = np.radians([a for _, a in suite.segments])
    axis = np.array([np.cos(angles[1]), np.sin(angles[1])])
    path_xy = np.concatenate([np.reshape(robot_xy, (-1, 2)), np.reshape(ball_xy, (-1, 2))])
    paths_width = float(np.ptp(path_xy @ axis)) if len(path_xy) else 0.0
    # [choice] The width bar is on the ball's path: the bar's arithmetic (0.35 m/s x 8.5 s = 3.0 m) is the ball's,
    # and a robot 0.35 m behind a perfectly tracked ball would make robot-and-ball 3.33 m, over the bar.
    width = float(np.ptp(np.reshape(ball_xy, (-1, 2)) @ axis)) if len(ball_xy) else 0.0
    go = moving(vel, suite.moving_l1_m_s) if len(vel) else np.zeros(0, dtype=bool)
    band = suite.max_direction_error_deg
    seg_err: list[float | None] = []
    latency: list[float | None] = []
    heading: list[np.ndarray] = []
    for j, (a, b) in enumerate(zip(starts, ends)):
        err = np.degrees(direction_error(vel, np.full(len(vel), angles[j]))) if len(vel) else np.zeros(0)
        half = go & (t_mid >= (a + b) / 2) & (t_mid < b)
        seg_err.append(float(err[half].mean()) if half.any() else None)
        if yaw is not None:
            heading.append(heading_error_deg(yaw[half], angles[j]))
        if j == 0:
            continue
        inside = np.nonzero(go & (t_mid >= a) & (t_mid < b))[0]
        out_of_band = [k for k in inside if err[k] > band]
        if not len(inside) or (out_of_band and out_of_band[-1] == inside[-1]):
            latency.append(None)  # never settled into the band
            continue
        settle = inside[0] if not out_of_band else inside[list(inside).index(out_of_band[-1]) + 1]
        latency.append(max(0.0, float(t_mid[settle] - a)))
    direction_ok = all(e is not None and e <= band for e in seg_err)
    latency_ok = all(x is not None and x <= suite.max_turn_latency_s for x in latency)
    width_ok, kept = width <= suite.max_width_m, max_dist <= suite.lost_ball_m
    out = {"width_m": round(width, 3), "paths_width_m": round(paths_width, 3), "segment_direction_err_deg": seg_err,
           "turn_latency_s": latency,
           "width_ok": bool(width_ok), "direction_ok": bool(direction_ok), "latency_ok": bool(latency_ok),
           "ball_kept": bool(kept), "passed": bool(width_ok and direction_ok and latency_ok and kept and not fell)}
    if yaw is not None:
        errs = np.concatenate(heading) if heading else np.zeros(0)
        out["heading_err_deg_sum"], out["heading_samples"] = float(errs.sum()), int(errs.size)
    return out


# ---------------------------------------------------------------- summaries


def summarize_tracking(suite: DribbleTrackingSuite, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Pooled over the episodes: ball-velocity RMSE, mean direction error, robot-ball distance; ball lost and
    falls as rates with 95% Wilson intervals."""
    n = len(rows)
    vel_n = sum(r["vel_samples"] for r in rows)
    dir_n = sum(r["direction_samples"] for r in rows)
    dists = [r["robot_ball_dist_mean_m"] for r in rows if r["robot_ball_dist_mean_m"] is not None]
    out: dict[str, Any] = {
        "attempts": n,
        "ball_vel_rmse_m_s": math.sqrt(sum(r["vel_sq_sum"] for r in rows) / vel_n) if vel_n else None,
        "direction_error_deg": sum(r["direction_err_deg_sum"] for r in rows) / dir_n if dir_n else None,
        "robot_heading_error_deg": (sum(r["heading_err_deg_sum"] for r in rows) / dir_n
                                    if dir_n and all("heading_err_deg_sum" in r for r in rows) else None),
        "robot_walk_offset_deg": pooled_walk_offset(rows),
        "robot_ball_dist_mean_m": float(np.mean(dists)) if dists else None,
        "robot_ball_dist_max_m": max((r["max_ball_dist_m"] for r in rows), default=None),
        **rate_fields("ball_lost_rate", [r["ball_lost"] for r in rows]),
        **rate_fields("fall_rate", [r["fell"] for r in rows]),
        "falls": int(sum(r["fell"] for r in rows)), "episodes": rows,
    }
    out["summary"] = (f"ball velocity RMSE {_num(out['ball_vel_rmse_m_s'], '.3f')} m/s, direction error "
                      f"{_num(out['direction_error_deg'], '.1f')} deg, ball lost in {out['ball_lost_rate_successes']}/"
                      f"{n}, {out['falls']}/{n} falls")
    return out


UTURN_RATES = (("uturn_pass_rate", "passed"), ("width_pass_rate", "width_ok"), ("direction_pass_rate", "direction_ok"),
               ("latency_pass_rate", "latency_ok"), ("ball_kept_rate", "ball_kept"))


def summarize_uturn(suite: DribbleUTurnSuite, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Each count a rate with its 95% Wilson interval (passed = every count at once, no fall), the width, the
    segments' direction errors and the turns' latencies (means; a turn that never settled counts as failed)."""
    n = len(rows)
    out: dict[str, Any] = {"attempts": n}
    for key, field in UTURN_RATES:
        out.update(rate_fields(key, [r[field] for r in rows]))
    out.update(rate_fields("fall_rate", [r["fell"] for r in rows]))
    widths = [r["width_m"] for r in rows]
    out["width_mean_m"] = float(np.mean(widths)) if widths else None
    out["width_max_m"] = float(np.max(widths)) if widths else None
    out["paths_width_max_m"] = max((r["paths_width_m"] for r in rows), default=None)
    heading_n = sum(r.get("heading_samples", 0) for r in rows)  # pooled over the samples, as the tracking summary
    out["robot_heading_error_deg"] = (sum(r["heading_err_deg_sum"] for r in rows if "heading_samples" in r) / heading_n
                                      if heading_n else None)
    out["robot_walk_offset_deg"] = pooled_walk_offset(rows)
    for j in range(len(suite.segments)):
        errs = [r["segment_direction_err_deg"][j] for r in rows if r["segment_direction_err_deg"][j] is not None]
        out[f"segment{j}_direction_error_deg"] = float(np.mean(errs)) if errs else None
    for j in range(1, len(suite.segments)):
        lat = [r["turn_latency_s"][j - 1] for r in rows if r["turn_latency_s"][j - 1] is not None]
        out[f"turn{j}_latency_s"] = float(np.mean(lat)) if lat else None
    out["falls"] = int(sum(r["fell"] for r in rows))
    out["episodes"] = rows
    out["summary"] = (f"U-turn passed {out['uturn_pass_rate_successes']}/{n}; width {_num(out['width_max_m'], '.2f')} "
                      f"m at most, {out['falls']}/{n} falls")
    return out


# ---------------------------------------------------------------- tables and plots


def _num(x: float | None, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def report_table(results: list[dict[str, Any]]) -> str:
    """Markdown: one table per protocol, a row per (policy, suite); rates as k/n (rate, 95% Wilson interval)."""
    out = []
    tracking = [r for r in results if r["protocol"] == "dribble_tracking"]
    if tracking:
        lines = ["| method | suite | domain | ball velocity RMSE (m/s) | direction error (deg) | robot heading error "
                 "(deg) | walk offset (deg) | robot-ball distance mean / max (m) | ball lost | falls |",
                 "|" + "---|" * 10]
        for r in tracking:
            lines.append(f"| {r['policy']} | {r['suite']} | {r['domain']} | {_num(r['ball_vel_rmse_m_s'], '.3f')} | "
                         f"{_num(r['direction_error_deg'], '.1f')} | {_num(r.get('robot_heading_error_deg'), '.1f')} | "
                         f"{_num(r.get('robot_walk_offset_deg'), '+.1f')} | "
                         f"{_num(r['robot_ball_dist_mean_m'], '.2f')} / "
                         f"{_num(r['robot_ball_dist_max_m'], '.2f')} | {rate_cell(r, 'ball_lost_rate')} | "
                         f"{rate_cell(r, 'fall_rate')} |")
        out.append("\n".join(lines) + "\n")
    uturn = [r for r in results if r["protocol"] == "dribble_uturn"]
    if uturn:
        segs = sorted({k for r in uturn for k in r if k.startswith("segment") and k.endswith("_deg")})
        turns = sorted({k for r in uturn for k in r if k.startswith("turn") and k.endswith("_latency_s")})
        head = (["method", "suite", "domain", "passed", "width <= bar", "ball's width mean / max (m)", "robot + ball width max (m)"]
                + [f"{k.split('_')[0]} direction error (deg)" for k in segs]
                + ["robot heading error (deg)", "walk offset (deg)"]
                + [f"{k.split('_')[0]} latency (s)" for k in turns]
                + ["direction", "latency", "ball kept", "falls"])
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in uturn:
            cells = [r["policy"], r["suite"], r["domain"], rate_cell(r, "uturn_pass_rate"), rate_cell(r, "width_pass_rate"),
                     f"{_num(r['width_mean_m'], '.2f')} / {_num(r['width_max_m'], '.2f')}",
                     _num(r.get("paths_width_max_m"), ".2f")]
            cells += [_num(r.get(k), ".1f") for k in segs] + [_num(r.get("robot_heading_error_deg"), ".1f"),
                                                              _num(r.get("robot_walk_offset_deg"), "+.1f")]
            cells += [_num(r.get(k), ".2f") for k in turns]
            cells += [rate_cell(r, "direction_pass_rate"), rate_cell(r, "latency_pass_rate"), rate_cell(r, "ball_kept_rate"),
                      rate_cell(r, "fall_rate")]
            lines.append("| " + " | ".join(cells) + " |")
        out.append("\n".join(lines) + "\n")
    return "\n".join(out)


def plot_result(result: dict[str, Any], path: Path, suite: DribbleSuiteBase) -> None:
    """Fig. 5-style figure of one evaluation: top-down robot and ball paths (the U-turn's coloured by heading
    segment, with the width bar along the second segment's direction) beside the ball's direction against the
    command over time (the ball's only while it moves) and the robot's heading; tracking adds the ball's speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    episodes = result["episodes"]
    uturn = result["protocol"] == "dribble_uturn"
    fig, axes = plt.subplots(1, 2 if uturn else 3, figsize=(13 if uturn else 16, 5.2), squeeze=False)
    ax_path, ax_dir = axes[0, 0], axes[0, 1]
    seg_colours = ["tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown"]
    starts = [t for t, _ in suite.segments] + [suite.end_s] if uturn else None
    for e, ep in enumerate(episodes):
        robot, ball = np.asarray(ep["robot_path"]).reshape(-1, 2), np.asarray(ep["ball_path"]).reshape(-1, 2)
        first = e == 0
        lw, alpha = (2.0, 1.0) if first else (0.8, 0.35)
        if uturn and len(robot):
            t = np.arange(len(robot)) * ep["path_dt_s"]
            for j in range(len(suite.segments)):
                sel = (t >= starts[j]) & (t <= starts[j + 1])
                ax_path.plot(robot[sel, 0], robot[sel, 1], color=seg_colours[j % 5], lw=lw, alpha=alpha)
                ax_path.plot(ball[sel, 0], ball[sel, 1], ".", color=seg_colours[j % 5], ms=3 if first else 1.5,
                             alpha=alpha)
        elif len(robot):
            ax_path.plot(robot[:, 0], robot[:, 1], color="0.3", lw=lw, alpha=alpha)
            ax_path.plot(ball[:, 0], ball[:, 1], ".", color="tab:red", ms=2 if first else 1, alpha=alpha)
        if len(robot):
            ax_path.plot(robot[0, 0], robot[0, 1], "o", color="k", ms=4)
        if ep["fell"] and len(robot):
            ax_path.plot(robot[-1, 0], robot[-1, 1], "x", color="k", ms=8, mew=2)
    if uturn:
        a = math.radians(suite.segments[1][1])
        axis = np.array([math.cos(a), math.sin(a)])
        pts = np.concatenate([np.asarray(ep["robot_path"] + ep["ball_path"]).reshape(-1, 2) for ep in episodes])
        if len(pts):  # the bar: 3.3 m from the paths' lowest point along the axis, as long as the paths are wide
            side = np.array([-axis[1], axis[0]])
            lo, a0, a1 = float((pts @ axis).min()), float((pts @ side).min()), float((pts @ side).max())
            for off, style in ((lo, "-"), (lo + suite.max_width_m, "--")):
                ends = np.array([off * axis + a0 * side, off * axis + a1 * side])
                ax_path.plot(ends[:, 0], ends[:, 1], style, color="0.6", lw=0.8)
        handles = [Line2D([], [], color=seg_colours[j % 5], lw=2, label=f"{ang:g} deg from {t0:g} s")
                   for j, (t0, ang) in enumerate(suite.segments)]
        handles += [Line2D([], [], color="0.6", ls="--", label=f"width bar {suite.max_width_m:g} m"),
                    Line2D([], [], color="0.3", lw=2, label="robot (line), ball (dots)")]
        ax_path.legend(handles=handles, fontsize=7, loc="best")
    else:
        ax_path.legend(handles=[Line2D([], [], color="0.3", lw=2, label="robot"),
                                Line2D([], [], color="tab:red", marker=".", ls="", label="ball"),
                                Line2D([], [], color="k", marker="x", ls="", label="fell")], fontsize=7)
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("x (m)")
    ax_path.set_ylabel("y (m)")
    ax_path.set_title("paths (episode 0 bold)", fontsize=9)

    ep0 = episodes[0] if episodes else {"samples": []}
    s = ep0["samples"]
    if s:
        t = np.array([x["t_s"] - x["step_s"] / 2 for x in s])
        vel = np.array([x["vel"] for x in s])
        cmd = np.array([x["command"] for x in s])
        go = moving(vel, suite.moving_l1_m_s)
        ball_dir = np.degrees(np.arctan2(vel[:, 1], vel[:, 0]))
        cmd_dir = np.degrees(cmd[:, 1])
        # unwrap each against the command so that a direction near +-180 plots beside it (Fig. 5 shifts by 360)
        ball_dir = cmd_dir + (ball_dir - cmd_dir + 180.0) % 360.0 - 180.0
        yaw = cmd_dir + (np.degrees([x["yaw"] for x in s]) - cmd_dir + 180.0) % 360.0 - 180.0
        ax_dir.plot(t[go], ball_dir[go], ".", color="tab:blue", ms=3, alpha=0.6, label="ball (moving)")
        ax_dir.plot(t, yaw, color="goldenrod", lw=2, label="robot heading")
        if all("robot_vel" in x for x in s):  # where the robot walks: apart from its heading when it crabs
            rv = np.array([x["robot_vel"] for x in s])
            walks = moving(rv, suite.moving_l1_m_s)
            walk_dir = cmd_dir + (np.degrees(np.arctan2(rv[:, 1], rv[:, 0])) - cmd_dir + 180.0) % 360.0 - 180.0
            ax_dir.plot(t[walks], walk_dir[walks], "x", color="tab:red", ms=3, alpha=0.5, label="robot walking")
        ax_dir.step(t, cmd_dir, where="mid", color="tab:purple", ls="--", lw=2, label="command")
        if uturn:
            for t0, _ in suite.segments[1:]:
                ax_dir.axvline(t0, color="0.7", lw=0.8)
        ax_dir.set_xlabel("time (s)")
        ax_dir.set_ylabel("velocity direction (deg)")
        ax_dir.legend(fontsize=7, loc="best")
        ax_dir.set_title("episode 0: ball and robot directions vs command", fontsize=9)
        if not uturn:
            ax_s = axes[0, 2]
            ax_s.plot(t, np.linalg.norm(vel, axis=1), color="tab:blue", lw=1.2, label="ball speed")
            ax_s.step(t, cmd[:, 0], where="mid", color="tab:purple", ls="--", lw=2, label="commanded speed")
            ax_s.set_xlabel("time (s)")
            ax_s.set_ylabel("ball speed (m/s)")
            ax_s.legend(fontsize=7)
            ax_s.set_title("episode 0: ball speed vs command", fontsize=9)
    fig.suptitle(f"{result['policy']} on {result['suite']} ({result['domain']}): {result.get('summary', '')}",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    save_figure(fig, path)


# ---------------------------------------------------------------- one planner on one suite


def evaluate_dribble(planner: JobResult, store: ArtifactStore, suite: DribbleSuiteBase, domain: str, name: str,
                     video: VideoRequest | None = None, video_optional: bool = False) -> dict[str, Any]:
    """A Dribble suite's protocol for one planner, in the suite's domain (its physics, or the planner's training
    sim). `domain` names it in the result (the suite's own: DribbleSuiteBase.domain_name). `video`: the episodes
    to film (see run_protocol for `video_optional`)."""
    t0 = time.time()
    spec = read_job_spec(planner.path)
    task = spec.stage.task
    if not isinstance(task, DribbleTask):
        raise HilmaUserError(f"{name}: a {task.kind} planner, not a dribble one: suite {suite.name} evaluates "
                             "dribble planners")
    act = load_planner(planner.path, spec, planner.checkpoint)
    dom = DribbleDomain.of_suite(suite, spec, task)
    make_env = partial(make_dribble_env, spec, load_controller(controller_of(planner, store)), dom, task,
                       spec.stage.observation)
    out = run_protocol(make_env, act, suite, task, name, video, video_optional)
    out["domain"] = domain
    out["wall_s"] = round(time.time() - t0, 2)
    return out
