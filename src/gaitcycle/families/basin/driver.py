"""The basin driver: chunks to an executor (this process, a local Dask cluster, a scheduler), results to a sink.

The engine returns data or writes to a *sink*: a ``BasinSink`` takes chunk results as
they finish, and a ``BasinStorage`` opens the sink made with the same settings (a
resume) or creates one. ``MemorySink`` keeps them in this process; the Zarr store
(``gaitcycle.io.basin_store``) implements both for files, and the CLI wires it in. A
chunk result is a dict of arrays over the chunk's extent: ``idx`` (the chunk's index),
``label``, ``steps``, ``fell_at``, ``fall_status``, ``cycle``, ``end_state``.
"""

from __future__ import annotations

import abc
import importlib
import itertools
import json
import os
import time
from collections.abc import Callable, Mapping

import numpy as np

from ...errors import UsageError
from ...hybrid.integrate import AbstractIntegrator, check_integrator
from ...hybrid.lean import LeanDOP853
from ...models import as_model
from ...models.base import Model
from .discovery import _final_discovery, _scout, catalogue_gaits
from .kernel import LANES, _Job, _targets, run_chunk
from .result import MISSING, NO_FALL, Basin, BasinGait, BasinGrid, _metadata

__all__ = ["BasinSink", "BasinStorage", "MemorySink", "compute_basin", "default_integrator"]


def default_integrator() -> LeanDOP853:
    """``LeanDOP853`` with lanes refilled as strides end, looser than the gait finder's
    default: labels need accuracy far below ``tol``, not 1e-11. In the stride table
    (benchmarks/RESULTS.md) its refilled batch is 4–30× faster than diffrax's ``vmap`` at a
    smaller error, and its results are the same bits in any batch, lane count or device count."""
    return LeanDOP853(rtol=1e-8, atol=1e-10)


# --------------------------------------------------------------------------- sinks


class BasinSink(abc.ABC):
    """Where a basin's chunk results go, as they finish.

    ``n_chunks``: chunks per grid axis; ``done``: a bool array of that shape; ``meta``: the
    attributes (``gaitcycle_basin``, the JSON metadata, and ``n_before_final_discovery``).
    """

    n_chunks: tuple[int, ...]

    @property
    @abc.abstractmethod
    def done(self) -> np.ndarray:
        """Which chunks are written (a chunk marked done is never computed again)."""

    @property
    @abc.abstractmethod
    def meta(self) -> dict:
        """The attributes written with ``set_meta`` (and at creation)."""

    @abc.abstractmethod
    def write_chunk(self, res: dict) -> None:
        """Store one chunk result; only then is it done."""

    @abc.abstractmethod
    def read(self) -> dict:
        """All arrays on the grid (label, steps, fell_at, fall_status, cycle, end_state)."""

    @abc.abstractmethod
    def relabel(self, labels, steps) -> None:
        """Replace the labels and step counts (after the final discovery)."""

    @abc.abstractmethod
    def set_meta(self, **kw) -> None:
        """Update the attributes."""

    def metadata(self) -> dict:
        """The basin's JSON metadata (model, params, grid, gaits ...), parsed."""
        return json.loads(self.meta["gaitcycle_basin"])

    def finalize(self) -> None:
        """Called once the basin is complete (a store consolidates its metadata)."""


class BasinStorage(abc.ABC):
    """A place for basins: it opens the sink made with the same settings, or creates one."""

    @abc.abstractmethod
    def open_existing(self, fingerprint: dict) -> BasinSink | None:
        """The sink made with ``fingerprint`` (to resume), None if there is none; another one is refused."""

    @abc.abstractmethod
    def create(self, fingerprint: dict, grid: BasinGrid, section_names, block, meta: dict) -> BasinSink:
        """A new, empty sink: no chunk done."""


def _storage(store) -> BasinStorage | None:
    """``store`` as a BasinStorage. A path means the Zarr storage of ``gaitcycle.io.basin_store``, bound here
    by name, at run time, as a plugin would be: the engine does not import ``io``."""
    if store is None or isinstance(store, BasinStorage):
        return store
    if isinstance(store, (str, os.PathLike)):
        import warnings

        warnings.warn("compute_basin(store=PATH) is deprecated (one release): pass "
                      "store=gaitcycle.io.basin_store.ZarrBasinStorage(PATH)", DeprecationWarning, stacklevel=3)
        return importlib.import_module("gaitcycle.io.basin_store").ZarrBasinStorage(store)
    raise UsageError(f"compute_basin: store must be a path or a BasinStorage, got {type(store).__name__}",
                     "e.g. store='basin.zarr'")


class MemorySink(BasinSink):
    """Where chunk results go when there is no store: arrays in this process."""

    def __init__(self, grid: BasinGrid, m: int, block, meta):
        shape = tuple(grid.shape)
        self.block = tuple(block)
        self.n_chunks = tuple(-(-s // b) for s, b in zip(shape, self.block))
        self.arrays = {
            "label": np.full(shape, MISSING, np.int16), "steps": np.zeros(shape, np.int32),
            "fell_at": np.full(shape, NO_FALL, np.int32), "fall_status": np.zeros(shape, np.int8),
            "cycle": np.zeros(shape, np.int8), "end_state": np.full((*shape, m), np.nan),
        }
        self._done = np.zeros(self.n_chunks, dtype=bool)
        self._meta = dict(meta)

    @property
    def done(self):
        return self._done

    @property
    def meta(self):
        return self._meta

    def write_chunk(self, res):
        sl = tuple(slice(i * b, i * b + e) for i, b, e in zip(res["idx"], self.block, res["label"].shape))
        for k, v in self.arrays.items():
            v[sl] = res[k]
        self._done[res["idx"]] = True

    def read(self):
        return {k: v.copy() for k, v in self.arrays.items()}

    def relabel(self, labels, steps):
        self.arrays["label"][...] = labels
        self.arrays["steps"][...] = steps

    def set_meta(self, **kw):
        self._meta.update(kw)



# --------------------------------------------------------------------------- the driver


def _block_shape(shape, chunk: int):
    """A rectangular block of about ``chunk`` points: whole trailing axes first."""
    block = [1] * len(shape)
    left = max(1, int(chunk))
    for i in range(len(shape) - 1, -1, -1):
        block[i] = max(1, min(int(shape[i]), left))
        left = max(1, left // block[i])
    return tuple(block)


def _fingerprint(model_name, params, grid, n_steps, tol, integ: AbstractIntegrator, block, discover_: bool) -> dict:
    return {
        "model": model_name,
        "params": {k: float(v) for k, v in sorted(params.items())},
        "grid": grid.to_dict(),
        "steps": int(n_steps),
        "tol": float(tol),
        "integrator": integ.settings(),
        "chunk_shape": [int(b) for b in block],
        "discover": bool(discover_),
    }


class _Executor:
    """Runs chunk tasks in this process, on a local Dask cluster, or on a running scheduler."""

    def __init__(self, workers: int | None, scheduler: str | None):
        self.client = self.cluster = None
        if scheduler is None and workers == 0:
            return
        from dask.distributed import Client, LocalCluster

        if scheduler is not None:
            self.client = Client(scheduler, timeout="10s")
        else:
            import os

            n = workers if workers is not None else max(1, min(os.cpu_count() or 1, 8))
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
            self.client = Client(self.cluster)

    def map(self, job: _Job, chunks):
        """Yield chunk results as they finish."""
        if self.client is None:
            for idx in chunks:
                yield run_chunk(job, idx)
            return
        from dask.distributed import as_completed

        job_f = self.client.scatter(job, broadcast=True)
        futures = [self.client.submit(run_chunk, job_f, idx, pure=False) for idx in chunks]
        for fut in as_completed(futures):
            yield fut.result()
            fut.release()

    def close(self):
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def compute_basin(
    model: Model,
    grid: BasinGrid,
    *,
    params: Mapping[str, float] | None = None,
    steps: int = 100,
    tol: float = 1e-4,
    integrator: AbstractIntegrator | None = None,
    chunk: int = 4096,
    lanes: int = LANES,
    store: BasinStorage | str | os.PathLike | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    discover_new: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> Basin:
    """Label every point of ``grid`` by the attractor it walks to (see the module docstring).

    ``steps``: stride budget per point. ``tol``: max-norm distance, in section
    coordinates, that counts as landing on a gait. ``chunk``: points per chunk, the unit of
    work of a worker and of a resume. ``lanes``: points walked side by side in a chunk, each
    lane taking the next point of its chunk as soon as its point stops (with ``LeanDOP853``,
    one domain); the labels do not depend on it, only the speed (a GPU wants thousands).
    ``store``: where the chunks go, a ``BasinStorage`` (resumable; the CLI passes
    ``gaitcycle.io.basin_store.ZarrBasinStorage(path)``), or a path for that Zarr storage;
    None keeps the results in memory. ``workers``: local Dask workers (default:
    the CPU count; 0 runs in this process without Dask). ``scheduler``: address of a
    running Dask scheduler. ``progress(done, total)`` after each chunk.
    """
    model = as_model(model, what="compute_basin: model")
    if not isinstance(grid, BasinGrid):
        raise ValueError(f"compute_basin: grid must be a BasinGrid, got {type(grid).__name__}")
    if not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise ValueError(f"compute_basin: steps must be an integer >= 1, got {steps!r}")
    if not (isinstance(tol, (int, float)) and 0 < tol < 1):
        raise ValueError(f"compute_basin: tol must be in (0, 1), got {tol!r}")
    if not (isinstance(chunk, (int, np.integer)) and chunk >= 1):
        raise ValueError(f"compute_basin: chunk must be a positive integer, got {chunk!r}")
    if not (isinstance(lanes, (int, np.integer)) and not isinstance(lanes, bool) and lanes >= 1):
        raise ValueError(f"compute_basin: lanes must be a positive integer, got {lanes!r}")
    if workers is not None and not (isinstance(workers, (int, np.integer)) and workers >= 0):
        raise ValueError(f"compute_basin: workers must be an integer >= 0, got {workers!r}")
    names = tuple(model.section.names)
    grid.check(names)
    integ = default_integrator() if integrator is None else check_integrator(integrator, "compute_basin")
    p = model.make_params(params)
    pf = {k: float(v) for k, v in p.items()}
    block = _block_shape(grid.shape, chunk)
    fp = _fingerprint(model.name, pf, grid, steps, tol, integ, block, discover_new)
    m = len(names)
    t0 = time.perf_counter()

    storage = _storage(store)
    sink = storage.open_existing(fp) if storage is not None else None
    if sink is not None:  # resuming: the legend and fixed coordinates come from the store
        meta = sink.metadata()
        n0 = int(sink.meta.get("n_before_final_discovery", len(meta["gaits"])))
        gaits = [BasinGait.from_dict(d) for d in meta["gaits"]][:n0]
        base_state = np.asarray(meta["base_state"], dtype=float)
    else:
        gaits = catalogue_gaits(model, pf)
        base_state = _base_state(grid, names, gaits, model)
    timings = {"gaits": time.perf_counter() - t0}
    axis_index = tuple(names.index(a) for a in grid.axes)

    def job_for(gs):
        targets, tlabel = _targets(gs, m)
        return _Job(_model_ref(model), pf, integ, block, grid, base_state, axis_index, targets, tlabel,
                    float(tol), int(steps), int(lanes))

    executor = None
    try:
        if sink is None:
            if discover_new:
                t1 = time.perf_counter()
                gaits = gaits + _scout(model, pf, job_for(gaits), gaits, tol)
                timings["scout"] = time.perf_counter() - t1
            meta = _metadata(model.name, pf, grid, names, base_state, gaits, steps, tol, integ.settings())
            meta["n_before_final_discovery"] = len(gaits)
            if storage is not None:
                sink = storage.create(fp, grid, names, block, meta)
            else:
                sink = MemorySink(grid, m, block, meta)
        job = job_for(gaits)
        todo = [idx for idx in itertools.product(*(range(n) for n in sink.n_chunks)) if not sink.done[idx]]
        total = int(np.prod(sink.n_chunks))
        done = total - len(todo)
        if progress is not None:
            progress(done, total)
        computed = 0
        t1 = time.perf_counter()
        if todo:
            executor = _Executor(workers, scheduler)
            for res in executor.map(job, todo):
                sink.write_chunk(res)
                done += 1
                computed += 1
                if progress is not None:
                    progress(done, total)
        timings["chunks"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        if discover_new:
            _final_discovery(model, pf, sink, gaits, tol, names, base_state, grid, steps, integ)
        timings["discovery"] = time.perf_counter() - t1
        sink.finalize()
    finally:
        if executor is not None:
            executor.close()
    wall = time.perf_counter() - t0
    return _basin_from_sink(sink, wall, computed, timings)


def _model_ref(model: Model):
    from ...models import is_registered

    return model.name if is_registered(model) else model


def _base_state(grid, names, gaits, model) -> np.ndarray:
    ref = next((g for g in gaits if g.stable), gaits[0] if gaits else None)
    missing = [n for n in names if n not in grid.axes and n not in grid.fixed]
    if missing and ref is None:
        raise ValueError(
            f"no gait found for model {model.name!r} at these parameters to fix {', '.join(missing)}: "
            "give their values in the grid's fixed coordinates"
        )
    z = np.array([grid.fixed.get(n, float(ref.orbit[0][i]) if ref is not None else 0.0) for i, n in enumerate(names)])
    for i, n in enumerate(names):
        if n in grid.axes:
            z[i] = grid.lo[grid.axes.index(n)]
    return z


def _basin_from_sink(sink, wall, computed, timings) -> Basin:
    meta = json.loads(sink.meta["gaitcycle_basin"])
    g = meta["grid"]
    a = sink.read()
    return Basin(
        model=meta["model"], params=dict(meta["params"]),
        grid=BasinGrid(tuple(g["axes"]), tuple(g["lo"]), tuple(g["hi"]), tuple(g["shape"]), g["fixed"]),
        section_names=tuple(meta["section"]), base_state=np.asarray(meta["base_state"], dtype=float),
        labels=a["label"], steps=a["steps"], fell_at=a["fell_at"], fall_status=a["fall_status"],
        end_state=a["end_state"], cycle=a["cycle"], gaits=tuple(BasinGait.from_dict(d) for d in meta["gaits"]),
        n_steps=int(meta["steps"]), tol=float(meta["tol"]), integrator=dict(meta["integrator"]),
        wall_time=wall, chunks_computed=computed, timings=timings,
    )
