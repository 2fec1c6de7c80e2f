"""Top-down trajectory plot of a scenario (matplotlib, Agg): room, obstacles, doors, paths.

Floor boxes light, obstacles by kind, doors as gaps with a marker, the participant as a disc with
an arrow for where they face, each timeline's agent path coloured by variant (points where the
agent stands facing away marked), people's paths dashed, goals as crosses.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fva_blender.io.atomic import atomic_path

KIND_COLOURS = {"wall": "#555555", "door_frame": "#8b5a2b", "furniture": "#c8a165"}
PATH_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")


def _rect(ax, b, **kw):
    from matplotlib.patches import Rectangle

    ax.add_patch(Rectangle((b.x0, b.y0), b.x1 - b.x0, b.y1 - b.y0, **kw))


def trajectory_plot(timelines: list, out_png: str | Path, *, title: str | None = None) -> Path:
    """Write the plot of ``timelines`` (same scenario) to ``out_png``; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = timelines[0].scenario
    fig, ax = plt.subplots(figsize=(6.0, 7.5), dpi=110)
    for b in sc.floor:
        _rect(ax, b, facecolor="#f3f1ea", edgecolor="none", zorder=0)
    for b in sc.obstacles:
        _rect(ax, b, facecolor=KIND_COLOURS.get(b.kind, "#999999"), edgecolor="black", linewidth=0.4, zorder=2)
        if b.kind == "furniture":
            ax.text(0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1), b.name.replace("_", " "), fontsize=6,
                    ha="center", va="center", zorder=3)
    for d in sc.doors:
        _rect(ax, d, facecolor="none", edgecolor="#2a9d8f", linewidth=1.2, linestyle=":", zorder=3)
        ax.text(d.x1 + 0.05, d.y1 + 0.05, d.name, fontsize=7, color="#2a9d8f", zorder=3)
    for g in sc.goals:
        ax.plot(g.x, g.y, "x", color="black", markersize=6, zorder=5)
        ax.text(g.x + 0.08, g.y - 0.15, g.name, fontsize=7, zorder=5)
    if sc.participant is not None:
        p = sc.participant
        ax.add_patch(plt.Circle((p.x, p.y), p.radius_m, color="#e76f51", alpha=0.8, zorder=4))
        h = math.radians(p.facing_deg)
        ax.arrow(p.x, p.y, 0.5 * math.sin(h), -0.5 * math.cos(h), width=0.02, color="#e76f51", zorder=4)
        ax.text(p.x + 0.4, p.y - 0.1, "participant", fontsize=7, color="#e76f51", zorder=4)
    for i, tl in enumerate(timelines):
        colour = PATH_COLOURS[i % len(PATH_COLOURS)]
        label = f"{tl.variant.name} ({tl.rig})"
        for a, col in enumerate(tl.columns):
            xy = np.asarray(col["xy"])
            ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, linewidth=1.0, alpha=0.8, zorder=6,
                    label=label if a == 0 else None)
        for k, person in enumerate(sc.people):
            pxy = tl.record.people_xy[k]
            ax.plot(pxy[:, 0], pxy[:, 1], "--", color="grey", linewidth=0.8, zorder=5,
                    label=person.name if i == 0 and k == 0 else None)
    ax.set_aspect("equal")
    xs = [b.x0 for b in sc.floor + sc.obstacles] + [b.x1 for b in sc.floor + sc.obstacles]
    ys = [b.y0 for b in sc.floor + sc.obstacles] + [b.y1 for b in sc.floor + sc.obstacles]
    ax.set_xlim(min(xs) - 0.2, max(xs) + 0.2)
    ax.set_ylim(min(ys) - 0.2, max(ys) + 0.2)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{sc.name}: agent paths (top view)", fontsize=10)
    ax.legend(loc="lower right", fontsize=7, framealpha=0.9)
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(out_png)
