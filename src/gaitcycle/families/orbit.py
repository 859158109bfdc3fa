"""Orbit diagrams by brute force: iterate the stride map on a grid of parameter values.

For each λ on the grid, walk ``n_transient`` strides from a start state, then keep
the next ``n_keep`` post-impact states. With ``follow=True`` each value starts from
the previous value's final state (the attractor is followed up the grid, as in
Garcia et al. 1998, Fig. 4); otherwise every value starts from ``start``. Falls are
marked, never raised. The grid is split into ``chains`` contiguous pieces walked side
by side under ``vmap`` (each piece a ``lax.scan`` over its values when following),
and into batches of fixed shape for progress reports, so one compilation serves all.

This is the independent check on continuation: it uses only the stride map, no
Newton, no Jacobians.

    >>> import numpy as np, gaitcycle as gc
    >>> from gaitcycle.families import orbit_diagram
    >>> od = orbit_diagram(gc.models.simplest, "slope", [0.0145, 0.0165], n_transient=400, n_keep=8)
    >>> od.periods().tolist()       # period 1 below the doubling at 0.0150884, period 2 above
    [1, 2]

Near a period doubling the transient decays like |μ|ⁿ with |μ| → 1, so there the
detected period is unreliable for any finite ``n_transient``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._kernels import disk_jit, prefetch
from ..cycles.gait import Gait, find_gait
from ..hybrid.integrate import Integrator, StrideStatus
from ..maps.stride import iterate
from ..models import as_model
from ..models.base import Model
from .kernel import Lens

__all__ = ["OrbitDiagram", "orbit_diagram"]


@dataclass(frozen=True)
class OrbitDiagram:
    """Kept post-impact states on a parameter grid.

    ``values`` (G,); ``states`` (G, n_keep, n), NaN after a fall; ``fell`` (G,);
    ``fell_at`` (G,) the stride index of the fall (−1 if none), counted from the
    value's first stride; ``status`` (G,) the StrideStatus of the fall (0 if none).
    """

    model: str
    param_name: str
    params: dict
    state_names: tuple[str, ...]
    values: np.ndarray
    states: np.ndarray
    fell: np.ndarray
    fell_at: np.ndarray
    status: np.ndarray
    n_transient: int
    follow: bool

    def periods(self, tol: float = 1e-6) -> np.ndarray:
        """Smallest p with ‖x_{i+p} − x_i‖_∞ < tol for all kept i; 0 if none, −1 if the walker fell."""
        out = np.zeros(len(self.values), dtype=int)
        n_keep = self.states.shape[1]
        for g, xs in enumerate(self.states):
            if self.fell[g]:
                out[g] = -1
                continue
            for per in range(1, n_keep // 2 + 1):
                if np.max(np.abs(xs[per:] - xs[:-per])) < tol:
                    out[g] = per
                    break
        return out

    def first_change(self, before: int, after: int, tol: float = 1e-6) -> tuple[float, float] | None:
        """Bracket (λᵢ, λⱼ): λⱼ the first grid value of period ``after`` preceded by one of period
        ``before``, λᵢ the last such; values in between are undecided (period 0, slow transients)."""
        per = self.periods(tol)
        seen = None
        for j, q in enumerate(per):
            if q == before:
                seen = j
            elif q == after and seen is not None:
                return float(self.values[seen]), float(self.values[j])
        return None

    def loss_of_gait(self) -> tuple[float, float] | None:
        """Bracket (last walking λ, first λ from which the walker fell and kept falling to the grid's end)."""
        fell = self.fell
        if not fell[-1]:
            return None
        i = len(fell) - 1
        while i > 0 and fell[i - 1]:
            i -= 1
        if i == 0:
            return None
        return float(self.values[i - 1]), float(self.values[i])

    def to_frame(self):
        """Long table: one row per kept state (value index, λ, j, state…, fell)."""
        import pandas as pd

        G, K, n = self.states.shape
        cols = {
            "param": np.repeat(self.values, K),
            "j": np.tile(np.arange(K), G),
            "fell": np.repeat(self.fell, K),
        }
        for i, name in enumerate(self.state_names):
            cols[name] = self.states[:, :, i].ravel()
        return pd.DataFrame(cols)

    def save(self, path) -> None:
        """CSV (long table) or NPZ (arrays), chosen by the extension."""
        path = str(path)
        if path.endswith(".csv"):
            self.to_frame().to_csv(path, index=False, float_format="%.17g")
        elif path.endswith(".npz"):
            np.savez(path, values=self.values, states=self.states, fell=self.fell, fell_at=self.fell_at, status=self.status)
        else:
            raise ValueError(f"orbit diagram file {path!r}: use a .csv or .npz extension")


def _kernel(system, lens, integ, n_keep: int, x0s, p, lam, n_transient):
    """lam (C, L): C chains of L values; returns kept (C, L, n_keep, n), status, fell_at, final.

    Compiled once per model, lens, integrator, kept count and shape through ``disk_jit``
    (kept on disk: a later process neither traces nor compiles it)."""

    def chain(x0, lams):
        def per_value(x_start, value):
            pl = lens.set(p, value)
            # the transient, then the kept strides: x_{T+1} … x_{T+K} (NaN from a failure on)
            tr = iterate(system, x_start, pl, k=n_transient, integrator=integ, kmax=1)
            kp = iterate(system, tr.x, pl, k=n_keep, integrator=integ)
            kept = jnp.concatenate([kp.states[1:], kp.x[None, :]])
            early = tr.status != StrideStatus.STRIKE
            st = jnp.where(early, tr.status, kp.status)
            fell_at = jnp.where(early, tr.fell_at, jnp.where(kp.fell_at >= 0, n_transient + kp.fell_at, -1))
            valid = ~early & ((kp.fell_at < 0) | (jnp.arange(n_keep) < kp.fell_at))  # row j: after kept stride j
            kept = jnp.where(valid[:, None], kept, jnp.nan)
            x_next = jnp.where(st == StrideStatus.STRIKE, kp.x, x_start)
            return x_next, (kept, st, fell_at)

        final, out = jax.lax.scan(per_value, x0, lams)
        return out, final

    (kept, st, fell_at), final = jax.vmap(chain)(x0s, lam)
    return kept, st, fell_at, final


def orbit_diagram(
    model: Model,
    param: str | tuple,
    values,
    *,
    params: Mapping[str, Any] | None = None,
    start=None,
    n_transient: int = 300,
    n_keep: int = 32,
    follow: bool = True,
    chains: int | None = None,
    batch: int = 16,
    integrator: Integrator | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> OrbitDiagram:
    """Brute-force orbit diagram of ``model`` over ``values`` of the parameter ``param``.

    ``start``: a full post-impact state, a Gait, or one state per grid value (G, n)
    (default: the model's first catalogued gait at ``values[0]``); when following,
    each chain starts from the state of its first value. ``chains``: contiguous pieces walked side by
    side (default 1 when following, all values otherwise). ``batch``: values per
    chain per compiled call. ``progress(done, total)`` after each call.
    """
    values = np.asarray(values, dtype=float).ravel()
    if values.size < 1 or not np.all(np.isfinite(values)):
        raise ValueError(f"orbit_diagram: values must be finite numbers, got {values!r}")
    for name, v in (("n_transient", n_transient), ("n_keep", n_keep), ("batch", batch)):
        if not (isinstance(v, (int, np.integer)) and v >= (0 if name == "n_transient" else 1)):
            raise ValueError(f"orbit_diagram: {name} must be a non-negative integer, got {v!r}")
    lens = Lens((param,) if isinstance(param, str) else tuple(param))
    model = as_model(model, what="orbit_diagram: model")
    names = [q.name for q in model.params]
    if lens.path[0] not in names:
        raise ValueError(f"model {model.name!r} has no parameter {lens.path[0]!r}; its parameters are: {', '.join(names)}")
    integ = integrator or Integrator()
    base = {**(params or {}), lens.path[0]: float(values[0])} if len(lens.path) == 1 else dict(params or {})
    p = model.make_params(base)
    n = len(model.state_names)
    G = values.size
    C = int(chains) if chains is not None else (1 if follow else min(G, batch))
    L = -(-G // C) if 1 <= C <= G else 0  # chains out of range: refused below, after the start's check
    step = min(batch, L) if follow else 1
    static = (model.system, lens, integ, int(n_keep))
    if start is None:
        if L:  # the diagram's program compiles on the second core while the gait is found
            prefetch(_kernel, static, (np.zeros((C, n)), p, np.zeros((C, step)), np.asarray(int(n_transient))))
        start = find_gait(model, params=base, integrator=integ)
    x0 = np.asarray(start.state if isinstance(start, Gait) else start, dtype=float)
    if x0.shape not in ((n,), (G, n)):
        raise ValueError(
            f"orbit_diagram: start must be a Gait, a full state of {n} values or one per grid value ({G}, {n}); got shape {x0.shape}"
        )
    if not (1 <= C <= G):
        raise ValueError(f"orbit_diagram: chains must be in [1, {G}], got {chains!r}")
    padded = np.concatenate([values, np.full(C * L - G, values[-1])]).reshape(C, L)
    starts = np.broadcast_to(x0, (G, n)) if x0.ndim == 1 else x0
    starts = np.concatenate([starts, np.repeat(starts[-1:], C * L - G, axis=0)]).reshape(C, L, n)
    kept_all, st_all, fa_all = [], [], []
    x_chain = starts[:, 0].copy()
    done = 0
    for j0 in range(0, L, step):
        block = padded[:, j0 : j0 + step]
        if block.shape[1] < step:  # keep one shape: pad with the last value, drop afterwards
            block = np.concatenate([block, np.repeat(block[:, -1:], step - block.shape[1], axis=1)], axis=1)
        kept, st, fa, final = disk_jit(
            _kernel, static, (x_chain, p, block, np.asarray(int(n_transient))),  # numpy: jnp.asarray is a program per shape
        )
        take = min(step, L - j0)
        kept_all.append(np.asarray(kept)[:, :take])
        st_all.append(np.asarray(st)[:, :take])
        fa_all.append(np.asarray(fa)[:, :take])
        if follow:
            x_chain = np.asarray(final)
        elif j0 + step < L:
            x_chain = starts[:, j0 + step].copy()
        done += take * C
        if progress is not None:
            progress(min(done, G), G)
    kept = np.concatenate(kept_all, axis=1).reshape(C * L, n_keep, n)[:G]
    st = np.concatenate(st_all, axis=1).reshape(-1)[:G]
    fa = np.concatenate(fa_all, axis=1).reshape(-1)[:G]
    return OrbitDiagram(
        model=model.name,
        param_name=lens.name,
        params={a: float(np.asarray(b)) for a, b in p.items() if np.ndim(b) == 0 and a != lens.path[0]},
        state_names=tuple(model.state_names),
        values=values,
        states=kept,
        fell=st != StrideStatus.STRIKE,
        fell_at=fa,
        status=st,
        n_transient=int(n_transient),
        follow=bool(follow),
    )
