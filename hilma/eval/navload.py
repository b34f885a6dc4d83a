"""NavLoad evaluation: Table I's protocol (goals around the load, attempts, timeout), the table, a top-down plot."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Callable

import numpy as np

from hilma.envs.navload import Episode, NavLoadDomain, NavLoadEnv, make_navload_env
from hilma.envs.recording import AttemptRecorder
from hilma.eval.policy_ref import controller_of, load_controller
from hilma.eval.stats import rate_cell, rate_fields
from hilma.eval.video.clip import VideoRequest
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


def goal_name(dx: float, dy: float) -> str:
    """A goal by where it lies from the load, as seen from the robot's start: 'front 1.0 m', '135 deg 0.8 m'."""
    import math

    deg = round(math.degrees(math.atan2(dy, dx))) % 360
    side = {0: "front", 90: "left", 180: "behind", 270: "right"}.get(deg, f"{deg} deg")
    return f"{side} {math.hypot(dx, dy):.1f} m"


def radius_key(radius_m: float) -> str:
    """The result key of success at a precision disc: success_rate_r30cm."""
    return f"success_rate_r{round(radius_m * 100)}cm"


@dataclass(frozen=True)
class AttemptEnd:
    """How one protocol attempt ended, from the step info of its last step."""

    fell: bool
    entered: bool  # the load entered the success disc (Table I's success), not after a fall
    at_rest: bool
    final_dist_m: float
    end_time_s: float
    entry_time_s: float | None
    path_len_m: float

    @classmethod
    def from_info(cls, info: dict, i: int) -> "AttemptEnd":
        fell = bool(info["fell"][i])
        entered = bool(info["entered"][i]) and not fell
        return cls(fell=fell, entered=entered, at_rest=bool(info["at_rest"][i]) and not fell,
                   final_dist_m=float(info["final_dist"][i]), end_time_s=float(info["elapsed_s"][i]),
                   entry_time_s=float(info["entry_time_s"][i]) if entered else None,
                   path_len_m=float(info["path_len_m"][i]))

    def rests_within(self, radius_m: float) -> bool:
        return self.at_rest and self.final_dist_m <= radius_m


def run_protocol(make_env: Callable[..., NavLoadEnv], act: Callable[[np.ndarray], np.ndarray],
                 suite: NavLoadSuite, policy_name: str, domain_name: str,
                 video: VideoRequest | None = None, hold_ended: bool = True) -> dict[str, Any]:
    """All attempts side by side (one env each). An attempt ends on a fall, at the timeout, or once the load,
    having entered Table I's disc, has come to rest; one attempt serves every radius. `video`: record the chosen
    attempts and render them one after the other (hilma.eval.navload_video). hold_ended: stop simulating the env
    of an attempt that has ended (the results are the same either way; `hilma bench eval` compares the two)."""
    items = protocol_episodes(suite)
    filmed = video.attempt_indices(len(items)) if video is not None else []
    env = make_env(episodes=[e for e, _, _ in items], num_envs=len(items), end_at_rest=True,
                   episode_length_s=suite.timeout_s, success_radius_m=suite.success_radius_m,
                   rest_speed_m_s=suite.rest_speed_m_s, rest_s=suite.rest_s)
    obs = env.reset()
    recorder = env.recorder = AttemptRecorder(env.ctrl.sim.qpos, filmed) if filmed else None
    active = np.ones(len(items), dtype=bool)
    ends: list[AttemptEnd | None] = [None] * len(items)
    rows: list[dict[str, Any] | None] = [None] * len(items)
    paths = [[(*env.robot_xy()[i], *env.load_xy()[i])] for i in range(len(items))]
    # The bar counts planner steps up to the timeout (the attempts run side by side: the ETA is the longest
    # one's); beside it, how many attempts have finished.
    bar = Progress(env.max_planner_steps, f"[eval] {policy_name} on {domain_name}", "planner steps")
    while active.any():
        obs, _, terminated, truncated, info = env.step(act(obs))
        for i in np.nonzero(active)[0]:
            ended = terminated[i] or truncated[i]
            paths[i].append((*env.robot_xy()[i], *env.load_xy()[i]) if not ended else paths[i][-1])
            if ended:
                ends[i] = AttemptEnd.from_info(info, i)
                rows[i] = _attempt_row(suite, items[i], ends[i], paths[i])
                active[i] = False
                if hold_ended:
                    env.ctrl.sim.hold(i)  # its env need not run on while the others do
                if recorder is not None:
                    recorder.end(i)
        bar.update(1, f"{int((~active).sum())}/{len(items)} attempts finished")
    bar.set(bar.total, f"{len(items)}/{len(items)} attempts finished")
    bar.close()
    rendered = None
    try:
        if recorder is not None:
            from hilma.eval.navload_video import FilmedAttempt, write_navload_video

            filmed_attempts = [FilmedAttempt(index=i, episode=items[i][0],
                                             goal=goal_name(*suite.goals_relative_to_load_m[items[i][1]]),
                                             qpos=recorder.qpos(i), end=ends[i]) for i in filmed]
            rendered = write_navload_video(env.ctrl.model, filmed_attempts, len(items), suite, policy_name,
                                           domain_name, video.path, dt_s=env.dt_ctrl)
    finally:
        env.close()
    out = summarize(suite, [r for r in rows if r is not None])
    return {"policy": policy_name, "task": "navload", "domain": domain_name, **out,
            **({"video": str(rendered.path), "video_attempts": [i + 1 for i in filmed]} if rendered else {})}


def _attempt_row(suite: NavLoadSuite, item: tuple[Episode, int, int], end: AttemptEnd, path: list) -> dict[str, Any]:
    ep, g, attempt = item
    row = {"goal": goal_name(*suite.goals_relative_to_load_m[g]), "goal_xy": list(ep.goal_xy),
           "attempt": attempt, "success": end.entered, "fell": end.fell,
           "time_s": round(end.entry_time_s, 2) if end.entry_time_s is not None else None,
           "end_time_s": round(end.end_time_s, 2), "at_rest": end.at_rest,
           "final_load_goal_dist_m": round(end.final_dist_m, 3), "path_len_m": round(end.path_len_m, 3),
           "path": [list(map(float, p)) for p in path]}
    for r in suite.precision_radii_m:
        row[radius_key(r)] = end.rests_within(r)
    return row


def summarize(suite: NavLoadSuite, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Success at every radius with its 95% Wilson interval, time to success, final distance, falls."""
    n = len(rows)
    out: dict[str, Any] = {"attempts": n}
    for key, hits in [("success_rate", [r["success"] for r in rows])] + [
            (radius_key(r), [row[radius_key(r)] for row in rows]) for r in suite.precision_radii_m]:
        out.update(rate_fields(key, hits))
    wins = [r["time_s"] for r in rows if r["success"]]
    final = np.array([r["final_load_goal_dist_m"] for r in rows])
    out.update({"avg_time_s": float(np.mean(wins)) if wins else None,
                "final_dist_median_m": float(np.median(final)) if n else None,
                "final_dist_p90_m": float(np.percentile(final, 90)) if n else None,
                "path_len_mean_m": float(np.mean([r["path_len_m"] for r in rows])) if n else None,
                "falls": int(sum(r["fell"] for r in rows)), "success_radius_m": suite.success_radius_m,
                "precision_radii_m": list(suite.precision_radii_m), "episodes": rows})
    return out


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


def precision_table(results: list[dict[str, Any]]) -> str:
    """Markdown: per policy and domain, success at every radius (k/n, rate, 95% Wilson interval), the load's
    final distance to the goal, its path, falls."""
    radii = sorted({x for r in results for x in r.get("precision_radii_m", [])}, reverse=True)
    head = (["method", "domain", f"success @ {results[0]['success_radius_m']:g} m (entered)" if results else "success"]
            + [f"at rest @ {x:g} m" for x in radii]
            + ["final distance median / p90 (m)", "load path (m)", "falls"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        dist = ("-" if r.get("final_dist_median_m") is None else
                f"{r['final_dist_median_m']:.2f} / {r['final_dist_p90_m']:.2f}")
        path = "-" if r.get("path_len_mean_m") is None else f"{r['path_len_mean_m']:.2f}"
        cells = [r["policy"], r["domain"], rate_cell(r, "success_rate")] + [rate_cell(r, radius_key(x)) for x in radii] \
            + [dist, path, str(r.get("falls", "-"))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_paths(result: dict[str, Any], path: Path, success_radius_m: float) -> None:
    """Top-down robot and load paths (like the paper's Fig. 4), one panel per goal direction: the goal discs
    labelled, each attempt numbered at the load's end point with its final distance, colours in the legend."""
    import math

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    episodes = result["episodes"]
    radii = result.get("precision_radii_m", [])
    fine = radius_key(min(radii)) if radii else None
    coarse = radius_key(max(radii)) if radii else None

    def direction(ep) -> int:
        start = np.asarray(ep["path"][0][2:4])
        d = np.asarray(ep["goal_xy"]) - start
        return round(math.degrees(math.atan2(d[1], d[0])) / 45.0) % 8

    groups: dict[int, list] = {}
    for ep in episodes:
        groups.setdefault(direction(ep), []).append(ep)
    keys = sorted(groups)
    cols = min(4, len(keys))
    rows_n = math.ceil(len(keys) / cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(4.2 * cols, 4.2 * rows_n + 0.9), squeeze=False)
    colours = {"rest": "tab:green", "entered": "tab:orange", "failed": "tab:red", "fell": "k"}
    for ax, key in zip(axes.flat, keys):
        for ep in groups[key]:
            p = np.asarray(ep["path"])
            outcome = ("fell" if ep["fell"] else "rest" if coarse and ep.get(coarse) else
                       "entered" if ep["success"] else "failed")
            c = colours[outcome]
            ax.plot(p[:, 0], p[:, 1], color=c, lw=0.8, alpha=0.6)
            ax.plot(p[:, 2], p[:, 3], color=c, lw=2.0, ls="--")
            ax.plot(p[0, 2], p[0, 3], "o", color="0.3", ms=5)
            ax.plot(p[-1, 2], p[-1, 3], "x", color=c, ms=7, mew=2)
            ax.annotate(f"#{episodes.index(ep)} {ep['final_load_goal_dist_m']:.2f} m", (p[-1, 2], p[-1, 3]),
                        textcoords="offset points", xytext=(4, 4), fontsize=7, color=c)
        for gx, gy in {tuple(ep["goal_xy"]) for ep in groups[key]}:
            ax.add_patch(plt.Circle((gx, gy), success_radius_m, fill=False, color="tab:blue", ls="--", alpha=0.7))
            for r in radii:
                ax.add_patch(plt.Circle((gx, gy), r, fill=False, color="tab:blue", ls=":", alpha=0.7))
            ax.plot(gx, gy, "+", color="tab:blue", ms=9)
        ax.set_aspect("equal")
        ax.set_title(f"goals at {45 * key} deg ({len(groups[key])} attempts)", fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.autoscale_view()
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    handles = [Line2D([], [], color="0.3", lw=0.8, label="robot path"),
               Line2D([], [], color="0.3", lw=2, ls="--", label="load path"),
               Line2D([], [], color="0.3", marker="o", ls="", label="load start"),
               Line2D([], [], color="0.3", marker="x", ls="", mew=2, label="load end (#attempt, final distance)"),
               Line2D([], [], color="tab:blue", ls="--", label=f"goal disc {success_radius_m:g} m (Table I)")]
    if radii:
        handles.append(Line2D([], [], color="tab:blue", ls=":", label=f"precision discs {', '.join(f'{r:g}' for r in radii)} m"))
        handles.append(Line2D([], [], color=colours["rest"], lw=3, label=f"at rest within {max(radii):g} m"))
    handles += [Line2D([], [], color=colours["entered"], lw=3, label=f"entered {success_radius_m:g} m only"),
                Line2D([], [], color=colours["failed"], lw=3, label="goal not reached"),
                Line2D([], [], color=colours["fell"], lw=3, label="fell")]
    rate = f"{100 * result['success_rate']:.1f}% entered {success_radius_m:g} m"
    if coarse:
        rate += f", {100 * result[coarse]:.1f}% at rest within {max(radii):g} m"
    if fine and fine != coarse:
        rate += f", {100 * result[fine]:.1f}% within {min(radii):g} m"
    fig.suptitle(f"{result['policy']} on {result['domain']}: {rate} ({result.get('attempts', len(episodes))} "
                 "attempts)", fontsize=11)
    fig.legend(handles=handles, loc="lower center", ncol=min(5, len(handles)), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08 if rows_n == 1 else 0.05, 1, 0.95))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_result(result: dict[str, Any], path: Path, suite: NavLoadSuite) -> None:
    """The figure of one NavLoad evaluation (the task registry's `plot`)."""
    plot_paths(result, path, suite.success_radius_m)


def report_table(results: list[dict[str, Any]]) -> str:
    """The markdown tables of several NavLoad evaluations (the task registry's `table`)."""
    return results_table(results)[0] + "\n" + precision_table(results)


def evaluate_planner(planner: JobResult, store: ArtifactStore, suite: NavLoadSuite, domain: str, name: str,
                     video: VideoRequest | None = None, sim_threads: int | None = None,
                     hold_ended: bool = True) -> dict[str, Any]:
    """Table I's protocol for one planner in one domain ('train' = its training physics, else `suite`'s).
    sim_threads: the domain's sim.threads in its place (`hilma bench eval`)."""
    spec = read_job_spec(planner.path)
    act = load_planner(planner.path, spec, planner.checkpoint)
    task, observation = spec.stage.task, spec.stage.observation
    dom = NavLoadDomain.named(domain, spec, task, suite if domain != TRAIN_DOMAIN else None, protocol=True)
    make_env = partial(make_navload_env, spec, load_controller(controller_of(planner, store)), dom, task, observation,
                       sim_threads=sim_threads)
    return run_protocol(make_env, act, suite, name, domain, video, hold_ended)
