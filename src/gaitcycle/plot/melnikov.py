"""Figure: the exact simplest walker's θ*(γ) against the Melnikov/Garcia asymptotics, log axes.

matplotlib is imported lazily, inside the function, with the Agg backend when headless.
"""

from __future__ import annotations

import numpy as np

from ._mpl import pyplot as _plt

__all__ = ["plot_theta_asymptotics"]


def plot_theta_asymptotics(branches, coefficients, *, garcia=None, path=None):
    """Left: θ*(γ) of the exact branches and Θ0 γ^{1/3} (+ Θ1 γ); right: the relative error of each law.

    ``branches``: AsymptoticBranch objects (gaits "long", "short"); ``coefficients``:
    gait -> (Θ0, Θ1) from Theorem 5.1 / A.1; ``garcia``: gait -> (Θ0, Θ1) as published,
    drawn dotted. Saves to ``path`` (PNG) if given; returns the figure.
    """
    plt = _plt()
    fig, (ax, ax_err) = plt.subplots(1, 2, figsize=(12.0, 4.6))
    colors = {"long": "tab:blue", "short": "tab:orange"}
    for b in branches:
        c = colors.get(b.gait, "tab:green")
        g = b.slopes
        Theta0, Theta1 = coefficients[b.gait]
        lead = Theta0 * g ** (1 / 3)
        first = lead + Theta1 * g
        ax.loglog(g, np.abs(b.theta), "o", color=c, ms=4, label=f"{b.gait} gait, exact")
        ax.loglog(g, lead, "-", color=c, lw=1, label=f"$\\Theta_0\\gamma^{{1/3}}$, $\\Theta_0$ = {Theta0:.6f}")
        ax_err.loglog(g, np.abs(b.theta - lead) / np.abs(b.theta), "-", color=c, lw=1, label=f"{b.gait}: $\\Theta_0\\gamma^{{1/3}}$")
        ax_err.loglog(g, np.abs(b.theta - first) / np.abs(b.theta), "--", color=c, lw=1.5, label=f"{b.gait}: + $\\Theta_1\\gamma$, $\\Theta_1$ = {Theta1:.5f} (Thm A.1)")
        if garcia and b.gait in garcia and garcia[b.gait][1] is not None:
            G0, G1 = garcia[b.gait]
            ax_err.loglog(g, np.abs(b.theta - (G0 * g ** (1 / 3) + G1 * g)) / np.abs(b.theta), ":", color=c, lw=1.5, label=f"{b.gait}: Garcia $\\Theta_1$ = {G1:.6f}")
    gg = np.geomspace(1e-8, 1e-2, 3)
    ax_err.loglog(gg, 0.3 * gg ** (2 / 3), color="0.6", lw=0.8)
    ax_err.loglog(gg, 0.3 * gg ** (4 / 3), color="0.6", lw=0.8)
    ax_err.text(gg[1], 0.45 * gg[1] ** (2 / 3), "$\\gamma^{2/3}$", color="0.4")
    ax_err.text(gg[1], 0.45 * gg[1] ** (4 / 3), "$\\gamma^{4/3}$", color="0.4")
    ax.set_xlabel("slope $\\gamma$ (rad)")
    ax.set_ylabel("post-impact stance angle $\\theta^*$ (rad)")
    ax.set_title("exact cycles as $\\gamma \\to 0$")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax_err.set_xlabel("slope $\\gamma$ (rad)")
    ax_err.set_ylabel("relative error of the asymptotic law (dimensionless)")
    ax_err.set_title("error of the asymptotic laws")
    ax_err.legend(fontsize=7)
    ax_err.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
