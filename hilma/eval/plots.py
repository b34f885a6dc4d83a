"""Evaluation plots (matplotlib, Agg): desired vs actual swing-foot trajectories and tracking error over time."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _swing_spans(mask: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    spans, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = t[i]
        if not m and start is not None:
            spans.append((start, t[i]))
            start = None
    if start is not None:
        spans.append((start, t[-1]))
    return spans


def plot_foot_tracking(trace: dict, path: Path, *, dt: float, period_s: float, leg_names=("FR", "FL", "RR", "RL"),
                       leg: int = 0, cycles: float = 2.0, skip_s: float = 0.5, title: str = "") -> Path:
    """trace: foot_fp, target_fp (T, legs, 3), is_swing (T, legs), goal_change_step (policy steps), one episode.

    Top: x and z of one foot (footprint frame) over ~`cycles` gait cycles after `skip_s`, desired vs actual,
    swing phases shaded, and the side view (x, z). Bottom: that foot's tracking error over the whole episode.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    foot, target, swing = trace["foot_fp"][:, leg], trace["target_fp"][:, leg], trace["is_swing"][:, leg]
    steps = len(foot)
    t = (np.arange(steps) + 1) * dt
    win = max(2, int(round(cycles * period_s / dt)))
    start = min(int(round(skip_s / dt)), max(0, steps - win))
    w = slice(start, min(steps, start + win))
    name = leg_names[leg] if leg < len(leg_names) else str(leg)

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    for ax, k, label in ((axes[0, 0], 0, "x"), (axes[0, 1], 2, "z")):
        for a, b in _swing_spans(swing[w], t[w]):
            ax.axvspan(a, b, color="tab:orange", alpha=0.12, lw=0)
        ax.plot(t[w], target[w, k], "--", color="tab:blue", label="desired (CPG + Bezier; stance: touchdown)")
        ax.plot(t[w], foot[w, k], color="tab:red", label="actual")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{name} foot {label}, footprint frame (m)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="best")
    axes[0, 0].set_title("swing phases shaded", fontsize=9)

    ax = axes[1, 0]
    sw = swing[w]
    ax.plot(np.where(sw, target[w, 0], np.nan), np.where(sw, target[w, 2], np.nan), "--", color="tab:blue",
            label="desired (swing)")
    ax.plot(np.where(sw, foot[w, 0], np.nan), np.where(sw, foot[w, 2], np.nan), color="tab:red",
            label="actual (swing)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"{name} swing paths, side view", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)

    ax = axes[1, 1]
    err = np.linalg.norm(foot - target, axis=-1) * 100.0
    ax.plot(t, np.where(swing, err, np.nan), color="tab:red", lw=0.8, label="swing")
    ax.plot(t, np.where(~swing, err, np.nan), color="0.6", lw=0.8, label="stance")
    for i, s in enumerate(trace.get("goal_change_step", [])):
        ax.axvline(s * dt, color="k", lw=0.6, ls=":", label="goal change" if i == 0 else None)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{name} ||foot - target|| (cm)")
    ax.set_title("tracking error over the episode", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path, dpi=110)


def save_figure(fig, path: Path, dpi: int = 100) -> Path:
    """Write a matplotlib figure as PNG at `path` (written beside it, then renamed: never half a file) and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    tmp.replace(path)
    return path
