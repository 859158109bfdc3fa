"""Branch switching at a period doubling, and the period-doubling cascade.

At a period doubling of a period-k gait (z*, λ*), a multiplier of DPᵏ_z is −1 with
eigenvector v, and a branch of period-2k gaits leaves (z*, λ*) tangent to (v, 0)
(the flip normal form: z ↦ −z + a z λ + b z³ has period-2 points z² ≈ −aλ/b, so
λ − λ* = O(|z − z*|²)). The first period-2k point is found by the bordered
corrector from û = (z* + h v, λ*) on the hyperplane ⟨t₀, u − û⟩_θ = 0, t₀ = (v, 0):
that hyperplane meets the period-2k branch at O(h²) from û but the period-k branch
only at O(h), so Newton lands on the new branch. The landing is checked: the
point must not be a period-k gait (‖Pᵏ(z) − z‖ well away from 0), else h is doubled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ..cycles.gait import GaitNotFound
from .branch import Branch, SpecialPoint
from .continuation import Runner
from .problem import ContinuationOptions, GaitProblem, PseudoArclength

__all__ = ["cascade", "switch_branch"]


def switch_branch(
    problem: GaitProblem,
    branch: Branch,
    point: SpecialPoint,
    algorithm: PseudoArclength | None = None,
    options: ContinuationOptions | None = None,
    *,
    amplitude: float | None = None,
    progress: Callable[[int, float], None] | None = None,
) -> Branch:
    """Continue the period-2k branch born at the period doubling ``point`` of ``branch``.

    ``amplitude``: the first offset h along the critical eigenvector, in the θ-norm
    (default ``|options.ds|``). Raises GaitNotFound if no period-2k gait is found
    within four doublings of h.
    """
    algorithm = algorithm or PseudoArclength()
    options = options or ContinuationOptions()
    if not algorithm.leaves_along_eigenvectors:
        raise ValueError("switch_branch needs PseudoArclength(): the new branch leaves the bifurcation at λ = λ*")
    if point.kind != "period-doubling" or point.eigenvector is None:
        raise ValueError(f"switch_branch needs a period-doubling point with its eigenvector, got kind {point.kind!r}")
    k2 = 2 * branch.k
    p = problem.model.make_params(branch.params)
    runner = Runner(problem, algorithm, options, p, k2)
    m = runner.m
    v = np.asarray(point.eigenvector, dtype=float)
    t0 = np.concatenate([v, [0.0]])
    t0 = t0 / np.sqrt(np.sum(runner.w * t0 * t0))
    u_star = np.concatenate([np.asarray(point.section_state, dtype=float), [point.param]])
    h = float(amplitude if amplitude is not None else abs(options.ds))
    why = "no trial"
    for _ in range(5):
        for sign in (1.0, -1.0):
            u_pred = u_star + sign * h * t0
            pt = runner.corr(u_pred, runner.w * t0, sign * t0)
            good, failure = runner.ok(pt)
            if not good:
                why = failure.text
                continue
            u1 = np.asarray(pt.u)
            # a period-k gait satisfies Pᵏ(z) = z; a period-2k point near z* has Pᵏ(z) − z ≈ −2(z − z*)
            back = runner.corr(u1, runner.e, runner.e, k=branch.k, max_iter=0)
            dist = np.linalg.norm(u1[:m] - u_star[:m])
            if float(back.residual) > 0.5 * dist:
                first = runner.record(pt)
                origin = {
                    "from": "period-doubling",
                    "param": float(point.param),
                    "bracket": [float(point.bracket[0]), float(point.bracket[1])],
                    "parent_k": int(branch.k),
                    "amplitude": h,
                }
                return runner.run(first, progress, origin)
            why = "the corrector fell back onto the period-k branch"
        h *= 2.0
    raise GaitNotFound(
        f"no period-{k2} gait found next to the period doubling at {branch.param_name} = {point.param:.10g} ({why})",
        "try another amplitude= or smaller steps",
    )


def cascade(
    problem: GaitProblem,
    algorithm: PseudoArclength | None = None,
    options: ContinuationOptions | None = None,
    *,
    depth: int = 4,
    refine: float = 4.0,
    progress: Callable[[int, int, float], None] | None = None,
) -> list[Branch]:
    """Follow a period-doubling cascade: continue, switch at the first doubling, repeat.

    Returns [period-k, period-2k, …] branches, at most ``depth`` switches. Each level's
    step limits (ds, ds_max, ds_min) are divided by ``refine``: successive doublings
    come closer by about Feigenbaum's δ ≈ 4.67, and the orbit's extent shrinks too.
    ``progress(level, n_points, λ)`` is called after each point.
    """
    algorithm = algorithm or PseudoArclength()
    options = options or ContinuationOptions()
    if not (isinstance(depth, int) and depth >= 0):
        raise ValueError(f"cascade: depth must be an integer >= 0, got {depth!r}")
    if not (refine >= 1.0):
        raise ValueError(f"cascade: refine must be >= 1, got {refine!r}")
    from .continuation import continuation

    cb = (lambda lvl: (lambda n, lam: progress(lvl, n, lam))) if progress else (lambda lvl: None)
    branch = continuation(problem, algorithm, options, progress=cb(0))
    out = [branch]
    opts = options
    for level in range(1, depth + 1):
        pds = [sp for sp in branch.special("period-doubling")]
        if not pds:
            break
        opts = replace(
            opts,
            ds=opts.ds / refine,
            ds_max=opts.ds_max / refine,
            ds_min=min(opts.ds_min, opts.ds_min / refine),
        )
        if branch.k * 2 > opts.kmax:
            break
        branch = switch_branch(problem, branch, pds[0], algorithm, opts, progress=cb(level))
        out.append(branch)
    return out
