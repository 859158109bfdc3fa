"""Figures of one gait: phase portraits, joint-angle time series, multipliers on the unit circle.

matplotlib is imported here only, lazily through ``_plt()``.
"""

from __future__ import annotations

import numpy as np

from ._mpl import pyplot as _plt
from .style import axis_label, legend_outside, short_title

__all__ = ["phase_portrait", "time_series", "multipliers_plot", "save"]


def _pairs(names):
    """(position index, velocity index, name) for each coordinate with a ``<name>_dot``."""
    out = []
    for i, n in enumerate(names):
        if n + "_dot" in names:
            out.append((i, names.index(n + "_dot"), n))
    return out


_SYMBOLS = {"theta": "θ", "phi": "φ", "q1": "q₁", "q2": "q₂", "q3": "q₃"}


def _domains(model):
    """(name, state names) of each of the model's domains (one for a one-domain walker)."""
    return [(d.name, tuple(d.state_names) or tuple(model.state_names)) for d in model.system.domains]


def phase_portrait(model, walk, gait=None, title=None):
    """Each coordinate against its velocity over the walk, with the post-impact states marked.

    With several domains, one row of panels per domain in that domain's own coordinates, the
    state entering it (circles) and leaving it at its event (squares) marked."""
    plt = _plt()
    doms = _domains(model)
    rows = [(name, _pairs(names)) for name, names in doms]
    cols = max(len(pr) for _, pr in rows)
    fig, axes = plt.subplots(len(rows), cols, figsize=(4.2 * cols, 3.8 * len(rows)), squeeze=False)
    for r, (name, pairs) in enumerate(rows):
        _, x_d, s_d = walk.in_domain(r)
        for c, ax in enumerate(axes[r]):
            if c >= len(pairs):
                ax.set_visible(False)
                continue
            i, j, n = pairs[c]
            for s in np.unique(s_d):
                sel = s_d == s
                ax.plot(x_d[sel, i], x_d[sel, j], lw=1.2, color="C0")
                if len(doms) > 1:
                    ax.plot(x_d[sel, i][:1], x_d[sel, j][:1], "o", ms=4, color="C3", label="entering" if s == 0 else None)
                    ax.plot(x_d[sel, i][-1:], x_d[sel, j][-1:], "s", ms=4, color="C2", label="at its event" if s == 0 else None)
            if len(doms) == 1:
                ax.plot(walk.post_impact[:, i], walk.post_impact[:, j], "o", ms=4, color="C3", label="post-impact")
                if len(walk.pre_impact):
                    ax.plot(walk.pre_impact[:, i], walk.pre_impact[:, j], "s", ms=4, color="C2", label="pre-impact")
            ax.set_xlabel(axis_label(model, n))
            ax.set_ylabel(axis_label(model, n + "_dot"))
            if len(doms) > 1:
                ax.set_title(f"domain {r}: {name}", fontsize=9)
            ax.grid(alpha=0.3)
        if rows[r][1]:
            legend_outside(axes[r][len(rows[r][1]) - 1])
    fig.suptitle(title or f"{short_title(model)}: phase portrait")
    fig.tight_layout()
    return fig


def time_series(model, walk, title=None, unit=None):
    """Joint angles against time over the walk (as in Fridman et al., Figs. 2–3); with several
    domains, each coordinate where its domain has it (dotted lines: intermediate events).

    Time is in the model's unit (``Model.units``; dimensionless for the simplest walker);
    ``unit`` overrides the text of the time axis."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    doms = _domains(model)
    if len(doms) == 1:
        for i, j, n in _pairs(model.state_names):
            ax.plot(walk.t, walk.x[:, i], lw=1.3, label=_SYMBOLS.get(n, n))
    else:
        names = list(dict.fromkeys(n for _, ns in doms for _, _, n in _pairs(ns)))
        dom = walk.domain
        for c, n in enumerate(names):
            y = np.full(walk.t.shape, np.nan)
            for r, (_, ns) in enumerate(doms):
                if n in ns:
                    sel = dom == r
                    y[sel] = walk.x[sel, ns.index(n)]
            ax.plot(walk.t, y, lw=1.3, color=f"C{c % 10}", label=_SYMBOLS.get(n, n))
        for t, _, j, _ in walk.events:
            if j < len(doms) - 1:
                ax.axvline(t, color="0.8", lw=0.8, ls=":")
    for t in walk.strike_times:
        ax.axvline(t, color="0.7", lw=0.8, ls="--")
    ax.set_xlabel(f"t [{unit}]" if unit else axis_label(model, "time"))
    coords = {model.info.unit(n) for _, _, n in _pairs(model.state_names)}
    ax.set_ylabel("coordinate" + (f" [{coords.pop()}]" if len(coords) == 1 else " [" + ", ".join(sorted(coords)) + "]"))
    legend_outside(ax)
    ax.grid(alpha=0.3)
    ax.set_title(title or f"{short_title(model)}: coordinates (dashed: impacts)")
    fig.tight_layout()
    return fig


def multipliers_plot(gait, title=None):
    """Nontrivial multipliers (filled) and trivial ones (open) with the unit circle."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.4, 4.4))
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="0.5", lw=1)
    mu = np.asarray(gait.multipliers)
    ax.plot(mu.real, mu.imag, "o", color="C3" if not gait.stable else "C0", ms=7, label="multipliers")
    tr = np.asarray(gait.trivial_multipliers)
    ax.plot(tr.real, tr.imag, "o", mfc="none", color="0.3", ms=7, label="trivial (reset rank)")
    r = max(1.2, 1.1 * np.max(np.abs(mu)))
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.axhline(0, color="0.85", lw=0.8)
    ax.axvline(0, color="0.85", lw=0.8)
    ax.set_xlabel("Re μ (dimensionless)")
    ax.set_ylabel("Im μ (dimensionless)")
    legend_outside(ax)
    ax.set_title(title or f"Floquet multipliers ({'stable' if gait.stable else 'unstable'})")
    fig.tight_layout()
    return fig


def save(fig, path_stem, formats=None, *, caption: str = "", metadata=None) -> list[str]:
    """Write ``path_stem.<ext>`` for each of ``formats`` (png, svg, pdf; default
    ``plot.style.figure_formats()``, png and svg); returns the paths."""
    from .style import figure_formats, save_figure

    formats = figure_formats() if formats is None else formats
    out = [save_figure(fig, f"{path_stem}.{ext}", caption=caption, metadata=metadata, close=False) for ext in formats]
    _plt().close(fig)
    return out
