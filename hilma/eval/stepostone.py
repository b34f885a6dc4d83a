"""StepOStone evaluation (Table II): trials on fixed courses in the training sim or a gazebo-like domain; per trial
the stones passed, the stones stepped on or hit, % avoided and falls, their average, a table and a top-down plot."""

from __future__ import annotations

import copy
import time
from functools import partial
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from hilma.envs.planner_step import GoalMap
from hilma.envs.recording import AttemptRecorder
from hilma.envs.stepostone import StepOStoneDomain, StepOStoneEnv, make_stepostone_env
from hilma.errors import HilmaUserError
from hilma.eval.plots import save_figure
from hilma.eval.policy_ref import controller_of, load_controller
from hilma.eval.stats import rate_fields
from hilma.eval.video.clip import VideoRequest
from hilma.learn.planner_policy import load_ppo_planner_actor
from hilma.progress import Progress
from hilma.spec.algorithm import PPOSpec
from hilma.spec.job import JobSpec
from hilma.spec.suite import StepOStoneSuite
from hilma.spec.tasks.stepostone import StepOStoneTask
from hilma.store import ArtifactStore, JobResult, read_job_spec

PATH_EVERY = 1  # planner steps between the path points a trial's row keeps


def course_seeds(suite: StepOStoneSuite) -> list[int]:
    """One course per trial, fixed by the suite's seed and the trial's index."""
    return [suite.seed * 1_000 + k for k in range(suite.trials)]


# ---------------------------------------------------------------- measures (plain functions of one trial)


def _pct(part: int, whole: int) -> float | None:
    return None if whole == 0 else 100.0 * part / whole


def met(hit: np.ndarray, passed: np.ndarray) -> np.ndarray:
    """[choice] The stones a trial met: passed, or hit (a stone the robot is stuck at or fell on was met and not
    avoided). % avoided is over these, so it stays in [0, 100]; where every hit stone was also passed (the paper's
    trials walked through) it is the paper's 1 - hit / passed."""
    return np.asarray(passed, dtype=bool) | np.asarray(hit, dtype=bool)


def trial_counts(hit: np.ndarray, passed: np.ndarray) -> dict[str, Any]:
    """Table II's columns of one trial from its per-stone flags (K,): stones passed (both hind feet beyond the
    far face), stones stepped on or hit (each stone once: the paper's "stones fell", knocked over by the robot),
    % hit = 100 hit / met (the paper's "% fell", over the stones passed) and % avoided = 100 - % hit (None when no
    stone was met)."""
    n_passed, n_hit, n_met = int(np.sum(passed)), int(np.sum(hit)), int(np.sum(met(hit, passed)))
    hit_pct = _pct(n_hit, n_met)
    return {"stones_passed": n_passed, "stones_hit": n_hit, "stones_met": n_met, "hit_pct": hit_pct,
            "avoided_pct": None if hit_pct is None else 100.0 - hit_pct}


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Table II's average row: stones passed and hit per trial (means), % avoided = 100 (1 - total hit / total
    met) as the paper's 87.5% (= 1 - 10/80 over its four trials); robot falls as a count and a rate with its
    95% Wilson interval. [choice] Beside them the pooled share of met stones not hit, with its Wilson interval
    (the per-stone rate behind % avoided), and the mean of the trials' own % avoided."""
    n = len(rows)
    avoided = [r["avoided_pct"] for r in rows if r["avoided_pct"] is not None]
    pooled = [not h for r in rows for h in r["met_hit"]]
    hit_pct = _pct(sum(r["stones_hit"] for r in rows), sum(r["stones_met"] for r in rows))
    out: dict[str, Any] = {
        "attempts": n,
        "stones_passed_mean": float(np.mean([r["stones_passed"] for r in rows])) if rows else None,
        "stones_hit_mean": float(np.mean([r["stones_hit"] for r in rows])) if rows else None,
        "hit_pct": hit_pct, "avoided_pct": None if hit_pct is None else 100.0 - hit_pct,
        "avoided_pct_trial_mean": float(np.mean(avoided)) if avoided else None,
        **rate_fields("met_not_hit_rate", pooled),
        **rate_fields("fall_rate", [r["fell"] for r in rows]),
        **rate_fields("left_course_rate", [r.get("left_course", False) for r in rows]),
        "falls": int(sum(r["fell"] for r in rows)), "trials": rows,
    }
    out["summary"] = (f"stones passed {_num(out['stones_passed_mean'], '.1f')}, hit {_num(out['stones_hit_mean'], '.1f')}"
                      f" per trial, {_num(out['avoided_pct'], '.1f')}% avoided over {n} trials, {out['falls']}/{n} robot falls"
                      f", {out['left_course_rate_successes']}/{n} left the course")
    return out


def _num(x: float | None, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


# ---------------------------------------------------------------- one run of the protocol


def run_protocol(make_env: Callable[..., StepOStoneEnv], actor: torch.nn.Module, suite: StepOStoneSuite,
                 policy_name: str, video: VideoRequest | None = None, video_optional: bool = False) -> dict[str, Any]:
    """Every trial side by side (one env each) to the trial's length, the course's end or a fall; their counts,
    summarised. `actor`: the planner's rsl-rl actor (recurrent with depth: its GRU state starts at zeros).
    `video`: the trial it asks for, with the planner's depth image inset (hilma.eval.stepostone_video); [choice]
    one trial per video (every trial's course is a model of its own): "every attempt" films the first. Where
    offscreen rendering is unavailable that is a one-line HilmaUserError, or with `video_optional` a
    `video_error` line in the result."""
    env = make_env(num_envs=suite.trials, course_seeds=course_seeds(suite), count_stones=True,
                   episode_length_s=suite.trial_length_s, seed=suite.seed)
    courses = [env.stones_of(i) for i in range(env.num_envs)]
    filmed = video.attempt_indices(suite.trials)[0] if video is not None else None
    film_model = copy.copy(env.ctrl.sim.models[filmed]) if filmed is not None else None  # its stones
    recorder = env.recorder = AttemptRecorder(env.ctrl.sim.qpos, [filmed]) if filmed is not None else None
    depth_frames: list[tuple[int, np.ndarray]] = []  # (recorded row, image) at each planner step of the filmed trial
    hit_at_s = np.full(env.task.num_stones, np.nan)  # when the filmed trial hit each stone
    if getattr(actor, "is_recurrent", False):
        actor.reset()
    n = env.num_envs
    active = np.ones(n, dtype=bool)
    paths: list[list[list[float]]] = [[env.ctrl.sim.qpos[i, :2].round(4).tolist()] for i in range(n)]
    rows: list[dict | None] = [None] * n
    bar = Progress(env.max_episode_length, f"[eval] {policy_name} on {suite.name}", "planner steps")
    while active.any():
        obs = env.get_observations()
        if recorder is not None and filmed in recorder.open and "depth" in obs.keys():
            depth_frames.append((len(recorder.rows[filmed]) - 1, obs["depth"][filmed, 0].numpy().copy()))
        with torch.inference_mode():
            action = actor(obs).numpy()
        qpos_before = env.ctrl.sim.qpos[:, :2].copy()
        _, terminated, truncated, info = env.advance(action)
        if recorder is not None and filmed in recorder.open:
            hit_at_s = info["hit_at_s"][filmed]
        for i in np.nonzero(active)[0]:
            # where the step ended (a trial that ended was restarted by then; a fall, reset mid-step, from before)
            paths[i].append((qpos_before[i] if info["fell"][i] else info["base_xy"][i]).round(4).tolist())
            if terminated[i] or truncated[i]:
                hit, passed = info["hit"][i][:len(courses[i].yaw)], info["passed"][i][:len(courses[i].yaw)]
                rows[i] = {"trial": int(i), **trial_counts(hit, passed), "fell": bool(info["fell"][i]),
                           "end_of_course": bool(info["end_of_course"][i]),
                           "left_course": bool(info["left_course"][i]), "t_s": float(info["elapsed_s"][i]),
                           "along_m": float(info["along_m"][i]), "met_hit": hit[met(hit, passed)].tolist(),
                           "hit": hit.tolist(), "passed": passed.tolist(), "path": paths[i][::PATH_EVERY],
                           "stones": {"centre_xy": courses[i].centre_xy.round(4).tolist(),
                                      "yaw": courses[i].yaw.round(4).tolist(),
                                      "half_size": courses[i].half_size.round(4).tolist()}}
                active[i] = False
                if recorder is not None:
                    recorder.end(i)
        bar.update(1, f"{int((~active).sum())}/{n} trials finished")
    bar.close()
    video_file = video_error = None
    if recorder is not None:
        from hilma.eval.stepostone_video import FilmedTrial, write_stepostone_video

        row = rows[filmed]
        outcome = (f"{row['stones_passed']} stones passed, {row['stones_hit']} hit"
                   + (", fell" if row["fell"] else "")) if row is not None else ""
        k = len(courses[filmed].yaw)
        # the row recorded at the end of the controller step that hit it (row 0: the start state)
        hit_row = np.where(np.isfinite(hit_at_s[:k]), np.round(np.nan_to_num(hit_at_s[:k]) / env.dt_ctrl), -1)
        film = FilmedTrial(index=filmed, qpos=recorder.qpos(filmed), depth=depth_frames, outcome=outcome,
                           stones=courses[filmed], hit_row=hit_row.astype(np.int64),
                           knocked_down=env.task.knock_down_hit_stones)
        try:
            video_file = str(write_stepostone_video(film_model, film, suite.trials, policy_name, suite.name,
                                                    video.path, dt_s=env.dt_ctrl).path)
        except HilmaUserError as exc:
            if not video_optional:
                env.close()
                raise
            video_error = exc.lines[0]
    env.close()
    out = summarize([r for r in rows if r is not None])
    return {"policy": policy_name, "task": "stepostone", "suite": suite.name, "protocol": suite.kind,
            "domain": suite.domain_name(), "seed": suite.seed, "trial_length_s": suite.trial_length_s, **out,
            **({"video": video_file} if video_file else {}),
            **({"video_error": video_error} if video_error else {})}


# ---------------------------------------------------------------- tables and plots


def report_table(results: list[dict[str, Any]]) -> str:
    """Markdown Table II (the paper's columns, and the robot's falls): a row per trial and an average row per
    (policy, suite)."""
    head = ["method", "suite", "domain", "trial", "stones passed", "stepped on or hit", "% hit", "% avoided",
            "robot fell", "left the course"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        for t in r["trials"]:
            lines.append(f"| {r['policy']} | {r['suite']} | {r['domain']} | {t['trial'] + 1} | {t['stones_passed']} | "
                         f"{t['stones_hit']} | {_num(t['hit_pct'], '.1f')} | {_num(t['avoided_pct'], '.1f')} | "
                         f"{'yes' if t['fell'] else 'no'} | {'yes' if t.get('left_course') else 'no'} |")
        left = r.get("left_course_rate_successes")
        lines.append(f"| {r['policy']} | {r['suite']} | {r['domain']} | **average** | "
                     f"{_num(r['stones_passed_mean'], '.1f')} | {_num(r['stones_hit_mean'], '.1f')} | "
                     f"{_num(r['hit_pct'], '.1f')} | {_num(r['avoided_pct'], '.1f')} | {r['falls']}/{r['attempts']} | "
                     f"{'-' if left is None else left}/{r['attempts']} |")
    return "\n".join(lines) + "\n"


def plot_result(result: dict[str, Any], path: Path, suite: StepOStoneSuite) -> None:
    """Top-down view of each trial (up to 4): its stones (red: stepped on or hit, grey: passed, light: ahead)
    and the base's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    trials = result["trials"][:4]
    half_width_m = result.get("course_half_width_m")
    fig, axes = plt.subplots(len(trials) or 1, 1, figsize=(12, 1.9 * max(len(trials), 1) + 0.8), squeeze=False)
    for ax, t in zip(axes[:, 0], trials):
        s = t["stones"]
        for k, (c, yaw, half) in enumerate(zip(s["centre_xy"], s["yaw"], s["half_size"])):
            rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
            corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * half[:2] @ rot.T + c
            colour = "tab:red" if t["hit"][k] else ("0.45" if t["passed"][k] else "0.8")
            ax.add_patch(Polygon(corners, closed=True, color=colour))
        p = np.asarray(t["path"]).reshape(-1, 2)
        ax.plot(p[:, 0], p[:, 1], color="tab:blue", lw=1.5)
        ax.plot(p[-1:, 0], p[-1:, 1], "x" if t["fell"] else "o", color="tab:blue")
        if half_width_m is not None:  # the corridor the base must keep to (StepOStoneTask.course_half_width_m)
            ax.axhspan(-half_width_m, half_width_m, color="tab:green", alpha=0.08, lw=0)
        ax.set_aspect("equal")
        reach = max(0.6, float(np.abs(p[:, 1]).max()) + 0.1)  # the whole path, also one that left the course
        ax.set_ylim(-reach, reach)
        ax.set_xlim(-0.2, max(float(p[:, 0].max()) + 0.5, 2.0))
        ax.set_title(f"trial {t['trial'] + 1}: {t['stones_passed']} passed, {t['stones_hit']} hit"
                     + (", fell" if t["fell"] else "") + (", left the course" if t.get("left_course") else ""),
                     fontsize=9)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(color="tab:red", label="stepped on or hit"), Patch(color="0.45", label="passed"),
               Patch(color="0.8", label="not reached"), Line2D([], [], color="tab:blue", label="base path")]
    if half_width_m is not None:
        handles.append(Patch(color="tab:green", alpha=0.25, label=f"course (+-{half_width_m:g} m)"))
    axes[0, 0].legend(handles=handles, loc="upper right", fontsize=7, ncol=len(handles))
    axes[-1, 0].set_xlabel("along the course (m)")
    fig.suptitle(f"{result['policy']} on {result['suite']} ({result['domain']}): {result.get('summary', '')}",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    save_figure(fig, path)


# ---------------------------------------------------------------- one planner on one suite


NOMINAL_GAIT = "nominal_gait"  # the name of Table II's floor row (the evaluate stage's nominal_gait_row)


class NominalGait(torch.nn.Module):
    """The planner action whose goal is the frozen controller's nominal gait: a zero Bezier residual (the action's
    zero is not one: it maps to each range's middle, and p0_x and p2_x are asymmetric, -0.02 and +0.02 m) and the
    task's forward speed, straight ahead (the task's own overrides still apply: course_steering sets vy and the yaw
    rate). What the controller alone avoids on a course: the floor a planner's row is read against."""

    def __init__(self, spec: JobSpec, task: StepOStoneTask):
        super().__init__()
        action = GoalMap(spec.residual, spec.gait).action_of(np.zeros((1, 2, 7)), [[task.forward_speed_m_s, 0.0, 0.0]])
        self.register_buffer("action", torch.as_tensor(action[0], dtype=torch.float32))

    def forward(self, obs) -> torch.Tensor:
        return self.action.expand(obs.batch_size[0], -1)


def evaluate_stepostone(planner: JobResult, store: ArtifactStore, suite: StepOStoneSuite, domain: str, name: str,
                        video: VideoRequest | None = None, video_optional: bool = False,
                        nominal_gait: bool = False) -> dict[str, Any]:
    """Table II's protocol for one planner in the suite's domain (its physics, or the planner's training sim).
    `nominal_gait`: the planner's controller and task with the NominalGait action instead of the planner (no depth
    image is cast: nothing reads it)."""
    t0 = time.time()
    spec = read_job_spec(planner.path)
    task = spec.stage.task
    if not isinstance(task, StepOStoneTask) or not isinstance(spec.stage.algorithm, PPOSpec):
        raise HilmaUserError(f"{name}: a {task.kind} planner, not a stepostone PPO one: suite {suite.name} "
                             "evaluates stepostone planners")
    observation = spec.stage.observation
    if nominal_gait:
        actor, observation = NominalGait(spec, task), observation.model_copy(update={"depth": None})
    else:
        actor = load_ppo_planner_actor(planner.path, spec, spec.stage.algorithm, planner.checkpoint)
    make_env = partial(make_stepostone_env, spec, load_controller(controller_of(planner, store)),
                       StepOStoneDomain.of_suite(suite, spec), task, observation)
    out = run_protocol(make_env, actor, suite, name, video, video_optional)
    out["domain"] = domain
    out["wall_s"] = round(time.time() - t0, 2)
    out["depth"] = observation.depth is not None
    out["course_half_width_m"] = task.course_half_width_m
    return out
