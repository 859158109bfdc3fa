"""Basin throughput: points/s and strides/s on 1 and 2 Dask workers, and the projected 10^6-point compass basin.

Run:  .venv/bin/python benchmarks/bench_basin.py [--model compass] [--shape 40,40] [--steps 100]
                                                 [--chunk 4096] [--workers 1,2] [--integrator diffrax]
                                                 [--out results.json]

For each worker count a local cluster of single-threaded worker processes is started
and warmed up (each worker compiles the chunk kernel once, on a throw-away grid of
the same chunk shape); then the grid is computed into a fresh Zarr store through
``--scheduler``-style use of that cluster. Rates use the chunk phase only (Dask
scheduling, the compiled chunks and the Zarr writes), fastest of ``--repeats`` runs
(the machine is shared); finding the gaits and the scout
batch run once per basin on the client and are reported apart. ``strides`` counts the
strides actually walked by the grid's points (a point stops when it converges or
falls), not the idle lanes of finished points.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time


import gaitcycle as gc
from gaitcycle.families.basin import BasinGrid, compute_basin
from gaitcycle.families.basin.driver import _block_shape
from gaitcycle.io.basin_store import ZarrBasinStorage

DEFAULTS = {
    "compass": (("q1_dot", "q2_dot"), (-1.6, -1.6), (-0.7, 1.0)),
    "simplest": (("theta", "theta_dot"), (0.15, -0.30), (0.30, -0.15)),
}


def integrator(name):
    """The basin's own default (``LeanDOP853`` at rtol 1e-8, atol 1e-10), or diffrax's Dopri8 at the same tolerances."""
    if name == "diffrax":
        return gc.Integrator(rtol=1e-8, atol=1e-10)
    from gaitcycle.families.basin.driver import default_integrator

    return default_integrator()


def run(model, shape, steps, chunk, workers, tmp, repeats, integ=None):
    from dask.distributed import LocalCluster

    axes, lo, hi = DEFAULTS[model.name]
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        addr = cluster.scheduler_address
        # every worker compiles the kernel before the clock starts: 2 chunks per worker, one stride
        # each (the stride budget is traced, so this is the kernel the timed run uses)
        # (a grid of the timed grid's block shape: another would compile another kernel)
        block = _block_shape(shape, chunk)
        warm = BasinGrid(axes, lo, hi, tuple(b * (2 * workers if i == 0 else 1) for i, b in enumerate(block)))
        t = time.perf_counter()
        compute_basin(model, warm, steps=1, chunk=chunk, scheduler=addr, discover_new=False, integrator=integ)
        warm_s = time.perf_counter() - t
        grid = BasinGrid(axes, lo, hi, shape)
        store = os.path.join(tmp, f"{model.name}-{workers}.zarr")
        times, loads = [], []
        for _ in range(repeats):  # the machine is shared: keep the fastest of a few runs
            shutil.rmtree(store, ignore_errors=True)
            loads.append(os.getloadavg()[0])
            b = compute_basin(model, grid, steps=steps, chunk=chunk, scheduler=addr, store=ZarrBasinStorage(store),
                              integrator=integ)
            times.append(b.timings["chunks"])
    finally:
        cluster.close()
    t_chunks = min(times)
    return {
        "workers": workers,
        "points": int(b.labels.size),
        "strides": b.strides,
        "chunk_phase_s": t_chunks,
        "points_per_s": b.labels.size / t_chunks,
        "strides_per_s": b.strides / t_chunks,
        "wall_s": b.wall_time,
        "timings_s": b.timings,
        "warmup_s": warm_s,
        "chunk_phase_all_s": times,
        "load_avg_1min": loads,
        "counts": b.counts(),
        "mean_strides_per_point": b.strides / b.labels.size,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="compass", choices=sorted(DEFAULTS))
    ap.add_argument("--shape", default="40,40")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--chunk", type=int, default=4096)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per worker count (the fastest is reported)")
    ap.add_argument("--integrator", default="default", choices=("default", "diffrax"),
                    help="default: the basin's own (LeanDOP853, rtol 1e-8); diffrax: Dopri8 at the same tolerances")
    ap.add_argument("--out", default=None, help="write the results as JSON")
    ap.add_argument("--keep", default=None, help="keep the Zarr stores in this directory")
    args = ap.parse_args()
    model = gc.get_model(args.model)
    shape = tuple(int(s) for s in args.shape.split(","))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        if args.keep:
            os.makedirs(args.keep, exist_ok=True)
            tmp = args.keep
        for w in (int(s) for s in args.workers.split(",")):
            r = run(model, shape, args.steps, args.chunk, w, tmp, args.repeats, integrator(args.integrator))
            rows.append(r)
            print(f"{args.model} ({args.integrator} integrator): {w} worker(s): {r['points']} points in {r['chunk_phase_s']:.1f} s "
                  f"-> {r['points_per_s']:.1f} points/s, {r['strides_per_s']:.1f} strides/s "
                  f"({r['mean_strides_per_point']:.2f} strides/point; runs {', '.join(f'{t:.1f}' for t in r['chunk_phase_all_s'])} s "
                  f"at load {', '.join(f'{v:.1f}' for v in r['load_avg_1min'])}); warm-up {r['warmup_s']:.1f} s; "
                  f"gaits {r['timings_s'].get('gaits', 0):.1f} s, scout {r['timings_s'].get('scout', 0):.1f} s", flush=True)
    best = max(rows, key=lambda r: r["points_per_s"])
    proj = 1e6 / best["points_per_s"]
    print(f"extrapolated (not measured) 10^6-point {args.model} basin on this machine, linear in the points from "
          f"{best['points']} measured ({best['workers']} workers, same region and stride budget {args.steps}): "
          f"{proj:.0f} s = {proj / 60:.1f} min")
    out = {
        "model": args.model, "integrator": args.integrator, "shape": list(shape), "steps": args.steps, "chunk": args.chunk, "results": rows,
        "projected_1e6_s": proj, "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                                             "load_avg_1min": os.getloadavg()[0]},
    }
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
