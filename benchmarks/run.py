"""The benchmark suite: one command, one table.

    .venv/bin/python benchmarks/run.py [--quick] [--repeats 5] [--cli]
    .venv/bin/python benchmarks/run.py --latency [--skip-reproduce] [--serve]
    .venv/bin/python benchmarks/run.py --sensitivity [--walkers simplest,compass]
    .venv/bin/python benchmarks/run.py --domains
    .venv/bin/python benchmarks/run.py --integrators [--walkers simplest,compass,torso3]

For the simplest walker (slope 0.009, long gait) and the compass gait (slope 2.87 deg,
stable gait), at rtol 1e-10, atol 1e-12, it times one stride (single, batched over 1e4
and 1e5 states 2% around the gait), the exact Jacobian, ``find_gait`` from a 10%
perturbed guess, a 200-point continuation (simplest walker), a full sensitivity table against one
``find_gait`` (as a ratio; ``--sensitivity`` for these rows alone) and compile times, for

- scipy ``solve_ivp(method="DOP853")`` with events (what users run without gaitcycle);
- the compiled floor: a hand-written numba DOP853 with dense-output events
  (benchmarks/numba_dop853.py; the batch is spread over all cores with ``prange``);
- the plain C floor (benchmarks/c_floor.py): the model's own flow, guards, fall and reset
  through SymPy's C printer, the lean path's step control and event rule, compiled here with
  ``gcc -O3 -march=native -fopenmp`` (2 threads); skipped with a notice without a compiler.
  Its batch is checked lane by lane against gaitcycle's refilled lean batch (statuses equal,
  x+ and strike time within 1e-9) before it is timed; batched rows give their ratio to the
  faster of the two floors;
- gaitcycle's diffrax path (``Integrator()``, diffrax Dopri8), also at rtol 1e-11,
  where it reaches the accuracy the DOP853 codes reach at 1e-10;
- gaitcycle's lean path (``LeanDOP853()``, hybrid/lean.py), batched both as
  ``vmap(stride)`` and as ``stride_batch`` (1024 lanes, each refilled as its stride ends),
  on one CPU device and split over all of them (gaitcycle makes one per core).

Where JAX sees a GPU (its CUDA build), the batched lean path also runs there on 1e5 and
1e6 states, reported as strides per minute beside the same batch on all CPU devices.

Beside every timing is the accuracy reached: max |x+ - x+_ref| over the stride's end
state (for batches, over sampled strike lanes), the reference being scipy at rtol 1e-13.
The implementations are timed round-robin in one process (medians of the repeats), so
that the load of a shared machine falls on all of them alike; compare the ratios.

``--latency`` instead times the CLI as a user meets it (issue 17): each call of the
issue's table in a fresh process, once with an empty kernel cache (cold: a new
``GAITCYCLE_CACHE`` directory) and once more with the cache that first run left (warm),
printed beside the issue's targets with met / not met. With ``--serve``, each call is then
run twice more from fresh processes, handed to a ``gaitcycle serve`` started on that warm cache
(the first loads the call's kernels into the server; the second is what a session of calls meets).
"""

from __future__ import annotations

import argparse
import importlib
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

import gaitcycle as gc
from gaitcycle.hybrid.lean import LeanDOP853

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE))
import compass_oracle  # noqa: E402
try:  # the compiled floor; --latency runs without numba
    import numba_dop853 as floor  # noqa: E402
except ImportError as _no_numba:
    floor, _NUMBA_MISSING = None, _no_numba
from oracles import simplest_stride  # noqa: E402
import c_floor  # noqa: E402  (the plain C floor: generated from the model, compiled here with gcc)

C_AGREE = 1e-9  # the C floor must match gaitcycle's lean strides (x+ and strike time) to this, or no timing

RTOL, ATOL = 1e-10, 1e-12
ROWS: list[tuple[str, str, str, str, str, str]] = []


def row(walker, what, impl, t, err="", note=""):
    if isinstance(t, float):
        t = _fmt_time(t)
    if isinstance(err, float):
        err = f"{err:.1e}"
    ROWS.append((walker, what, impl, t, err, note))


def _fmt_time(s):
    if not math.isfinite(s):
        return "-"
    if s < 1e-3:
        return f"{s * 1e6:.2f} µs"
    if s < 1:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def round_robin(fns: dict, repeats: int, number: dict | int = 1) -> dict:
    """Median seconds per call of each function, timed in turn so that load hits all alike."""
    ts = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            n = number[k] if isinstance(number, dict) else number
            t = time.perf_counter()
            for _ in range(n):
                fn()
            ts[k].append((time.perf_counter() - t) / n)
    return {k: statistics.median(v) for k, v in ts.items()}


def timed(fn):
    t = time.perf_counter()
    out = fn()
    jax.block_until_ready(out)
    return out, time.perf_counter() - t


class Walker:
    """One benchmark case: model, parameters, gait state, references, floor."""

    def __init__(self, name):
        self.name = name
        if name == "simplest":
            self.model = gc.models.simplest
            self.p = self.model.make_params({"slope": 0.009})
            self.z = np.asarray(gc.find_gait(self.model, gait="long", params={"slope": 0.009}).section_state)
            self.ref = lambda x, rtol=1e-13, atol=1e-15: simplest_stride(np.asarray(x), 0.009, rtol, atol)[0]
            self.fparams = floor.simplest_params(0.009)
            self.fstride, self.fbatch = floor.simplest_stride, floor.simplest_batch
        else:
            self.model = gc.models.compass
            self.p = self.model.make_params()
            psi = float(self.p["slope"])
            self.z = np.asarray(gc.find_gait(self.model, gait="stable").section_state)
            c = compass_oracle.coefficients(**compass_oracle.DEFAULTS)
            self.ref = lambda x, rtol=1e-13, atol=1e-14: compass_oracle.stride(np.asarray(x), psi, c, rtol, atol)[0]
            self.fparams = floor.compass_params(psi)
            self.fstride, self.fbatch = floor.compass_stride, floor.compass_batch
        self.lift = jax.jit(jax.vmap(lambda z, p: self.model.section.lift(z, p), in_axes=(0, None)))
        self.x0 = np.asarray(self.model.section.lift(jnp.asarray(self.z), self.p))
        self.cfloor, self.cparams, self.c_notice = None, c_floor.flat_params(self.model, self.p), ""
        try:
            t = time.perf_counter()
            self.cfloor = c_floor.build(self.model)
            self.c_build = time.perf_counter() - t
        except c_floor.CompilerMissing as e:
            self.c_notice = f"C floor skipped: {e}"
            print(f"benchmarks/run.py: {self.c_notice}", file=sys.stderr)

    def states(self, n, spread=0.02, seed=0):
        rng = np.random.default_rng(seed)
        return self.lift(jnp.asarray(self.z * (1 + spread * rng.standard_normal((n, self.z.size)))), self.p)

    def batch_error(self, xs, res):
        """max |x+ - x+_ref| over six strike lanes spread through a batch result."""
        st = np.asarray(res.status)
        sample = np.flatnonzero(st == 0)[:: max(1, int(np.sum(st == 0)) // 6)][:6]
        return max(float(np.max(np.abs(np.asarray(res.x_plus[i]) - self.ref(xs[i])))) for i in sample)

    def reset_floor(self, out):
        """x+ from the floor's pre-impact state (the model's own reset, outside the timing)."""
        return np.asarray(self.model.system.reset(jnp.asarray(out[1:]), self.p))


def bench_walker(W: Walker, args):
    name, sys_, p, x0 = W.name, W.model.system, W.p, W.x0
    ref = W.ref(x0)
    reps = args.repeats

    # -- single stride ------------------------------------------------------------
    out = np.empty(1 + x0.size)
    W.fstride(x0, W.fparams, RTOL, ATOL, 20.0, out)  # numba compile
    err_floor = float(np.max(np.abs(W.reset_floor(out) - ref)))
    err_scipy = float(np.max(np.abs(W.ref(x0, RTOL, ATOL) - ref)))
    integs = {"diffrax": gc.Integrator(), "diffrax rtol 1e-11": gc.Integrator(rtol=1e-11, atol=1e-13), "lean": LeanDOP853()}
    singles, compiles, errs = {}, {}, {}
    for k, integ in integs.items():
        f = jax.jit(lambda x, p, integ=integ: gc.stride(sys_, x, p, integrator=integ).x_plus)
        res, compiles[k] = timed(lambda f=f: f(x0, p))
        errs[k] = float(np.max(np.abs(np.asarray(res) - ref)))
        singles[k] = lambda f=f: f(x0, p).block_until_ready()
    fns = {"scipy": lambda: W.ref(x0, RTOL, ATOL), "floor": lambda: W.fstride(x0, W.fparams, RTOL, ATOL, 20.0, out), **singles}
    number = {"scipy": 5, "floor": 200, "c": 200, **{k: 30 for k in singles}}
    if W.cfloor is not None:
        cout = np.empty(1 + 2 * x0.size)
        err_c = float(np.max(np.abs(W.cfloor.stride(x0, W.cparams, RTOL, ATOL, 20.0, out=cout)[2] - ref)))
        fns["c"] = lambda: W.cfloor.stride(x0, W.cparams, RTOL, ATOL, 20.0, out=cout)
    t = round_robin(fns, reps, number)
    row(name, "single stride", "scipy solve_ivp DOP853", t["scipy"], err_scipy, "1.0x (baseline)")
    row(name, "single stride", "numba DOP853 (floor)", t["floor"], err_floor, f"{t['scipy'] / t['floor']:.0f}x scipy")
    if W.cfloor is not None:
        row(name, "single stride", "C DOP853 (floor)", t["c"], err_c,
            f"{t['scipy'] / t['c']:.0f}x scipy; generated and compiled in {W.c_build:.1f} s")
    else:
        row(name, "single stride", "C DOP853 (floor)", "-", "", W.c_notice)
    for k in integs:
        row(name, "single stride", f"gaitcycle {k}", t[k], errs[k], f"{t['scipy'] / t[k]:.0f}x scipy")

    # -- batched ----------------------------------------------------------------------
    sizes = (10_000,) if args.quick else (10_000, 100_000)
    lean_ref = {}
    for n in sizes:
        xs = W.states(n)
        xs_np = np.asarray(xs)
        fout, fst = np.empty((n, 1 + x0.size)), np.empty(n, np.int64)
        W.fbatch(xs_np[:8], W.fparams, RTOL, ATOL, 20.0, fout[:8], fst[:8])  # compile
        fns = {"floor": lambda: W.fbatch(xs_np, W.fparams, RTOL, ATOL, 20.0, fout, fst)}
        errs_b, comp_b, strikes = {}, {}, {}
        refill = ("lean refill", f"lean refill, {len(jax.devices('cpu'))} devices")
        which = ("diffrax", "lean", *refill) if n <= 10_000 or args.full else ("lean", *refill)
        for k in which:
            integ = integs[k.split()[0]]
            if k.startswith("lean refill"):  # gc.stride_batch: lanes refilled from the queue as strides end
                dev = None if "devices" in k else 1  # None: one shard per CPU device (one per core)
                f = jax.jit(lambda xs, p, integ=integ, dev=dev: gc.stride_batch(sys_, xs, p, integrator=integ, devices=dev))
            else:
                f = jax.jit(jax.vmap(lambda x, p, integ=integ: gc.stride(sys_, x, p, integrator=integ), in_axes=(0, None)))
            res, comp_b[k] = timed(lambda f=f: f(xs, p))
            if k == "lean refill":
                lean_ref[n] = dict(status=np.asarray(res.status), x_plus=np.asarray(res.x_plus), time=np.asarray(res.time))
            strikes[k] = float(np.mean(np.asarray(res.status) == 0))
            errs_b[k] = W.batch_error(xs_np, res)
            fns[k] = lambda f=f: jax.block_until_ready(f(xs, p).x_plus)
        c_check = None
        if W.cfloor is not None:  # the C floor against gaitcycle's refilled lean batch, lane by lane
            cbuf, cst = np.empty((n, 1 + 2 * x0.size)), np.empty(n, np.int32)
            c_t, _, c_xp, _ = W.cfloor.batch(xs_np, W.cparams, RTOL, ATOL, 20.0, threads=2, out=cbuf, status=cst)
            g = lean_ref[n]
            both = (cst == 0) & (g["status"] == 0)
            c_check = dict(status=int(np.sum(cst != g["status"])), dx=float(np.max(np.abs(c_xp[both] - g["x_plus"][both]))),
                           dt=float(np.max(np.abs(c_t[both] - g["time"][both]))), strikes=float(np.mean(cst == 0)))
            c_check["ok"] = c_check["status"] == 0 and max(c_check["dx"], c_check["dt"]) <= C_AGREE
            print(f"C floor vs gaitcycle lean refill, {name}, {n} strides: {c_check['status']} lanes differ in status; "
                  f"max |x+ diff| {c_check['dx']:.1e}, max |t diff| {c_check['dt']:.1e} over {int(both.sum())} strikes "
                  f"({'agrees' if c_check['ok'] else 'DISAGREES'}, bound {C_AGREE:g})", file=sys.stderr, flush=True)
            if c_check["ok"]:
                fns["c"] = lambda: W.cfloor.batch(xs_np, W.cparams, RTOL, ATOL, 20.0, threads=2, out=cbuf, status=cst)
            sample = np.flatnonzero(cst == 0)[:6]
            c_check["err"] = max(float(np.max(np.abs(c_xp[i] - W.ref(xs_np[i])))) for i in sample)
        fns["floor"]()
        sample = np.flatnonzero(fst == 0)[:6]
        err_fb = max(float(np.max(np.abs(W.reset_floor(fout[i]) - W.ref(xs_np[i])))) for i in sample)
        t = round_robin(fns, max(2, reps // 2))
        best = min(t["floor"], t.get("c", math.inf))
        label = f"batched 1e{int(round(math.log10(n)))}"
        row(name, label, f"numba DOP853 (floor, {os.cpu_count()} cores)", t["floor"] / n, err_fb,
            f"{t['floor'] / best:.2f}x faster floor; {float(np.mean(fst == 0)) * 100:.0f}% strikes")
        if c_check is None:
            row(name, label, "C DOP853 (floor, 2 threads)", "-", "", W.c_notice)
        elif not c_check["ok"]:
            row(name, label, "C DOP853 (floor, 2 threads)", "-", c_check["err"],
                f"not timed: disagrees with gaitcycle ({c_check['status']} statuses, |dx+| {c_check['dx']:.1e}, "
                f"|dt| {c_check['dt']:.1e})")
        else:
            row(name, label, "C DOP853 (floor, 2 threads)", t["c"] / n, c_check["err"],
                f"{t['c'] / best:.2f}x faster floor; agrees with lean refill to {max(c_check['dx'], c_check['dt']):.1e}")
        for k in which:
            row(name, label, f"gaitcycle {k}" + ("" if "refill" in k else " (vmap)"), t[k] / n, errs_b[k],
                f"{t[k] / best:.2f}x faster floor; compile {comp_b[k]:.1f} s")

    # -- Jacobian ------------------------------------------------------------------------
    jt = {}
    for k in ("diffrax", "lean"):
        integ = integs[k]
        f = jax.jit(lambda x, p, integ=integ: gc.stride_jacobian(sys_, x, p, integrator=integ)[1])
        _, c = timed(lambda f=f: f(x0, p))
        jt[k] = (lambda f=f: f(x0, p).block_until_ready(), c)
    t = round_robin({**{k: v[0] for k, v in jt.items()}, **{"s_" + k: singles[k] for k in jt}}, reps, 20)
    for k in jt:
        row(name, "Jacobian (jacfwd)", f"gaitcycle {k}", t[k], "", f"{t[k] / t['s_' + k]:.2f} strides; compile {jt[k][1]:.1f} s")

    # -- find_gait from a 10% perturbed guess --------------------------------------------
    guess = np.asarray(W.model.section.lift(jnp.asarray(W.z * 1.1), p))
    params = {k: float(v) for k, v in p.items()}
    g_ref = None
    fg = {}
    for k in ("diffrax", "lean"):
        integ = integs[k]
        call = lambda integ=integ: gc.find_gait(W.model, guess, params=params, integrator=integ)  # noqa: E731
        g, c = timed(call)
        g_ref = g_ref if g_ref is not None else g
        fg[k] = (call, c, g)
    t = round_robin({k: v[0] for k, v in fg.items()}, reps, 3)
    for k, (_, c, g) in fg.items():
        row(name, "find_gait, 10% guess", f"gaitcycle {k}", t[k], f"{np.max(np.abs(g.state - g_ref.state)):.1e}",
            f"{g.iterations} Newton steps; first call {c:.1f} s")
    for k in integs:
        row(name, "compile, single stride", f"gaitcycle {k}", compiles[k], "", "")


def bench_field(args):
    """ns per batched evaluation of the vector field: the compass's and torso3's by autodiff and by
    symbolic derivation (and the compass's closed form), jit(vmap) over 1e5 states
    (``bench_compass.vector_field``), and beside them the C floor's generated field (2 threads)
    on the same states. Issue 17's target: the compass's field <= 60 ns."""
    from bench_compass import vector_field

    batch = 100_000
    for name, label, ns, comp, err in vector_field(batch, max(3, args.repeats)):
        row(name, "vector field, batched 1e5", f"gaitcycle {label}", f"{ns:.1f} ns", err,
            f"first call {comp:.2f} s" + ("; target <= 60 ns" if name == "compass" and label == "symbolic" else ""))
    for name in ("compass", "torso3"):
        m = gc.get_model(name)
        try:
            cf = c_floor.build(m)
        except c_floor.CompilerMissing as e:
            row(name, "vector field, batched 1e5", "C (generated)", "-", "", f"skipped: {e}")
            continue
        except Exception as e:  # a model the generator cannot read: say so, keep the table
            row(name, "vector field, batched 1e5", "C (generated)", "-", "", f"not generated: {type(e).__name__}: {e}")
            continue
        p = m.make_params()
        n = len(m.system.state_names)
        rng = np.random.default_rng(1)
        xs = np.concatenate([0.3 * rng.standard_normal((batch, n // 2)), rng.standard_normal((batch, n - n // 2))], 1)
        ref = np.asarray(jax.jit(jax.vmap(m.system.flow, in_axes=(0, None)))(jnp.asarray(xs), p))
        prm, buf = c_floor.flat_params(m, p), np.empty_like(xs)
        err = float(np.max(np.abs(cf.rhs_batch(xs, prm, out=buf) - ref)))
        t = round_robin({"c": lambda: cf.rhs_batch(xs, prm, out=buf)}, max(3, args.repeats), 5)["c"]
        row(name, "vector field, batched 1e5", "C (generated, 2 threads)", f"{t / batch * 1e9:.1f} ns", err,
            "the model's own field through SymPy's C printer")


def bench_integrators(args):
    """``gc.Integrator()`` (diffrax Dopri8) against ``gc.LeanDOP853()`` per model, for issue 17's
    choice of the default integrator: a stride from the default gait's state, its Jacobian, and
    ``find_gait`` from the catalogued guess, each jit-compiled once (first call reported apart),
    then timed round-robin; and how far the two gaits lie apart (state, multipliers), with each
    gait's own fixed-point residual |P(x*) - x*| measured by a third integrator, diffrax at
    rtol 1e-12, atol 1e-14 (independent of both step sequences)."""
    tight = gc.Integrator(rtol=1e-12, atol=1e-14)
    for name in args.walkers.split(","):
        if name == "none":
            continue
        m = gc.get_model(name)
        sys_, p = m.system, m.make_params()
        integs = {"diffrax": gc.Integrator(), "lean": gc.LeanDOP853()}
        fns, first, gaits = {}, {}, {}
        for k, integ in integs.items():
            g, first[f"find {k}"] = timed(lambda integ=integ: gc.find_gait(m, integrator=integ))
            gaits[k] = g
        x0 = np.asarray(gaits["diffrax"].state)
        for k, integ in integs.items():
            fs = jax.jit(lambda x, p, integ=integ: gc.stride(sys_, x, p, integrator=integ).x_plus)
            fj = jax.jit(lambda x, p, integ=integ: gc.stride_jacobian(sys_, x, p, integrator=integ)[1])
            _, first[f"stride {k}"] = timed(lambda f=fs: f(x0, p))
            _, first[f"jac {k}"] = timed(lambda f=fj: f(x0, p))
            fns[f"stride {k}"] = lambda f=fs: f(x0, p).block_until_ready()
            fns[f"jac {k}"] = lambda f=fj: f(x0, p).block_until_ready()
            fns[f"find {k}"] = lambda integ=integ: gc.find_gait(m, integrator=integ)
        number = {k: (1 if k.startswith("find") else 10) for k in fns}
        t = round_robin(fns, max(3, args.repeats), number)
        ftight = jax.jit(lambda x, p: gc.stride(sys_, x, p, integrator=tight).x_plus)
        resid = {k: float(np.max(np.abs(np.asarray(ftight(jnp.asarray(g.state), p)) - g.state))) for k, g in gaits.items()}
        dz = float(np.max(np.abs(gaits["lean"].state - gaits["diffrax"].state)))
        mults = {k: np.sort_complex(np.asarray(g.multipliers)) for k, g in gaits.items()}
        dmu = float(np.max(np.abs(mults["lean"] - mults["diffrax"]))) if mults["lean"].shape == mults["diffrax"].shape else math.nan
        for k in integs:
            row(name, "stride (integrator choice)", f"gaitcycle {k}", t[f"stride {k}"], "",
                f"{t[f'stride {k}'] / t['stride diffrax']:.2f}x diffrax; first call {first[f'stride {k}']:.1f} s")
            row(name, "Jacobian (integrator choice)", f"gaitcycle {k}", t[f"jac {k}"], "",
                f"{t[f'jac {k}'] / t[f'stride {k}']:.2f} strides; {t[f'jac {k}'] / t['jac diffrax']:.2f}x diffrax; "
                f"first call {first[f'jac {k}']:.1f} s")
            row(name, "find_gait (integrator choice)", f"gaitcycle {k}", t[f"find {k}"], f"{resid[k]:.1e}",
                f"{t[f'find {k}'] / t['find diffrax']:.2f}x diffrax; first call {first[f'find {k}']:.1f} s; "
                f"{gaits[k].iterations} Newton steps; error = |P(x*) - x*| at rtol 1e-12")
        row(name, "gait agreement", "lean vs diffrax", "", f"{dz:.1e}", f"max |x*_lean - x*_diffrax|; multipliers differ by {dmu:.1e}")


def bench_continuation(args):
    from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, continuation

    opts = ContinuationOptions(p_min=1e-4, p_max=0.0185, ds=1.5e-4, ds_max=1.5e-4, max_points=200)
    for k, integ in (("diffrax", gc.Integrator()), ("lean", LeanDOP853())):
        prob = GaitProblem(gc.models.simplest, "slope", params={"slope": 0.009}, integrator=integ)
        br, c = timed(lambda prob=prob: continuation(prob, PseudoArclength(), opts))
        ts = []
        for _ in range(max(1, args.repeats // 2)):
            t = time.perf_counter()
            br = continuation(prob, PseudoArclength(), opts)
            ts.append(time.perf_counter() - t)
        npts = len(np.asarray(br.param)) if hasattr(br, "param") else opts.max_points
        row("simplest", f"continuation, {npts} points", f"gaitcycle {k}", statistics.median(ts), "",
            f"first call {c:.1f} s")


def bench_sensitivity(args):
    """A full sensitivity table of each walker's default gait (``gc.sensitivity`` with respect to
    every parameter) against one ``find_gait`` from the catalogued guess, timed round-robin after
    both compiled once: the ratio is issue 19's measure (at most 3). ``bench_sensitivity.py``
    gives the longer table (a guess 1e-3 off, one name)."""
    for name in args.walkers.split(","):
        if name == "none":
            continue
        m = gc.get_model(name)
        names = tuple(q.name for q in m.params)
        g, c_find = timed(lambda m=m: gc.find_gait(m))
        _, c_sens = timed(lambda m=m, g=g: gc.sensitivity(g, wrt=names, model=m))
        t = round_robin({"find": lambda m=m: gc.find_gait(m),
                         "sens": lambda m=m, g=g: gc.sensitivity(g, wrt=names, model=m)}, args.repeats)
        row(name, f"sensitivity table, {len(names)} parameter{'s' if len(names) > 1 else ''}", "gaitcycle", t["sens"], "",
            f"{t['sens'] / t['find']:.2f}x one find_gait ({_fmt_time(t['find'])}); first calls {c_sens:.1f} s / {c_find:.1f} s")


def _domains_alone(system):
    """Each domain of ``system`` as a one-domain system of its own (its flow to its guard, then its reset)."""
    return [gc.HybridSystem(flow=d.flow, guard=d.guard, reset=d.jump, fall=d.fall, state_names=d.state_names)
            for d in system.domains]


def bench_domains(args):
    """Issue 16's measure: a multi-domain stride against the sum of its domains' flows, each
    domain batched alone from the states that enter it, and the one-domain compass gait against
    the same physics in two domains (``MultiDomainSystem.by_phases``). ``stride_batch`` with
    ``LeanDOP853``, 1e4 states 2% around each gait, timed round-robin; target: at most 1.10x."""
    from gaitcycle.hybrid.system import MultiDomainSystem

    n = 10_000
    lean = LeanDOP853()
    cases = []
    for name in ("compass", "kneed", "slip"):
        if name not in {i.name for i in gc.models.describe_models()}:
            continue  # not built in (yet)
        m = gc.get_model(name)
        g = gc.find_gait(m)
        p = m.make_params()
        rng = np.random.default_rng(0)
        z = np.asarray(g.section_state) * (1.0 + 0.02 * rng.standard_normal((n, len(g.section_state))))
        xs = jax.jit(jax.vmap(lambda z, m=m, p=p: m.section.lift(z, p)))(jnp.asarray(z))
        one = m.system if name == "compass" else None
        cases.append((name, one, MultiDomainSystem.by_phases(one) if one is not None else m.system, p, xs))
    for name, one, multi, p, xs in cases:
        run = lambda sys_: jax.jit(lambda xs, p: gc.stride_batch(sys_, xs, p, integrator=lean))  # noqa: E731
        f_multi = run(multi)
        res = f_multi(xs, p)
        ok = np.asarray(res.status) == 0
        xs = xs[np.flatnonzero(ok)]
        entries, y = [], xs
        alone = _domains_alone(multi)
        for d in alone:  # the states that enter each domain, domain by domain
            entries.append(y)
            y = run(d)(y, p).x_plus
        fns = {"multi": lambda: jax.block_until_ready(f_multi(xs, p).x_plus)}
        for j, d in enumerate(alone):
            f = run(d)
            f(entries[j], p)
            fns[f"d{j}"] = lambda f=f, e=entries[j]: jax.block_until_ready(f(e, p).x_plus)
        if one is not None:
            f_one = run(one)
            f_one(xs, p)
            fns["one"] = lambda: jax.block_until_ready(f_one(xs, p).x_plus)
        t = round_robin(fns, max(3, args.repeats))
        total = sum(t[f"d{j}"] for j in range(len(alone)))
        m = len(xs)
        row(name, f"{len(alone)}-domain stride, batch {m}", "gaitcycle lean refill", t["multi"] / m, "",
            f"{t['multi'] / total:.3f}x the sum of its domains alone ({_fmt_time(total / m)})")
        if one is not None:
            row(name, f"{len(alone)}-domain stride, batch {m}", "gaitcycle lean refill, one domain", t["one"] / m, "",
                f"the {len(alone)}-domain stride is {t['multi'] / t['one']:.3f}x this")


def bench_gpu(args):
    """Strides per minute on a GPU (JAX's CUDA build), beside the same batch on the CPU."""
    try:
        gpus = [d for d in jax.devices() if d.platform != "cpu"]
    except RuntimeError:
        gpus = []
    if not gpus:
        row("simplest", "GPU batched", "-", "-", "", f"no GPU in this JAX ({jax.default_backend()} backend)")
        return
    W = Walker("simplest")
    sys_, gpu = W.model.system, gpus[0]
    p_gpu = jax.device_put(W.p, gpu)
    for n in (100_000, 1_000_000):
        xs = W.states(n)
        xs_gpu = jax.device_put(xs, gpu)
        cases = {
            "lean (vmap)": jax.jit(jax.vmap(lambda x, p: gc.stride(sys_, x, p, integrator=LeanDOP853()), in_axes=(0, None))),
            "lean refill": jax.jit(lambda xs, p: gc.stride_batch(sys_, xs, p, integrator=LeanDOP853(), lanes=min(n, 1 << 16))),
        }
        for k, f in cases.items():
            res, comp = timed(lambda f=f: f(xs_gpu, p_gpu))
            err = W.batch_error(np.asarray(xs), res)
            t = round_robin({k: lambda f=f: jax.block_until_ready(f(xs_gpu, p_gpu).x_plus)}, max(2, args.repeats // 2))[k]
            row("simplest", f"GPU batched 1e{int(round(math.log10(n)))}", f"gaitcycle {k}, {gpu.device_kind}", t / n, err,
                f"{60 * n / t:.2e} strides/min; compile {comp:.1f} s")
        cpu = jax.jit(lambda xs, p: gc.stride_batch(sys_, xs, p, integrator=LeanDOP853(), devices=None).x_plus)
        cpu(xs, W.p).block_until_ready()
        t = round_robin({"cpu": lambda: cpu(xs, W.p).block_until_ready()}, 2)["cpu"]
        row("simplest", f"GPU batched 1e{int(round(math.log10(n)))}", "gaitcycle lean refill, all CPU devices", t / n, "",
            f"{60 * n / t:.2e} strides/min (the CPU beside it)")


def bench_cli():
    from bench_stride import cli_call_times  # benchmarks/ is on sys.path when run as a script

    ts = cli_call_times()
    row("simplest", "CLI `gaitcycle cycle`", "cold cache / warm", f"{ts[0]:.1f} s / {ts[1]:.1f} s", "", "")


# (label, arguments, cold target s, warm target s, the call that warms the cache first or None).
# The targets are issue 17's: start-up <= 0.3 s, a warm call <= 1.5 s, and each cold call's own.
WARM = 1.5
LATENCY_CALLS = [
    ("gaitcycle --help", ["--help"], 0.3, 0.3, None),
    ("gaitcycle --version", ["--version"], 0.3, 0.3, None),
    ("gaitcycle models", ["models"], 0.3, 0.3, None),
    ("cycle simplest --json", ["cycle", "simplest", "--json"], 5.0, WARM, None),
    ("  then --max-iter 25 (a changed value)", ["cycle", "simplest", "--json", "--max-iter", "25"], WARM, WARM,
     ["cycle", "simplest", "--json"]),
    ("cycle compass", ["cycle", "compass"], 6.0, WARM, None),
    ("gaits compass", ["gaits", "compass"], 10.0, WARM, None),
    ("continue simplest (0.009 -> 0.02)", ["continue", "simplest", "--param", "slope", "--from", "0.009", "--to", "0.02"],
     10.0, WARM, None),
    ("orbit-diagram simplest (8 values)", ["orbit-diagram", "simplest", "--param", "slope", "--range", "0.009", "0.012",
                                           "--n", "8", "--transient", "50", "--keep", "8"], 10.0, WARM, None),
    ("animate simplest --steps 6", ["animate", "simplest", "--steps", "6", "--out", "walk.gif"], 10.0, WARM, None),
    ("report simplest", ["report", "simplest", "--out", "report.html"], 10.0, WARM, None),
    ("vhc compass", ["vhc", "compass"], 20.0, WARM, None),
    ("melnikov", ["melnikov"], 20.0, WARM, None),
    ("cycle torso3", ["cycle", "torso3"], 30.0, WARM, None),
    ("reproduce all", ["reproduce", "all", "--out", "reproduction"], 180.0, 45.0, None),
]


def _cli() -> list[str]:
    """The installed ``gaitcycle`` script beside this Python (what a user runs), else ``-m gaitcycle``."""
    script = Path(sys.executable).with_name("gaitcycle")
    return [str(script)] if script.exists() else [sys.executable, "-m", "gaitcycle"]


def _user_env(cache) -> dict:
    """This process's environment as a user's shell has it, on the given kernel cache: without
    ``PYTHONDONTWRITEBYTECODE``, which some sandboxes set and users do not (with it, every call
    compiles gaitcycle's modules from source again: 50-90 ms of each call on a 2-core machine)."""
    env = {**os.environ, "GAITCYCLE_CACHE": str(cache)}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _time_call(args, cache, workdir, timeout) -> tuple[float, int]:
    import subprocess

    env = _user_env(cache)
    t = time.perf_counter()
    try:
        rc = subprocess.run(_cli() + args, cwd=workdir, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, timeout=timeout).returncode
    except subprocess.TimeoutExpired:
        rc = -1
    return time.perf_counter() - t, rc


def _time_served(args_, cache, workdir, timeout) -> tuple[float, float, int]:
    """The call handed to a `gaitcycle serve` on the same cache: its first and second time (the
    first loads its kernels into the server), and the second's exit code (-2: not served)."""
    import signal
    import subprocess

    env = _user_env(cache)
    env.pop("GAITCYCLE_SERVE", None)
    log = Path(workdir) / "serve.log"
    server = subprocess.Popen(_cli() + ["serve", "--idle", "10"], env=env, stdout=subprocess.DEVNULL,
                              stderr=open(log, "wb"))
    try:
        deadline = time.monotonic() + 300
        while "ready" not in log.read_text(errors="replace"):
            if server.poll() is not None or time.monotonic() > deadline:
                return float("nan"), float("nan"), -2
            time.sleep(0.1)
        first, _ = _time_call(args_, cache, workdir, timeout)
        second, rc = _time_call(args_, cache, workdir, timeout)
        served = log.read_text(errors="replace").count(f"`gaitcycle {' '.join(args_)}` exit")
        return first, second, rc if served == 2 else -2
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=60)
        except subprocess.TimeoutExpired:
            server.kill()


def bench_latency(args) -> None:
    """Each call in fresh processes: cold (empty cache), then warm (the cache it left), then
    handed to a `gaitcycle serve` on that cache (``--serve``)."""
    import shutil
    import tempfile

    rows = []
    for label, call, t_cold, t_warm, before in LATENCY_CALLS:
        if args.skip_reproduce and call[0] == "reproduce":
            continue
        if args.only and not any(o in label for o in args.only.split(",")):
            continue
        root = Path(tempfile.mkdtemp(prefix="gaitcycle-latency-"))
        cache, work = root / "cache", root / "work"
        cache.mkdir()
        work.mkdir()
        try:
            if before is not None:
                _time_call(before, cache, work, args.timeout)
            cold, rc_c = _time_call(call, cache, work, args.timeout)
            warm, rc_w = _time_call(call, cache, work, args.timeout)
            served = _time_served(call, cache, work, args.timeout) if args.serve else None
        finally:
            shutil.rmtree(root, ignore_errors=True)
        rows.append((label, cold, rc_c, t_cold, warm, rc_w, t_warm, served))
        more = "" if served is None else f", served {served[0]:.2f} s then {served[1]:.2f} s (exit {served[2]})"
        print(f"  {label}: cold {cold:.2f} s (exit {rc_c}), warm {warm:.2f} s (exit {rc_w}){more}", file=sys.stderr,
              flush=True)

    def cell(t, rc, target):
        verdict = "met" if rc == 0 and t <= target else "not met"
        note = "" if rc == 0 else {-1: f", timed out after {args.timeout:.0f} s", -2: ", not served"}.get(rc, f", exit {rc}")
        return f"{t:.2f} s", f"≤ {target:g} s: {verdict}{note}"

    head = ("call", "cold", "target (cold)", "warm", "target (warm)") + (("served: 1st / 2nd", "target (2nd)")
                                                                         if args.serve else ())

    def served_cells(sv, tw):
        if sv is None:
            return ()
        first, second, rc = sv
        t, verdict = cell(second, rc, tw)
        return (f"{first:.2f} / {t}", verdict)

    table = [(label, *cell(c, rc_c, tc), *cell(w, rc_w, tw), *served_cells(sv, tw))
             for label, c, rc_c, tc, w, rc_w, tw, sv in rows]
    widths = [max(len(r[i]) for r in [head, *table]) for i in range(len(head))]
    line = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    print("cold: a fresh process with an empty GAITCYCLE_CACHE; warm: the same call again with the cache it left "
          "(the --max-iter row: after `cycle simplest --json` filled the cache); wall time end to end, with Python's "
          "bytecode cache on as in a user's shell (PYTHONDONTWRITEBYTECODE dropped)"
          + ("; served: the call twice more, from fresh processes, handed to a `gaitcycle serve` started on that "
             "cache (the 1st loads its kernels into the server)" if args.serve else ""))
    print(line(head))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in table:
        print(line(r))


def machine_line() -> str:
    load = os.getloadavg()
    return (f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.platform()}; "
            f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; Python {platform.python_version()}, "
            f"jax {jax.__version__} ({jax.default_backend()}), numba {floor.nb.__version__ if floor else 'not installed'}, "
            f"C floor: {_cc_version()}")


def _cc_version() -> str:
    import subprocess

    cc = c_floor.compiler()
    if cc is None:
        return "no compiler (skipped)"
    first = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[:1]
    return f"{(first or [cc])[0]} {' '.join(c_floor.FLAGS[:3])}, 2 threads"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="batch 1e4 only, no continuation")
    ap.add_argument("--full", action="store_true", help="also the diffrax path on 1e5 states (slow)")
    ap.add_argument("--cli", action="store_true", help="also a cold and a warm CLI call")
    ap.add_argument("--walkers", default="simplest,compass", help="comma-separated; 'none' for only the continuation/CLI rows")
    ap.add_argument("--latency", action="store_true",
                    help="only the start-up and compile latency of CLI calls, cold and warm, in fresh processes (issue 17)")
    ap.add_argument("--skip-reproduce", action="store_true", help="with --latency: leave out `reproduce all` (minutes)")
    ap.add_argument("--only", default="", help="with --latency: only the rows whose label contains one of these (comma-separated)")
    ap.add_argument("--serve", action="store_true",
                    help="with --latency: also time each call handed to a `gaitcycle serve` on its warm cache")
    ap.add_argument("--timeout", type=float, default=1800.0, help="with --latency: seconds allowed per call")
    ap.add_argument("--sensitivity", action="store_true",
                    help="only the sensitivity rows (a full table against one find_gait, per walker)")
    ap.add_argument("--integrators", action="store_true",
                    help="only gc.Integrator() against gc.LeanDOP853() per model: stride, Jacobian, find_gait, gait agreement")
    ap.add_argument("--domains", action="store_true",
                    help="only the multi-domain rows (a stride against the sum of its domains' flows; issue 16)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if args.latency:
        load0 = os.getloadavg()
        bench_latency(args)
        print(machine_line() + f" (load average at the start {load0[0]:.1f} {load0[1]:.1f} {load0[2]:.1f})")
        print(f"suite {time.perf_counter() - t0:.0f} s")
        return
    if args.sensitivity:
        bench_sensitivity(args)
        _print_table(t0, args)
        return
    if args.domains:
        bench_domains(args)
        _print_table(t0, args)
        return
    if args.integrators:
        bench_integrators(args)
        _print_table(t0, args)
        return
    if floor is None:
        raise SystemExit(f"benchmarks/run.py: the stride tables need numba for the compiled floor ({_NUMBA_MISSING})")
    for name in args.walkers.split(","):
        if name != "none":
            bench_walker(Walker(name), args)
    bench_field(args)
    if not args.quick:
        bench_continuation(args)
    bench_gpu(args)
    bench_sensitivity(args)
    bench_domains(args)
    if args.cli:
        bench_cli()
    _print_table(t0, args)


def _print_table(t0, args):
    print(machine_line())
    print(f"rtol {RTOL:g}, atol {ATOL:g}; error = max |x+ - x+_ref|, ref: scipy DOP853 at rtol 1e-13; "
          f"medians of {args.repeats} round-robin repeats; suite {time.perf_counter() - t0:.0f} s")
    widths = [max(len(r[i]) for r in ROWS + [("walker", "measure", "implementation", "time", "error", "note")])
              for i in range(6)]
    head = ("walker", "measure", "implementation", "time", "error", "note")
    line = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    print(line(head))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in ROWS:
        print(line(r))


if __name__ == "__main__":
    main()
