"""Trajectory plots like the paper's Figures 3, 4, 7, 10, 14, 15."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from plugins.scitos.world import World


def plot_trajectories(
    world: World,
    paths: Sequence[np.ndarray],
    outcomes: Sequence[str],
    out: Path,
    title: str = "",
    robot_radius: float = 0.3,
) -> Path:
    """Draw walls, openings, every path, its start and failures; save a PNG at ``out``.

    ``paths`` are (n_i, 3) pose arrays; an episode that did not succeed has
    its end marked with a red cross and its path drawn in red.
    """
    # the object API, not pyplot: no global state, safe in threads, imported only when drawing
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    fig = Figure(figsize=(6, 6), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for x1, y1, x2, y2 in world.segments:
        ax.plot([x1, x2], [y1, y2], color="black", lw=3, solid_capstyle="butt")
    for door in world.doors:
        left, right = door.jambs()
        ax.plot(*door.centre, marker="+", color="grey", ms=10)
        ax.plot([left[0], right[0]], [left[1], right[1]], color="grey", lw=0.8, ls=":")
    for p, outcome in zip(paths, outcomes, strict=True):
        ok = outcome == "success"
        ax.plot(p[:, 0], p[:, 1], lw=0.9, color="tab:blue" if ok else "tab:red", alpha=0.8)
        ax.plot(p[0, 0], p[0, 1], "o", ms=3, color="tab:green")
        ax.add_patch(
            Circle((p[0, 0], p[0, 1]), robot_radius, fill=False, lw=0.3, color="tab:green")
        )
        if not ok:
            ax.plot(p[-1, 0], p[-1, 1], "x", ms=8, color="tab:red")
    n_ok = sum(o == "success" for o in outcomes)
    ax.set_title(f"{title} ({n_ok}/{len(outcomes)} through)".strip())
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(out, metadata={"Software": None})
    return out
