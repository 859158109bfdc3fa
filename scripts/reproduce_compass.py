"""Reproduce Freidovich et al., Fig. 2 and 3: the compass gait's two symmetric cycles over ψ ∈ (0, 5°].

    python scripts/reproduce_compass.py [--out docs/figures]

Both symmetric gaits are found at ψ = 2.87° and continued in the slope down towards 0
and up to 5°. Drawn as in the paper (solid stable, dashed unstable): the initial
(post-impact) state against ψ (Fig. 2), the half-period T = T_p/2 (one step) and the
total energy (Fig. 3). The stable cycle's period doubling near 4.4° is located, and
the period-2 (asymmetric) gait is continued beyond it by branch switching.
Writes compass_initial_states.png, compass_period_energy.png, compass_pd.png and
compass_cycles.json.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import gaitcycle as gc
from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, continuation, switch_branch
from gaitcycle.plot.branch import figure, plot_branch, plot_multipliers, save

DEG = math.pi / 180.0


def both_ways(prob, lo, hi, ds, ds_max):
    """Continue down to ``lo`` and up to ``hi`` from the start; the two halves joined (rows by λ order)."""
    down = continuation(prob, PseudoArclength(), ContinuationOptions(p_min=lo, ds=-ds, ds_max=ds_max, max_points=400))
    up = continuation(prob, PseudoArclength(), ContinuationOptions(p_max=hi, ds=ds, ds_max=ds_max, max_points=400))
    return down, up


def energies(model, br):
    p = model.make_params(br.params)
    f = jax.jit(jax.vmap(lambda x, s: model.walker.energy(x, {**p, "slope": s})))  # the Walker it is built from
    return np.asarray(f(jnp.asarray(br.state), jnp.asarray(br.param)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--low", type=float, default=0.1, help="lowest slope, degrees")
    ap.add_argument("--high", type=float, default=5.0, help="highest slope, degrees")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = gc.get_model("compass")
    report, timings = {}, {}
    lo, hi = args.low * DEG, args.high * DEG
    halves = {}
    for name in ("stable", "unstable"):
        t = time.perf_counter()
        prob = GaitProblem(model, "slope", params={"slope": 2.87 * DEG}, gait=name)
        halves[name] = both_ways(prob, lo, hi, 2e-3, 4e-3)
        timings[f"{name}_s"] = time.perf_counter() - t
        report[name] = [
            {"range_deg": [float(b.param.min() / DEG), float(b.param.max() / DEG)], "points": len(b), "stop": b.stop_reason,
             "special": [{**sp.to_dict(), "param_deg": sp.param / DEG, "bracket_deg": [v / DEG for v in sp.bracket]}
                         for sp in b.special_points]}
            for b in halves[name]
        ]
    up = halves["stable"][1]
    pds = up.special("period-doubling")
    asym = None
    if pds:
        sp = pds[0]
        report["period_doubling_deg"] = {"param": sp.param / DEG, "bracket": [v / DEG for v in sp.bracket],
                                         "multipliers": [[float(v.real), float(v.imag)] for v in sp.multipliers]}
        t = time.perf_counter()
        asym = switch_branch(GaitProblem(model, "slope", params={"slope": 2.87 * DEG}, gait="stable"), up, sp,
                             PseudoArclength(), ContinuationOptions(p_max=hi + 1.0 * DEG, ds=5e-4, ds_max=2e-3, max_points=400))
        timings["asymmetric_s"] = time.perf_counter() - t
        st = asym.step_times
        report["asymmetric"] = {
            "range_deg": [float(asym.param.min() / DEG), float(asym.param.max() / DEG)], "points": len(asym),
            "stop": asym.stop_reason, "stable_points": int(asym.stable.sum()),
            "step_time_difference_at_end": float(abs(st[-1, 0] - st[-1, 1])),
            "special": [{**s.to_dict(), "param_deg": s.param / DEG} for s in asym.special_points],
        }
    report["timings"] = timings
    (out / "compass_cycles.json").write_text(json.dumps(report, indent=1, default=float))
    print(json.dumps({k: report.get(k) for k in ("period_doubling_deg", "asymmetric", "timings")}, indent=1, default=float))

    scale = 1.0 / DEG
    branches = [*halves["stable"], *halves["unstable"]]
    colors = ["tab:blue", "tab:blue", "tab:orange", "tab:orange"]
    fig, axs = figure(ncols=3, size=(4.6, 4.0))
    for j, coord in enumerate(("q1", "q1_dot", "q2_dot")):
        for b, c in zip(branches, colors):
            plot_branch(b, coord=coord, ax=axs[0, j], scale=scale, color=c, label="")
        if asym is not None:
            plot_branch(asym, coord=coord, ax=axs[0, j], scale=scale, color="tab:green", label="")
        axs[0, j].set_xlabel("ψ (deg)")
        axs[0, j].set_ylabel(coord + "(0+)")
    axs[0, 0].set_title("initial states (blue: stable cycle's branch, orange: unstable;\n green: period-2 asymmetric; dashed = unstable)", fontsize=8)
    save(fig, out / "compass_initial_states.png")

    fig, axs = figure(ncols=2)
    for b, c in zip(branches, colors):
        plot_branch(b, coord="period", ax=axs[0, 0], scale=scale, color=c, label="")
        E = energies(model, b)
        for stable in (True, False):
            sel = b.stable == stable
            axs[0, 1].plot(np.where(sel, b.param * scale, np.nan), np.where(sel, E, np.nan), "-" if stable else "--", color=c)
    axs[0, 0].set_xlabel("ψ (deg)")
    axs[0, 0].set_ylabel("half-period T = T_p/2 (s)")
    axs[0, 1].set_xlabel("ψ (deg)")
    axs[0, 1].set_ylabel("total energy E(0+) (J; V = 0 at the stance foot)")
    axs[0, 0].set_title("half-period (solid stable, dashed unstable)", fontsize=9)
    axs[0, 1].set_title("total energy", fontsize=9)
    save(fig, out / "compass_period_energy.png")

    if asym is not None:
        fig, axs = figure(ncols=2)
        plot_branch(up, coord="q1", ax=axs[0, 0], scale=scale, color="tab:blue", label="period 1 (symmetric)")
        plot_branch(asym, coord="q1", ax=axs[0, 0], scale=scale, color="tab:green", label="period 2 (asymmetric)")
        axs[0, 0].set_xlim(3.5, args.high + 1.0)
        axs[0, 0].set_xlabel("ψ (deg)")
        axs[0, 0].legend(fontsize=8)
        axs[0, 0].set_title(f"period doubling at ψ = {report['period_doubling_deg']['param']:.6f} deg", fontsize=9)
        plot_multipliers(up, ax=axs[0, 1])
        axs[0, 1].set_title("multipliers, stable cycle, ψ up to 5 deg", fontsize=9)
        save(fig, out / "compass_pd.png")


if __name__ == "__main__":
    main()
