"""Figures of basins (matplotlib imported here only, lazily, headless).

``plot_basin(basin)``: the label map (one colour per gait, grey for fell, dark for
undecided) with each gait's post-impact states marked (star: stable, open circle:
unstable) and a legend of labels with their point counts; beside it, the strides each
converging point took. Grids of more than two axes are shown on the slice through the
middle of the further axes; a one-axis grid is drawn as a strip.
"""

from __future__ import annotations

import numpy as np

from .branch import _plt, save
from .style import OKABE_ITO, axis_label

__all__ = ["plot_basin", "save"]

_GAIT_COLORS = [c for c in OKABE_ITO if c != "#000000"]  # Okabe–Ito; black is kept for the markers
_CODE_COLORS = {-1: "#d0d0d0", -2: "#303030", -3: "#ffffff"}


def _slice(b):
    """(labels, steps, x, y, names) on the first two axes; further axes at their middle index."""
    labels, steps = b.labels, b.steps
    idx = tuple([slice(None), slice(None)] + [s // 2 for s in b.grid.shape[2:]])
    coords = b.grid.coords()
    if labels.ndim == 1:
        return labels[:, None], steps[:, None], coords[0], np.array([0.0, 1.0]), (b.grid.axes[0], "")
    return labels[idx], steps[idx], coords[0], coords[1], b.grid.axes[:2]


def _edges(c):
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def plot_basin(b, *, show_steps: bool = True, model=None):
    """The figure of a ``Basin`` (returns the matplotlib Figure); axes in ``model``'s units
    (default: the basin's model, by name). The legend sits below the panels, off the data."""
    plt = _plt()
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    labels, steps, x, y, (nx, ny) = _slice(b)
    codes = sorted(set(b.legend()) | set(np.unique(labels).tolist()))
    colors = [(_CODE_COLORS[c] if c < 0 else _GAIT_COLORS[c % len(_GAIT_COLORS)]) for c in codes]
    cmap = ListedColormap(colors)
    norm = BoundaryNorm(np.arange(len(codes) + 1) - 0.5, len(codes))
    index = np.searchsorted(codes, labels)
    ncols = 2 if show_steps else 1
    fig, axs = plt.subplots(1, ncols, figsize=(4.2 * ncols, 4.0), squeeze=False, layout="constrained")
    m = model if model is not None else b.model
    ax = axs[0, 0]
    ax.pcolormesh(_edges(x), _edges(y), index.T, cmap=cmap, norm=norm, shading="flat", rasterized=True)
    legend = b.legend()
    handles = []
    for c, col in zip(codes, colors):
        n = int(np.sum(b.labels == c))
        text = legend.get(c, str(c))
        if c >= 0:
            text = f"{c}: {text}{'' if b.gaits[c].stable else ', unstable'}"
        else:
            text = f"{c}: {text}"
        handles.append(Patch(facecolor=col, edgecolor="0.4", label=f"{text} — {n}"))
    names = list(b.section_names)
    if labels.shape[1] > 1 or b.labels.ndim == 1:
        ix = names.index(nx)
        iy = names.index(ny) if ny in names else None
        for c, g in enumerate(b.gaits):
            col = _GAIT_COLORS[c % len(_GAIT_COLORS)]
            gx = g.orbit[:, ix]
            gy = g.orbit[:, iy] if iy is not None else np.full(len(gx), 0.5)
            if g.stable:  # white face: the star sits on its own basin's colour
                ax.plot(gx, gy, "*", ms=16, mfc="white", mec="k", mew=1.2, ls="none")
            else:
                ax.plot(gx, gy, "o", ms=9, mfc="none", mec=col, mew=2.0, ls="none")
            handles.append(plt.Line2D([], [], marker="*" if g.stable else "o", ls="none", ms=10 if g.stable else 7,
                                      mfc="white" if g.stable else "none", mec="k" if g.stable else col,
                                      label=f"gait {c} ({'stable' if g.stable else 'unstable'}, period {g.k})"))
    ax.set_xlim(_edges(x)[0], _edges(x)[-1])
    ax.set_ylim(_edges(y)[0], _edges(y)[-1])
    ax.set_xlabel(axis_label(m, nx))
    ax.set_ylabel(axis_label(m, ny) if ny else "")
    fixed = [f"{n} = {v:.4g}" for n, v in zip(names, b.base_state) if n not in b.grid.axes]
    params = ", ".join(f"{k} = {v:.4g}" for k, v in b.params.items())
    ax.set_title(f"basin: {b.labels.size} points, {b.n_steps} strides\n{params}"
                 + (f"; fixed: {', '.join(fixed)}" if fixed else ""), fontsize=8)
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=7)
    if show_steps:
        ax2 = axs[0, 1]
        s = np.where(labels >= 0, steps, np.nan).astype(float)
        mesh = ax2.pcolormesh(_edges(x), _edges(y), s.T, cmap="viridis", shading="flat", rasterized=True)
        ax2.set_facecolor("#d0d0d0")
        fig.colorbar(mesh, ax=ax2, label="strides to converge (count)")
        ax2.set_xlabel(axis_label(m, nx))
        ax2.set_ylabel(axis_label(m, ny) if ny else "")
        ax2.set_title("strides taken to converge\n(grey: fell or undecided)", fontsize=8)
    return fig
