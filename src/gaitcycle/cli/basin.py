"""``basin``: basins of attraction on a grid of section states, chunked over Dask, stored in Zarr."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from . import common
from .common import (CliError, check_int, check_job, check_output, console, deprecated, emit_json, parse_axis_ranges,  # noqa: F401
                     parse_number, parse_ranges, parse_sets, parse_shape, write_output)

SECONDS_PER_POINT_STRIDE = 4e-5  # one stride of one lane in a batched chunk, on one core (lean stepper)

from .basic import JsonOpt, SetOpt
from .common import resolve_model as _model
from .figures import FormatOpt, StyleOpt, check_style, drawing, figure_path, write_figure


def _list(text: str, what: str, example: str) -> list[str]:
    parts = [s.strip() for s in text.split(",")]
    if any(s == "" for s in parts):
        raise CliError(f"{what}: empty entry in {text!r}", f"e.g. {what} {example}")
    return parts


class _Bar:
    """A rich progress bar over chunks with an ETA, on stderr; silent when stderr is not a terminal."""

    def __init__(self, what: str):
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        con = console()
        self.progress = Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("chunks"),
            TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=con, transient=True,
            disable=not con.is_terminal,
        )
        self.task = self.progress.add_task(what, total=None)
        self.first = None

    def __enter__(self):
        self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        return self.progress.__exit__(*exc)

    def __call__(self, done: int, total: int):
        if self.first is None:  # chunks found in the store do not count towards the rate
            self.first = done
            self.progress.update(self.task, total=total - done, completed=0)
            return
        self.progress.update(self.task, completed=done - self.first)


def _quiet() -> None:
    """Silence what Dask, Zarr's event loop and asyncio would print while an interrupted run winds down."""
    import logging
    import sys
    import warnings

    for name in ("distributed", "asyncio", "tornado", "zarr", "jax"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    # Zarr's coroutines cut short by the interrupt are closed at exit, after its event loop:
    # each would print "Exception ignored in ..." with a traceback. The process is ending anyway.
    sys.unraisablehook = lambda unraisable: None
    warnings.simplefilter("ignore")  # ... and "coroutine ... was never awaited"


class _CtrlC:
    """Ctrl-C in the chunk loop stops at the next chunk boundary, so that no chunk is left half-written
    and the store resumes cleanly; a second Ctrl-C, or one outside the loop, stops at once."""

    def __init__(self):
        self.in_loop = self.requested = False
        self.old = None

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            self.old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, kind, *exc):
        import signal

        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
        if kind is not None and issubclass(kind, KeyboardInterrupt):
            _quiet()
        return False

    def _handler(self, signum, frame):
        _quiet()
        if self.in_loop and not self.requested:
            self.requested = True
            return
        raise KeyboardInterrupt

    def progress(self, done: int, total: int) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.in_loop = done < total


def _summary_text(b, store) -> str:
    from ..families.basin import FELL, UNDECIDED

    g = b.grid
    lines = [f"{b.model}: basin on {' x '.join(f'{a} [{lo:g}, {hi:g}] ({n})' for a, lo, hi, n in zip(g.axes, g.lo, g.hi, g.shape))}"
             f", {b.labels.size} points, up to {b.n_steps} strides, tol {b.tol:g}"]
    lines.append("  params: " + ", ".join(f"{k}={v:.10g}" for k, v in b.params.items()))
    for i, gait in enumerate(b.gaits):
        n = int((b.labels == i).sum())
        z = ", ".join(f"{v:+.6f}" for v in gait.orbit[0])
        lines.append(f"  label {i:>2}: {gait.label:<28} {'stable' if gait.stable else 'unstable':<8} z = ({z})  "
                     f"{n} points  [{gait.source}]")
    for code in (FELL, UNDECIDED):
        lines.append(f"  label {code:>2}: {b.legend()[code]:<28} {int((b.labels == code).sum())} points")
    lines.append(f"  converged: {100 * b.fraction_converged:.2f}%   strides: {b.strides}   "
                 f"chunks computed now: {b.chunks_computed}   wall time {b.wall_time:.2f} s")
    lines.append(f"  store: {store}")
    return "\n".join(lines)


def _grid_ranges(m, names, items, axes):
    """(axes, [lo1, hi1, lo2, hi2, ...]) from ``--range NAME=LO:HI`` (one per axis), or from the old
    ``--axes A,B --range LO1,HI1,LO2,HI2`` (a deprecation notice)."""
    example = " ".join(f"--range {n}={lo}:{hi}" for n, (lo, hi) in zip(names[:2], (("0.1", "0.3"), ("-0.4", "-0.05"))))
    ax = _list(axes, "--axes", ",".join(names[:2])) if axes is not None else None
    for a in ax or ():
        if a not in names:
            raise CliError(f"--axes: {a!r} is not a section coordinate of {m.name}", f"choose from {', '.join(names)}")
    if len(items) == 1 and "=" not in items[0] and "," in items[0]:  # the old spelling LO1,HI1,LO2,HI2
        if ax is None:
            raise CliError(f"--range {items[0]} names no axes", f"write one --range NAME=LO:HI per axis, e.g. {example}")
        pairs = parse_ranges(items[0], len(ax), example=",".join(["0.1,0.3", "-0.4,-0.05"][: len(ax)] + ["0,1"] * max(0, len(ax) - 2)))
        deprecated(f"--range {items[0]}", " ".join(f"--range {a}={lo:g}:{hi:g}" for a, (lo, hi) in zip(ax, pairs)))
        return ax, [v for pair in pairs for v in pair]
    given = parse_axis_ranges(items, example=f"{names[0]}=0.1:0.3")
    for a in given:
        if a not in names:
            raise CliError(f"--range: {a!r} is not a section coordinate of {m.name}", f"choose from {', '.join(names)}")
    if ax is not None and set(ax) != set(given):
        raise CliError(f"--axes {','.join(ax)} and the --range axes {','.join(given)} differ",
                       "drop --axes (the --range order is the grid's), or give a --range for each of them")
    ax = ax or list(given)
    return ax, [v for a in ax for v in given[a]]


def basin_cmd(
    model: Annotated[str, typer.Argument(help="Model name (see `gaitcycle models`).")],
    range_: Annotated[list[str], typer.Option("--range", help="NAME=LO:HI, once per axis, in the grid's order: a section coordinate and its extent (e.g. --range theta=0.1:0.3 --range theta_dot=-0.4:-0.05).")],
    shape: Annotated[str, typer.Option("--shape", help="N1,N2: grid points on each axis.")],
    store: Annotated[Path, typer.Option("--store", help="Zarr store (a directory); a rerun resumes it.")],
    axes: Annotated[Optional[str], typer.Option("--axes", help="NAME1,NAME2: the axes' order (default: the order of --range).")] = None,
    set_: SetOpt = None,
    fix: Annotated[
        Optional[list[str]],
        typer.Option("--fix", help="Other section coordinate NAME=VALUE (default: the gait's value). Repeatable."),
    ] = None,
    steps: Annotated[int, typer.Option("--steps", help="Stride budget per point.")] = 100,
    tol: Annotated[float, typer.Option("--tol", help="Max-norm distance to a gait's section state that counts as converged.")] = 1e-4,
    chunk: Annotated[int, typer.Option("--chunk", help="Points per chunk (one compiled computation; a worker's unit of work and of a resume).")] = 4096,
    workers: Annotated[Optional[int], typer.Option("--workers", help="Local Dask workers (default: CPU count; 0: this process, no Dask).")] = None,
    scheduler: Annotated[Optional[str], typer.Option("--scheduler", help="Address of a running Dask scheduler (tcp://host:port).")] = None,
    discover: Annotated[bool, typer.Option("--discover/--no-discover", help="Find new attractors (period-2, ...) by Newton.")] = True,
    yes: Annotated[bool, typer.Option("--yes", help="Run a basin estimated to take over 10 minutes or 2 GB anyway.")] = False,
    plot: Annotated[Optional[Path], typer.Option("--plot", help="Write the basin figure (.png, .pdf, .svg).")] = None,
    fmt: FormatOpt = None,
    style: StyleOpt = None,
    json: JsonOpt = False,
):
    """Basin of attraction: label each grid point by the gait it walks to, or fell / undecided.

    Labels: >= 0 the gait's index in the legend; -1 fell; -2 undecided after --steps strides.
    """
    from ..families.basin import BasinGrid, compute_basin
    from ..io.basin_store import BasinStoreMismatch, ZarrBasinStorage

    m = _model(model)
    params = parse_sets(m, set_)
    names = list(m.section.names)
    ax, rng = _grid_ranges(m, names, range_, axes)
    shp = parse_shape(shape, len(ax), example=",".join(["100"] * len(ax)))
    fixed = {}
    for item in fix or ():
        if "=" not in item:
            raise CliError(f"--fix expects NAME=VALUE, got {item!r}", f"e.g. --fix {names[0]}=0.2")
        k, v = item.split("=", 1)
        k = k.strip()
        if k not in names or k in ax:
            raise CliError(f"--fix: {k!r} is not a section coordinate off the grid",
                           f"choose from {', '.join(n for n in names if n not in ax) or 'none'}")
        fixed[k] = parse_number(v, what=f"--fix {k}")
    check_int(steps, what="--steps", low=1, high=1_000_000, example="100")
    check_int(chunk, what="--chunk", low=1, high=1 << 20, example="4096")
    if not (0 < tol < 1):
        raise CliError(f"--tol must be a number in (0, 1), got {tol!r}", "e.g. --tol 1e-4")
    if workers is not None:
        check_int(workers, what="--workers", low=0, high=1024, example="2")
    check_output(store, what="--store", directory=True)
    if plot is not None:
        plot, fmt = figure_path(plot, fmt)
    check_style(style)
    points = math.prod(shp)
    per_point = 16 + 8 * len(names)  # label, steps, fall step and status, cycle, end state
    lanes = workers if workers else (max(1, min(os.cpu_count() or 1, 8)) if workers is None else 1)
    check_job(f"basin --shape {','.join(map(str, shp))} ({points:.3g} points)", memory=3.0 * points * per_point,
              disk=float(points * per_point), seconds=points * steps * SECONDS_PER_POINT_STRIDE / lanes, yes=yes,
              smaller="use a smaller --shape or fewer --steps")
    try:
        grid = BasinGrid(tuple(ax), tuple(rng[0::2]), tuple(rng[1::2]), tuple(shp), fixed)
    except ValueError as e:
        raise CliError(str(e), "e.g. --range theta=0.1:0.3 --range theta_dot=-0.4:-0.05 --shape 100,100") from None
    common.STATE.interrupt_note = f"the store {store} keeps every finished chunk: run the same command again to resume"

    def progress(done, total):
        ctrl_c.progress(done, total)
        bar(done, total)

    import contextlib

    quiet_workers = contextlib.nullcontext()
    if scheduler is None and workers != 0:  # our own local workers: they leave Ctrl-C to this process
        import dask

        quiet_workers = dask.config.set({"distributed.worker.preload": ["gaitcycle.cli._dask_worker"]})
    try:
        with quiet_workers, _CtrlC() as ctrl_c, _Bar(f"basin {m.name}") as bar:
            b = compute_basin(m, grid, params=params, steps=steps, tol=tol, chunk=chunk, store=ZarrBasinStorage(store), workers=workers,
                              scheduler=scheduler, discover_new=discover, progress=progress)
    except BasinStoreMismatch as e:
        raise CliError(str(e), f"rerun with the store's settings, pass another --store, or delete {store}") from None
    except OSError as e:
        if scheduler is not None:
            raise CliError(f"cannot reach the Dask scheduler at {scheduler}: {e}", "check the address, or drop --scheduler") from None
        raise CliError(f"cannot use the store {store}: {e}", "check the path is writable") from None
    if plot is not None:
        from ..plot.basin import plot_basin

        with drawing(style):
            fig = plot_basin(b, model=m)
            write_figure(fig, plot, fmt, model=m, params=b.params, caption=f"Basin of attraction on {' x '.join(ax)}.",
                         grid=b.grid.to_dict(), steps=steps, tol=tol)
    if json:
        emit_json({**b.summary(), "store": str(store), "plot": str(plot) if plot else None})
        return
    print(_summary_text(b, store))
    if plot is not None:
        print(f"  figure: {plot}")


def register(app: typer.Typer) -> None:
    app.command("basin")(basin_cmd)
