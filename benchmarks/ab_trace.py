"""A/B of one stride's trace and run times: this tree's ``hybrid/lean.py`` (or, with ``--integrator
diffrax``, ``hybrid/integrate.py``) against another revision's.

    .venv/bin/python benchmarks/ab_trace.py --before REV [--model simplest|compass] [--integrator lean|diffrax]
                                            [--repeats 5] [--calls 200]

Both in one process, round-robin (each first in turn), on the model's gait state (its first catalogued gait, found by
``find_gait``; the simplest walker's long gait at slope 0.009): for a stride, a ``jacfwd`` in the state and one in
the parameters, the seconds to trace (``jax.make_jaxpr`` of a fresh function, min of the
repeats), then the µs per call of the compiled program (min of ``--calls`` calls, each
repeat). Tracing is the part of a cold start that no cache keeps; the run time shows what a
lever costs or saves once compiled. Prints each figure, the ratio after/before, and whether
the two revisions' outputs agree to the bit.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import gaitcycle as gc
from ab_lean import load_lean
from gaitcycle.hybrid import lean as lean_now


def _case(name):
    if name == "simplest":
        m = gc.models.simplest
        p = m.make_params({"slope": 0.009})
        return m.system, m.section.lift(jnp.asarray([0.2003109005, -0.1998324730]), p), p
    m = getattr(gc.models, name)
    p = m.make_params()
    g = gc.find_gait(m, integrator=lean_now.LeanDOP853())
    return m.system, jnp.asarray(g.state), p


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--before", required=True, help="git revision whose lean.py (or integrate.py) is the baseline")
    ap.add_argument("--model", default="simplest")
    ap.add_argument("--integrator", choices=["lean", "diffrax"], default="lean")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--calls", type=int, default=200)
    args = ap.parse_args()
    system, x, p = _case(args.model)
    if args.integrator == "lean":
        impls = {"before": load_lean(args.before).LeanDOP853(), "after": lean_now.LeanDOP853()}
    else:
        impls = {"before": load_lean(args.before, "integrate").Integrator(), "after": gc.Integrator()}

    def programs(integ):
        def state(x, p):
            return integ.flow_to_guard(system, x, p)[1]
        return {"stride": lambda x, p: integ.flow_to_guard(system, x, p),
                "jacfwd x": jax.jacfwd(state), "jacfwd p": jax.jacfwd(state, argnums=1)}

    rows = list(programs(impls["after"]))
    trace = {(k, r): [] for k in impls for r in rows}
    run = {(k, r): [] for k in impls for r in rows}
    jitted = {(k, r): jax.jit(f) for k, i in impls.items() for r, f in programs(i).items()}
    out = {key: jax.block_until_ready(f(x, p)) for key, f in jitted.items()}
    for rep in range(args.repeats):
        for r in rows:
            for k in (list(impls) if rep % 2 == 0 else list(impls)[::-1]):  # each goes first in turn
                integ = impls[k]
                f = programs(integ)[r]
                t0 = time.perf_counter()
                jax.make_jaxpr(lambda x, p, f=f: f(x, p))(x, p)
                trace[k, r].append(time.perf_counter() - t0)
                g = jitted[k, r]
                ts = []
                for _ in range(args.calls):
                    t0 = time.perf_counter()
                    jax.block_until_ready(g(x, p))
                    ts.append(time.perf_counter() - t0)
                run[k, r].append(min(ts))
    print(f"{args.model}, {args.integrator}: min of {args.repeats} repeats ({args.calls} calls each for the run time)")
    print(f"{'':>9} {'trace before':>13} {'after':>8} {'ratio':>6}   {'run before':>11} {'after':>9} {'ratio':>6}  bits")
    for r in rows:
        tb, ta = min(trace["before", r]), min(trace["after", r])
        rb, ra = min(run["before", r]) * 1e6, min(run["after", r]) * 1e6
        same = all(np.array_equal(u, v, equal_nan=True)
                   for u, v in zip(jax.tree.leaves(out["before", r]), jax.tree.leaves(out["after", r])))
        print(f"{r:>9} {tb:11.3f} s {ta:6.3f} s {ta / tb:6.3f}   {rb:8.1f} µs {ra:6.1f} µs {ra / rb:6.3f}  {'same' if same else 'DIFFER'}")
    print(f"machine: {jax.devices()[0].platform}, {len(jax.devices('cpu'))} CPU devices")


if __name__ == "__main__":
    main()
