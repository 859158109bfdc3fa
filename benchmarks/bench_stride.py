"""One stride of the simplest walker: gaitcycle (single, batched, Jacobian) against scipy DOP853.

Run:  .venv/bin/python benchmarks/bench_stride.py [--batch 10000] [--repeats 5]

Both sides integrate the same stride at the same tolerances (rtol 1e-10, atol 1e-12)
in one process; accuracy is measured against scipy at rtol 1e-13. Medians of repeats.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import gaitcycle as gc

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from oracles import simplest_lift, simplest_stride  # noqa: E402

GAMMA, RTOL, ATOL = 0.009, 1e-10, 1e-12


def median_time(fn, repeats, number=1):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        ts.append((time.perf_counter() - t) / number)
    return statistics.median(ts)


def cli_call_times() -> list[float]:
    """Wall times of two identical CLI calls in fresh processes with a new cache: cold, then warm."""
    exe = [sys.executable, "-m", "gaitcycle", "cycle", "simplest", "--set", "slope=0.009", "--json"]
    env = dict(os.environ, GAITCYCLE_CACHE=str(Path(tempfile.gettempdir()) / f"gc-bench-{os.getpid()}"))
    times = []
    for _ in range(2):
        t = time.perf_counter()
        subprocess.run(exe, check=True, capture_output=True, env=env)
        times.append(time.perf_counter() - t)
    return times


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cli", action="store_true", help="also time a cold and a warm CLI call")
    args = ap.parse_args()

    m = gc.models.simplest
    p = m.make_params({"slope": GAMMA})
    integ = gc.Integrator(rtol=RTOL, atol=ATOL)
    z = np.array([0.2003109005, -0.1998324730])
    x0 = simplest_lift(z)

    ref, T_ref, _ = simplest_stride(x0, GAMMA, rtol=1e-13, atol=1e-15)

    single = jax.jit(lambda x, p: gc.stride(m.system, x, p, integrator=integ))
    t = time.perf_counter()
    out = single(x0, p)
    jax.block_until_ready(out)
    compile_single = time.perf_counter() - t
    t_ours = median_time(lambda: jax.block_until_ready(single(x0, p)), args.repeats, 50)
    err_ours = float(np.max(np.abs(np.asarray(out.x_plus) - ref)))

    t_scipy = median_time(lambda: simplest_stride(x0, GAMMA, rtol=RTOL, atol=ATOL), args.repeats, 10)
    err_scipy = float(np.max(np.abs(simplest_stride(x0, GAMMA, rtol=RTOL, atol=ATOL)[0] - ref)))

    rng = np.random.default_rng(0)
    zs = z * (1 + 0.02 * rng.standard_normal((args.batch, 2)))
    xs = jnp.asarray(np.stack([simplest_lift(zz) for zz in zs]))
    batched = jax.jit(jax.vmap(lambda x, p: gc.stride(m.system, x, p, integrator=integ), in_axes=(0, None)))
    t = time.perf_counter()
    jax.block_until_ready(batched(xs, p))
    compile_batched = time.perf_counter() - t
    t_batch = median_time(lambda: jax.block_until_ready(batched(xs, p)), max(2, args.repeats // 2)) / args.batch
    ok = np.asarray(batched(xs, p).status) == 0
    sample = np.flatnonzero(ok)[:5]
    err_batch = max(float(np.max(np.abs(np.asarray(batched(xs, p).x_plus[i]) - simplest_stride(np.asarray(xs[i]), GAMMA, 1e-13, 1e-15)[0]))) for i in sample)

    jac = jax.jit(lambda x, p: gc.stride_jacobian(m.system, x, p, integrator=integ))
    t = time.perf_counter()
    jax.block_until_ready(jac(x0, p))
    compile_jac = time.perf_counter() - t
    t_jac = median_time(lambda: jax.block_until_ready(jac(x0, p)), args.repeats, 20)

    print(f"machine: {platform.machine()} {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}, jax {jax.__version__}")
    print(f"simplest walker, one stride at rtol {RTOL:g}, atol {ATOL:g}; error = max |x+ - x+_ref| (ref: scipy rtol 1e-13)")
    print(f"{'implementation':<34}{'per stride':>14}{'error':>12}{'vs scipy':>12}")
    print(f"{'scipy solve_ivp DOP853':<34}{t_scipy * 1e6:>11.1f} µs{err_scipy:>12.1e}{1.0:>11.1f}x")
    print(f"{'gaitcycle single (jit)':<34}{t_ours * 1e6:>11.1f} µs{err_ours:>12.1e}{t_scipy / t_ours:>11.1f}x")
    print(f"{'gaitcycle batched (vmap ' + str(args.batch) + ')':<34}{t_batch * 1e6:>11.1f} µs{err_batch:>12.1e}{t_scipy / t_batch:>11.1f}x")
    print(f"{'gaitcycle Jacobian (jacfwd, 4 dirs)':<34}{t_jac * 1e6:>11.1f} µs{'':>12}{'':>12}  = {t_jac / t_ours:.2f} strides")
    print(f"compile: single {compile_single:.1f} s, batched {compile_batched:.1f} s, Jacobian {compile_jac:.1f} s;"
          f" batch: {ok.mean() * 100:.1f}% strikes")

    if args.cli:
        times = cli_call_times()
        print(f"CLI `gaitcycle cycle simplest --json`: first (cold cache) {times[0]:.1f} s, second {times[1]:.1f} s")


if __name__ == "__main__":
    main()
