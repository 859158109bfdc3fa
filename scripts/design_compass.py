"""The compass gait at 3 deg: the hip-to-leg mass ratio and a/b split that minimise the spectral radius.

    python scripts/design_compass.py [--out docs/figures] [--n 31]

``gc.optimize`` minimises ρ = max |μ| of the stable gait over hip_mass ∈ [2, 20] kg (leg_mass
5 kg fixed: the ratio m_H/m ∈ [0.4, 4]) and a ∈ [0.6, 0.95] m with b = leg_length − a (the
tie keeps a + b = l = 1 m), from (m_H, a) = (10, 0.6). The check is an independent grid scan:
find_gait on an n × n grid over the same box, each point started from its solved neighbour
(a snake through the grid). Prints the optimum, the grid's best and whether the optimum is at
or below it; writes design_compass.png: the scan's contour map of ρ with the optimiser's path.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import gaitcycle as gc
from gaitcycle.plot.branch import figure, save

SLOPE = 0.05236  # 3 deg
VARY = {"hip_mass": (2.0, 20.0), "a": (0.6, 0.95)}
START = {"slope": SLOPE, "a": 0.6, "b": 0.4}


def scan(model, state, n):
    """ρ on an n × n grid (NaN where find_gait fails), in a snake so that each start is a neighbour's gait."""
    H = np.linspace(*VARY["hip_mass"], n)
    A = np.linspace(*VARY["a"], n)
    R = np.full((n, n), np.nan)
    row_start = state
    for i, h in enumerate(H):
        st = row_start
        cols = range(n) if i % 2 == 0 else range(n - 1, -1, -1)
        for j in cols:
            g = gc.find_gait(model, st, params={"slope": SLOPE, "hip_mass": h, "a": A[j], "b": 1.0 - A[j]}, throw=False)
            if g.converged:
                R[i, j] = float(np.max(np.abs(g.multipliers)))
                st = g.state
        row_start = st
    return H, A, R


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--n", type=int, default=31)
    args = ap.parse_args()
    m = gc.models.compass
    t0 = time.perf_counter()
    r = gc.optimize(m, "spectral-radius", VARY, params=START, tied={"b": "leg_length - a"}, gait="stable")
    t1 = time.perf_counter()
    print(f"optimize: {r.status} ({r.message}); {r.nfev} gaits solved, {len(r.path) - 1} iterations, {t1 - t0:.1f} s")
    print(f"  optimum: hip_mass = {r.optimum['hip_mass']:.6f} kg (m_H/m = {r.optimum['hip_mass'] / 5.0:.4f}), "
          f"a = {r.optimum['a']:.6f} m, b = {r.params['b']:.6f} m")
    print(f"  spectral radius {r.value:.8f}; gradient d/dhip_mass = {r.gradient['hip_mass']:+.3e}, "
          f"d/da = {r.gradient['a']:+.3e}")
    print("  multipliers there: " + ", ".join(f"{complex(v):.6f}" for v in r.gait.multipliers))
    H, A, R = scan(m, gc.find_gait(m, params=START, gait="stable").state, args.n)
    t2 = time.perf_counter()
    i, j = np.unravel_index(np.nanargmin(R), R.shape)
    print(f"grid {args.n} x {args.n} ({np.isfinite(R).sum()} gaits, {t2 - t1:.1f} s): best spectral radius "
          f"{R[i, j]:.8f} at hip_mass = {H[i]:.4f}, a = {A[j]:.4f}")
    print(f"  optimiser <= grid best: {r.value <= R[i, j]} (difference {R[i, j] - r.value:.3e})")

    fig, axes = figure()
    ax = axes[0][0]
    levels = np.linspace(np.nanmin(R), min(np.nanmax(R), 1.0), 25)
    cs = ax.contourf(H / 5.0, A, np.where(R <= 1.0, R, np.nan).T, levels=levels, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="spectral radius ρ")
    ax.contour(H / 5.0, A, R.T, levels=levels[::3], colors="k", linewidths=0.4)
    px = [p["hip_mass"] / 5.0 for p in r.path]
    py = [p["a"] for p in r.path]
    ax.plot(px, py, "-o", color="tab:red", ms=3, lw=1.2, label="L-BFGS-B iterates")
    ax.plot(px[-1], py[-1], "*", color="white", mec="k", ms=14, clip_on=False, zorder=5, label=f"optimum ρ = {r.value:.4f}")
    ax.plot(H[i] / 5.0, A[j], "s", mfc="none", mec="w", ms=9, clip_on=False, zorder=4, label=f"grid best ρ = {R[i, j]:.4f}")
    ax.set_xlabel("hip-to-leg mass ratio m_H / m")
    ax.set_ylabel("a (m), b = 1 − a")
    ax.set_title("compass gait at 3°: spectral radius of the stable gait")
    ax.legend(loc="lower left", fontsize=8)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save(fig, out / "design_compass.png")
    print(f"wrote {out / 'design_compass.png'}")


if __name__ == "__main__":
    main()
