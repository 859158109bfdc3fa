"""Figures of the heavy-torso biped (Fridman et al. Section IV); matplotlib imported lazily, headless.

* ``plot_walk``: angles and velocities against time of a closed-loop walk (the paper's Figs. 2-3),
  with the torques, the tracking error and the vertical ground reaction.
* ``plot_return_map``: the 1-D map (36) with the diagonal, Q* and the failure bounds.
* ``plot_table_one``: T^μ and Q* against μ = 1/m3, computed and printed.
"""

from __future__ import annotations

import numpy as np

from .branch import _plt

__all__ = ["plot_return_map", "plot_table_one", "plot_walk"]


def plot_walk(result, samples, path=None):
    """``result`` from ``theory.torso3.closed_loop``; ``samples = (y, torques, R_N)`` at ``result['walk'].x``."""
    plt = _plt()
    w = result["walk"]
    y, G, R = samples
    fig, ax = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True)
    names = ("q1 (stance)", "q2 (swing)", "q3 (torso)")
    # the samples of one step are contiguous; break the lines at the strikes
    breaks = np.flatnonzero(np.diff(w.stride_index)) + 1
    segs = np.split(np.arange(len(w.t)), breaks)
    for k in range(3):
        for j, s in enumerate(segs):
            ax[0, 0].plot(w.t[s], w.x[s, k], color=f"C{k}", label=names[k] if j == 0 else None)
            ax[0, 1].plot(w.t[s], w.x[s, 3 + k], color=f"C{k}", label=names[k].replace("q", "qdot", 1) if j == 0 else None)
    ax[0, 0].set_ylabel("angle (rad)")
    ax[0, 1].set_ylabel("angular velocity (rad/s)")
    for j, s in enumerate(segs):
        ax[1, 0].plot(w.t[s], G[s, 0], color="C3", label="Gamma1 (stance hip)" if j == 0 else None)
        ax[1, 0].plot(w.t[s], G[s, 1], color="C4", label="Gamma2 (swing hip)" if j == 0 else None)
        ax[1, 1].plot(w.t[s], R[s], color="C5", label="R_N (vertical reaction)" if j == 0 else None)
    ax[1, 0].set_ylabel("torque (N m)")
    ax[1, 1].axhline(0.0, color="k", lw=0.8)
    ax[1, 1].set_ylabel("force (N)")
    ax[1, 1].set_yscale("symlog", linthresh=100.0)
    err = np.max(np.abs(y), axis=1)
    tw = ax[1, 1].twinx()
    tw.semilogy(w.t, np.maximum(err, 1e-16), color="C7", lw=0.8, label="max |y| (tracking error)")
    tw.set_ylabel("tracking error (rad)")
    for a_ in ax.ravel():
        for t in w.strike_times:
            a_.axvline(t, color="0.8", lw=0.6, zorder=0)
        a_.legend(loc="best", fontsize=8)
    tw.legend(loc="lower right", fontsize=8)
    for a_ in ax[1]:
        a_.set_xlabel("time (s)")
    fig.suptitle("torso3: full closed loop (IO linearisation, PD on the outputs)")
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=110)
    return fig


def plot_return_map(zd, p, analysis, path=None):
    """Q_{n+1} = P(Q_n) of (36) with the diagonal, the fixed point and the failure bounds."""
    plt = _plt()
    a = analysis
    Qs = np.linspace(0.0, max(2.0 * a["Q_star"], 1.0), 200)
    P = np.array([float(zd.map(q, p)) for q in Qs[[0, -1]]])
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    ax.plot(Qs[[0, -1]], P, label=f"P(Q) (36), slope {a['slope']:.4f}")
    ax.plot(Qs[[0, -1]], Qs[[0, -1]], "k--", lw=0.8, label="Q_{n+1} = Q_n")
    ax.plot([a["Q_star"]], [a["Q_star"]], "ko", label=f"Q* = {a['Q_star']:.4f} (37)")
    ax.axvspan(0, a["Q_min"], color="tab:red", alpha=0.15, label=f"falls back: Q < {a['Q_min']:.3f}")
    if np.isfinite(a["Q_max"]):
        ax.axvspan(a["Q_max"], Qs[-1], color="tab:blue", alpha=0.08, label=f"R_N < 0 somewhere: Q > {a['Q_max']:.3f}")
    ax.set_xlim(0, Qs[-1])
    ax.set_xlabel("Q_n = qdot1(0)^2 (1/s^2)")
    ax.set_ylabel("Q_{n+1}")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title("torso3: the 1-D Poincare map of the zero dynamics")
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=110)
    return fig


def plot_table_one(rows_fixed, rows_scaled, printed, path=None):
    """T^μ and Q* against μ: I3 fixed, I3/m3 fixed, and the printed Table I."""
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    mu_p = np.array([r[0] for r in printed])
    for rows, lab, mk in ((rows_scaled, "computed, I3/m3 fixed", "o-"), (rows_fixed, "computed, I3 fixed (f_sigma < 0: singular)", "x:")):
        mu = np.array([r["mu"] for r in rows])
        ax[0].semilogx(mu, [r["step_time"] for r in rows], mk, label=lab)
        ax[1].semilogx(mu, [r["Q_star"] for r in rows], mk, label=lab)
    ax[0].semilogx(mu_p, [r[1] for r in printed], "s--", color="k", label="printed (Table I)")
    ax[1].semilogx(mu_p, [r[2] for r in printed], "s--", color="k", label="printed (Table I)")
    ax[0].set_ylabel("T^mu (s)")
    ax[1].set_ylabel("Q* (1/s^2)")
    for a_ in ax:
        a_.set_xlabel("mu = 1/m3 (1/kg)")
        a_.legend(fontsize=8)
    fig.suptitle("Table I: heavy-torso limit")
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=110)
    return fig


def make_figures(outdir="docs/figures", *, steps: int = 8, start: float = -1.0):
    """Write torso3_walk.png, torso3_perturbed.png, torso3_return_map.png and torso3_table1.png.

    Returns the numbers quoted in docs/torso3.md.
    """
    from pathlib import Path

    import jax.numpy as jnp

    from ..theory import torso3 as th

    from ..models import torso3 as model
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    p = th.params()
    a = th.predict(p)
    res = th.closed_loop(start, p, steps=steps)
    samples = [np.asarray(v) for v in th._samples(jnp.asarray(res["walk"].x), p)]
    plot_walk(res, samples, out / "torso3_walk.png")
    pert = th.closed_loop(a["qdot1_0"], p, steps=3, perturb=[0.0, 0.0, 0.02, 0.0, 0.0, 0.2])
    ps = [np.asarray(v) for v in th._samples(jnp.asarray(pert["walk"].x), p)]
    plot_walk(pert, ps, out / "torso3_perturbed.png")
    plot_return_map(model.parts.zero_dynamics(), p, a, out / "torso3_return_map.png")
    fixed = th.table_one(p)
    scaled = th.table_one(p, scale_torso_inertia=True)
    plot_table_one(fixed, scaled, th.TABLE_I, out / "torso3_table1.png")
    return {"analysis": a, "walk": {k: v for k, v in res.items() if k != "walk"},
            "perturbed": {k: v for k, v in pert.items() if k != "walk"}, "table_fixed": fixed, "table_scaled": scaled}
