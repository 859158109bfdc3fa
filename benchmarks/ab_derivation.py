"""A/B: the compass gait's equations by autodiff against the symbolic derivation (the model's default).

    .venv/bin/python benchmarks/ab_derivation.py [--n 10000] [--repeats 7] [--unroll]

Both systems are built from the same ``Walker`` of ``gaitcycle.models._compass`` (only
``derivation`` differs) with the model's guard and fall; on the same 2%-perturbed states of
the stable gait they run ``gc.stride_batch`` with ``LeanDOP853`` (one device), a single
stride and its Jacobian, timed round-robin in one process (medians), beside the numba floor.
The symbolic system's strides are compared with the autodiff one's (max |x+ diff|, |t diff|,
statuses), so that the speed-up is measured at equal answers. Issue 17's lever "smaller
graphs", taken for the compass model (its ``Walker(derivation="symbolic")``). ``--unroll``
adds both systems with ``LeanDOP853(unroll=True)`` (the 12 stages written out; the default,
None, decides by the traced field's size), and the scipy single stride for the single-stride
ratio.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import os
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import gaitcycle as gc

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numba_dop853 as floor  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--unroll", action="store_true", help="also LeanDOP853(unroll=True) for both systems")
    args = ap.parse_args()
    cm = importlib.import_module("gaitcycle.models._compass")
    m = gc.get_model("compass")
    p = m.make_params()
    sym, ad = (dataclasses.replace(cm.walker, derivation=d).system(cm.guard, fall=cm.fall)
               for d in ("symbolic", "autodiff"))
    systems = {"autodiff": (ad, gc.LeanDOP853()), "symbolic": (sym, gc.LeanDOP853())}
    if args.unroll:
        systems.update({"autodiff unroll": (ad, gc.LeanDOP853(unroll=True)),
                        "symbolic unroll": (sym, gc.LeanDOP853(unroll=True))})
    z = np.asarray(gc.find_gait(m, gait="stable").section_state)
    rng = np.random.default_rng(0)
    xs = jax.jit(jax.vmap(lambda z: m.section.lift(z, p)))(jnp.asarray(z * (1 + 0.02 * rng.standard_normal((args.n, z.size)))))
    x0 = xs[0]
    fns, res = {}, {}
    for k, (s, lean) in systems.items():
        fb = jax.jit(lambda xs, p, s=s, lean=lean: gc.stride_batch(s, xs, p, integrator=lean, devices=1))
        f1 = jax.jit(lambda x, p, s=s, lean=lean: gc.stride(s, x, p, integrator=lean).x_plus)
        fj = jax.jit(lambda x, p, s=s, lean=lean: gc.stride_jacobian(s, x, p, integrator=lean)[1])
        res[k] = fb(xs, p)
        f1(x0, p).block_until_ready()
        fj(x0, p).block_until_ready()
        fns[f"batch {k}"] = (lambda fb=fb: jax.block_until_ready(fb(xs, p).x_plus), 1)
        fns[f"single {k}"] = (lambda f1=f1: f1(x0, p).block_until_ready(), 20)
        fns[f"jac {k}"] = (lambda fj=fj: fj(x0, p).block_until_ready(), 20)
    xs_np = np.asarray(xs)
    fp = floor.compass_params(float(p["slope"]))
    fo, fst = np.empty((args.n, 5)), np.empty(args.n, np.int64)
    floor.compass_batch(xs_np, fp, 1e-10, 1e-12, 20.0, fo, fst)
    fns["batch numba floor"] = (lambda: floor.compass_batch(xs_np, fp, 1e-10, 1e-12, 20.0, fo, fst), 1)
    if args.unroll:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        import compass_oracle

        c = compass_oracle.coefficients(**compass_oracle.DEFAULTS)
        x0n = np.asarray(x0)
        fns["single scipy"] = (lambda: compass_oracle.stride(x0n, float(p["slope"]), c, 1e-10, 1e-12), 3)
    a = res["autodiff"]
    for k in systems:
        if k == "autodiff":
            continue
        b = res[k]
        both = (np.asarray(a.status) == 0) & (np.asarray(b.status) == 0)
        print(f"{k} vs autodiff on {args.n} strides: {int(np.sum(np.asarray(a.status) != np.asarray(b.status)))} statuses "
              f"differ; max |x+ diff| {np.max(np.abs(np.asarray(a.x_plus)[both] - np.asarray(b.x_plus)[both])):.1e}, "
              f"max |t diff| {np.max(np.abs(np.asarray(a.time)[both] - np.asarray(b.time)[both])):.1e}")
    ts = {k: [] for k in fns}
    for _ in range(args.repeats):
        for k, (fn, num) in fns.items():
            t = time.perf_counter()
            for _ in range(num):
                fn()
            ts[k].append((time.perf_counter() - t) / num)
    med = {k: statistics.median(v) for k, v in ts.items()}
    load = os.getloadavg()
    print(f"compass, lean, medians of {args.repeats} round-robin repeats; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    for k in systems:
        scipy = f"; {med['single scipy'] / med[f'single {k}']:.0f}x scipy" if "single scipy" in med else ""
        print(f"  {k:>15}: batched {med[f'batch {k}'] / args.n * 1e6:7.2f} µs/stride "
              f"({med[f'batch {k}'] / med['batch numba floor']:.2f}x numba floor), single {med[f'single {k}'] * 1e6:8.1f} µs, "
              f"Jacobian {med[f'jac {k}'] * 1e6:8.1f} µs ({med[f'jac {k}'] / med[f'single {k}']:.2f} strides){scipy}")
    print(f"  numba floor: batched {med['batch numba floor'] / args.n * 1e6:.2f} µs/stride")


if __name__ == "__main__":
    main()
