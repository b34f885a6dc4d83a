"""NavLoad evaluation: Table I's protocol (goals around the load, attempts, timeout), the table, a top-down plot."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from functools import partial

from hilma.envs.navload import Episode, NavLoadDomain, NavLoadEnv, make_navload_env
from hilma.eval.policy_ref import controller_of, load_controller
from hilma.learn.planner_policy import load_planner
from hilma.progress import Progress
from hilma.spec.experiment import TRAIN_DOMAIN
from hilma.spec.suite import NavLoadSuite
from hilma.store import ArtifactStore, JobResult, read_job_spec


def protocol_episodes(suite: NavLoadSuite) -> list[tuple[Episode, int, int]]:
    """(episode, goal index, attempt) for every attempt: robot 1 m behind the load, goals around the load."""
    out = []
    load = (suite.robot_start_behind_load_m, 0.0)
    for g, (dx, dy) in enumerate(suite.goals_relative_to_load_m):
        for attempt in range(suite.attempts_per_goal):
            out.append((Episode((0.0, 0.0, 0.0), load, (load[0] + dx, load[1] + dy)), g, attempt))
    return out


GOAL_NAMES = {(1.0, 0.0): "front", (-1.0, 0.0): "behind", (0.0, 1.0): "left", (0.0, -1.0): "right"}


def run_protocol(make_env: Callable[..., NavLoadEnv], act: Callable[[np.ndarray], np.ndarray],
                 suite: NavLoadSuite, policy_name: str, domain_name: str,
                 video_path: Path | None = None) -> dict[str, Any]:
    """All attempts side by side (one env each); an attempt ends on success, a fall, or the timeout."""
    items = protocol_episodes(suite)
    env = make_env(episodes=[e for e, _, _ in items], num_envs=len(items), terminate_on_success=True,
                   episode_length_s=suite.timeout_s, success_radius_m=suite.success_radius_m)
    obs = env.reset()
    if video_path is not None:
        env.recorded_qpos = [env.ctrl.sim.qpos[0].copy()]
    active = np.ones(len(items), dtype=bool)
    rows: list[dict[str, Any] | None] = [None] * len(items)
    paths = [[(*env.robot_xy()[i], *env.load_xy()[i])] for i in range(len(items))]
    # The bar counts planner steps up to the timeout (the attempts run side by side: the ETA is the longest
    # one's); beside it, how many attempts have finished.
    bar = Progress(env.max_planner_steps, f"[eval] {policy_name} on {domain_name}", "planner steps")
    while active.any():
        obs, _, terminated, truncated, info = env.step(act(obs))
        for i in np.nonzero(active)[0]:
            paths[i].append((*env.robot_xy()[i], *env.load_xy()[i]) if not (terminated[i] or truncated[i])
                            else paths[i][-1])
            if terminated[i] or truncated[i]:
                ep, g, attempt = items[i]
                ok = bool(info["success"][i] and not info["fell"][i])
                rows[i] = {"goal": GOAL_NAMES.get(tuple(suite.goals_relative_to_load_m[g]), str(g)),
                           "goal_xy": list(ep.goal_xy), "attempt": attempt, "success": ok,
                           "fell": bool(info["fell"][i]), "time_s": round(float(info["elapsed_s"][i]), 2),
                           "final_load_goal_dist_m": round(float(info["load_goal_dist"][i]), 3),
                           "path": [list(map(float, p)) for p in paths[i]]}
                active[i] = False
                if i == 0 and env.recorded_qpos is not None:  # the first attempt is over: stop recording
                    recorded, env.recorded_qpos = env.recorded_qpos, None
        bar.update(1, f"{int((~active).sum())}/{len(items)} attempts finished")
    bar.set(bar.total, f"{len(items)}/{len(items)} attempts finished")
    bar.close()
    video = None
    if video_path is not None:
        from hilma.eval.video import write_video

        video = str(write_video(env.ctrl.model, np.asarray(recorded), Path(video_path), policy_dt_s=env.dt_ctrl))
    env.close()
    done = [r for r in rows if r is not None]
    wins = [r for r in done if r["success"]]
    return {"policy": policy_name, "task": "navload", "domain": domain_name,
            "success_rate": len(wins) / len(done), "avg_time_s": float(np.mean([r["time_s"] for r in wins]))
            if wins else None, "episodes": done, **({"video": video} if video else {})}


def results_table(results: list[dict[str, Any]]) -> tuple[str, str]:
    """Markdown and CSV: one row per policy, a success / average-time pair per domain (Table I's columns)."""
    domains = list(dict.fromkeys(r["domain"] for r in results))
    policies = list(dict.fromkeys(r["policy"] for r in results))
    cell = {(r["policy"], r["domain"]): r for r in results}
    head = "| method | " + " | ".join(f"{d} success | {d} avg time (s)" for d in domains) + " |"
    lines = [head, "|" + "---|" * (1 + 2 * len(domains))]
    csv = ["method," + ",".join(f"{d}_success,{d}_avg_time_s" for d in domains)]
    for p in policies:
        md, cs = [p], [p]
        for d in domains:
            r = cell.get((p, d))
            if r is None:
                md += ["-", "-"]
                cs += ["", ""]
                continue
            t = "-" if r["avg_time_s"] is None else f"{r['avg_time_s']:.1f}"
            md += [f"{100 * r['success_rate']:.1f}%", t]
            cs += [f"{r['success_rate']:.4f}", "" if r["avg_time_s"] is None else f"{r['avg_time_s']:.2f}"]
        lines.append("| " + " | ".join(md) + " |")
        csv.append(",".join(cs))
    return "\n".join(lines) + "\n", "\n".join(csv) + "\n"


def plot_paths(result: dict[str, Any], path: Path, success_radius_m: float) -> None:
    """Top-down robot and load paths per attempt, goals as discs (like the paper's Fig. 4)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6))
    for ep in result["episodes"]:
        p = np.asarray(ep["path"])
        color = "tab:green" if ep["success"] else "tab:red"
        ax.plot(p[:, 0], p[:, 1], color=color, lw=1, alpha=0.7)
        ax.plot(p[:, 2], p[:, 3], color=color, lw=2, ls="--")
        ax.add_patch(plt.Circle(ep["goal_xy"], success_radius_m, fill=False, color="tab:blue", alpha=0.5))
    ax.plot([], [], color="k", lw=1, label="robot")
    ax.plot([], [], color="k", lw=2, ls="--", label="load")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{result['policy']} on {result['domain']}: {100 * result['success_rate']:.1f}% success")
    ax.legend(loc="upper left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def evaluate_planner(planner: JobResult, store: ArtifactStore, suite: NavLoadSuite, domain: str, name: str,
                     video_path: Path | None = None) -> dict[str, Any]:
    """Table I's protocol for one planner in one domain ('train' = its training physics, else `suite`'s)."""
    spec = read_job_spec(planner.path)
    act = load_planner(planner.path, spec)
    task, observation = spec.stage.task, spec.stage.observation
    dom = NavLoadDomain.named(domain, spec, task, suite if domain != TRAIN_DOMAIN else None)
    make_env = partial(make_navload_env, spec, load_controller(controller_of(planner, store)), dom, task, observation)
    return run_protocol(make_env, act, suite, name, domain, video_path)
