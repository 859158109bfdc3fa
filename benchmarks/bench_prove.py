"""Where the time of ``gc.prove`` goes: the four target gaits, stage by stage.

Run:  .venv/bin/python benchmarks/bench_prove.py [--repeats 3]

For each target (the simplest walker at slope 0.009, long and short gaits; the compass at 2.87°,
stable and unstable) in one process: the first ``gc.prove`` (which traces the model into SymPy
and compiles the float gait's kernels), then ``--repeats`` warm calls split into their stages:
``find_gait`` (the float centre), the chord-Newton refinement of the centre on the validated point
stride, one validated point stride, and the Krawczyk test over the 1e-10 box (the validated box
stride with the C¹ variational equations, then K(Z)). Best of the repeats is printed.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import gaitcycle as gc

TARGETS = (("simplest", "long", {"slope": 0.009}), ("simplest", "short", {"slope": 0.009}),
           ("compass", "stable", {"slope": float(np.deg2rad(2.87))}),
           ("compass", "unstable", {"slope": float(np.deg2rad(2.87))}))


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="warm rounds (best is printed)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    from gaitcycle.verify.balls import ball_model
    from gaitcycle.verify.krawczyk import existence, stride_enclosure
    from gaitcycle.verify.prove import _refine
    from gaitcycle.verify.taylor import arb_context

    print(f"# {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print("model     gait      first prove  warm prove  find_gait  refine  point stride  krawczyk  steps  verdict")
    for name, gait, params in TARGETS:
        m = gc.get_model(name)
        first, r = timed(lambda: gc.prove(m, params=params, gait=gait))
        best = {k: np.inf for k in ("prove", "find", "refine", "point", "krawczyk")}
        for _ in range(args.repeats):
            best["prove"] = min(best["prove"], timed(lambda: gc.prove(m, params=params, gait=gait))[0])
            p = m.make_params(params)
            bm = ball_model(m, p)
            t, g = timed(lambda: gc.find_gait(m, params=p, gait=gait))
            best["find"] = min(best["find"], t)
            with arb_context(20):
                t, z = timed(lambda: _refine(bm, list(g.section_state), g.jacobian, 20))
                best["refine"] = min(best["refine"], t)
                best["point"] = min(best["point"], timed(lambda: stride_enclosure(bm, z, 0.0, point_only=True))[0])
                best["krawczyk"] = min(best["krawczyk"], timed(lambda: existence(bm, z, 1e-10))[0])
        print(f"{name:<9} {gait:<9} {first:10.2f}s {best['prove']:10.2f}s {best['find']:9.2f}s {best['refine']:6.2f}s "
              f"{best['point']:12.2f}s {best['krawczyk']:8.2f}s {r.steps:6d}  {r.verdict}")


if __name__ == "__main__":
    main()
