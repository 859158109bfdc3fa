"""Figure in the spirit of Freidovich et al. Fig. 5: the cycle and two neighbours started on γ₊, in (q1, q̇1, q̇2).

Left: 3-D view with the cycle's continuous arc (solid), two trajectories started on γ₊
at other speeds (dashed, dash-dotted), the lines γ₊ and γ₋ and the impact jump. Right:
the landing distance from γ₋ against the start offset (log–log), linear near the cycle.
matplotlib is imported lazily, with the Agg backend when headless.
"""

from __future__ import annotations

import numpy as np

from ._mpl import pyplot as _plt

__all__ = ["plot_invariance"]


def plot_invariance(model, cycle, invariance, *, neighbours=(-0.1, 0.1), path=None, save=None):
    """Draw the Fig. 5 experiment; ``neighbours``: start offsets δ/|b| of the two dashed trajectories;
    ``save``: keywords of ``plot.style.save_figure`` (``fmt``, ``caption``, ``metadata``).

    Saves to ``path`` if given (PNG, SVG or PDF by its extension, ``plot.style.save_figure``); returns the figure.
    """
    from ..maps.simulate import simulate
    from ..theory.hzd_invariance import gamma_minus, gamma_plus

    plt = _plt()
    p = model.make_params(cycle.params)
    b = cycle.state[2]
    fig = plt.figure(figsize=(13.0, 5.4))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    styles = [("-", "k", "cycle"), ("--", "tab:blue", None), ("-.", "tab:red", None)]
    starts = [cycle.state] + [gamma_plus(cycle, b * (1.0 + s))[0] for s in neighbours]
    for (ls, col, label), x0, s in zip(styles, starts, (0.0, *neighbours)):
        w = simulate(model, x0, p, 1, samples_per_phase=120)
        ax.plot(w.x[:, 0], w.x[:, 2], w.x[:, 3], ls=ls, color=col, lw=1.6,
                label=label or f"start on γ₊, q̇1 = b(1{s:+.0%})".replace("%", " %"))
        if len(w.pre_impact):
            xm = w.pre_impact[0]
            ax.scatter([xm[0]], [xm[2]], [xm[3]], color=col, s=18)
    v = np.linspace(1.45 * b, 0.6 * b, 2)
    gp = gamma_plus(cycle, v)
    ax.plot(gp[:, 0], gp[:, 2], gp[:, 3], color="tab:green", lw=3, alpha=0.7, label="γ₊ = Z ∩ Γ₊")
    xm, um = gamma_minus(model, cycle)
    vm = np.linspace(1.4 * cycle.d, 0.6 * cycle.d, 2)
    gm = xm[None, :] + (vm - xm[2])[:, None] * um[None, :]
    ax.plot(gm[:, 0], gm[:, 2], gm[:, 3], color="tab:purple", lw=3, alpha=0.7, label="γ₋ = Z ∩ Γ₋")
    ax.plot([xm[0], cycle.state[0]], [xm[2], cycle.state[2]], [xm[3], cycle.state[3]], ":", color="0.4",
            label="impact F(γ₋) ⊂ γ₊")
    ax.set_xlabel("q1 [rad]")
    ax.set_ylabel("q̇1 [rad/s]")
    ax.set_zlabel("q̇2 [rad/s]")
    ax.set_title(f"slope {np.degrees(cycle.params['slope']):.3g}°: trajectories from γ₊ miss γ₋")
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.05), fontsize=7)  # below the 3-D box, off the data
    ax2 = fig.add_subplot(1, 2, 2)
    off, dist = invariance.offsets, invariance.distance
    for sign, mk, lab in ((1, "o", "δ > 0"), (-1, "s", "δ < 0")):
        sel = (np.sign(off) == sign) & np.isfinite(dist)
        ax2.loglog(np.abs(off[sel]), dist[sel], mk, ms=4, label=lab)
    xs = np.geomspace(np.min(np.abs(off[off != 0])), np.max(np.abs(off)), 50)
    ax2.loglog(xs, invariance.slope * xs, "k:", label=f"{invariance.slope:.3g}·|δ| (order {invariance.order:.3f})")
    at0 = dist[off == 0]
    if at0.size:
        ax2.axhline(max(float(at0[0]), 1e-16), color="0.5", lw=0.8, label=f"at the cycle: {float(at0[0]):.1e}")
    ax2.set_xlabel("start offset |δ| along γ₊ (q̇1(0+) = b + δ) [rad/s]")
    ax2.set_ylabel("distance of x⁻ from γ₋ at the next impact\n(max norm over the state) [rad, rad/s]")
    ax2.set_title(f"non-invariance of Z under the flow: {invariance.behaviour} near the cycle")
    ax2.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)  # outside, right of the data
    ax2.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    if path is not None:
        from .style import save_figure

        save_figure(fig, path, close=False, **(save or {}))
    return fig
