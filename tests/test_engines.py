"""The shared engines: damped Newton, natural continuation, energy-relation roots, Floquet helpers."""

import math
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gaitcycle.cycles.floquet import order_multipliers, section_jacobian
from gaitcycle.cycles.natural import march, secant_predict
from gaitcycle.cycles.solve import NewtonStatus, damped_newton
from gaitcycle.families.algorithms import ContinuationAlgorithm, Natural, PseudoArclength
from gaitcycle.mechanics.energy_roots import quadratic_roots, reset_velocities


def _fn(residual, ok=lambda u: True):
    def fn(u):
        R = residual(u)
        return R, jax.jacfwd(residual)(u), jnp.asarray(ok(u)), jnp.sum(u)

    return fn


def _solve(residual, u0, ok=lambda u: True, **kw):
    kw = {"tol": 1e-12, "max_iter": 30, **kw}
    return jax.jit(lambda u: damped_newton(_fn(residual, ok), u, **kw))(jnp.asarray(u0, dtype=float))


def test_newton_converges_quadratically_with_aux_at_the_root():
    sol = _solve(lambda u: jnp.stack([u[0] ** 2 - 2.0, u[1] - 1.0]), [1.0, 0.0])
    assert int(sol.status) == NewtonStatus.CONVERGED
    np.testing.assert_allclose(np.asarray(sol.u), [math.sqrt(2.0), 1.0], rtol=0, atol=1e-12)
    assert float(sol.aux) == pytest.approx(math.sqrt(2.0) + 1.0, abs=1e-12)  # aux of the accepted point
    assert 3 <= int(sol.iterations) <= 8 and int(sol.evaluations) == int(sol.iterations) + 1


@pytest.mark.parametrize("batched", [False, True], ids=["one", "vmap"])
def test_newton_traces_its_function_once(batched):
    """The residual and Jacobian (for a gait: the whole stride map and its ``jacfwd``) are traced
    once: the shapes of ``aux`` for the loop's carry come from the trace that the loop's body
    reuses, under ``jit`` and under ``vmap`` of the solve alike; the answer is the same."""
    traces = []

    def fn(u):
        traces.append(1)
        return _fn(lambda u: u ** 3 - 2.0)(u)

    solve = jax.jit(lambda u: damped_newton(fn, u, tol=1e-12, max_iter=30))
    u0 = jnp.ones((4, 2)) if batched else jnp.ones(2)
    sol = (jax.vmap(solve) if batched else solve)(u0)
    assert len(traces) == 1
    np.testing.assert_allclose(np.asarray(sol.u), np.full(u0.shape, 2.0 ** (1 / 3)), rtol=0, atol=1e-12)
    assert np.all(np.asarray(sol.status) == NewtonStatus.CONVERGED)


def test_newton_statuses():
    quad = lambda u: jnp.stack([u[0] ** 2 - 2.0])  # noqa: E731
    assert int(_solve(quad, [1.0], ok=lambda u: u[0] < 0.0).status) == NewtonStatus.FELL_AT_GUESS
    sing = lambda u: jnp.stack([u[0] + u[1] - 1.0, 2 * u[0] + 2 * u[1] - 3.0])  # noqa: E731
    assert int(_solve(sing, [0.0, 0.0], max_cond=1e13).status) == NewtonStatus.SINGULAR
    no_root = lambda u: jnp.stack([u[0] ** 2 + 1.0])  # noqa: E731  ‖R‖ ≥ 1: the line search must fail
    sol = _solve(no_root, [1.0])
    assert int(sol.status) == NewtonStatus.LINE_SEARCH_FAILED and float(sol.residual) >= 1.0
    assert int(_solve(quad, [1.0], max_iter=1).status) == NewtonStatus.MAX_ITER
    sol = _solve(quad, [1.0], max_evals=2)
    assert int(sol.status) == NewtonStatus.MAX_ITER and int(sol.evaluations) == 2
    # a rejected trial (ok False beyond u = 1.3) is backtracked, not accepted
    sol = _solve(quad, [3.0], ok=lambda u: u[0] > 1.3)
    assert int(sol.status) == NewtonStatus.CONVERGED and float(sol.u[0]) == pytest.approx(math.sqrt(2.0))


def test_newton_relative_tolerance_and_noise_floor():
    # the root 1e6 √2 is no float: |R| at the nearest one is about u ulp(u) ≈ 3e-4
    big = lambda u: jnp.stack([u[0] ** 2 - 2e12])  # noqa: E731
    assert int(_solve(big, [1e6], tol=1e-9, relative=False).status) != NewtonStatus.CONVERGED
    sol = _solve(big, [1e6], tol=1e-9)  # ‖R‖ ≤ 1e-9 (1 + 1.4e6)
    assert int(sol.status) == NewtonStatus.CONVERGED and float(sol.u[0]) == pytest.approx(1e6 * math.sqrt(2), rel=1e-15)

    def noisy(u):  # |R| = 5e-13 within 5e-13 of the root u = 1 (a noise floor), J = 1 everywhere
        x = u[0] - 1.0
        return jnp.stack([x + jax.lax.stop_gradient(jnp.where(jnp.abs(x) < 5e-13, 5e-13 - x, 0.0))])

    assert int(_solve(noisy, [1.5], tol=1e-13).status) == NewtonStatus.LINE_SEARCH_FAILED
    sol = _solve(noisy, [1.5], tol=1e-13, noise_floor=True)
    assert int(sol.status) == NewtonStatus.CONVERGED and abs(float(sol.u[0]) - 1.0) < 1e-10


def test_secant_predict():
    assert secant_predict([(0.0, np.array([1.0]))], 5.0)[0] == 1.0
    assert secant_predict([(0.0, np.array([1.0])), (1.0, np.array([3.0]))], 2.5)[0] == 6.0
    assert secant_predict([(1.0, np.array([1.0])), (1.0, np.array([3.0]))], 2.5)[0] == 3.0  # no secant


def test_march_halves_failed_steps_and_reaches_the_target():
    calls = []

    def solve(u_pred, s):
        calls.append(s)
        if 0.4 < s < 0.6 and len(calls) < 4:  # the first tries inside (0.4, 0.6) fail
            return None, None, f"no solution at {s}"
        return s, np.array([s**2]), ""

    hist = [(0.0, np.array([0.0]))]
    end = march(solve, hist, 1.0, step=0.5, min_step=1e-3)
    assert end.reached and end.result == 1.0 and hist[-1][0] == 1.0
    assert [h[0] for h in hist] == sorted(h[0] for h in hist)
    assert calls[:3] == [0.5, 0.25, 0.75]  # halved after the failure, doubled after the success


def test_march_gives_up_below_min_step_and_says_where():
    hist = [(0.0, np.array([0.0]))]
    end = march(lambda u, s: (None, None, "fell") if s > 0.3 else (s, np.array([s]), ""), hist, 1.0,
                step=1.0, min_step=0.1)
    assert not end.reached and end.why == "fell" and end.last <= 0.3 < end.failed_at
    assert march(lambda u, s: (None, None, "x"), [(0.0, np.zeros(1))], 0.0, step=0.0, min_step=0.0).reached is False


def test_quadratic_roots_larger_first_and_nan_when_complex():
    r = np.asarray(quadratic_roots(lambda d: (d - 0.5) * (d + 3.0)))
    np.testing.assert_allclose(r, [-3.0, 0.5])
    assert np.all(np.isnan(np.asarray(quadratic_roots(lambda d: d**2 + 1.0))))
    A = jnp.array([[2.0, 1.0], [0.5, 3.0]])
    f, h = reset_velocities(A, 1.0, 0.25)
    np.testing.assert_allclose(np.asarray(A @ jnp.stack([0.25, h])), [1.0, float(f)])


def test_order_multipliers_and_section_jacobian():
    mu = order_multipliers(np.array([0.5, 0.3 - 0.8j, -0.9, 0.3 + 0.8j]))
    np.testing.assert_array_equal(mu, [-0.9, 0.3 + 0.8j, 0.3 - 0.8j, 0.5])
    L = jnp.array([[1.0, 0.0], [2.0, 1.0], [0.0, 3.0]])
    sec = SimpleNamespace(lift=lambda z, p: L @ z * p, chart=lambda x, p: x[:2] ** 2)
    P = lambda x: jnp.sin(x) + 0.1 * x[::-1]  # noqa: E731
    z = jnp.array([0.3, -0.2])
    J_full = jax.jacfwd(P)(sec.lift(z, 2.0))
    got = section_jacobian(sec, z, P(sec.lift(z, 2.0)), J_full, 2.0)
    want = jax.jacfwd(lambda w: sec.chart(P(sec.lift(w, 2.0)), 2.0))(z)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-14)


def test_continuation_algorithms_own_their_predictor():
    assert isinstance(Natural(), ContinuationAlgorithm) and isinstance(PseudoArclength(), ContinuationAlgorithm)
    with pytest.raises(TypeError):
        ContinuationAlgorithm()  # abstract
    # points with tangents of unit weighted norm (Σ wᵢ tᵢ² = 1 for w = (1/2, 1/2))
    pt = lambda z, lam, t: SimpleNamespace(u=np.array([z, lam]), t=math.sqrt(2) * np.array(t), lam=lam)  # noqa: E731
    pts = [pt(1.0, 0.0, [0.6, 0.8]), pt(2.0, 1.0, [0.6, 0.8])]
    w = PseudoArclength(theta=0.5).weights(1)
    np.testing.assert_allclose(w, [0.5, 0.5])
    u, c = Natural().predict(pts, -1.0, 0.5, w)
    np.testing.assert_allclose(u, [1.5, 0.5])  # secant: z = 2 + (2 - 1)(0.5 - 1)/1
    np.testing.assert_allclose(c, [0.0, 1.0])
    u, c = PseudoArclength().predict(pts, 1.0, 0.5, w)
    np.testing.assert_allclose(u, [2.0 + 0.3 * math.sqrt(2), 1.0 + 0.4 * math.sqrt(2)])
    np.testing.assert_allclose(c, [0.3 * math.sqrt(2), 0.4 * math.sqrt(2)])
    opts = SimpleNamespace(max_angle=0.1)
    assert PseudoArclength().check(pts[0], pt(2.0, 1.0, [0.8, -0.6]), w, opts)  # turned by 90 degrees
    assert PseudoArclength().check(pts[0], pts[1], w, opts) == ""
    seen = []
    Natural().correct(lambda u, c, t: seen.append((u, c, t)), "u", "c", pts[1])
    assert seen[0][:2] == ("u", "c") and seen[0][2] is pts[1].t  # the tangent of the last point orients it
