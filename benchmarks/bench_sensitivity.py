"""The cost of a full sensitivity table of the compass gait against one ``find_gait``.

Run:  .venv/bin/python benchmarks/bench_sensitivity.py [--repeats 7] [--model compass]

In one process, after compiling each once (their first calls are printed too): one
``find_gait(model)`` from the catalogued guess (the call a user makes; Newton from the
model's guess), one ``find_gait`` from a guess 1e-3 off the gait (a few Newton steps), and
``gc.sensitivity(gait, wrt=all names)`` (the full table: fixed point, state, step times,
multipliers, spectral radius for every parameter) and with one name. The candidates are
timed interleaved, round by round; best and median of ``--repeats`` rounds are printed,
with the ratio sensitivity / find_gait (issue 19 asks for at most 3 for the full table).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

import gaitcycle as gc


def timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="interleaved rounds (best and median are printed)")
    ap.add_argument("--model", default="compass", help="a registered model (default compass)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    m = gc.get_model(args.model)
    names = tuple(p.name for p in m.params)
    g = gc.find_gait(m)
    off = g.state * (1.0 + 1e-3)
    cands = {
        "find_gait (catalogued guess)": lambda: gc.find_gait(m),
        "find_gait (guess 1e-3 off)": lambda: gc.find_gait(m, off, k=g.k),
        f"sensitivity, all {len(names)} names": lambda: gc.sensitivity(g, wrt=names, model=m),
        f"sensitivity, 1 name ({names[0]})": lambda: gc.sensitivity(g, wrt=names[:1], model=m),
    }
    first = {k: timed(f) for k, f in cands.items()}  # compilation (or the disk cache's reload)
    times = {k: [] for k in cands}
    for _ in range(args.repeats):
        for k, f in cands.items():
            times[k].append(timed(f))
    base = min(times["find_gait (catalogued guess)"])
    print(f"# {m.name}: sensitivity against find_gait ({platform.machine()}, {args.repeats} rounds, interleaved)")
    print(f"{'candidate':<34} {'first call':>11} {'best':>10} {'median':>10} {'best / find_gait':>17}")
    for k, ts in times.items():
        print(f"{k:<34} {first[k]:>10.3f}s {min(ts) * 1e3:>8.2f}ms {statistics.median(ts) * 1e3:>8.2f}ms "
              f"{min(ts) / base:>17.2f}")
    s = gc.sensitivity(g, wrt=names, model=m)
    print(f"# d(spectral radius)/d(name): " + ", ".join(f"{n}={v:+.4g}" for n, v in zip(names, s.spectral_radius)))
    print(f"# cond_fold = {s.cond_fold:.3g}; refused multipliers: {sum(bool(r) for r in s.multiplier_reasons)}"
          f"; gait multipliers |mu| = {np.round(np.abs(g.multipliers), 6).tolist()}")


if __name__ == "__main__":
    main()
