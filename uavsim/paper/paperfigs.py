"""The figures of ``uavsim reproduce``: curves over episodes and the topology views.

Every figure is written three times: ``STEM.png`` (200 dpi), ``STEM.pdf`` and
``STEM.csv`` with the data it plots, in the house style of :mod:`uavsim.viz.style`
(one column of a two-column paper). The curves over episodes are
:func:`uavsim.viz.figures.curves`, shared with ``compare`` and ``plot``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uavsim.viz import style
from uavsim.viz.figures import curves, write_table

SIZE = style.COLUMN
EC_COLOUR, PRIMARY_COLOUR, UAV_COLOUR = style.EC_COLOUR, style.PRIMARY_COLOUR, style.UAV_COLOUR
_figure = style.figure


def _save(fig, out: Path, stem: str, rows: list[list], header: list[str]) -> list[str]:
    return style.save(fig, out, stem, ("png", "pdf")) + [write_table(out, stem, header, rows)]


def _num(v) -> str:
    return repr(float(v))


__all__ = ["curves", "raw_and_drawn", "topology_2d", "topology_3d"]


def loglog(out: Path, stem: str, x, y, *, xlabel: str, ylabel: str, slope: float, extra=()) -> list[str]:
    """``y`` against ``x`` on log-log axes, with the fitted power law ``y ~ x^slope`` dashed.

    ``extra`` holds ``(name, values)`` columns written to the CSV beside ``x`` and ``y``.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    with _figure() as (fig, ax):
        ax.loglog(x, y, marker="o", markersize=3, label="measured")
        fit = np.exp(np.polyval(np.polyfit(np.log(x), np.log(y), 1), np.log(x)))
        ax.loglog(x, fit, linestyle="--", color="0.4", linewidth=0.8, label=f"fitted slope {slope:.2f}")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper left", framealpha=0.85, handlelength=1.5, borderaxespad=0.3)
        rows = [[_num(a), _num(b), *(_num(v[k]) for _, v in extra)] for k, (a, b) in enumerate(zip(x, y))]
        return _save(fig, out, stem, rows, [xlabel.replace(" ", "_"), ylabel.replace(" ", "_"),
                                            *(name for name, _ in extra)])


def raw_and_drawn(out: Path, stem: str, raw: list, drawn: list, title: str, *, ylabel: str = "",
                  modes: bool = False) -> list[str]:
    """Two panels side by side: uavsim's curves (mean over runs, 95% band) and the same means as drawn.

    ``raw`` holds ``(label, (runs, episodes))``, ``drawn`` ``(label, (episodes,))`` in the same order: the
    authors' plotting transform of the raw means (:mod:`uavsim.paper.asdrawn`), titled ``title``. A drawn
    curve the transform leaves undefined (NaN: a flat curve min–max normalised) is left out of the right
    panel, as the script would draw it, and written empty in the CSV.
    """
    from uavsim.viz.figures import mean_band

    pyplot = style.plt()
    with pyplot.rc_context(style.rc()):
        fig, (left, right) = pyplot.subplots(1, 2, figsize=(2 * SIZE[0], SIZE[1] + 0.45))
        try:
            rows = []
            for (label, values), (_, curve) in zip(raw, drawn):
                mean, half = mean_band(values)
                x = np.arange(1, len(mean) + 1)
                look = {"color": style.mode_colour(label), "linestyle": style.mode_dash(label)} if modes else {}
                line, = left.plot(x, mean, label=label, **look)
                left.fill_between(x, mean - half, mean + half, color=line.get_color(), alpha=0.2, linewidth=0)
                curve = np.asarray(curve, dtype=float)
                if np.isfinite(curve).all():
                    right.plot(x, curve, color=line.get_color(), linestyle=line.get_linestyle(), label=label)
                rows += [[label, e + 1, _num(mean[e]), _num(half[e]),
                          _num(curve[e]) if np.isfinite(curve[e]) else ""] for e in range(len(mean))]
            for ax, t in ((left, f"uavsim: mean of {raw[0][1].shape[0]} runs, 95% CI band"), (right, title)):
                ax.set_xlabel("episode")
                ax.set_xlim(1, max(2, len(x)))
                ax.grid(True, alpha=0.3)
                ax.set_title(style.drawn_text(t, 70), fontsize=6.5)
            left.set_ylabel(ylabel)
            left.legend(loc="upper center", bbox_to_anchor=(1.1, -0.16), ncol=5, frameon=False, handlelength=1.4,
                        columnspacing=0.8, handletextpad=0.4)
            files = style.save(fig, out, stem, ("png", "pdf"))
        finally:
            pyplot.close(fig)
    return files + [write_table(out, stem, ["series", "episode", "raw_mean", "raw_ci95_half", "as_drawn"], rows)]


# ----------------------------------------------------------------------------- topology

def _region_borders(ax, regions, z=None) -> None:
    (l1, l2), (mx, my) = regions.grid, regions.split
    r1, r2 = regions.shape
    look = dict(color="0.55", linewidth=0.6, linestyle="--")
    for i in range(mx + 1):
        xs, ys = [i * r1, i * r1], [0, l2]
        ax.plot(xs, ys, *([[z, z]] if z is not None else []), **look)
    for j in range(my + 1):
        xs, ys = [0, l1], [j * r2, j * r2]
        ax.plot(xs, ys, *([[z, z]] if z is not None else []), **look)


def _node_rows(nodes, cells, h_uav, relay=None, region=None) -> list[list]:
    rows = [["EC", "emergency centre", *map(_num, nodes["ec"]), "", ""],
            ["PT", "primary transmitter", *map(_num, nodes["pt"]), "", ""],
            ["PR", "primary receiver", *map(_num, nodes["pr"]), "", ""]]
    for u, (x, y) in enumerate(np.asarray(cells)):
        role = "" if relay is None else ("relay" if u == relay else "sensing")
        reg = "" if region is None else int(region[u])
        rows.append([f"UAV {u}", "UAV", _num(x), _num(y), _num(h_uav), role, reg])
    return rows


NODE_HEADER = ["node", "kind", "x_cells", "y_cells", "z_cells", "role", "region"]


def topology_3d(out: Path, stem: str, regions, nodes, cells, h_uav: float) -> list[str]:
    """3-D view before region assignment: the ground grid with its regions, PT/PR, EC and UAVs at altitude."""
    cells = np.asarray(cells, dtype=float)
    with _figure(size=(3.5, 3.0), projection="3d") as (fig, ax):
        _region_borders(ax, regions, z=0.0)
        for key, marker in (("pt", "^"), ("pr", "v")):
            ax.scatter(*nodes[key], color=PRIMARY_COLOUR, marker=marker, s=22, depthshade=False,
                       label="primary " + ("transmitter" if key == "pt" else "receiver"))
        ax.scatter(*nodes["ec"], color=EC_COLOUR, marker="D", s=22, depthshade=False, label="emergency centre")
        ax.scatter(cells[:, 0], cells[:, 1], np.full(len(cells), h_uav), color=UAV_COLOUR, marker="o", s=16,
                   depthshade=False, label="UAV")
        for u, (x, y) in enumerate(cells):
            ax.plot([x, x], [y, y], [0, h_uav], color=UAV_COLOUR, linewidth=0.5, alpha=0.6)
            ax.text(x, y, h_uav * 1.12, f"{u}", fontsize=5.5, color="0.15")
        ax.set_xlabel("x (cells)", labelpad=-6)
        ax.set_ylabel("y (cells)", labelpad=-6)
        ax.set_zlabel("altitude (cells)", labelpad=-7)
        ax.tick_params(pad=-3, labelsize=5.5)
        ax.set_xlim(0, max(regions.grid[0], nodes["ec"][0]) + 1)
        ax.set_ylim(0, regions.grid[1])
        ax.set_zlim(0, h_uav * 1.3)
        ax.view_init(elev=24, azim=-60)
        ax.legend(loc="upper left", fontsize=5.5, ncol=2, bbox_to_anchor=(0.0, 1.02), frameon=False)
        return _save(fig, out, stem, _node_rows(nodes, cells, h_uav), NODE_HEADER)


def topology_2d(out: Path, stem: str, regions, nodes, cells, h_uav: float, after=None) -> list[str]:
    """Top view with region borders; ``after`` = (allocation cells, region per UAV, relay) for the assigned view.

    Before: the UAVs' initial cells. After: each UAV at its region's centre, the
    primary region shaded blue and the sensing regions green, thin arrows from
    the initial cells.
    """
    from matplotlib.patches import Rectangle

    (l1, l2), (r1, r2) = regions.grid, regions.shape
    cells0 = np.asarray(cells, dtype=float)
    with _figure(size=(3.5, 3.0)) as (fig, ax):
        origins = regions.origins()
        for m, (ox, oy) in enumerate(origins):
            ax.text(ox + 0.6, oy + r2 - 0.6, f"R{m}", fontsize=5, color="0.5", ha="left", va="top", style="italic")
        if after is not None:
            acells, region, relay = np.asarray(after[0], dtype=float), np.asarray(after[1]), int(after[2])
            for u, m in enumerate(region):
                if m < 0:  # a UAV without a task
                    continue
                colour = PRIMARY_COLOUR if u == relay else UAV_COLOUR
                ax.add_patch(Rectangle(origins[m], r1, r2, facecolor=colour, alpha=0.10, edgecolor="none",
                                       label="primary region" if u == relay else
                                       ("sensing region" if u == min(v for v in range(len(region)) if v != relay)
                                        else None)))
            for u in range(len(acells)):
                ax.annotate("", xy=acells[u], xytext=cells0[u],
                            arrowprops=dict(arrowstyle="->", color="0.5", linewidth=0.5, shrinkA=2, shrinkB=3))
            ax.scatter(cells0[:, 0], cells0[:, 1], facecolors="none", edgecolors=UAV_COLOUR, marker="o", s=12,
                       linewidths=0.6, label="UAV before")
            sens = np.array([u != relay for u in range(len(acells))])
            ax.scatter(acells[sens, 0], acells[sens, 1], color=UAV_COLOUR, marker="o", s=18, label="sensing UAV")
            ax.scatter(acells[~sens, 0], acells[~sens, 1], color=UAV_COLOUR, marker="*", s=55,
                       edgecolors="k", linewidths=0.4, label="relay UAV")
            shown = acells
        else:
            ax.scatter(cells0[:, 0], cells0[:, 1], color=UAV_COLOUR, marker="o", s=18, label="UAV")
            shown = cells0
        for u, (x, y) in enumerate(shown):
            ax.text(x + 1.0, y + 1.0, f"{u}", fontsize=6, color="0.1", fontweight="bold")
        _region_borders(ax, regions)
        ax.scatter(*nodes["pt"][:2], color=PRIMARY_COLOUR, marker="^", s=26, label="primary TX", clip_on=False,
                   zorder=5)
        ax.scatter(*nodes["pr"][:2], color=PRIMARY_COLOUR, marker="v", s=26, label="primary RX", zorder=5)
        ax.scatter(*nodes["ec"][:2], color=EC_COLOUR, marker="D", s=22, label="emergency centre", clip_on=False,
                   zorder=5)
        ax.set_xlim(-1, max(l1, nodes["ec"][0]) + 2)
        ax.set_ylim(-1, l2 + 1)
        ax.set_aspect("equal")
        ax.set_xlabel("x (cells)")
        ax.set_ylabel("y (cells)")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, frameon=False, handletextpad=0.3,
                  columnspacing=0.9)
        if after is None:
            rows = _node_rows(nodes, cells0, h_uav)
        else:
            rows = _node_rows(nodes, cells0, h_uav) + [
                [f"UAV {u} after", "UAV", _num(x), _num(y), _num(h_uav), "relay" if u == relay else "sensing",
                 int(region[u])] for u, (x, y) in enumerate(acells)]
        return _save(fig, out, stem, rows, NODE_HEADER)
