"""The figures of ``zoo.similarity``: ``D`` per cell of a grid world (the paper's Figure 5) and a greedy episode's
paths, routed steps apart from the team's (Figure 6(b))."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def draw_walls(ax, layout) -> None:
    """The layout's walls dark and its doorways hatched, one cell a unit, rows down."""
    from matplotlib.patches import Rectangle

    height, width = layout.shape
    for row, col in np.argwhere(layout.walls):
        ax.add_patch(Rectangle((col - 0.5, row - 0.5), 1, 1, color="0.15", zorder=2))
    for row, col in layout.doorways:
        ax.add_patch(Rectangle((col - 0.5, row - 0.5), 1, 1, fill=False, edgecolor="tab:blue", linewidth=2.5, hatch="//", zorder=3))
    ax.set(xlim=(-0.5, width - 0.5), ylim=(height - 0.5, -0.5), xticks=range(width), yticks=range(height))
    ax.set_aspect("equal")


def plot_similarity(rows: list, layout, env_id: str, output: Path, numbered: dict[str, list], subtitle: str = "") -> Path:
    """
    One heatmap of ``D`` per robot (walls dark, doorway hatched), one colour bar.

    :param rows: ``zoo.similarity.Row``\ s: a robot, a cell and its ``D``
    :param numbered: per robot, the rows whose cells are numbered 1, 2, ... (the largest ``D`` first)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    agents = list(dict.fromkeys(r.agent for r in rows))
    vmax = max(r.D for r in rows) or 1.0
    fig, axes = plt.subplots(1, len(agents), figsize=(5.2 * len(agents) + 1.0, 4.2), squeeze=False)
    for ax, agent in zip(axes[0], agents):
        grid = np.full(layout.shape, np.nan)
        for r in rows:
            if r.agent == agent:
                grid[r.row, r.col] = r.D
        image = ax.imshow(grid, cmap="viridis", vmin=0.0, vmax=vmax, interpolation="nearest")
        draw_walls(ax, layout)
        for rank, r in enumerate(numbered.get(agent, []), 1):
            ax.text(r.col, r.row, str(rank), ha="center", va="center", color="white", fontsize=9, fontweight="bold", zorder=4)
        goal = layout.goals[agent]
        ax.text(goal[1], goal[0], "G", ha="center", va="center", color="red", fontsize=9, zorder=4)
        ax.set_title(f"{agent}: D = |R - max q|")
    fig.colorbar(image, ax=axes[0].tolist(), label="D", shrink=0.85)
    fig.suptitle(f"{env_id}{': ' + subtitle if subtitle else ''} (doorway hatched, 1-{max(map(len, numbered.values()), default=0)}: largest D, G: goal)", fontsize=10)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=120)
    plt.close(fig)
    return output


def plot_trajectory(episode: dict[str, Any], layout, agents: list[str], env_id: str, output: Path, title: str,
                    labels: tuple[str, str] = ("routed (expert)", "learned (team)")) -> Path:  # fmt: skip
    """Each robot's path: routed steps solid, learned (team) steps dashed (``labels``: their legend names)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    colours = ["tab:red", "tab:green", "tab:purple", "tab:orange"]
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    ax.imshow(np.where(layout.walls, np.nan, 0.0), cmap="Greys", vmin=0, vmax=4)
    draw_walls(ax, layout)
    for i, (agent, path) in enumerate(zip(agents, episode["paths"])):
        offset = (i - (len(agents) - 1) / 2) * 0.12
        colour = colours[i % len(colours)]
        for step, (a, b) in enumerate(zip(path[:-1], path[1:])):
            routed = bool(episode["routed"][step][i])
            if a == b:  # stood still (or blocked)
                ax.plot(a[1] + offset, a[0] + offset, "o", color=colour, markersize=4, fillstyle="full" if routed else "none", zorder=5)
                continue
            ax.plot([a[1] + offset, b[1] + offset], [a[0] + offset, b[0] + offset], color=colour, linewidth=2,
                    linestyle="-" if routed else "--", zorder=5)  # fmt: skip
        ax.plot(path[0][1] + offset, path[0][0] + offset, "s", color=colour, markersize=8, zorder=6)
        goal = layout.goals[agent]
        ax.plot(goal[1], goal[0], "*", color=colour, markersize=13, zorder=6)
    handles = [Line2D([], [], color="k", linestyle="-", label=labels[0]),
               Line2D([], [], color="k", linestyle="--", label=labels[1])]  # fmt: skip
    handles += [Line2D([], [], color=colours[i], marker="s", linestyle="", label=f"{a} (start ■, goal ★)") for i, a in enumerate(agents)]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, fontsize=8)
    ax.set_title(f"{env_id}: {title}", fontsize=10)
    fig.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=120)
    plt.close(fig)
    return output
