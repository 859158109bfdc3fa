"""The powered walker: the push-off (and hip spring) that minimise the work per distance at a given speed.

    python scripts/design_powered.py [--out docs/figures] [--speed 0.3]

Level ground. ``gc.optimize`` minimises the push-off work per distance P²/(2 d) (the cost of
transport, ``parts["gait_quantities"]["work_per_distance"]``) over push-off P ∈ [0.01, 0.2]
and hip stiffness κ ∈ [0, 10], with the speed held at v* by a quadratic penalty
w (v − v*)² (``optimize`` takes bounds, not constraints), w raised from 10 to 1e4 with each
run started at the last optimum (the penalty method); the penalty leaves the speed off by
about ∂J/∂v / (2 w), printed. Two independent checks:

* a 1-D scan along the constraint: for each κ on a grid, ``gc.identify`` solves for the P
  with speed v* exactly (least squares on the gait quantity ``speed``), and the work per
  distance there is read off; its minimum over the grid must be at or above the optimum's
  (less the penalty's slack);
* a 2-D grid scan of (P, κ) with ``find_gait``: the contour map of the work per distance
  with the contour v = v* on it, and the optimiser's path.

Writes design_powered.png.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import gaitcycle as gc
from gaitcycle.plot.branch import figure, save

VARY = {"push_off": (0.01, 0.2), "hip_stiffness": (0.0, 10.0)}
START = {"push_off": 0.1, "hip_stiffness": 1.0, "slope": 0.0}
WEIGHTS = (10.0, 1e2, 1e3, 1e4)


def grid(model, n_p=25, n_k=21):
    Q = model.parts["gait_quantities"]
    Ps = np.geomspace(*VARY["push_off"], n_p)
    Ks = np.linspace(*VARY["hip_stiffness"], n_k)
    W, V = np.full((n_k, n_p), np.nan), np.full((n_k, n_p), np.nan)
    for i, k in enumerate(Ks):
        last = None
        for j, P in enumerate(Ps):
            params = {"push_off": P, "hip_stiffness": k, "slope": 0.0}
            g = gc.find_gait(model, params=params, throw=False)
            if not g.converged and last is not None:
                g = gc.find_gait(model, last.state, params=params, throw=False)
            if g.converged:
                p = model.make_params(g.params)
                W[i, j] = float(Q["work_per_distance"](g.state, g.period, p))
                V[i, j] = float(Q["speed"](g.state, g.period, p))
                last = g
    return Ps, Ks, W, V


def along_constraint(model, v_star, Ks):
    """For each κ, the P with speed v* (``gc.identify``), and the work per distance there."""
    Q = model.parts["gait_quantities"]
    rows = []
    P0 = START["push_off"]
    for k in Ks:
        fit = gc.identify(model, {"speed": v_star}, ["push_off"], params={**START, "push_off": P0, "hip_stiffness": k},
                          functions=Q)
        g = fit.gait
        p = model.make_params(g.params)
        rows.append((k, fit.fitted["push_off"], float(Q["work_per_distance"](g.state, g.period, p)),
                     fit.values["speed"], float(np.max(np.abs(g.multipliers)))))
        P0 = fit.fitted["push_off"]
    return np.array(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--speed", type=float, default=0.3)
    args = ap.parse_args()
    m = gc.models.powered
    Q = m.parts["gait_quantities"]
    v_star = args.speed

    def penalised(w):
        def objective(x, T, p):
            return Q["work_per_distance"](x, T, p) + w * (Q["speed"](x, T, p) - v_star) ** 2
        return objective

    # the penalty method: the weight raised in steps, each run started at the last optimum (a weight of
    # 1e4 at once makes L-BFGS-B's first step leap across the box, onto a degenerate gait of tiny steps)
    t0 = time.perf_counter()
    start, path, runs = dict(START), [], []
    for w in WEIGHTS:
        r = gc.optimize(m, penalised(w), VARY, params=start)
        runs.append(r)
        path.extend(r.path)
        print(f"  weight {w:g}: {r.status}, push_off = {r.optimum['push_off']:.6f}, "
              f"hip_stiffness = {r.optimum['hip_stiffness']:.6f}, {r.nfev} gaits")
        if not r.success:
            break
        start = {**START, **r.optimum}
    t1 = time.perf_counter()
    print(f"optimize: {r.status} ({r.message}); {sum(q.nfev for q in runs)} gaits solved in {len(runs)} runs, {t1 - t0:.1f} s")
    p = m.make_params(r.gait.params)
    w_opt = float(Q["work_per_distance"](r.gait.state, r.gait.period, p))
    v_opt = float(Q["speed"](r.gait.state, r.gait.period, p))
    print(f"  optimum: push_off = {r.optimum['push_off']:.6f}, hip_stiffness = {r.optimum['hip_stiffness']:.6f}")
    print(f"  work per distance {w_opt:.8f}, speed {v_opt:.8f} (target {v_star}, off by {v_opt - v_star:+.2e}), "
          f"step length {float(Q['step_length'](r.gait.state, r.gait.period, p)):.6f}, step time {r.gait.period:.6f}")
    print(f"  gradient of the penalised objective: " + ", ".join(f"d/d{n} = {v:+.3e}" for n, v in r.gradient.items()))
    print("  multipliers there: " + ", ".join(f"{complex(v):.6f}" for v in r.gait.multipliers))

    Ks1 = np.linspace(*VARY["hip_stiffness"], 11)
    line = along_constraint(m, v_star, Ks1)
    t2 = time.perf_counter()
    print(f"along v = {v_star} (identify for P at each kappa, {t2 - t1:.1f} s):")
    print(f"  {'kappa':>6} {'P':>10} {'W/d':>11} {'speed':>10} {'rho':>7}")
    for k, P, w, v, rho in line:
        print(f"  {k:6.2f} {P:10.6f} {w:11.8f} {v:10.7f} {rho:7.4f}")
    best = int(np.argmin(line[:, 2]))
    print(f"  smallest work per distance on the line: {line[best, 2]:.8f} at kappa = {line[best, 0]:g}; "
          f"optimiser {w_opt:.8f} (difference {line[best, 2] - w_opt:+.2e})")
    Ps, Ks, W, V = grid(m)
    t3 = time.perf_counter()
    print(f"grid {W.shape[1]} x {W.shape[0]} ({np.isfinite(W).sum()} gaits, {t3 - t2:.1f} s)")

    fig, axes = figure(2)
    ax = axes[0][0]
    L = np.log10(W)
    levels = np.linspace(np.nanmin(L), np.nanmax(L), 25)
    cs = ax.contourf(Ps, Ks, L, levels=levels, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="log10 of the work per distance P²/(2d) (M g)")
    cv = ax.contour(Ps, Ks, V, levels=[v_star], colors="w", linewidths=1.5)
    ax.clabel(cv, fmt={v_star: f"v = {v_star:g}"}, fontsize=8)
    ax.plot([q["push_off"] for q in path], [q["hip_stiffness"] for q in path], "-o", color="tab:red", ms=3,
            lw=1.2, label="L-BFGS-B iterates (penalty)")
    ax.plot(r.optimum["push_off"], r.optimum["hip_stiffness"], "*", color="white", mec="k", ms=14, clip_on=False,
            zorder=5, label=f"optimum W/d = {w_opt:.5f}")
    inside = line[:, 1] <= VARY["push_off"][1]
    ax.plot(line[inside, 1], line[inside, 0], "s", mfc="none", mec="orange", ms=6, label="identify: P with v = v* per κ")
    ax.set_xscale("log")
    ax.set_xlim(*VARY["push_off"])
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.set_xticks([0.01, 0.02, 0.05, 0.1, 0.2])
    ax.set_xlabel("push-off impulse P (M √(g l))")
    ax.set_ylabel("hip stiffness κ (m g l)")
    ax.set_title(f"level ground: cost of transport; white: speed v* = {v_star:g} √(g l)")
    ax.legend(loc="lower left", fontsize=7)
    ax = axes[0][1]
    ax.plot(line[:, 0], line[:, 2], "-s", color="orange", ms=4, label="along v = v* (identify)")
    ax.plot(r.optimum["hip_stiffness"], w_opt, "*", color="tab:red", mec="k", ms=14, clip_on=False, label="optimum")
    ax.set_xlabel("hip stiffness κ (m g l)")
    ax.set_ylabel("work per distance P²/(2d) (M g)")
    ax.set_title("at one speed, a stiffer spring (quicker, shorter steps) costs less")
    ax.legend(fontsize=8)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save(fig, out / "design_powered.png")
    print(f"wrote {out / 'design_powered.png'}")


if __name__ == "__main__":
    main()
