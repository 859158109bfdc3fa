"""A/B of the lean stepper's refilled batch: this tree's ``hybrid/lean.py`` against another revision's.

    .venv/bin/python benchmarks/ab_lean.py --before REV [--batch 10000] [--repeats 7] [--spread 0.02]

Both run in one process, timed round-robin (medians), on the same states of the simplest
walker (slope 0.009, long gait, ``spread`` relative normal noise on (θ, θ̇)), with
``gc.stride_batch(..., lanes=1024, devices=1)``. The other revision's lean.py is loaded
from git as a module beside this one (its own helpers come from this tree). Prints the
µs per stride of each, their ratio, and how many lanes differ in status or strike time.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import gaitcycle as gc
from gaitcycle.hybrid import lean as lean_now

ROOT = Path(__file__).resolve().parent.parent


def load_lean(rev: str, module: str = "lean"):
    """``gaitcycle.hybrid.<module>`` as it was at ``rev``, loaded beside this tree's."""
    src = subprocess.run(["git", "show", f"{rev}:src/gaitcycle/hybrid/{module}.py"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    name = f"gaitcycle.hybrid._{module}_before"
    spec = importlib.util.spec_from_loader(name, loader=None)
    mod = importlib.util.module_from_spec(spec)
    mod.__package__ = "gaitcycle.hybrid"
    sys.modules[name] = mod
    exec(compile(src, f"{rev}:{module}.py", "exec"), mod.__dict__)
    return mod


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--before", required=True, help="git revision whose lean.py is the baseline")
    ap.add_argument("--batch", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--spread", type=float, default=0.02)
    ap.add_argument("--lanes", type=int, default=1024)
    args = ap.parse_args()
    m = gc.models.simplest
    p = m.make_params({"slope": 0.009})
    rng = np.random.default_rng(0)
    z = np.array([0.2003109005, -0.1998324730]) * (1 + args.spread * rng.standard_normal((args.batch, 2)))
    xs = jax.vmap(lambda z: m.section.lift(z, p))(jnp.asarray(z))
    old = load_lean(args.before)
    impls = {"before": old.LeanDOP853(), "after": lean_now.LeanDOP853()}
    fns = {k: jax.jit(lambda xs, p, i=i: gc.stride_batch(m.system, xs, p, integrator=i, lanes=args.lanes, devices=1))
           for k, i in impls.items()}
    out = {}
    for k, f in fns.items():
        t0 = time.perf_counter()
        out[k] = jax.block_until_ready(f(xs, p))
        print(f"compile+first {k}: {time.perf_counter() - t0:.1f} s")
    ts = {k: [] for k in fns}
    for _ in range(args.repeats):
        for k, f in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(xs, p))
            ts[k].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) / args.batch * 1e6 for k, v in ts.items()}
    for k in fns:
        print(f"{k:>7}: {med[k]:8.2f} µs/stride   (runs: {', '.join(f'{t:.2f}' for t in ts[k])} s)")
    print(f"ratio after/before: {med['after'] / med['before']:.3f}")
    sa, sb = np.asarray(out["after"].status), np.asarray(out["before"].status)
    ta, tb = np.asarray(out["after"].time), np.asarray(out["before"].time)
    both = (sa == 0) & (sb == 0)
    print(f"status differs on {int(np.sum(sa != sb))} lanes; strike time differs by > 1e-7 on "
          f"{int(np.sum(np.abs(ta - tb)[both] > 1e-7))} of {int(np.sum(both))} lanes that strike in both")
    print(f"machine: {jax.devices()[0].platform}, {len(jax.devices('cpu'))} CPU devices")


if __name__ == "__main__":
    main()
