"""Reproduce Garcia et al. (1998): the simplest walker's period-doubling cascade.

    python scripts/reproduce_simplest.py [--out docs/figures] [--n 320] [--depth 5]

1. The long-period gait continued from slope γ = 1e-4 (and the short-period gait).
2. The cascade: continue, locate the period doubling, switch to the period-2k
   branch, repeat; the Feigenbaum ratios δₙ = (γₙ − γₙ₋₁)/(γₙ₊₁ − γₙ).
3. A brute-force orbit diagram over γ ∈ [0.014, 0.0196] (stride map only, no Newton),
   each chain started on the stable continued gait at its first value; the slope
   above which the walker falls.
Writes simplest_cascade.png (overlay), simplest_cascade_zoom.png,
simplest_long_gait.png, simplest_multipliers.png and simplest_cascade.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import gaitcycle as gc
from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, cascade, continuation, orbit_diagram
from gaitcycle.io import save_branch
from gaitcycle.plot.branch import figure, plot_branch, plot_multipliers, plot_orbit_diagram, save

GARCIA = {"first_pd": 0.0151, "ratios": [5.9, 5.2, 4.6], "cannot_walk": 0.019}


def start_states(branches, values):
    """For each γ, the post-impact state of the nearest stable continued gait (over all branches);
    past the cascade's end (chaos) that is the deepest branch's last stable gait, on the attractor."""
    lam = np.concatenate([br.param[br.stable] for br in branches])
    xs = np.concatenate([br.orbit[br.stable, 0] for br in branches])
    return xs[np.argmin(np.abs(lam[None, :] - np.asarray(values)[:, None]), axis=1)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--n", type=int, default=320, help="orbit-diagram grid values")
    ap.add_argument("--depth", type=int, default=5, help="period doublings to follow")
    ap.add_argument("--transient", type=int, default=500)
    ap.add_argument("--keep", type=int, default=64)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = gc.models.simplest
    report: dict = {"garcia_1998": GARCIA}
    timings = {}

    # 1. the long and the short gait from γ = 1e-4
    t = time.perf_counter()
    long_prob = GaitProblem(model, "slope", params={"slope": 1e-4}, gait="long")
    long_br = continuation(long_prob, PseudoArclength(), ContinuationOptions(p_max=0.0196, ds=1e-3, ds_max=2e-3, max_points=400))
    short_br = continuation(
        GaitProblem(model, "slope", params={"slope": 1e-4}, gait="short"),
        PseudoArclength(),
        ContinuationOptions(p_max=0.0196, ds=1e-3, ds_max=2e-3, max_points=400),
    )
    timings["long_and_short_branches_s"] = time.perf_counter() - t

    # 2. the cascade, from the long gait at 0.009
    t = time.perf_counter()
    prob = GaitProblem(model, "slope", params={"slope": 0.009}, gait="long")
    opts = ContinuationOptions(p_max=0.0196, ds=2e-3, ds_max=2e-3, max_points=400)
    branches = cascade(prob, PseudoArclength(), opts, depth=args.depth)
    timings["cascade_s"] = time.perf_counter() - t
    pds = []
    for br in branches:
        sp = br.special("period-doubling")
        if sp:
            pds.append({"k": br.k, "to_k": 2 * br.k, "param": sp[0].param, "bracket": list(sp[0].bracket),
                        "multipliers": [[float(v.real), float(v.imag)] for v in sp[0].multipliers]})
    gam = np.array([p["param"] for p in pds])
    gaps = np.diff(gam)
    ratios = (gaps[:-1] / gaps[1:]).tolist()
    report["period_doublings"] = pds
    report["feigenbaum_ratios"] = ratios
    report["branches"] = [{"k": b.k, "points": len(b), "range": [float(b.param.min()), float(b.param.max())],
                           "stop": b.stop_reason} for b in branches]
    report["long_gait"] = {"points": len(long_br), "range": [float(long_br.param.min()), float(long_br.param.max())],
                           "special": [sp.to_dict() for sp in long_br.special_points]}
    report["short_gait"] = {"points": len(short_br), "range": [float(short_br.param.min()), float(short_br.param.max())],
                            "stable_anywhere": bool(short_br.stable.any()),
                            "special": [sp.kind for sp in short_br.special_points]}

    # 3. orbit diagram, vmapped chains started on the continued attractors
    values = np.linspace(0.014, 0.0196, args.n)
    chains = 32 if args.n % 32 == 0 else 1
    t = time.perf_counter()
    od = orbit_diagram(model, "slope", values, params={"slope": 0.014}, start=start_states(branches, values),
                       n_transient=args.transient, n_keep=args.keep, follow=True, chains=chains,
                       batch=max(args.n // chains, 1))
    timings["orbit_diagram_s"] = time.perf_counter() - t
    per = od.periods(1e-6)
    loss = od.loss_of_gait()
    report["orbit_diagram"] = {
        "values": [float(values[0]), float(values[-1]), int(args.n)],
        "transient": args.transient, "keep": args.keep,
        "first_period_2": od.first_change(1, 2), "first_period_4": od.first_change(2, 4),
        "first_period_8": od.first_change(4, 8),
        "walker_falls_from": loss,
        "periods": per.tolist(),
    }
    report["timings"] = timings

    # figures
    fig, axs = figure()
    ax = axs[0, 0]
    plot_orbit_diagram(od, coord="theta", ax=ax, size=0.8)
    plot_branch(branches, coord="theta", ax=ax)
    ax.set_xlim(values[0], values[-1])
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Simplest walker: continued branches (solid stable, dashed unstable)\nover the brute-force orbit diagram", fontsize=9)
    save(fig, out / "simplest_cascade.png")

    fig, axs = figure()
    ax = axs[0, 0]
    zoom = (od.values >= 0.0179) & (od.values <= 0.0186)
    if zoom.any():
        from dataclasses import replace

        plot_orbit_diagram(replace(od, values=od.values[zoom], states=od.states[zoom], fell=od.fell[zoom]),
                           coord="theta", ax=ax, size=1.0)
    plot_branch(branches[2:], coord="theta", ax=ax)
    ax.set_xlim(0.0179, 0.0186)
    ax.set_ylim(0.235, 0.275)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("zoom: period 4, 8, 16, 32", fontsize=9)
    save(fig, out / "simplest_cascade_zoom.png")

    fig, axs = figure(ncols=2)
    plot_branch(long_br, coord="theta", ax=axs[0, 0], label="long gait", color="tab:blue")
    plot_branch(short_br, coord="theta", ax=axs[0, 0], label="short gait", color="tab:orange")
    axs[0, 0].set_xscale("log")
    axs[0, 0].legend(fontsize=8)
    axs[0, 0].set_title("period-1 gaits from γ = 1e-4 (dashed: unstable)", fontsize=9)
    plot_branch(long_br, coord="period", ax=axs[0, 1], color="tab:blue")
    plot_branch(short_br, coord="period", ax=axs[0, 1], color="tab:orange")
    axs[0, 1].set_xscale("log")
    axs[0, 1].set_title("step time", fontsize=9)
    save(fig, out / "simplest_long_gait.png")

    fig, axs = figure(ncols=2, size=(5.2, 5.0))
    plot_multipliers(long_br, ax=axs[0, 0])
    axs[0, 0].set_title("long gait, γ from 1e-4 to 0.0196", fontsize=9)
    plot_multipliers(branches[1], ax=axs[0, 1])
    axs[0, 1].set_title("period-2 gait (multipliers of P²)", fontsize=9)
    save(fig, out / "simplest_multipliers.png")

    for b in branches[:2]:  # the deeper branches are large tables; rerun to get them
        save_branch(b, out / f"simplest_branch_k{b.k}.csv")
    (out / "simplest_cascade.json").write_text(json.dumps(report, indent=1))
    print(json.dumps({k: report[k] for k in ("period_doublings", "feigenbaum_ratios", "timings")}, indent=1))
    print("orbit diagram:", {k: v for k, v in report["orbit_diagram"].items() if k != "periods"})


if __name__ == "__main__":
    main()
