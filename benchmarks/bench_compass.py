"""One stride of the compass gait (and, beside it, the simplest walker): gaitcycle against scipy DOP853.

Run:  .venv/bin/python benchmarks/bench_compass.py [--batch 10000] [--rounds 7]

For each model, in one process: one stride from its stable gait's post-impact state
(perturbed for the batch), by gaitcycle jit (single), gaitcycle jit+vmap (batch) and
scipy ``solve_ivp(method="DOP853")`` with the same two-phase event rule, all at
rtol 1e-10, atol 1e-12. Accuracy is max |x⁺ − x⁺_ref| against scipy at rtol 1e-13.
The scipy right-hand sides are scalar closed forms (math, no numpy arrays inside),
the fastest honest baseline; the compass one is the paper's (5), not the derived one.
The candidates are timed interleaved, round by round, and the best round is kept
(``--median`` for medians); the ratio is scipy time / gaitcycle time (> 1: gaitcycle faster).
At the same nominal tolerance scipy's DOP853 lands closer to the reference, so a
gaitcycle row at 100x tighter tolerance is printed too, for an accuracy-matched ratio.

First, a table of the vector field alone (``vector_field``): ns per batched evaluation
of the compass's field derived by autodiff, derived symbolically (the default,
``gaitcycle.mechanics.symbolic``) and written in closed form, and torso3's by both
derivations (``--field-only`` prints just this table).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

import gaitcycle as gc

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import compass_oracle  # noqa: E402
from oracles import simplest_lift, simplest_stride  # noqa: E402

RTOL, ATOL = 1e-10, 1e-12
MEDIAN = False
PSI = math.radians(2.87)
CO = compass_oracle.coefficients(**compass_oracle.DEFAULTS)


def compass_rhs(t, x):
    """The paper's (5) in scalars: M q̈ = −C q̇ − G with the 2×2 M inverted by Cramer's rule."""
    q1, q2, w1, w2 = x
    p1, p2, p3, p4, p5 = CO["p1"], CO["p2"], CO["p3"], CO["p4"], CO["p5"]
    c, s = math.cos(q1 - q2), math.sin(q1 - q2)
    r1 = p2 * s * w2 * w2 + p4 * math.sin(q1)
    r2 = -p2 * s * w1 * w1 - p5 * math.sin(q2)
    m12 = -p2 * c
    det = p1 * p3 - m12 * m12
    return [w1, w2, (p3 * r1 - m12 * r2) / det, (p1 * r2 - m12 * r1) / det]


def _cross(t, x):
    return x[1] - x[0]


def _strike(t, x):
    return x[0] + x[1] + 2 * PSI


_cross.terminal, _cross.direction = True, 1
_strike.terminal, _strike.direction = True, -1


def compass_scipy(x0, rtol=RTOL, atol=ATOL):
    s1 = solve_ivp(compass_rhs, (0, 10), x0, method="DOP853", rtol=rtol, atol=atol, events=_cross)
    t1, x1 = s1.t_events[0][0], s1.y_events[0][0]
    s2 = solve_ivp(compass_rhs, (t1, 10), x1, method="DOP853", rtol=rtol, atol=atol, events=_strike)
    return compass_oracle.reset(s2.y_events[0][0], CO)


def race(candidates, rounds):
    """Time each ``name: (fn, number)`` once per round, interleaved, so load bursts on a
    shared machine hit all alike; returns the best (or, with --median, the median) mean
    time per call for each name."""
    ts = {name: [] for name in candidates}
    for _ in range(rounds):
        for name, (fn, number) in candidates.items():
            t = time.perf_counter()
            for _ in range(number):
                fn()
            ts[name].append((time.perf_counter() - t) / number)
    pick = statistics.median if MEDIAN else min
    return {name: pick(v) for name, v in ts.items()}


def measure(name, model, p, x0, perturb, scipy_stride, scipy_ref, batch, rounds):
    x0 = np.asarray(x0, float)
    xj = jnp.asarray(x0)
    ref = scipy_ref(x0)
    integ = gc.Integrator(rtol=RTOL, atol=ATOL)
    # the same nominal tolerance is not the same accuracy: gaitcycle is also timed 100x tighter
    tight = gc.Integrator(rtol=RTOL / 100, atol=ATOL / 100, max_steps=16384)
    single = jax.jit(lambda x, p: gc.stride(model.system, x, p, integrator=integ))
    single_t = jax.jit(lambda x, p: gc.stride(model.system, x, p, integrator=tight))
    batched = jax.jit(jax.vmap(lambda x, p: gc.stride(model.system, x, p, integrator=integ), in_axes=(0, None)))
    rng = np.random.default_rng(0)
    xs = jnp.asarray(np.stack([perturb(rng) for _ in range(batch)]))

    t = time.perf_counter()
    out = jax.block_until_ready(single(xj, p))
    compile_single = time.perf_counter() - t
    out_t = jax.block_until_ready(single_t(xj, p))
    t = time.perf_counter()
    res = jax.block_until_ready(batched(xs, p))
    compile_batched = time.perf_counter() - t

    times = race(
        {
            "scipy": (lambda: scipy_stride(x0), 10),
            "single": (lambda: jax.block_until_ready(single(xj, p)), 50),
            "tight": (lambda: jax.block_until_ready(single_t(xj, p)), 50),
            "batch": (lambda: jax.block_until_ready(batched(xs, p)), 1),
        },
        rounds,
    )
    ok = np.asarray(res.status) == 0
    sample = np.flatnonzero(ok)[:5]
    err_batch = max(float(np.max(np.abs(np.asarray(res.x_plus[i]) - scipy_ref(np.asarray(xs[i]))))) for i in sample)
    return dict(
        name=name,
        t_scipy=times["scipy"], err_scipy=float(np.max(np.abs(scipy_stride(x0) - ref))),
        t_ours=times["single"], err_ours=float(np.max(np.abs(np.asarray(out.x_plus) - ref))),
        t_tight=times["tight"], err_tight=float(np.max(np.abs(np.asarray(out_t.x_plus) - ref))),
        t_batch=times["batch"] / batch, err_batch=err_batch,
        compile=(compile_single, compile_batched), strikes=ok.mean(),
    )


def compass_closed_form(x, p):
    """The paper's (5) in jnp, coefficients p1..p5 of (1) from the parameters: the closed form."""
    mH, m, a, b, l, g = (p[k] for k in ("hip_mass", "leg_mass", "a", "b", "leg_length", "gravity"))
    p1, p2, p3 = (mH + m) * l**2 + m * a**2, m * l * b, m * b**2
    p4, p5 = (mH * l + m * a + m * l) * g, m * b * g
    q1, q2, w1, w2 = x[0], x[1], x[2], x[3]
    c, s = jnp.cos(q1 - q2), jnp.sin(q1 - q2)
    r1 = p2 * s * w2 * w2 + p4 * jnp.sin(q1)
    r2 = -p2 * s * w1 * w1 - p5 * jnp.sin(q2)
    m12 = -p2 * c
    det = p1 * p3 - m12 * m12
    return jnp.stack([w1, w2, (p3 * r1 - m12 * r2) / det, (p1 * r2 - m12 * r1) / det])


def vector_field(batch, rounds):
    """ns per batched evaluation of ẋ = f(x, p): autodiff and symbolic derivations beside the
    closed form (compass), and autodiff beside symbolic (torso3's passive swing flow), one
    jit(vmap) over ``batch`` states each, timed interleaved; plus each kernel's first call
    (trace and compile; for the symbolic rows also the SymPy derivation, and for the first
    of them SymPy's import)."""
    import dataclasses
    import importlib

    cmod, tmod = (importlib.import_module(f"gaitcycle.models._{m}") for m in ("compass", "torso3"))

    rows = []
    for name, mod, extra in (("compass", cmod, {"closed form (5)": compass_closed_form}), ("torso3", tmod, {})):
        p = gc.get_model(name).make_params()
        n = mod.walker.n
        fields = {"autodiff": dataclasses.replace(mod.walker, derivation="autodiff").flow(),
                  "symbolic": dataclasses.replace(mod.walker, derivation="symbolic").flow(), **extra}
        rng = np.random.default_rng(1)
        xs = jnp.asarray(np.concatenate([0.3 * rng.standard_normal((batch, n)), rng.standard_normal((batch, n))], 1))
        fns, compile_s = {}, {}
        for label, f in fields.items():
            fn = jax.jit(jax.vmap(f, in_axes=(0, None)))
            t = time.perf_counter()
            jax.block_until_ready(fn(xs, p))
            compile_s[label] = time.perf_counter() - t
            fns[label] = fn
        ref = np.asarray(fns["autodiff"](xs, p))
        times = race({k: (lambda fn=fn: jax.block_until_ready(fn(xs, p)), 5) for k, fn in fns.items()}, rounds)
        for label in fns:
            err = float(np.max(np.abs(np.asarray(fns[label](xs, p)) - ref)))
            rows.append((name, label, times[label] / batch * 1e9, compile_s[label], err))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=10_000)
    ap.add_argument("--rounds", type=int, default=7, help="interleaved timing rounds")
    ap.add_argument("--no-simplest", action="store_true", help="skip the simplest walker's rows")
    ap.add_argument("--median", action="store_true", help="report medians of the rounds instead of the best")
    ap.add_argument("--field-batch", type=int, default=100_000, help="states per batched vector-field evaluation")
    ap.add_argument("--field-only", action="store_true", help="only the vector-field rows")
    args = ap.parse_args()
    global MEDIAN
    MEDIAN = args.median

    field = vector_field(args.field_batch, args.rounds)
    print(f"vector field ẋ = f(x, p), jit(vmap) over {args.field_batch} states; "
          "error = max |f - f_autodiff|")
    print(f"{'model':<10}{'derivation':<22}{'per evaluation':>16}{'1st call':>10}{'error':>11}")
    for name, label, ns, comp, err in field:
        print(f"{name:<10}{label:<22}{ns:>13.1f} ns{comp:>9.2f}s{err:>11.1e}")
    if args.field_only:
        return

    rows = []
    compass = gc.get_model("compass")
    pc = compass.make_params({"slope": PSI})
    zc = np.array([0.21689478039793, -1.08427652948967, -0.39727734650329])  # stable gait, tests/test_compass.py
    rows.append(measure(
        "compass", compass, pc, compass_oracle.lift(zc, PSI),
        lambda rng: compass_oracle.lift(zc * (1 + 0.01 * rng.standard_normal(3)), PSI),
        compass_scipy, lambda x: compass_scipy(x, 1e-13, 1e-15), args.batch, args.rounds,
    ))
    if not args.no_simplest:
        g = 0.009
        zs = np.array([0.2003109005, -0.1998324730])
        rows.append(measure(
            "simplest", gc.get_model("simplest"), gc.get_model("simplest").make_params({"slope": g}), simplest_lift(zs),
            lambda rng: simplest_lift(zs * (1 + 0.02 * rng.standard_normal(2))),
            lambda x: simplest_stride(x, g, rtol=RTOL, atol=ATOL)[0],
            lambda x: simplest_stride(x, g, rtol=1e-13, atol=1e-15)[0], args.batch, args.rounds,
        ))

    print(f"machine: {platform.machine()} {os.cpu_count()} cores, {platform.python_implementation()} "
          f"{platform.python_version()}, jax {jax.__version__} ({jax.devices()[0].platform})")
    print(f"one stride at rtol {RTOL:g}, atol {ATOL:g}; error = max |x+ - x+_ref| (ref: scipy rtol 1e-13); "
          f"ratio = scipy time / this time")
    print(f"{'model':<10}{'implementation':<30}{'per stride':>14}{'error':>11}{'ratio':>10}")
    for r in rows:
        print(f"{r['name']:<10}{'scipy solve_ivp DOP853':<30}{r['t_scipy'] * 1e6:>11.1f} µs{r['err_scipy']:>11.1e}{1.0:>9.2f}x")
        print(f"{'':<10}{'gaitcycle single (jit)':<30}{r['t_ours'] * 1e6:>11.1f} µs{r['err_ours']:>11.1e}"
              f"{r['t_scipy'] / r['t_ours']:>9.2f}x")
        print(f"{'':<10}{f'gaitcycle single, rtol {RTOL / 100:g}':<30}{r['t_tight'] * 1e6:>11.1f} µs{r['err_tight']:>11.1e}"
              f"{r['t_scipy'] / r['t_tight']:>9.2f}x")
        label = f"gaitcycle batch (vmap {args.batch})"
        print(f"{'':<10}{label:<30}{r['t_batch'] * 1e6:>11.1f} µs{r['err_batch']:>11.1e}"
              f"{r['t_scipy'] / r['t_batch']:>9.2f}x")
        print(f"{'':<10}compile: single {r['compile'][0]:.1f} s, batch {r['compile'][1]:.1f} s; "
              f"batch strikes {r['strikes'] * 100:.1f}%")


if __name__ == "__main__":
    main()
