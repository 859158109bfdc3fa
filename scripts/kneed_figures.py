"""Figures and numbers of the kneed passive walker for docs/kneed.md (McGeer 1990; Hsu Chen 2007).

    python scripts/kneed_figures.py [--out docs/figures] [--basin 41] [--steps 60]

The period-1 gait at Hsu Chen's parameters (``find_gait(get_model("kneed"))``), one stride
of it (phase portraits per domain; foot clearance and knee angle against time, the knee
strike and heel strike marked), its multipliers, the branch continued in the slope both
ways from 0.0504 rad with its special points, the swing foot's lowest point along the
branch, a basin slice in (q1, q̇1) at the gait's q̇2, and an animation of four strides.
Writes kneed_phase.png, kneed_stride.png, kneed_multipliers.png, kneed_branch.png,
kneed_clearance.png, kneed_basin.png, kneed_walk.gif and kneed_results.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import gaitcycle as gc
from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, continuation
from gaitcycle.families.basin import BasinGrid, compute_basin
from gaitcycle.models import _kneed as K
from gaitcycle.plot.basin import plot_basin
from gaitcycle.plot.branch import figure, plot_branch, plot_multipliers
from gaitcycle.plot.branch import save as save_branch_figure
from gaitcycle.plot.gait import multipliers_plot, phase_portrait

SLOPE_MIN, SLOPE_MAX = 0.0, 0.25  # rad: the continuation's bounds


def _complex(mu):
    return [[float(np.real(m)), float(np.imag(m))] for m in mu]


def gait_record(g):
    return {"state": g.state.tolist(), "section_state": g.section_state.tolist(), "step_time": float(g.step_times[0]),
            "domain_times": dict(zip(g.domain_names, map(float, g.domain_times[0]))),
            "multipliers": _complex(g.multipliers), "abs_multipliers": np.abs(g.multipliers).tolist(),
            "trivial_multipliers": _complex(g.trivial_multipliers), "residual": float(g.residual)}


def stride_figure(model, walk, p, path):
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(7.0, 5.6), sharex=True)
    for d, colour in ((0, "C0"), (1, "C1")):
        t, x, s = walk.in_domain(d)
        for i in np.unique(s):
            sel = s == i
            c = [float(K.foot_clearance(jnp.asarray(y), p, d)) for y in x[sel]]
            a.plot(t[sel], 100 * np.asarray(c), color=colour, label=model.system.domains[d].name if i == 0 else None)
            if d == 0:
                b.plot(t[sel], np.degrees(x[sel, 1] - x[sel, 2]), color=colour)
            else:
                b.plot(t[sel], np.zeros(sel.sum()), color=colour)
    for time_, _, _, label in walk.events:
        for ax in (a, b):
            ax.axvline(time_, color="0.6", lw=0.8, ls="--" if label == "knee strike" else "-")
    a.axhline(0, color="k", lw=0.6)
    a.set_ylabel("swing-foot clearance [cm]")
    a.legend(fontsize=8)
    a.set_title("dashed: knee strike, solid: heel strike", fontsize=9)
    b.set_ylabel("knee angle q2 − q3 [deg]")
    b.set_xlabel("t [s]")
    for ax in (a, b):
        ax.grid(alpha=0.3)
    fig.suptitle(f"{model.title}: two strides of the period-1 gait")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def lowest_foot(model, branch):
    """The swing foot's lowest point above the slope between lift-off and the heel strike, for the
    gait at each branch point (one stride simulated): below zero at lift-off if the foot starts into
    the slope, otherwise the deepest of the dips between its first and last local maximum."""
    lam, low = [], []
    for i in range(len(branch.param)):
        p = model.make_params(branch.params, slope=float(branch.param[i]))
        w = gc.simulate(model.system, np.asarray(branch.state[i]), p, 1, samples_per_phase=60)
        if w.fell:
            continue
        c = np.array([float(K.foot_clearance(jnp.asarray(x[: model.system.domains[d].dim]), p, int(d)))
                      for x, d in zip(w.x, w.domain)])
        t = w.t
        keep = np.concatenate([[False], np.diff(t) > 1e-9])  # each time once (phases share their ends), t > 0
        c = c[keep]
        peaks = [j for j in range(1, len(c) - 1) if c[j - 1] < c[j] > c[j + 1]]
        start = c[: peaks[0]].min() if peaks else c.min()
        dips = c[peaks[0]: peaks[-1] + 1].min() if len(peaks) > 1 else np.inf
        lam.append(float(branch.param[i]))
        low.append(start if start < 0 else dips)
    return np.asarray(lam), np.asarray(low)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--basin", type=int, default=41, help="basin grid points per axis")
    ap.add_argument("--steps", type=int, default=60, help="basin stride budget")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = gc.get_model("kneed")
    p = model.make_params()
    report, timings = {"params": p.as_floats()}, {}

    t0 = time.perf_counter()
    g = gc.find_gait(model)
    timings["find_gait_s"] = time.perf_counter() - t0
    report["gait"] = gait_record(g)
    report["check_section"] = str(model.check_section())

    walk = gc.simulate(model.system, g.state, p, 2, samples_per_phase=80)
    report["events"] = [[float(t), int(s), int(d), label] for t, s, d, label in walk.events]
    fig = phase_portrait(model, walk, g)
    fig.savefig(out / "kneed_phase.png", dpi=110)
    stride_figure(model, walk, p, out / "kneed_stride.png")
    fig = multipliers_plot(g)
    fig.savefig(out / "kneed_multipliers.png", dpi=130)

    # the branch in the slope, both ways from the default
    t0 = time.perf_counter()
    prob = GaitProblem(model, "slope", gait="period1")
    halves = [continuation(prob, PseudoArclength(), ContinuationOptions(p_min=SLOPE_MIN, p_max=SLOPE_MAX, ds=ds,
                                                                           ds_max=0.005, max_points=400))
              for ds in (-0.002, 0.002)]
    timings["continuation_s"] = time.perf_counter() - t0
    report["branch"] = [{"direction": name, "points": len(br.param), "ends_at": float(br.param[-1]),
                         "stop_reason": br.stop_reason,
                         "special_points": [{"kind": s.kind, "slope": float(s.param),
                                             "bracket": [float(v) for v in s.bracket],
                                             "section_state": np.asarray(s.section_state).tolist(),
                                             "multipliers": _complex(s.multipliers), "note": s.note}
                                            for s in br.special_points]}
                        for name, br in zip(("down", "up"), halves)]
    fig, axs = figure(ncols=2)
    plot_branch(halves, coord=0, ax=axs[0, 0])
    axs[0, 0].set_title("period-1 branch: solid stable, dashed unstable", fontsize=9)
    for br in halves:
        plot_multipliers(br, ax=axs[0, 1])
    axs[0, 1].set_title("multipliers along the branch", fontsize=9)
    save_branch_figure(fig, out / "kneed_branch.png")
    from gaitcycle.io.branch import save_branch

    for name, br in zip(("down", "up"), halves):
        save_branch(br, out / f"kneed_branch_{name}.csv")

    # where the foot first goes below the slope along the branch
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    report["clearance"] = []
    for name, br in zip(("down", "up"), halves):
        lam, low = lowest_foot(model, br)
        low = np.where(np.isfinite(low), low, np.nan)
        stable = np.interp(lam, br.param, br.stable.astype(float)) > 0.5 if len(lam) else lam
        ax.plot(lam, 100 * low, ".", ms=3, label=f"continued {name}")
        below = lam[low < 0]
        report["clearance"].append({"direction": name, "slopes": lam.tolist(), "lowest_m": low.tolist(),
                                    "first_below_slope": float(below.min()) if len(below) else None,
                                    "stable_points_below": int(np.sum(stable & (low < 0))) if len(lam) else 0})
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("slope γ [rad]")
    ax.set_ylabel("lowest swing-foot clearance [cm]")
    ax.set_title("kneed walker: the gait's swing foot between lift-off and heel strike", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "kneed_clearance.png", dpi=130)
    plt.close(fig)

    # a basin slice in (q1, q1_dot) at the gait's q2_dot
    t0 = time.perf_counter()
    z = g.section_state
    grid = BasinGrid(("q1", "q1_dot"), (z[0] - 0.07, z[1] - 0.8), (z[0] + 0.13, z[1] + 0.3), (args.basin, args.basin))
    b = compute_basin(model, grid, steps=args.steps, workers=0)
    timings["basin_s"] = time.perf_counter() - t0
    labels = np.asarray(b.labels)
    report["basin"] = {"grid": {"axes": grid.axes, "lo": grid.lo, "hi": grid.hi, "shape": grid.shape,
                                "fixed_q2_dot": float(z[2])}, "steps": args.steps,
                       "counts": {str(int(k)): int(v) for k, v in zip(*np.unique(labels, return_counts=True))}}
    fig = plot_basin(b)
    fig.savefig(out / "kneed_basin.png", dpi=130)

    # the animation
    from gaitcycle.plot.animate import animate_gif
    from gaitcycle.plot.frames import walk_frames

    w4 = gc.simulate(model.system, g.state, p, 4, samples_per_phase=60)
    animate_gif(walk_frames(model, w4, p, fps=25.0), str(out / "kneed_walk.gif"), title=model.title)

    report["timings_s"] = timings
    (out / "kneed_results.json").write_text(json.dumps(report, indent=1))
    print(json.dumps({k: report[k] for k in ("gait", "branch")}, indent=1)[:6000])


if __name__ == "__main__":
    main()
