"""The compiled chunk of a basin: walk a block of grid points until each lands on a gait, falls, or runs out of strides.

Each chunk is one jitted, vmapped computation: a ``lax.while_loop`` over strides
(``stride_batch``, lanes refilled as strides end) in which finished points stop (their
lanes walk the reference gait, a cheap and well-behaved stride) and the loop ends when
every point is done. A falling point is a status, never an exception. Every chunk is
computed by the same compiled function at the same lane positions, so results do not
depend on where or in which order chunks run. ``run_chunk`` is the task a Dask worker runs.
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
from ...maps.stride import stride_batch
from ...models.base import Model
from .result import FELL, UNDECIDED, BasinGait, BasinGrid

__all__ = ["HISTORY", "MAX_TARGETS", "run_chunk"]

HISTORY = 9  # post-impact states kept per point: cycles of period up to HISTORY - 1 are detected
MAX_TARGETS = 32  # padded number of gait states a point is compared with (one compilation for all)


def _chunk_kernel(system, section, integ, z0, p, targets, target_label, tol, cycle_tol, n_steps, x_idle):
    """Walk a batch of section states. targets (T, m); target_label (T,), negative for padding rows."""
    B, m = z0.shape
    lift = jax.vmap(lambda z: section.lift(z, p))
    chart = jax.vmap(lambda x: section.chart(x, p))
    walk = lambda xs: stride_batch(system, xs, p, integrator=integ)  # noqa: E731  (lanes refilled as strides end)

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
        i, x, z, label, steps, fell_at, fall_status, hist = c
        active = label == UNDECIDED
        s = walk(jnp.where(active[:, None], x, x_idle[None, :]))
        ok = s.status == StrideStatus.STRIKE
        z_new = chart(jnp.where(ok[:, None], s.x_plus, 0.0))
        hit, lab = classify(z_new)
        fell = active & ~ok
        moved = active & ok
        label = jnp.where(fell, FELL, jnp.where(moved & hit, lab, label))
        steps = jnp.where(moved, i + 1, steps)
        fell_at = jnp.where(fell, i, fell_at)  # 0-based: the stride that failed
        fall_status = jnp.where(fell, s.status, fall_status)
        x = jnp.where(moved[:, None], s.x_plus, x)
        z = jnp.where(moved[:, None], z_new, z)
        slot = (i + 1) % HISTORY
        hist = hist.at[:, slot].set(jnp.where(moved[:, None], z_new, hist[:, slot]))
        return (i + 1, x, z, label, steps, fell_at, fall_status, hist)

    i, x, z, label, steps, fell_at, fall_status, hist = jax.lax.while_loop(cond, body, init)
    # the cycle an undecided point ends on: smallest q with ||z_N - z_{N-q}|| < cycle_tol
    last = hist[:, i % HISTORY]
    qs = jnp.arange(1, HISTORY)
    back = hist[:, (i - qs) % HISTORY]  # (B, H-1, m)
    dq = jnp.max(jnp.abs(back - last[:, None, :]), axis=-1)
    close = (dq < cycle_tol) & (qs[None, :] <= i)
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
    x_idle: np.ndarray
    tol: float
    n_steps: int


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
    args = (jnp.asarray(z), p, jnp.asarray(job.targets), jnp.asarray(job.target_label, dtype=jnp.int32),
            jnp.asarray(job.tol), jnp.asarray(10.0 * job.tol), jnp.asarray(job.n_steps, dtype=jnp.int32),
            jnp.asarray(job.x_idle))
    out = disk_jit(_chunk_kernel, (model.system, model.section, job.integrator), args)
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
