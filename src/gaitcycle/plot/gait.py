"""Figures of one gait: phase portraits, joint-angle time series, multipliers on the unit circle.

matplotlib is imported here only, lazily through ``_plt()``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["phase_portrait", "time_series", "multipliers_plot", "save"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _pairs(names):
    """(position index, velocity index, name) for each coordinate with a ``<name>_dot``."""
    out = []
    for i, n in enumerate(names):
        if n + "_dot" in names:
            out.append((i, names.index(n + "_dot"), n))
    return out


_SYMBOLS = {"theta": "θ", "phi": "φ", "q1": "q₁", "q2": "q₂", "q3": "q₃"}


def _label(name, dot=False, unit="rad"):
    s = _SYMBOLS.get(name, name)
    return f"{s}{'̇' if dot else ''} [{unit}{'/s' if dot else ''}]"


def phase_portrait(model, walk, gait=None, title=None):
    """Each coordinate against its velocity over the walk, with the post-impact states marked."""
    plt = _plt()
    pairs = _pairs(model.state_names)
    fig, axes = plt.subplots(1, len(pairs), figsize=(4.2 * len(pairs), 3.8), squeeze=False)
    for ax, (i, j, n) in zip(axes[0], pairs):
        for s in np.unique(walk.stride_index):
            sel = walk.stride_index == s
            ax.plot(walk.x[sel, i], walk.x[sel, j], lw=1.2, color="C0")
        ax.plot(walk.post_impact[:, i], walk.post_impact[:, j], "o", ms=4, color="C3", label="post-impact")
        if len(walk.pre_impact):
            ax.plot(walk.pre_impact[:, i], walk.pre_impact[:, j], "s", ms=4, color="C2", label="pre-impact")
        ax.set_xlabel(_label(n))
        ax.set_ylabel(_label(n, dot=True))
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(title or f"{model.title}: phase portrait")
    fig.tight_layout()
    return fig


def time_series(model, walk, title=None, unit="s"):
    """Joint angles against time over the walk (as in Fridman et al., Figs. 2–3)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    for i, j, n in _pairs(model.state_names):
        ax.plot(walk.t, walk.x[:, i], lw=1.3, label=_SYMBOLS.get(n, n))
    for t in walk.strike_times:
        ax.axvline(t, color="0.7", lw=0.8, ls="--")
    ax.set_xlabel(f"t [{unit}]")
    ax.set_ylabel("angle [rad]")
    ax.legend(fontsize=8, ncol=4)
    ax.grid(alpha=0.3)
    ax.set_title(title or f"{model.title}: joint angles (dashed: impacts)")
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
    ax.set_xlabel("Re μ")
    ax.set_ylabel("Im μ")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(title or f"Floquet multipliers ({'stable' if gait.stable else 'unstable'})")
    fig.tight_layout()
    return fig


def save(fig, path_stem) -> list[str]:
    """Write ``path_stem.png`` and ``path_stem.svg``; returns the paths."""
    out = []
    for ext in ("png", "svg"):
        p = f"{path_stem}.{ext}"
        fig.savefig(p, dpi=120)
        out.append(p)
    _plt().close(fig)
    return out
