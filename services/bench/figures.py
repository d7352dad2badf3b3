"""Matplotlib figures of ``agv-nav bench paper``: the paper's Fig. 11 and Fig. 12.

Fig. 11: the trajectories of the three hybrids over the map, obstacle-free and with random
obstacles (one seed). Fig. 12: heading, linear and angular velocity over time for the same
runs. Written as PNG with the Agg backend (no display needed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["plot_fig11", "plot_fig12"]

COLOURS = {"astar": "tab:red", "theta": "tab:green", "improved": "tab:blue"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _draw_map(ax, grid, obstacles: Sequence) -> None:
    from matplotlib.patches import Circle, Rectangle

    from sim.obstacles import CellObstacle

    res = grid.resolution
    x0, y0 = grid.origin_x, grid.origin_y
    extent = (x0, x0 + grid.width * res, y0, y0 + grid.height * res)
    ax.imshow(np.where(grid.blocked, 0.0, 1.0), cmap="gray", origin="lower", extent=extent, vmin=0, vmax=1)
    for o in obstacles:
        if isinstance(o, CellObstacle):
            ax.add_patch(
                Rectangle((x0 + o.i * res, y0 + o.j * res), o.size * res, o.size * res, color="0.6", zorder=2)
            )
        else:
            ax.add_patch(Circle((o.x, o.y), o.r, color="0.6", zorder=2))
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xticks(np.arange(extent[0], extent[1] + 1e-9, 5 * res))
    ax.set_yticks(np.arange(extent[2], extent[3] + 1e-9, 5 * res))
    ax.tick_params(labelsize=7)


def plot_fig11(
    path: str | Path,
    grid,
    envs: Mapping[str, tuple[Sequence, Mapping[str, object]]],
    labels: Mapping[str, str],
    start,
    goal,
) -> Path:
    """Trajectories: one row per environment (``envs[name] = (obstacles, {planner: Trace})``),
    one column per planner; the first global path dashed, the last replanned one dotted, the
    driven trajectory solid."""
    plt = _plt()
    planners = list(labels)
    fig, axes = plt.subplots(
        len(envs), len(planners), figsize=(4.2 * len(planners), 4.2 * len(envs)), squeeze=False
    )
    for r, (env, (obstacles, traces)) in enumerate(envs.items()):
        for c, name in enumerate(planners):
            ax = axes[r][c]
            _draw_map(ax, grid, obstacles)
            tr = traces.get(name)
            if tr is not None:
                if tr.paths:
                    p = np.asarray(tr.paths[0])
                    ax.plot(p[:, 0], p[:, 1], "--", color="k", lw=1, label="global path", zorder=3)
                    ax.plot(p[1:-1, 0], p[1:-1, 1], "o", color="k", ms=3, zorder=3)
                if len(tr.paths) > 1:
                    q = np.asarray(tr.paths[-1])
                    ax.plot(
                        q[:, 0],
                        q[:, 1],
                        ":",
                        color="0.35",
                        lw=1.2,
                        zorder=3,
                        label=f"last of {len(tr.paths) - 1} replans",
                    )
                ax.plot(tr.x, tr.y, color=COLOURS.get(name, "tab:blue"), lw=2, label="AGV", zorder=4)
            ax.plot(*start, "s", color="tab:orange", ms=7, zorder=5)
            ax.plot(*goal, "*", color="tab:purple", ms=11, zorder=5)
            ax.set_title(f"({chr(97 + 2 * c + r)}) {labels[name]}\n{env}", fontsize=9)
            if (c == 0 or len(getattr(tr, "paths", ())) > 1) and ax.get_legend_handles_labels()[0]:
                ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_fig12(path: str | Path, envs: Mapping[str, Mapping[str, object]], labels: Mapping[str, str]) -> Path:
    """Heading [deg], linear velocity [m/s] and angular velocity [deg/s] over time: one column
    per environment (``envs[name] = {planner: Trace}``), the three planners overlaid."""
    plt = _plt()
    fig, axes = plt.subplots(3, len(envs), figsize=(6.0 * len(envs), 8.0), squeeze=False, sharex="col")
    rows = (("heading [deg]", "theta"), ("linear velocity [m/s]", "v"), ("angular velocity [deg/s]", "w"))
    for c, (env, traces) in enumerate(envs.items()):
        for r, (ylabel, field) in enumerate(rows):
            ax = axes[r][c]
            for name, tr in traces.items():
                y = np.asarray(getattr(tr, field), dtype=float)
                if field == "theta":
                    y = np.degrees(np.unwrap(y))
                elif field == "w":
                    y = np.degrees(y)
                ax.plot(tr.t, y, color=COLOURS.get(name, None), lw=1.3, label=labels.get(name, name))
            ax.set_ylabel(ylabel, fontsize=8)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if r == 0:
                ax.set_title(f"({chr(97 + c)}, {chr(99 + c)}, {chr(101 + c)}) {env}", fontsize=9)
                if ax.get_legend_handles_labels()[0]:
                    ax.legend(fontsize=7)
        axes[-1][c].set_xlabel("simulated time [s]", fontsize=8)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
