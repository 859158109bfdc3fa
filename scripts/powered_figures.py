"""The powered simplest walker on level ground: gaits over (P, κ), speed, step length, multipliers and work.

    python scripts/powered_figures.py [--out docs/figures]

For each hip stiffness κ in KAPPAS, the long gait of ``models.powered`` over push-off P in
PUSH_OFFS (each gait found from its catalogued small-angle guess, or from its neighbour
where that fails), with the small-angle predictions beside it (``parts["small_angle"]``).
Prints the table that docs/powered.md quotes and writes three figures:

* powered_speed_step.png: step length and speed against P, one curve per κ (dashed: small angles);
* powered_multipliers.png: the spectral radius of the gait against P (stable below 1);
* powered_work.png: the push-off work per distance (the cost of transport) against speed, and
  the energy balance |W_C − W_P| / W_P of every gait (collision loss = push-off work on level ground).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import gaitcycle as gc
from gaitcycle.plot.branch import figure, save

KAPPAS = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0)
PUSH_OFFS = tuple(np.round(np.geomspace(0.005, 0.2, 15), 6))


def scan(model):
    Q, small = model.parts["gait_quantities"], model.parts["small_angle"]
    rows = []
    for kappa in KAPPAS:
        last = None
        for P in PUSH_OFFS:
            params = {"push_off": float(P), "hip_stiffness": kappa, "slope": 0.0}
            g = gc.find_gait(model, params=params, throw=False)
            if not g.converged and last is not None:
                g = gc.find_gait(model, last.state, params=params, throw=False)
            row = {"P": float(P), "kappa": kappa, "found": bool(g.converged), **{f"sa_{k}": v for k, v in small(P, kappa).items()}}
            if g.converged:
                p = model.make_params(g.params)
                row.update({n: float(f(g.state, g.period, p)) for n, f in Q.items()})
                row.update(step_time=g.period, theta=float(g.state[0]), theta_dot=float(g.state[1]),
                           rho=float(np.max(np.abs(g.multipliers))), stable=bool(g.stable),
                           multipliers=[complex(v) for v in g.multipliers])
                last = g
            rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    args = ap.parse_args()
    m = gc.models.powered
    rows = scan(m)
    print(f"{'kappa':>6} {'P':>8} {'T':>8} {'T_sa':>8} {'theta':>9} {'theta_sa':>9} {'d':>7} {'v':>7} "
          f"{'W_P':>9} {'W_C-W_P':>9} {'W/d':>9} {'rho':>7}")
    for r in rows:
        if not r["found"]:
            print(f"{r['kappa']:6g} {r['P']:8.5f}  not found")
            continue
        print(f"{r['kappa']:6g} {r['P']:8.5f} {r['step_time']:8.5f} {r['sa_step_time']:8.5f} {r['theta']:9.6f} "
              f"{r['sa_theta']:9.6f} {r['step_length']:7.4f} {r['speed']:7.4f} {r['push_off_work']:9.3e} "
              f"{r['collision_work'] - r['push_off_work']:+9.1e} {r['work_per_distance']:9.3e} {r['rho']:7.4f}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    colors = dict(zip(KAPPAS, ("k", "tab:blue", "tab:green", "tab:orange", "tab:red", "tab:purple")))

    def series(kappa, key):
        rs = [r for r in rows if r["kappa"] == kappa and r["found"]]
        return np.array([r["P"] for r in rs]), np.array([r[key] for r in rs])

    fig, axes = figure(2)
    for kappa in KAPPAS:
        c = colors[kappa]
        for ax, key in zip(axes[0], ("step_length", "speed")):
            P, y = series(kappa, key)
            ax.plot(P, y, "-o", color=c, ms=3, label=f"κ = {kappa:g}")
            Pa = np.array([r["P"] for r in rows if r["kappa"] == kappa])
            ya = np.array([r[f"sa_{key}"] for r in rows if r["kappa"] == kappa])
            ax.plot(Pa, ya, "--", color=c, lw=0.8)
    for ax, lab in zip(axes[0], ("step length d (l)", "speed v (√(g l))")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("push-off impulse P (M √(g l))")
        ax.set_ylabel(lab)
        ax.grid(True, which="both", lw=0.3)
    axes[0][0].legend(fontsize=8)
    axes[0][0].set_title("level ground; dashed: small angles, d = 2√(P tanh(τ/2))")
    axes[0][1].set_title("v = d / T; a stiffer hip spring steps faster")
    save(fig, out / "powered_speed_step.png")

    fig, axes = figure()
    ax = axes[0][0]
    for kappa in KAPPAS:
        P, y = series(kappa, "rho")
        ax.plot(P, y, "-o", color=colors[kappa], ms=3, label=f"κ = {kappa:g}")
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel("push-off impulse P (M √(g l))")
    ax.set_ylabel("spectral radius max |μ|")
    ax.set_title("powered simplest walker, level ground: stability of the long gait")
    ax.legend(fontsize=8)
    save(fig, out / "powered_multipliers.png")

    fig, axes = figure(2)
    for kappa in KAPPAS:
        _, v = series(kappa, "speed")
        _, w = series(kappa, "work_per_distance")
        axes[0][0].plot(v, w, "-o", color=colors[kappa], ms=3, label=f"κ = {kappa:g}")
        P, wp = series(kappa, "push_off_work")
        _, wc = series(kappa, "collision_work")
        axes[0][1].plot(P, np.abs(wc - wp) / wp, "o", color=colors[kappa], ms=3, label=f"κ = {kappa:g}")
    axes[0][0].set_xscale("log")
    axes[0][0].set_yscale("log")
    axes[0][0].set_xlabel("speed v (√(g l))")
    axes[0][0].set_ylabel("push-off work per distance P²/(2 d) (M g)")
    axes[0][0].set_title("cost of transport: quicker steps are cheaper at one speed")
    axes[0][0].legend(fontsize=8)
    axes[0][0].grid(True, which="both", lw=0.3)
    axes[0][1].set_xscale("log")
    axes[0][1].set_yscale("log")
    axes[0][1].set_xlabel("push-off impulse P (M √(g l))")
    axes[0][1].set_ylabel("|W_C − W_P| / W_P")
    axes[0][1].set_title("energy balance: collision loss = push-off work P²/2")
    save(fig, out / "powered_work.png")
    print(f"wrote {out / 'powered_speed_step.png'}, {out / 'powered_multipliers.png'}, {out / 'powered_work.png'}")


if __name__ == "__main__":
    main()
