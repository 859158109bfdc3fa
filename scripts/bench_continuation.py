"""Benchmark: a 200-point pseudo-arclength continuation of the simplest walker's long gait.

    python scripts/bench_continuation.py            # uses the persistent compilation cache
    GAITCYCLE_CACHE=off python scripts/bench_continuation.py   # cold: includes tracing + compiling

Prints the first call (tracing, compiling or loading the kernel, plus the run) and the
mean of three further calls (the run only), with the number of points, corrector
iterations and special points.
"""

import json
import time

import numpy as np

import gaitcycle as gc
from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, continuation


def main():
    gait = gc.find_gait(gc.models.simplest, params={"slope": 0.009})
    prob = GaitProblem(gc.models.simplest, "slope", start=gait)
    opts = ContinuationOptions(p_max=0.3, ds=1e-3, ds_max=1e-3, max_points=200)
    t = time.perf_counter()
    br = continuation(prob, PseudoArclength(), opts)
    first = time.perf_counter() - t
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        br = continuation(prob, PseudoArclength(), opts)
        runs.append(time.perf_counter() - t)
    print(json.dumps({
        "points": len(br),
        "slope_range": [float(br.param[0]), float(br.param[-1])],
        "corrector_iterations": int(br.iterations.sum()),
        "special_points": [(sp.kind, sp.param) for sp in br.special_points],
        "first_call_s": round(first, 3),
        "later_calls_s": [round(r, 3) for r in runs],
        "per_point_ms": round(1e3 * float(np.mean(runs)) / len(br), 3),
    }, indent=1))


if __name__ == "__main__":
    main()
