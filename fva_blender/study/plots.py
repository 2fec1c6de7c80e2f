"""Study plots (matplotlib, Agg backend), each written as PNG and SVG (atomically).

- :func:`plot_validation`: f_pred (value, tolerance band or range) against f_obtained with its 95 %
  interval, per rated agent, green where the prediction holds and red where it does not.
- :func:`plot_f_distribution`: the distribution of each agent's (gait's) per-response f.
  Both draw at most :data:`MAX_PLOTTED_AGENTS` agents (the paper's gait study has 49), the first in
  the chart's order, and say so in the title; the table and the JSON keep every one.
- :func:`plot_measures`: per measure, one bar per condition (mean) with +-1 SD error bars; at most
  :data:`MAX_PLOTTED_MEASURES` measures and :data:`MAX_PLOTTED_CONDITIONS` conditions, the first in
  the results' order (the table and the JSON keep every one), and the title says so.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fva_blender.io.atomic import atomic_path

HIT, MISS, NONE = "#2a9d4b", "#d1495b", "#888888"
CONDITION_COLOURS = ("#8d99ae", "#2b6cb0", "#e9a23b", "#6a4c93", "#3a9d8f")


def _figure(width: float, height: float):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, *plt.subplots(figsize=(width, height), dpi=110)


def _save(plt, fig, stem: Path) -> list[Path]:
    out = []
    fig.tight_layout()
    for ext in (".png", ".svg"):
        target = stem.with_suffix(ext)
        with atomic_path(target) as tmp:
            fig.savefig(tmp, format=ext[1:])
        out.append(target)
    plt.close(fig)
    return out


MAX_PLOTTED_AGENTS = 60         # a column each; a set of 10,000 videos would make a figure 7,500 inches wide


def _first_agents(rows: list) -> tuple[list, str]:
    """The rows a chart draws and the note its title gets when some are left out."""
    if len(rows) <= MAX_PLOTTED_AGENTS:
        return rows, ""
    return rows[:MAX_PLOTTED_AGENTS], f"\nfirst {MAX_PLOTTED_AGENTS} of {len(rows)} agents: the table has every one"


def plot_validation(v, stem: str | Path) -> list[Path]:
    """``v``: a :class:`~fva_blender.study.validation.Validation`; writes ``stem``.png/.svg."""
    centre = (lambda r: sum(r.f_pred) / 2 if r.f_pred is not None else (r.f_obtained or 0.0))
    rows, left_out = _first_agents(sorted(v.rows, key=lambda r: (centre(r), r.rating_id)))
    plt, fig, ax = _figure(max(5.0, 0.75 * len(rows) + 2.0), 4.2)
    x = np.arange(len(rows))
    for i, r in enumerate(rows):
        lo, hi = r.f_pred or (None, None)
        if lo is None:
            pass                                # nothing predicted (a gait study): f_obtained only
        elif lo == hi:
            ax.add_patch(plt.Rectangle((i - 0.35, lo - v.tolerance), 0.7, 2 * v.tolerance, color="#dddddd", lw=0))
            ax.plot([i - 0.35, i + 0.35], [lo, lo], color="#555555", lw=2)
        else:
            ax.add_patch(plt.Rectangle((i - 0.35, lo), 0.7, hi - lo, color="#dddddd", lw=0))
        if r.f_obtained is None:
            continue
        colour = NONE if r.hit is None else (HIT if r.hit else MISS)
        err = None if r.ci95 is None else [[r.f_obtained - r.ci95[0]], [r.ci95[1] - r.f_obtained]]
        ax.errorbar([i], [r.f_obtained], yerr=err, fmt="o", color=colour, capsize=4, ms=7, zorder=3)
    ax.set_xticks(x, [f"{r.rating_id}\n(n={r.n_raters})" for r in rows], rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_xlim(-0.6, len(rows) - 0.4)
    ax.set_ylabel("friendliness f")
    ax.set_title(f"f_pred (grey: range or value +- {v.tolerance:g}) vs f_obtained (95% CI): "
                 f"{v.n_hits} of {v.n_judged} as predicted" + left_out, fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    return _save(plt, fig, Path(stem))


def plot_f_distribution(v, stem: str | Path) -> list[Path]:
    """Per agent, a box plot of its per-response f with the points, sorted by f_obtained."""
    rows, left_out = _first_agents(sorted((r for r in v.rows if r.rating_id in v.scores), key=lambda r: r.f_obtained))
    plt, fig, ax = _figure(max(5.0, 0.6 * len(rows) + 2.0), 4.0)
    data = [v.scores[r.rating_id] for r in rows]
    if data:
        ax.boxplot(data, positions=np.arange(len(rows)), widths=0.6, showfliers=False,
                   medianprops={"color": "#2b6cb0"})
        rng = np.random.default_rng(0)            # jitter only; fixed so the figure is reproducible
        for i, d in enumerate(data):
            ax.scatter(i + rng.uniform(-0.18, 0.18, d.size), d, s=6, color="#333333", alpha=0.35, lw=0)
            ax.plot([i - 0.3, i + 0.3], [rows[i].f_obtained] * 2, color=NONE if rows[i].hit is None else (HIT if rows[i].hit else MISS), lw=2)
    ax.set_xticks(np.arange(len(rows)), [r.rating_id for r in rows], rotation=30, ha="right", fontsize=8)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("per-response f = (mean of 7 items - 1) / 6")
    ax.set_title("distribution of each agent's f (bar: f_obtained)" + left_out, fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    return _save(plt, fig, Path(stem))


MAX_PLOTTED_MEASURES = 40       # one bar group each: beyond this the chart is wider than anyone reads
MAX_PLOTTED_CONDITIONS = len(CONDITION_COLOURS)     # a colour each; more would repeat colours


def plotted_share(results) -> tuple[int, int, int, int]:
    """(measures drawn, measures in all, conditions drawn, conditions in all) of :func:`plot_measures`."""
    conds = len(dict.fromkeys(c for m in results for c in m.mean))
    return (min(len(results), MAX_PLOTTED_MEASURES), len(results),
            min(conds, MAX_PLOTTED_CONDITIONS), conds)


def plot_measures(results, stem: str | Path, scale: tuple[float, float] = (1.0, 7.0)) -> list[Path]:
    """``results``: the :class:`~fva_blender.study.analysis.MeasureResult` list of ``analyze``.
    Draws the first :data:`MAX_PLOTTED_MEASURES` measures and :data:`MAX_PLOTTED_CONDITIONS`
    conditions (see :func:`plotted_share`), so a file of 100,000 measures gives a readable chart
    at once instead of a figure 100,000 bars wide."""
    n_measures, all_measures, n_conds, all_conds = plotted_share(results)
    conds = list(dict.fromkeys(c for m in results for c in m.mean))[:n_conds]
    results = list(results)[:n_measures]
    plt, fig, ax = _figure(max(5.0, 1.1 * len(results) + 2.0), 4.0)
    width = 0.8 / max(len(conds), 1)
    x = np.arange(len(results))
    for j, c in enumerate(conds):
        means = [m.mean.get(c, np.nan) for m in results]
        sds = [m.sd.get(c) or 0.0 for m in results]
        ax.bar(x + (j - (len(conds) - 1) / 2) * width, means, width * 0.92, yerr=sds, capsize=3,
               color=CONDITION_COLOURS[j % len(CONDITION_COLOURS)], label=c)
    for i, m in enumerate(results):
        if m.p_value is not None:
            star = "*" if m.p_value < 0.05 else ""
            ax.text(i, scale[1] + 0.05, f"p={m.p_value:.3f}{star}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, [m.measure.replace("_", " ") for m in results], rotation=20, ha="right", fontsize=8)
    ax.set_ylim(scale[0], scale[1] + 0.6)
    ax.set_ylabel(f"mean response ({scale[0]:g}-{scale[1]:g}), error bars +-1 SD")
    shown = [f"first {n_measures} of {all_measures} measures"] if n_measures < all_measures else []
    shown += [f"first {n_conds} of {all_conds} conditions"] if n_conds < all_conds else []
    ax.set_title("per-measure means by condition (Friedman p above)"
                 + (f"\n{', '.join(shown)}: the table has every one" if shown else ""), fontsize=9)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    ax.grid(axis="y", alpha=0.3)
    return _save(plt, fig, Path(stem))
