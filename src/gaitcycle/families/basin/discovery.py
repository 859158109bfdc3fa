"""The gaits of a basin's legend: the model's catalogue, and new attractors found by Newton.

Gaits come from the model's catalogue (stable ones are targets, unstable ones are kept
for the figure). A *scout* batch, one chunk of points spread over the grid, is walked
first; points that end on a cycle (‖z_N − z_{N−q}‖ < 10 tol for some q ≤ 8) seed Newton
on Pᵍ, and stable gaits that are new are added before the grid is computed. After the
grid, cycles still left undecided go through the same step (``_final_discovery``).
"""

from __future__ import annotations

from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ...hybrid.integrate import Integrator
from ...maps.stride import return_map
from ...models.base import Model
from .kernel import _run_points
from .result import UNDECIDED, BasinGait, _metadata

__all__ = ["MAX_NEWTON", "catalogue_gaits", "discover"]

MAX_NEWTON = 8  # Newton attempts per discovery pass


@eqx.filter_jit
def _orbit_kernel(system, section, integ, z, p, k: int):
    def one(zc, _):
        zn, _, _, _ = return_map(system, section, zc, p, k=1, integrator=integ)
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
    from ...cycles.gait import find_gait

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
    from ...cycles.gait import find_gait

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



def _scout(model, pf, job, gaits, tol) -> list[BasinGait]:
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
    meta_new = _metadata(model.name, pf, grid, names, base_state, all_gaits, steps, tol, integ.settings())
    meta_new["n_before_final_discovery"] = n0
    sink.set_meta(**meta_new)
    sink.relabel(new_labels.astype(np.int16), new_steps.astype(np.int32))
