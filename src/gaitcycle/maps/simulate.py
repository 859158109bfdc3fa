"""Multi-stride simulation with dense trajectories, for plots, animations and fall reports."""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..hybrid.integrate import Integrator, StrideStatus, flow_to_guard
from ..hybrid.system import HybridSystem

__all__ = ["Walk", "simulate"]


@dataclass(frozen=True)
class Walk:
    """A simulated walk.

    ``strike_times``: absolute times of the strikes; ``post_impact``: the state after
    each strike (row 0 is the start). ``t``, ``x``: dense samples of the whole walk
    (time increasing; the state jumps at strikes). ``fell_at``: index of the stride in
    which the walk ended without a strike (None if all ``steps`` strides completed),
    with ``reason``.
    """

    strike_times: np.ndarray
    post_impact: np.ndarray
    pre_impact: np.ndarray
    t: np.ndarray
    x: np.ndarray
    stride_index: np.ndarray
    fell_at: int | None
    reason: str

    @property
    def fell(self) -> bool:
        return self.fell_at is not None

    @property
    def steps(self) -> int:
        return len(self.strike_times)


@eqx.filter_jit
def _dense_stride(system, x0, p, integ, n):
    t, x_minus, status, samples = flow_to_guard(system, x0, p, integ, dense=n)
    return t, x_minus, system.reset(x_minus, p), status, samples


def simulate(
    system: HybridSystem,
    x0,
    p,
    steps: int,
    *,
    integrator: Integrator | None = None,
    samples_per_phase: int = 60,
    fall_text: str = "",
) -> Walk:
    """Walk ``steps`` strides from the post-impact state ``x0``; stops at the first failure."""
    if not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise ValueError(f"steps must be an integer ≥ 1, got {steps!r}")
    if not (isinstance(samples_per_phase, int) and samples_per_phase >= 2):
        raise ValueError(f"samples_per_phase must be an int ≥ 2, got {samples_per_phase!r}")
    integ = integrator or Integrator()
    x = jnp.asarray(x0, dtype=float)
    t0 = 0.0
    strikes, posts, pres, ts, xs, idx = [], [np.asarray(x)], [], [], [], []
    fell_at, reason = None, f"completed {steps} strides"
    for i in range(int(steps)):
        t, x_minus, x_plus, status, (st, sx, valid) = _dense_stride(system, x, p, integ, samples_per_phase)
        status = StrideStatus(int(status))
        valid = np.asarray(valid)
        for j in range(valid.shape[0]):
            if valid[j]:
                ts.append(t0 + np.asarray(st[j]))
                xs.append(np.asarray(sx[j]))
                idx.append(np.full(samples_per_phase, i))
        if status != StrideStatus.STRIKE:
            fell_at = i
            reason = f"stride {i}: {status.describe()}"
            if status == StrideStatus.FELL and fall_text:
                reason += f" ({fall_text})"
            break
        t0 += float(t)
        strikes.append(t0)
        pres.append(np.asarray(x_minus))
        posts.append(np.asarray(x_plus))
        x = x_plus
    n = len(x0)
    return Walk(
        strike_times=np.asarray(strikes),
        post_impact=np.asarray(posts),
        pre_impact=np.asarray(pres).reshape(-1, n),
        t=np.concatenate(ts) if ts else np.zeros(0),
        x=np.concatenate(xs) if xs else np.zeros((0, n)),
        stride_index=np.concatenate(idx) if idx else np.zeros(0, int),
        fell_at=fell_at,
        reason=reason,
    )
