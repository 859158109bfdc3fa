"""Basins of attraction on section slices: a label for every point of a grid of post-impact states.

A *basin grid* varies one or more section coordinates (``axes``) over ``lo .. hi`` on
``shape`` points; the other section coordinates are fixed (``fixed=``, or the
reference gait's value). Each grid point z is lifted to a post-impact state and walked
stride by stride until it

* lands within ``tol`` (max-norm in section coordinates) of a post-impact state of a
  stable gait found and confirmed by Newton: ``label`` = the gait's index in
  ``Basin.gaits`` (its period is ``gaits[label].k``), ``steps`` = strides taken (0 if
  it starts there);
* fails a stride (the fall predicate, no strike within ``t_max``, solver failure):
  ``label = FELL``, ``fall_step`` = the 1-based number of the failed stride,
  ``fall_status`` its StrideStatus, ``steps = fall_step - 1``;
* does neither within ``steps`` strides: ``label = UNDECIDED``.

Label codes (``LABEL_CODES``): ``FELL = -1``, ``UNDECIDED = -2``, ``MISSING = -3`` (a
chunk not yet computed; only seen in an unfinished store).

**New attractors.** Gaits come from the model's catalogue (stable ones are targets,
unstable ones are kept for the figure). With ``discover=True`` a *scout* batch, one
chunk of points spread over the grid, is walked first; points that end on a cycle
(‖z_N − z_{N−q}‖ < 10 tol for some q ≤ 8) seed Newton on Pᵍ, and stable gaits that
are new are added before the grid is computed. After the grid, cycles still left
undecided go through the same step; points that end within ``tol`` of a gait found
then get its label, with ``steps = N`` (they were walked the whole budget).

**Computation.** The grid is cut into rectangular chunks of equal shape (the last ones
padded), each one jitted, vmapped computation: a ``lax.while_loop`` over strides in
which finished points stop (their lanes walk the reference gait, a cheap and
well-behaved stride) and the loop ends when every point is done. A falling point is a
status, never an exception. Chunks run in this process (``workers=0``), on a local
Dask cluster of ``workers`` single-threaded processes, or on a running scheduler
(``scheduler="tcp://..."``). Every chunk is computed by the same compiled function at
the same lane positions, so results do not depend on where or in which order chunks run.

**Store.** With ``store=PATH`` results go to a Zarr store (``gaitcycle.io.basin_store``)
as each chunk finishes; a rerun with the same arguments computes only missing chunks
and gives the same store; a store made with other arguments is refused.

    >>> import gaitcycle as gc
    >>> from gaitcycle.families.basin import BasinGrid, compute_basin
    >>> grid = BasinGrid(("theta", "theta_dot"), (0.15, -0.30), (0.25, -0.15), (8, 8))
    >>> b = compute_basin(gc.models.simplest, grid, params={"slope": 0.009}, steps=40, workers=0)
    >>> sorted(b.counts().items())                                       # doctest: +SKIP
    [('fell', 37), ('long (period 1)', 27)]
"""

from __future__ import annotations

import itertools
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._kernels import disk_jit
from ..hybrid.integrate import Integrator, StrideStatus
from ..maps.stride import return_map, stride_batch
from ..models.base import Model

__all__ = [
    "FELL",
    "LABEL_CODES",
    "MISSING",
    "UNDECIDED",
    "Basin",
    "BasinGait",
    "BasinGrid",
    "compute_basin",
]

FELL = -1  #: a stride ended without a strike
UNDECIDED = -2  #: neither converged nor fell within the stride budget
MISSING = -3  #: not computed yet (an unfinished store)
LABEL_CODES = {FELL: "fell", UNDECIDED: "undecided", MISSING: "not computed"}

HISTORY = 9  # post-impact states kept per point: cycles of period up to HISTORY - 1 are detected
MAX_TARGETS = 32  # padded number of gait states a point is compared with (one compilation for all)
MAX_NEWTON = 8  # Newton attempts per discovery pass


def default_integrator() -> Integrator:
    """Looser than the gait finder's default: labels need accuracy far below ``tol``, not 1e-11."""
    return Integrator(rtol=1e-8, atol=1e-10)


@dataclass(frozen=True)
class BasinGrid:
    """A grid over section coordinates ``axes``: ``shape[i]`` points from ``lo[i]`` to ``hi[i]``.

    ``fixed`` gives the other section coordinates (default: the reference gait's values).
    """

    axes: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape: tuple[int, ...]
    fixed: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        for name in ("axes", "lo", "hi", "shape"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        object.__setattr__(self, "lo", tuple(float(v) for v in self.lo))
        object.__setattr__(self, "hi", tuple(float(v) for v in self.hi))
        object.__setattr__(self, "fixed", {str(k): float(v) for k, v in dict(self.fixed).items()})
        n = len(self.axes)
        if n < 1:
            raise ValueError("BasinGrid: axes must name at least one section coordinate")
        if len(set(self.axes)) != n:
            raise ValueError(f"BasinGrid: axes must be distinct, got {self.axes}")
        if not (len(self.lo) == len(self.hi) == len(self.shape) == n):
            raise ValueError(
                f"BasinGrid: lo, hi and shape need one value per axis ({n}), got {len(self.lo)}, {len(self.hi)}, {len(self.shape)}"
            )
        for a, lo, hi, s in zip(self.axes, self.lo, self.hi, self.shape):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"BasinGrid: axis {a} needs finite lo < hi, got {lo:g}, {hi:g}")
            if not (isinstance(s, (int, np.integer)) and s >= 2):
                raise ValueError(f"BasinGrid: axis {a} needs at least 2 points, got {s!r}")
        for a in self.fixed:
            if a in self.axes:
                raise ValueError(f"BasinGrid: {a} is both an axis and fixed")

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def coords(self) -> list[np.ndarray]:
        return [np.linspace(lo, hi, int(s)) for lo, hi, s in zip(self.lo, self.hi, self.shape)]

    def check(self, names: Sequence[str]) -> None:
        """Every axis and fixed coordinate must be a section coordinate."""
        for a in (*self.axes, *self.fixed):
            if a not in names:
                raise ValueError(f"{a!r} is not a section coordinate; the model's section coordinates are: {', '.join(names)}")

    def to_dict(self) -> dict:
        return {"axes": list(self.axes), "lo": list(self.lo), "hi": list(self.hi), "shape": [int(s) for s in self.shape],
                "fixed": dict(sorted(self.fixed.items()))}


@dataclass(frozen=True)
class BasinGait:
    """A gait in a basin's legend: its k post-impact section states (``orbit``, (k, m)) and stability."""

    name: str
    k: int
    orbit: np.ndarray
    state: np.ndarray
    multipliers: np.ndarray
    stable: bool
    source: str  #: "catalogue" or "discovered"

    @property
    def label(self) -> str:
        return f"{self.name} (period {self.k})"

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "k": int(self.k),
            "orbit": np.asarray(self.orbit, dtype=float).tolist(),
            "state": np.asarray(self.state, dtype=float).tolist(),
            "multipliers": [[float(v.real), float(v.imag)] for v in np.asarray(self.multipliers, dtype=complex)],
            "stable": bool(self.stable),
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> "BasinGait":
        return cls(
            name=d["name"], k=int(d["k"]), orbit=np.asarray(d["orbit"], dtype=float), state=np.asarray(d["state"], dtype=float),
            multipliers=np.asarray([complex(a, b) for a, b in d["multipliers"]], dtype=complex),
            stable=bool(d["stable"]), source=d["source"],
        )


@dataclass(frozen=True)
class Basin:
    """Labels on a grid. Arrays have the grid's shape; ``end_state`` has a last axis of section coordinates.

    ``cycle``: the period q ≥ 1 of the cycle an undecided point ended on (0: none found).
    ``strides``: strides integrated in total (work done, for rates).
    """

    model: str
    params: dict
    grid: BasinGrid
    section_names: tuple[str, ...]
    base_state: np.ndarray  #: section state of the grid's fixed coordinates (axes at their first value)
    labels: np.ndarray
    steps: np.ndarray
    fall_step: np.ndarray
    fall_status: np.ndarray
    end_state: np.ndarray
    cycle: np.ndarray
    gaits: tuple[BasinGait, ...]
    n_steps: int
    tol: float
    integrator: dict
    wall_time: float = float("nan")
    chunks_computed: int = 0
    timings: dict = field(default_factory=dict)  #: seconds spent on gaits, scout, chunks, discovery

    def legend(self) -> dict[int, str]:
        """Label value → text, for every code and gait (also those with no point)."""
        out = {i: g.label for i, g in enumerate(self.gaits)}
        out.update({FELL: LABEL_CODES[FELL], UNDECIDED: LABEL_CODES[UNDECIDED]})
        if np.any(self.labels == MISSING):
            out[MISSING] = LABEL_CODES[MISSING]
        return out

    def counts(self) -> dict[str, int]:
        """Number of points per label text."""
        values, n = np.unique(self.labels, return_counts=True)
        legend = self.legend()
        return {legend.get(int(v), str(int(v))): int(c) for v, c in zip(values, n)}

    @property
    def fraction_converged(self) -> float:
        return float(np.mean(self.labels >= 0))

    @property
    def strides(self) -> int:
        return int(np.sum(self.steps) + np.sum(self.labels == FELL))

    def summary(self) -> dict[str, Any]:
        """The CLI's JSON summary."""
        return {
            "model": self.model,
            "params": {k: float(v) for k, v in self.params.items()},
            "grid": self.grid.to_dict(),
            "points": int(self.labels.size),
            "steps": int(self.n_steps),
            "tol": float(self.tol),
            "label_codes": {str(k): v for k, v in LABEL_CODES.items()},
            "counts": self.counts(),
            "label_counts": {str(k): int(np.sum(self.labels == k)) for k in self.legend()},
            "fraction_converged": self.fraction_converged,
            "gaits": [g.to_dict() for g in self.gaits],
            "strides": self.strides,
            "chunks_computed": int(self.chunks_computed),
            "wall_time_s": float(self.wall_time),
            "timings_s": {k: float(v) for k, v in self.timings.items()},
        }

    def to_dataset(self):
        """An xarray Dataset (coordinates, labels, steps, fall step, metadata in ``attrs``)."""
        import xarray as xr

        dims = tuple(self.grid.axes)
        coords = {a: c for a, c in zip(dims, self.grid.coords())}
        data = {
            "label": (dims, self.labels),
            "steps": (dims, self.steps),
            "fall_step": (dims, self.fall_step),
            "fall_status": (dims, self.fall_status),
            "cycle": (dims, self.cycle),
            "end_state": ((*dims, "section"), self.end_state),
        }
        ds = xr.Dataset(data, coords=coords)
        ds.attrs.update(_metadata(self.model, self.params, self.grid, self.section_names, self.base_state, self.gaits,
                                  self.n_steps, self.tol, self.integrator))
        return ds

    @classmethod
    def from_dataset(cls, ds, wall_time: float = float("nan"), chunks_computed: int = 0) -> "Basin":
        a = ds.attrs
        meta = json.loads(a["gaitcycle_basin"]) if isinstance(a.get("gaitcycle_basin"), str) else a["gaitcycle_basin"]
        g = meta["grid"]
        return cls(
            model=meta["model"], params=dict(meta["params"]),
            grid=BasinGrid(tuple(g["axes"]), tuple(g["lo"]), tuple(g["hi"]), tuple(g["shape"]), g["fixed"]),
            section_names=tuple(meta["section"]), base_state=np.asarray(meta["base_state"], dtype=float),
            labels=np.asarray(ds["label"].values), steps=np.asarray(ds["steps"].values),
            fall_step=np.asarray(ds["fall_step"].values), fall_status=np.asarray(ds["fall_status"].values),
            end_state=np.asarray(ds["end_state"].values), cycle=np.asarray(ds["cycle"].values),
            gaits=tuple(BasinGait.from_dict(d) for d in meta["gaits"]), n_steps=int(meta["steps"]),
            tol=float(meta["tol"]), integrator=dict(meta["integrator"]), wall_time=wall_time, chunks_computed=chunks_computed,
        )


def _metadata(model, params, grid, section_names, base_state, gaits, n_steps, tol, integrator) -> dict:
    """Store attributes: one JSON document (exact floats) plus a few plain keys for browsing."""
    meta = {
        "model": model,
        "params": {k: float(v) for k, v in sorted(params.items())},
        "grid": grid.to_dict(),
        "section": list(section_names),
        "base_state": [float(v) for v in base_state],
        "steps": int(n_steps),
        "tol": float(tol),
        "integrator": integrator,
        "label_codes": {str(k): v for k, v in LABEL_CODES.items()},
        "gaits": [g.to_dict() for g in gaits],
    }
    legend = {str(i): g.label for i, g in enumerate(gaits)}
    return {"gaitcycle_basin": json.dumps(meta, sort_keys=True), "model": model, "legend": json.dumps(legend)}


# --------------------------------------------------------------------------- the compiled chunk


def _chunk_kernel(system, section, integ, z0, p, targets, target_label, tol, cycle_tol, n_steps, x_idle):
    """Walk a batch of section states. targets (T, m); target_label (T,), negative for padding rows."""
    B, m = z0.shape
    lift = jax.vmap(lambda z: section.lift(z, p))
    chart = jax.vmap(lambda x: section.chart(x, p))
    walk = lambda xs: stride_batch(system, xs, p, integ)  # noqa: E731  (lanes refilled as strides end)

    # No NaN may enter a max-reduction here: XLA on CPU returns -inf for max(NaN, ...) once the
    # batch is wide enough to vectorise (seen at 72 lanes), so padding is masked, never NaN.
    valid = target_label >= 0

    def classify(z):
        d = jnp.max(jnp.abs(z[:, None, :] - targets[None, :, :]), axis=-1)  # (B, T)
        d = jnp.where(valid[None, :], d, jnp.inf)
        j = jnp.argmin(d, axis=1)
        return d[jnp.arange(B), j] < tol, target_label[j]

    x0 = lift(z0)
    hit0, lab0 = classify(z0)
    label0 = jnp.where(hit0, lab0, UNDECIDED).astype(jnp.int32)
    hist0 = jnp.repeat(z0[:, None, :], HISTORY, axis=1)
    zeros = jnp.zeros(B, jnp.int32)
    init = (jnp.asarray(0, jnp.int32), x0, z0, label0, zeros, zeros - 1, zeros, hist0)

    def cond(c):
        i, label = c[0], c[3]
        return (i < n_steps) & jnp.any(label == UNDECIDED)

    def body(c):
        i, x, z, label, steps, fall_step, fall_status, hist = c
        active = label == UNDECIDED
        s = walk(jnp.where(active[:, None], x, x_idle[None, :]))
        ok = s.status == StrideStatus.STRIKE
        z_new = chart(jnp.where(ok[:, None], s.x_plus, 0.0))
        hit, lab = classify(z_new)
        fell = active & ~ok
        moved = active & ok
        label = jnp.where(fell, FELL, jnp.where(moved & hit, lab, label))
        steps = jnp.where(moved, i + 1, steps)
        fall_step = jnp.where(fell, i + 1, fall_step)
        fall_status = jnp.where(fell, s.status, fall_status)
        x = jnp.where(moved[:, None], s.x_plus, x)
        z = jnp.where(moved[:, None], z_new, z)
        slot = (i + 1) % HISTORY
        hist = hist.at[:, slot].set(jnp.where(moved[:, None], z_new, hist[:, slot]))
        return (i + 1, x, z, label, steps, fall_step, fall_status, hist)

    i, x, z, label, steps, fall_step, fall_status, hist = jax.lax.while_loop(cond, body, init)
    # the cycle an undecided point ends on: smallest q with ||z_N - z_{N-q}|| < cycle_tol
    last = hist[:, i % HISTORY]
    qs = jnp.arange(1, HISTORY)
    back = hist[:, (i - qs) % HISTORY]  # (B, H-1, m)
    dq = jnp.max(jnp.abs(back - last[:, None, :]), axis=-1)
    close = (dq < cycle_tol) & (qs[None, :] <= i)
    cycle = jnp.where(jnp.any(close, axis=1), qs[jnp.argmax(close, axis=1)], 0)
    cycle = jnp.where(label == UNDECIDED, cycle, 0).astype(jnp.int32)
    return label, steps, fall_step, fall_status.astype(jnp.int32), z, cycle


@dataclass(frozen=True)
class _Job:
    """Everything a worker needs to compute any chunk (small and picklable)."""

    model: Any  # a registered model's name, or the Model itself
    params: dict
    integrator: Integrator
    block: tuple[int, ...]
    grid: BasinGrid
    base_state: np.ndarray
    axis_index: tuple[int, ...]
    targets: np.ndarray
    target_label: np.ndarray
    x_idle: np.ndarray
    tol: float
    n_steps: int


def _resolve_model(model) -> Model:
    if isinstance(model, Model):
        return model
    from ..models import get_model

    return get_model(model)


def _chunk_slices(grid: BasinGrid, block, idx) -> tuple[slice, ...]:
    return tuple(slice(i * b, min((i + 1) * b, s)) for i, b, s in zip(idx, block, grid.shape))


def _points(job: _Job, slices) -> np.ndarray:
    """Section states of a block, padded to the full block shape by repeating its last point."""
    sub = [c[s] for c, s in zip(job.grid.coords(), slices)]
    sub = [np.concatenate([c, np.full(b - len(c), c[-1])]) for c, b in zip(sub, job.block)]
    mesh = np.meshgrid(*sub, indexing="ij")
    z = np.tile(job.base_state, (int(np.prod(job.block)), 1))
    for a, mgrid in zip(job.axis_index, mesh):
        z[:, a] = mgrid.ravel()
    return z


def _run_points(job: _Job, z: np.ndarray):
    import gaitcycle  # noqa: F401  (float64 and the compilation cache, also in a fresh worker)

    if not jax.config.jax_enable_x64:
        raise RuntimeError("basin chunk: float64 is not enabled in this process")
    model = _resolve_model(job.model)
    p = model.make_params(job.params)
    args = (jnp.asarray(z), p, jnp.asarray(job.targets), jnp.asarray(job.target_label, dtype=jnp.int32),
            jnp.asarray(job.tol), jnp.asarray(10.0 * job.tol), jnp.asarray(job.n_steps, dtype=jnp.int32),
            jnp.asarray(job.x_idle))
    out = disk_jit(_chunk_kernel, (model.system, model.section, job.integrator), args)
    return [np.asarray(a) for a in out]


def run_chunk(job: _Job, idx: tuple[int, ...]) -> dict:
    """Compute one chunk (the task run by a Dask worker); arrays cut to the chunk's true extent."""
    slices = _chunk_slices(job.grid, job.block, idx)
    label, steps, fall_step, fall_status, z_end, cycle = _run_points(job, _points(job, slices))
    ext = tuple(s.stop - s.start for s in slices)
    cut = tuple(slice(0, e) for e in ext)
    shape = tuple(job.block)
    m = z_end.shape[-1]
    return {
        "idx": tuple(idx),
        "label": label.reshape(shape)[cut].astype(np.int16),
        "steps": steps.reshape(shape)[cut].astype(np.int32),
        "fall_step": fall_step.reshape(shape)[cut].astype(np.int32),
        "fall_status": fall_status.reshape(shape)[cut].astype(np.int8),
        "cycle": cycle.reshape(shape)[cut].astype(np.int8),
        "end_state": z_end.reshape(*shape, m)[cut].astype(np.float64),
    }


# --------------------------------------------------------------------------- gaits and discovery


@eqx.filter_jit
def _orbit_kernel(system, section, integ, z, p, k: int):
    def one(zc, _):
        zn, _, _, _ = return_map(system, section, zc, p, 1, integ)
        return zn, zc

    _, zs = jax.lax.scan(one, z, None, length=k)
    return zs


def _basin_gait(model, g, name, source) -> BasinGait:
    p = model.make_params(g.params)
    z = jnp.asarray(g.section_state)
    orbit = np.asarray(g.section_state)[None, :] if g.k == 1 else np.asarray(
        _orbit_kernel(model.system, model.section, Integrator(), z, p, int(g.k)))
    return BasinGait(name=name, k=int(g.k), orbit=orbit, state=np.asarray(g.state), multipliers=np.asarray(g.multipliers),
                     stable=bool(g.stable), source=source)


def _near(z, gaits, radius) -> bool:
    return any(np.min(np.max(np.abs(g.orbit - z[None, :]), axis=1)) < radius for g in gaits)


def catalogue_gaits(model: Model, params: Mapping[str, float]) -> list[BasinGait]:
    """The model's catalogued gaits that Newton finds at ``params`` (stable and unstable), without repeats."""
    from ..cycles.gait import find_gait

    out: list[BasinGait] = []
    for name in model.gaits:
        g = find_gait(model, params=dict(params), gait=name, throw=False)
        if not g.converged:
            continue
        bg = _basin_gait(model, g, name, "catalogue")
        if not _near(bg.orbit[0], out, 1e-7):
            out.append(bg)
    return out


def discover(model: Model, params, z_end, cycle, gaits, tol, *, max_newton: int = MAX_NEWTON) -> list[BasinGait]:
    """New stable gaits seeded by points that ended on cycles (``cycle > 0``), confirmed by Newton on Pᵍ.

    Candidates are taken in the given order; a candidate within 10 tol (the cycle
    test's tolerance) of a stable gait's state or of an earlier Newton start is skipped,
    so one attractor costs one Newton solve. Unstable gaits do not mask candidates: a
    period-2 attractor is born right beside the period-1 gait it doubled from.
    """
    from ..cycles.gait import find_gait

    found: list[BasinGait] = []
    tried: list[np.ndarray] = []
    radius = 10.0 * tol
    stable = [g for g in gaits if g.stable]
    n_known = sum(1 for g in gaits if g.source == "discovered")
    for z, q in zip(np.asarray(z_end), np.asarray(cycle)):
        if q <= 0 or not np.all(np.isfinite(z)):
            continue
        if _near(z, [*stable, *found], radius) or any(np.max(np.abs(t - z)) < radius for t in tried):
            continue
        if len(tried) >= max_newton:
            break
        tried.append(z)
        x = model.section.lift(jnp.asarray(z), model.make_params(params))
        g = find_gait(model, np.asarray(x), params=dict(params), k=int(q), throw=False)
        if not (g.converged and g.stable):
            continue
        bg = _basin_gait(model, g, f"found-{n_known + len(found) + 1}", "discovered")
        if not _near(bg.orbit[0], [*gaits, *found], 1e-6):
            found.append(bg)
    return found


def _targets(gaits: Sequence[BasinGait], m: int):
    rows = [(z, i) for i, g in enumerate(gaits) if g.stable for z in g.orbit]
    if len(rows) > MAX_TARGETS:
        raise ValueError(f"basin: {len(rows)} stable gait states exceed the limit of {MAX_TARGETS}")
    targets = np.zeros((MAX_TARGETS, m))
    labels = np.full(MAX_TARGETS, UNDECIDED, dtype=np.int32)
    for r, (z, i) in enumerate(rows):
        targets[r], labels[r] = z, i
    return targets, labels


# --------------------------------------------------------------------------- in-memory sink


class _MemorySink:
    """Where chunk results go when there is no store."""

    def __init__(self, grid: BasinGrid, m: int, block, meta):
        shape = tuple(grid.shape)
        self.block = tuple(block)
        self.n_chunks = tuple(-(-s // b) for s, b in zip(shape, self.block))
        self.arrays = {
            "label": np.full(shape, MISSING, np.int16), "steps": np.zeros(shape, np.int32),
            "fall_step": np.full(shape, -1, np.int32), "fall_status": np.zeros(shape, np.int8),
            "cycle": np.zeros(shape, np.int8), "end_state": np.full((*shape, m), np.nan),
        }
        self.done = np.zeros(self.n_chunks, dtype=bool)
        self.meta = dict(meta)

    def write_chunk(self, res):
        sl = tuple(slice(i * b, i * b + e) for i, b, e in zip(res["idx"], self.block, res["label"].shape))
        for k, v in self.arrays.items():
            v[sl] = res[k]
        self.done[res["idx"]] = True

    def read(self):
        return {k: v.copy() for k, v in self.arrays.items()}

    def relabel(self, labels, steps):
        self.arrays["label"][...] = labels
        self.arrays["steps"][...] = steps

    def set_meta(self, **kw):
        self.meta.update(kw)


# --------------------------------------------------------------------------- the driver


def _block_shape(shape, chunk: int):
    """A rectangular block of about ``chunk`` points: whole trailing axes first."""
    block = [1] * len(shape)
    left = max(1, int(chunk))
    for i in range(len(shape) - 1, -1, -1):
        block[i] = max(1, min(int(shape[i]), left))
        left = max(1, left // block[i])
    return tuple(block)


def _fingerprint(model_name, params, grid, n_steps, tol, integ: Integrator, block, discover_: bool) -> dict:
    return {
        "model": model_name,
        "params": {k: float(v) for k, v in sorted(params.items())},
        "grid": grid.to_dict(),
        "steps": int(n_steps),
        "tol": float(tol),
        "integrator": _integrator_dict(integ),
        "chunk_shape": [int(b) for b in block],
        "discover": bool(discover_),
    }


def _integrator_dict(integ: Integrator) -> dict:
    solver = type(integ).__name__ if hasattr(integ, "flow_to_guard") else type(integ.solver).__name__
    return {"solver": solver, "rtol": float(integ.rtol), "atol": float(integ.atol),
            "t_max": float(integ.t_max), "max_steps": int(integ.max_steps)}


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
    integrator: Integrator | None = None,
    chunk: int = 256,
    store=None,
    workers: int | None = None,
    scheduler: str | None = None,
    discover_new: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> Basin:
    """Label every point of ``grid`` by the attractor it walks to (see the module docstring).

    ``steps``: stride budget per point. ``tol``: max-norm distance, in section
    coordinates, that counts as landing on a gait. ``chunk``: points per chunk.
    ``store``: a Zarr store path (resumable). ``workers``: local Dask workers (default:
    the CPU count; 0 runs in this process without Dask). ``scheduler``: address of a
    running Dask scheduler. ``progress(done, total)`` after each chunk.
    """
    if not isinstance(model, Model):
        raise ValueError(f"compute_basin: model must be a Model, got {type(model).__name__}")
    if not isinstance(grid, BasinGrid):
        raise ValueError(f"compute_basin: grid must be a BasinGrid, got {type(grid).__name__}")
    if not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise ValueError(f"compute_basin: steps must be an integer >= 1, got {steps!r}")
    if not (isinstance(tol, (int, float)) and 0 < tol < 1):
        raise ValueError(f"compute_basin: tol must be in (0, 1), got {tol!r}")
    if not (isinstance(chunk, (int, np.integer)) and chunk >= 1):
        raise ValueError(f"compute_basin: chunk must be a positive integer, got {chunk!r}")
    if workers is not None and not (isinstance(workers, (int, np.integer)) and workers >= 0):
        raise ValueError(f"compute_basin: workers must be an integer >= 0, got {workers!r}")
    names = tuple(model.section.names)
    grid.check(names)
    integ = integrator or default_integrator()
    p = model.make_params(params)
    pf = {k: float(v) for k, v in p.items()}
    block = _block_shape(grid.shape, chunk)
    fp = _fingerprint(model.name, pf, grid, steps, tol, integ, block, discover_new)
    m = len(names)
    t0 = time.perf_counter()

    sink = None
    if store is not None:
        from ..io.basin_store import BasinStore

        sink = BasinStore.open_existing(store, fp)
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
    ref = next((g for g in gaits if g.stable), gaits[0] if gaits else None)
    x_idle = np.asarray(model.section.lift(jnp.asarray(ref.orbit[0] if ref is not None else base_state), p))

    def job_for(gs):
        targets, tlabel = _targets(gs, m)
        return _Job(_model_ref(model), pf, integ, block, grid, base_state, axis_index, targets, tlabel, x_idle,
                    float(tol), int(steps))

    executor = None
    try:
        if sink is None:
            if discover_new:
                t1 = time.perf_counter()
                gaits = gaits + _scout(model, pf, job_for(gaits), gaits, tol)
                timings["scout"] = time.perf_counter() - t1
            meta = _metadata(model.name, pf, grid, names, base_state, gaits, steps, tol, _integrator_dict(integ))
            meta["n_before_final_discovery"] = len(gaits)
            if store is not None:
                from ..io.basin_store import BasinStore

                sink = BasinStore.create(store, fp, grid, names, block, meta)
            else:
                sink = _MemorySink(grid, m, block, meta)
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
        if hasattr(sink, "finalize"):
            sink.finalize()
    finally:
        if executor is not None:
            executor.close()
    wall = time.perf_counter() - t0
    return _basin_from_sink(sink, wall, computed, timings)


def _model_ref(model: Model):
    from ..models import _REGISTRY

    return model.name if _REGISTRY.get(model.name) is model else model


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


def _scout(model, pf, job: _Job, gaits, tol) -> list[BasinGait]:
    """One chunk of points spread evenly over the grid, walked with the catalogue's gaits as targets."""
    B = int(np.prod(job.block))
    flat = np.unique(np.round(np.linspace(0, job.grid.size - 1, B)).astype(int))
    flat = np.concatenate([flat, np.full(B - len(flat), flat[-1])])
    coords = job.grid.coords()
    idx = np.unravel_index(flat, job.grid.shape)
    z = np.tile(job.base_state, (B, 1))
    for a, c, ii in zip(job.axis_index, coords, idx):
        z[:, a] = c[ii]
    label, _, _, _, z_end, cycle = _run_points(job, z)
    return discover(model, pf, z_end, np.where(label == UNDECIDED, cycle, 0), gaits, tol)


def _final_discovery(model, pf, sink, gaits, tol, names, base_state, grid, steps, integ):
    """Cycles left undecided after the grid: confirm new gaits by Newton, label the points that end on them.

    Idempotent: the candidates are the points still undecided or labelled with a gait of
    this pass, so a rerun after a kill finds the same gaits and the same labels.
    """
    meta = sink.meta
    n0 = int(meta["n_before_final_discovery"])
    arrays = sink.read()
    labels, cycle = arrays["label"].astype(np.int32), arrays["cycle"].astype(np.int32)
    cand = (cycle > 0) & ((labels == UNDECIDED) | (labels >= n0))
    if not np.any(cand):
        return
    base = list(gaits[:n0])
    z_end = arrays["end_state"][cand]
    found = discover(model, pf, z_end, cycle[cand], base, tol)
    all_gaits = base + found
    new_labels = labels.copy()
    new_labels[cand] = UNDECIDED
    new_steps = arrays["steps"].copy()
    for j, g in enumerate(found):
        d = np.min(np.max(np.abs(z_end[:, None, :] - g.orbit[None, :, :]), axis=-1), axis=1)
        hit = d < tol
        sub = new_labels[cand]
        sub[hit & (sub == UNDECIDED)] = n0 + j
        new_labels[cand] = sub
    new_steps[cand & (new_labels >= n0)] = steps
    meta_new = _metadata(model.name, pf, grid, names, base_state, all_gaits, steps, tol, _integrator_dict(integ))
    meta_new["n_before_final_discovery"] = n0
    sink.set_meta(**meta_new)
    sink.relabel(new_labels.astype(np.int16), new_steps.astype(np.int32))


def _basin_from_sink(sink, wall, computed, timings) -> Basin:
    meta = json.loads(sink.meta["gaitcycle_basin"])
    g = meta["grid"]
    a = sink.read()
    return Basin(
        model=meta["model"], params=dict(meta["params"]),
        grid=BasinGrid(tuple(g["axes"]), tuple(g["lo"]), tuple(g["hi"]), tuple(g["shape"]), g["fixed"]),
        section_names=tuple(meta["section"]), base_state=np.asarray(meta["base_state"], dtype=float),
        labels=a["label"], steps=a["steps"], fall_step=a["fall_step"], fall_status=a["fall_status"],
        end_state=a["end_state"], cycle=a["cycle"], gaits=tuple(BasinGait.from_dict(d) for d in meta["gaits"]),
        n_steps=int(meta["steps"]), tol=float(meta["tol"]), integrator=dict(meta["integrator"]),
        wall_time=wall, chunks_computed=computed, timings=timings,
    )
