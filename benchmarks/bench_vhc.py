"""Reduced search (Freidovich et al. Prop. 1) against full shooting and continuation, over slopes, in one run.

    python benchmarks/bench_vhc.py [--n 20] [--low 0.25] [--high 5] [--json docs/figures/vhc_crossval.json]

1. Both cycles at 2.87 deg by the reduced search (scan + Newton in (a, b)).
2. On n slopes in [low, high] deg: each family followed by the reduced Newton (2 unknowns,
   2nd-order ODE (26) on a fixed interval, no events) and by full shooting ``find_gait``
   (3 unknowns, the 4th-order flow with arming and strike events), same secant predictor.
3. Pseudo-arclength continuation (``gaitcycle.families``) of each family over the same
   range; the reduced Newton is run at every continuation point's slope and compared.
Prints the tables (markdown) and the cost of each method side by side; times exclude
compilation (a warm-up solve of each kernel comes first).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

import gaitcycle as gc
from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, continuation
from gaitcycle.theory import vhc_search as V

DEG = math.pi / 180


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--low", type=float, default=0.25)
    ap.add_argument("--high", type=float, default=5.0)
    ap.add_argument("--json", default="")
    ap.add_argument("--no-continuation", action="store_true")
    args = ap.parse_args()
    model = gc.get_model("compass")
    slopes = np.linspace(args.low, args.high, args.n) * DEG
    out = V.cross_validate(model, slopes)
    rows = out["rows"]
    print("## Reduced search vs full shooting\n")
    print("| psi (deg) | root | q1(0+) | q2(0+) | q1_dot(0+) | q2_dot(0+) | T (s) | max abs dstate | abs dT | stable |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if not r["ok"]:
            print(f"| {r['slope'] / DEG:.4f} | {r['d_root']} | failed | | | | | | | |")
            continue
        s = r["reduced"]
        print(f"| {r['slope'] / DEG:.4f} | {r['d_root']} | {s[0]:.8f} | {s[1]:.8f} | {s[2]:.8f} | {s[3]:.8f} | "
              f"{r['period_reduced']:.8f} | {r['state_diff']:.1e} | {r['period_diff']:.1e} | {r['stable']} |")
    ok = [r for r in rows if r["ok"]]
    print(f"\nworst over {len(ok)} cycles: state {max(r['state_diff'] for r in ok):.2e}, "
          f"period {max(r['period_diff'] for r in ok):.2e}")
    cont = {}
    if not args.no_continuation:
        print("\n## Reduced search at the slopes of pseudo-arclength continuation\n")
        for r, name in ((0, "stable"), (1, "unstable")):
            prob = GaitProblem(model, "slope", params={"slope": 2.87 * DEG}, gait=name)
            t = time.perf_counter()
            brs = [continuation(prob, PseudoArclength(), ContinuationOptions(p_min=args.low * DEG, ds=-s * 2e-3,
                                                                             ds_max=4e-3, max_points=400))
                   if s > 0 else
                   continuation(prob, PseudoArclength(), ContinuationOptions(p_max=args.high * DEG, ds=2e-3,
                                                                             ds_max=4e-3, max_points=400))
                   for s in (1, -1)]
            t_cont = time.perf_counter() - t
            start = next(c for c in V.search(model, {"slope": 2.87 * DEG}, confirm_cycles=False) if c.d_root == r)
            base = {k: float(v) for k, v in model.make_params().items()}
            worst_s = worst_t = 0.0
            t_red, n = [], 0
            lo_seen, hi_seen = math.inf, -math.inf
            for br in brs:  # each half in its own order, outward from 2.87 deg
                hist = [(2.87 * DEG, start.u)]
                for lam, x, per in zip(br.param, br.state, br.period):
                    if not (args.low * DEG - 1e-12 <= lam <= args.high * DEG + 1e-12):
                        continue
                    c, secs = V._march(model, hist, float(lam), r, base, "slope", V.REDUCED)
                    t_red.append(secs)
                    n += 1
                    lo_seen, hi_seen = min(lo_seen, lam), max(hi_seen, lam)
                    if c is None:
                        worst_s = worst_t = math.inf
                        continue
                    worst_s = max(worst_s, float(np.max(np.abs(c.state - x))))
                    worst_t = max(worst_t, abs(c.period - per))
            lam = np.array([lo_seen, hi_seen])
            npts = sum(len(b) for b in brs)
            cont[name] = {"points": n, "continuation_s": t_cont, "continuation_s_per_point": t_cont / npts,
                          "reduced_median_s": float(np.median(t_red)), "worst_state": worst_s, "worst_period": worst_t,
                          "range_deg": [float(lam.min() / DEG), float(lam.max() / DEG)]}
            print(f"{name}: {n} continuation points on [{lam.min() / DEG:.3f}, {lam.max() / DEG:.3f}] deg; "
                  f"reduced vs continuation worst |dstate| {worst_s:.1e}, |dT| {worst_t:.1e}")
    c = out["cost"]
    print("\n## Cost per solve (one slope, Newton from the secant predictor)\n")
    print("| method | unknowns | ODE order | events | rtol | median wall time per slope (s) |")
    print("|---|---|---|---|---|---|")
    print(f"| reduced (Prop. 1, (26) + (28)) | {c['reduced']['unknowns']} | {c['reduced']['ode_order']} "
          f"(+1 quadrature for T) | {c['reduced']['events']} | {c['reduced']['rtol']:g} | {c['reduced']['median_s']:.4f} "
          f"(Newton kernel alone {c['reduced']['median_kernel_s']:.4f}; the rest is the Case-2 check on 201 points) |")
    print(f"| full shooting (find_gait, problem (10)) | {c['full']['unknowns']} | {c['full']['ode_order']} | "
          f"{c['full']['events']} | {c['full']['rtol']:g} | {c['full']['median_s']:.4f} |")
    for name, v in cont.items():
        print(f"| pseudo-arclength continuation, {name} | {c['full']['unknowns']} + 1 | {c['full']['ode_order']} | "
              f"{c['full']['events']} | {c['full']['rtol']:g} | {v['continuation_s_per_point']:.4f} per branch point |")
    print(f"\nreduced search from scratch at 2.87 deg (scan + Newton, both roots): {c['reduced']['search_at_start_s']:.2f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "cost": c, "continuation": cont}, fh, indent=1)


if __name__ == "__main__":
    main()
