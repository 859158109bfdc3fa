"""Figures of branches and orbit diagrams (matplotlib imported here only, lazily, headless).

* ``plot_branch``: a state coordinate (or the period) against the parameter, stable
  parts solid, unstable parts dashed, special points marked; all k post-impact
  states of a period-k gait are drawn, so branches overlay an orbit diagram.
* ``plot_multipliers``: each multiplier's path in the complex plane, with |μ| = 1.
* ``plot_orbit_diagram``: the kept post-impact states as dots, falls as crosses.
"""

from __future__ import annotations

import numpy as np

from ._mpl import pyplot as _plt
from .style import OKABE_ITO, axis_label, param_label

__all__ = ["figure", "plot_branch", "plot_multipliers", "plot_orbit_diagram", "save"]

# special points told apart by marker shape first, colour second (Okabe–Ito)
_MARK = {"fold": ("s", OKABE_ITO[3]), "branch-point": ("D", OKABE_ITO[4]), "period-doubling": ("o", OKABE_ITO[1]),
         "neimark-sacker": ("^", OKABE_ITO[2]), "fall": ("X", "black")}
_COLORS = list(OKABE_ITO)


def figure(ncols: int = 1, nrows: int = 1, size=(6.4, 4.4)):
    plt = _plt()
    return plt.subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), squeeze=False, layout="constrained")


def _pieces(lam, y, stable, special):
    """Polylines of constant stability; a change between two points is split at the special point
    found there (interpolated in λ), else at the midpoint, which both pieces share."""
    pieces, cur_l, cur_y = [], [lam[0]], [y[0]]
    for i in range(len(lam) - 1):
        if stable[i] != stable[i + 1]:
            frac = 0.5
            for sp in special:
                if sp.index == i and lam[i + 1] != lam[i]:
                    frac = min(max((sp.param - lam[i]) / (lam[i + 1] - lam[i]), 0.0), 1.0)
            lb, yb = lam[i] + frac * (lam[i + 1] - lam[i]), y[i] + frac * (y[i + 1] - y[i])
            pieces.append((np.array(cur_l + [lb]), np.array(cur_y + [yb]), bool(stable[i])))
            cur_l, cur_y = [lb], [yb]
        cur_l.append(lam[i + 1])
        cur_y.append(y[i + 1])
    pieces.append((np.array(cur_l), np.array(cur_y), bool(stable[-1])))
    return pieces


def _coord(branch_or_names, coord):
    names = list(branch_or_names)
    if isinstance(coord, int):
        return coord
    if coord not in names:
        raise ValueError(f"unknown coordinate {coord!r}; choose one of {', '.join(names)} or 'period'")
    return names.index(coord)


def plot_branch(branches, *, coord=0, ax=None, scale: float = 1.0, label=None, special: bool = True, color=None,
                model=None):
    """Draw one branch or a list of branches: ``coord`` (name, index or 'period') against λ·scale.

    Axis labels carry the units of ``model`` (a Model or name; default: the branch's model)."""
    if not isinstance(branches, (list, tuple)):
        branches = [branches]
    if ax is None:
        _, axs = figure()
        ax = axs[0, 0]
    for b_i, br in enumerate(branches):
        col = color or _COLORS[b_i % len(_COLORS)]
        lam = br.param * scale
        if coord == "period":
            ys = [br.period / br.k]
        else:
            i = _coord(br.state_names, coord)
            ys = [br.orbit[:, j, i] for j in range(br.k)]
        lab = label if label is not None else f"period {br.k}"
        for j, y in enumerate(ys):
            first = True
            for xl, yl, stable in _pieces(lam, y, br.stable, br.special_points):
                ax.plot(xl, yl, "-" if stable else "--", color=col, lw=1.6 if stable else 1.0,
                        label=lab if (j == 0 and first) else None)
                first = False
        if special:
            for sp in br.special_points:
                mk, c = _MARK.get(sp.kind, ("o", "k"))
                if coord == "period":
                    idx = min(sp.index, len(br) - 1)
                    yv = [br.period[idx] / br.k]
                else:
                    yv = [sp.state[_coord(br.state_names, coord)]]
                ax.plot([sp.param * scale] * len(yv), yv, mk, color=c, ms=7, mfc="none", mew=1.5)
    m = model if model is not None else branches[0].model
    ax.set_xlabel(param_label(m, branches[0].param_name, scale))
    if coord == "period":
        ax.set_ylabel("step time " + axis_label(m, "time")[2:])
    else:
        ax.set_ylabel(axis_label(m, coord if isinstance(coord, str) else branches[0].state_names[coord]))
    return ax


def plot_multipliers(branch, *, ax=None, color_by_param: bool = True):
    """Paths of the multipliers in the complex plane, with the unit circle and special points."""
    plt = _plt()
    if ax is None:
        _, axs = figure(size=(5.2, 5.0))
        ax = axs[0, 0]
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="0.6", lw=1.0)
    mu = branch.multipliers
    for i in range(mu.shape[1]):
        if color_by_param:
            sc = ax.scatter(mu[:, i].real, mu[:, i].imag, c=branch.param, s=6, cmap="viridis")
        else:
            ax.plot(mu[:, i].real, mu[:, i].imag, ".", ms=3)
    if color_by_param and mu.shape[1]:
        plt.colorbar(sc, ax=ax, label=param_label(branch.model, branch.param_name), shrink=0.75)
    for sp in branch.special_points:
        mk, c = _MARK.get(sp.kind, ("o", "k"))
        ax.plot(sp.multipliers.real, sp.multipliers.imag, mk, color=c, mfc="none", ms=8, mew=1.5, label=sp.kind)
    ax.set_aspect("equal")
    ax.set_xlabel("Re μ (dimensionless)")
    ax.set_ylabel("Im μ (dimensionless)")
    ax.axhline(0, color="0.85", lw=0.8, zorder=0)
    ax.axvline(0, color="0.85", lw=0.8, zorder=0)
    return ax


def plot_orbit_diagram(od, *, coord=0, ax=None, scale: float = 1.0, color="0.25", size: float = 0.6, model=None):
    """Kept post-impact states against λ·scale; values from which the walker fell as crosses at the bottom."""
    if ax is None:
        _, axs = figure()
        ax = axs[0, 0]
    i = _coord(od.state_names, coord)
    K = od.states.shape[1]
    lam = np.repeat(od.values, K) * scale
    y = od.states[:, :, i].ravel()
    ok = np.isfinite(y)
    ax.plot(lam[ok], y[ok], ".", color=color, ms=size, ls="none", label="orbit diagram")
    if np.any(od.fell):
        lo = np.nanmin(y) if np.any(ok) else 0.0
        ax.plot(od.values[od.fell] * scale, np.full(int(np.sum(od.fell)), lo), "x", color=OKABE_ITO[3], ms=3, label="fell")
    m = model if model is not None else getattr(od, "model", None)
    ax.set_xlabel(param_label(m, od.param_name, scale))
    ax.set_ylabel(axis_label(m, od.state_names[i]))
    return ax


def save(fig, path, dpi: int | None = None, *, fmt: str | None = None, caption: str = "", metadata=None) -> None:
    """Write ``fig`` (PNG, SVG or PDF by ``fmt`` or the extension) with its caption and provenance."""
    from .style import save_figure

    save_figure(fig, path, fmt=fmt, caption=caption, metadata=metadata, dpi=dpi)
