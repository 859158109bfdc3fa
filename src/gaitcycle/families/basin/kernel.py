"""The compiled chunk of a basin: walk a block of grid points until each lands on a gait, falls, or runs out of strides.

Each chunk is one jitted computation, the integrator's ``walk_batch``: with
``LeanDOP853`` on a one-domain walker, ``lanes`` points walk side by side and a lane takes
the chunk's next point as soon as its point stops (``hybrid.lean._walk_batch``); otherwise
the chunk walks a stride at a time (``hybrid.integrate.walk_by_strides``). A falling point
is a status, never an exception. A point's result does not depend on its lane, on the
other points or on ``lanes``, so results do not depend on where or in which order chunks
run. ``run_chunk`` is the task a Dask worker runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..._kernels import disk_jit
from ...hybrid.integrate import AbstractIntegrator, StrideStatus
from ...models.base import Model
from .result import FELL, UNDECIDED, BasinGait, BasinGrid

__all__ = ["HISTORY", "LANES", "MAX_TARGETS", "run_chunk"]

HISTORY = 9  # post-impact states kept per point: cycles of period up to HISTORY - 1 are detected
MAX_TARGETS = 32  # padded number of gait states a point is compared with (one compilation for all)
# points walked side by side in a chunk (``compute_basin(lanes=...)``). On 2 CPU cores, compass,
# 4000-point chunks: 250 lanes walked 4100 points/s per core, 125 or 500 lanes 3400-3700, 1000
# lanes 2900, and 200-point chunks on 200 lanes (no refill) 1300 (benchmarks/RESULTS.md).
LANES = 256


def _chunk_kernel(system, section, integ, lanes, z0, p, targets, target_label, tol, cycle_tol, n_steps):
    """Walk a batch of section states. targets (T, m); target_label (T,), negative for padding rows.

    Each point is one item of the integrator's ``walk_batch``; after each of its strides,
    ``visit`` charts the new state, compares it with the targets and keeps the last
    ``HISTORY`` states. A point stops on a target, at a fall or after ``n_steps`` strides.
    """
    B, m = z0.shape
    lift = jax.vmap(lambda z: section.lift(z, p))

    # No NaN may enter a max-reduction here: XLA on CPU returns -inf for max(NaN, ...) once the
    # batch is wide enough to vectorise (seen at 72 lanes), so padding is masked, never NaN.
    valid = target_label >= 0

    def classify(z):
        d = jnp.max(jnp.abs(z[None, :] - targets), axis=-1)  # (T,)
        d = jnp.where(valid, d, jnp.inf)
        j = jnp.argmin(d)
        return d[j] < tol, target_label[j]

    def visit(x_plus, status, mem):
        label, steps, fell_at, fall_status, z, hist = mem
        active = label == UNDECIDED  # a point that starts on a target walks one stride, unseen
        ok = status == StrideStatus.STRIKE
        z_new = section.chart(jnp.where(ok, x_plus, 0.0), p)
        hit, lab = classify(z_new)
        fell = active & ~ok
        moved = active & ok
        label = jnp.where(fell, FELL, jnp.where(moved & hit, lab, label))
        fell_at = jnp.where(fell, steps, fell_at)  # 0-based: the stride that failed
        fall_status = jnp.where(fell, status, fall_status)
        steps = jnp.where(moved, steps + 1, steps)
        z = jnp.where(moved, z_new, z)
        slot = steps % HISTORY
        hist = hist.at[slot].set(jnp.where(moved, z_new, hist[slot]))
        return label != UNDECIDED, (label, steps, fell_at, fall_status, z, hist)

    hit0, lab0 = jax.vmap(classify)(z0)
    zeros = jnp.zeros(B, jnp.int32)
    mem0 = (jnp.where(hit0, lab0, UNDECIDED).astype(jnp.int32), zeros, zeros - 1, zeros, z0,
            jnp.repeat(z0[:, None, :], HISTORY, axis=1))
    label, steps, fell_at, fall_status, z, hist = integ.walk_batch(system, lift(z0), p, visit, mem0, n_steps, lanes)
    # the cycle an undecided point ends on (it walked all n_steps strides): smallest q with
    # ||z_N - z_{N-q}|| < cycle_tol
    rows = jnp.arange(B)
    last = hist[rows, steps % HISTORY]
    qs = jnp.arange(1, HISTORY)
    back = hist[rows[:, None], (steps[:, None] - qs[None, :]) % HISTORY]  # (B, H-1, m)
    dq = jnp.max(jnp.abs(back - last[:, None, :]), axis=-1)
    close = (dq < cycle_tol) & (qs[None, :] <= steps[:, None])
    cycle = jnp.where(jnp.any(close, axis=1), qs[jnp.argmax(close, axis=1)], 0)
    cycle = jnp.where(label == UNDECIDED, cycle, 0).astype(jnp.int32)
    return label, steps, fell_at, fall_status.astype(jnp.int32), z, cycle


@dataclass(frozen=True)
class _Job:
    """Everything a worker needs to compute any chunk (small and picklable)."""

    model: Any  # a registered model's name, or the Model itself
    params: dict
    integrator: AbstractIntegrator
    block: tuple[int, ...]
    grid: BasinGrid
    base_state: np.ndarray
    axis_index: tuple[int, ...]
    targets: np.ndarray
    target_label: np.ndarray
    tol: float
    n_steps: int
    lanes: int = LANES


def _resolve_model(model) -> Model:
    if isinstance(model, Model):
        return model
    from ...models import get_model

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
    # numpy arguments: jnp.asarray of a host array is an XLA program of its own (one per shape)
    args = (np.asarray(z, dtype=float), p, np.asarray(job.targets, dtype=float), np.asarray(job.target_label, dtype=np.int32),
            np.asarray(float(job.tol)), np.asarray(10.0 * job.tol), np.asarray(job.n_steps, dtype=np.int32))
    out = disk_jit(_chunk_kernel, (model.system, model.section, job.integrator, job.lanes), args)
    return [np.asarray(a) for a in out]


def run_chunk(job: _Job, idx: tuple[int, ...]) -> dict:
    """Compute one chunk (the task run by a Dask worker); arrays cut to the chunk's true extent."""
    slices = _chunk_slices(job.grid, job.block, idx)
    label, steps, fell_at, fall_status, z_end, cycle = _run_points(job, _points(job, slices))
    ext = tuple(s.stop - s.start for s in slices)
    cut = tuple(slice(0, e) for e in ext)
    shape = tuple(job.block)
    m = z_end.shape[-1]
    return {
        "idx": tuple(idx),
        "label": label.reshape(shape)[cut].astype(np.int16),
        "steps": steps.reshape(shape)[cut].astype(np.int32),
        "fell_at": fell_at.reshape(shape)[cut].astype(np.int32),
        "fall_status": fall_status.reshape(shape)[cut].astype(np.int8),
        "cycle": cycle.reshape(shape)[cut].astype(np.int8),
        "end_state": z_end.reshape(*shape, m)[cut].astype(np.float64),
    }



def _targets(gaits: Sequence[BasinGait], m: int):
    rows = [(z, i) for i, g in enumerate(gaits) if g.stable for z in g.orbit]
    if len(rows) > MAX_TARGETS:
        raise ValueError(f"basin: {len(rows)} stable gait states exceed the limit of {MAX_TARGETS}")
    targets = np.zeros((MAX_TARGETS, m))
    labels = np.full(MAX_TARGETS, UNDECIDED, dtype=np.int32)
    for r, (z, i) in enumerate(rows):
        targets[r], labels[r] = z, i
    return targets, labels
