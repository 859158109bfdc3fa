"""Theorem 5.1 checker (Makarenkov), the scaled simplest walker, and the exact walker as γ → 0."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

from gaitcycle.theory import scaled_walker as sw
from gaitcycle.theory.melnikov import family_point, first_order, melnikov


# ---- the checker on analytic map families (independent of any walker) --------------------------


def P_line(z, eps, args):
    # at eps = 0 the line z2 = 0 is fixed, P_z = diag(1, 1/2); fixed points for eps ≠ 0 at z1 = ±1, z2 = 2 eps z1
    return jnp.stack([z[0] + eps * (1.0 - z[0] ** 2), 0.5 * z[1] + eps * z[0]])


def xi_line(s, args):
    return jnp.stack([s, 0.0 * s])


def P_sheared(z, eps, args):
    # fixed line z2 = 0 again, but P_z = [[1, s], [0, 1/2]]: the left eigenvector z = (1, 2s)/|.| moves with s
    return jnp.stack([z[0] + z[0] * z[1] + eps, 0.5 * z[1] + eps * z[0] ** 2])


def P_rotated(z, eps, args):
    # the line family of P_line seen in rotated coordinates, with args = rotation angle
    c, s = jnp.cos(args), jnp.sin(args)
    R = jnp.array([[c, -s], [s, c]])
    return R @ P_line(R.T @ z, eps, None)


def xi_rotated(s, args):
    return jnp.stack([jnp.cos(args) * s, jnp.sin(args) * s])


def test_checker_line_family():
    res = melnikov(P_line, xi_line, [-2.0, -0.3, 0.4, 2.0])
    assert res.z_constant
    assert [round(b.s0, 12) for b in res.zeros] == [-1.0, 1.0]
    minus, plus = res.zeros
    np.testing.assert_allclose(plus.rho, [0.5], atol=1e-15)
    np.testing.assert_allclose(plus.point.z, [1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(plus.point.y, [1.0, 0.0], atol=1e-15)
    assert plus.lambda_star == pytest.approx(-2.0, abs=1e-14)  # multiplier 1 − 2 eps z1
    assert minus.lambda_star == pytest.approx(2.0, abs=1e-14)
    assert plus.stable and plus.exists and not minus.stable and minus.exists
    assert "(5.9) fails" in minus.verdict
    w, _ = first_order(plus)
    np.testing.assert_allclose(w, [0.0, 2.0], atol=1e-13)


def test_checker_rotated_family_invariants():
    # the verdict, rho and lambda* do not depend on the coordinates; z, y rotate
    a = 0.7
    res = melnikov(P_rotated, xi_rotated, [-2.0, 0.4, 2.0], jnp.asarray(a))
    plus = res.zeros[-1]
    assert plus.s0 == pytest.approx(1.0, abs=1e-12)
    assert plus.lambda_star == pytest.approx(-2.0, abs=1e-12)
    np.testing.assert_allclose(plus.point.y, [math.cos(a), math.sin(a)], atol=1e-12)
    assert float(plus.point.z @ plus.point.y) == pytest.approx(1.0, abs=1e-14)  # (5.1)
    assert float(plus.point.z_tilde @ plus.point.y_tilde) == pytest.approx(1.0, abs=1e-14)
    assert abs(float(plus.point.z @ plus.point.y_tilde)) < 1e-14  # (5.2)
    w, _ = first_order(plus, jnp.asarray(a))
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    np.testing.assert_allclose(w, R @ [0.0, 2.0], atol=1e-12)


def test_checker_multiplier_prediction():
    # Theorem A.2: the multiplier near 1 of the true fixed point is 1 + eps lambda* + o(eps)
    import jax

    plus = melnikov(P_line, xi_line, [0.4, 2.0]).zeros[0]
    for eps in (1e-3, 1e-4):
        zf = jnp.array([1.0, 2.0 * eps])
        np.testing.assert_allclose(P_line(zf, eps, None), zf, atol=1e-15)
        mu = np.linalg.eigvals(np.asarray(jax.jacfwd(P_line)(zf, eps, None)))
        near = mu[np.argmin(np.abs(mu - 1))]
        assert (near - 1) / eps == pytest.approx(plus.lambda_star, rel=1e-12)


def test_checker_detects_s_dependent_z():
    res = melnikov(P_sheared, xi_line, [-1.0, 0.5, 1.0])
    assert not res.z_constant
    assert res.z_variation > 0.1
    pt = family_point(P_sheared, xi_line, 0.5)
    assert pt.residual == 0.0 and pt.tangent_residual < 1e-15
    np.testing.assert_allclose(pt.z, np.array([1.0, 1.0]) / math.sqrt(2.0), atol=1e-14)


def test_checker_bad_grid():
    with pytest.raises(ValueError, match="s_grid"):
        melnikov(P_line, xi_line, [1.0])


def xi_off(s, args):
    return jnp.stack([s, 0.1 + 0.0 * s])  # not fixed: P_line moves z2 = 0.1 to 0.05


def test_checker_rejects_non_family():
    res = melnikov(P_line, xi_off, [0.4, 2.0])
    (b,) = res.zeros
    assert not b.conditions["family"] and not b.exists and "not a family" in b.verdict
    with pytest.raises(ValueError, match="no fixed point bifurcates"):
        first_order(b)


# ---- δ = 0 closed forms (4.2)-(4.6), (6.3): no integration ---------------------------------------


def test_period_roots_and_family():
    T1, T2 = sw.period_roots()
    assert T1 == pytest.approx(math.pi, abs=1e-14)
    assert T2 == pytest.approx(3.81209, abs=5e-6)
    assert abs(sw.period_equation(T2)) < 1e-11
    assert sw.alpha(T2) == pytest.approx(-1.0452, abs=5e-5)


def test_closed_form_matrix_6_3():
    J, T_z, X_t, X_z = sw.closed_form_jacobian(sw.period_roots()[1], 1.0)
    np.testing.assert_allclose(J, [[-5.07075, -5.8082], [5.8082, 6.55701]], atol=6e-6)
    ev = np.sort(np.linalg.eigvals(J).real)
    assert ev[0] == pytest.approx(0.48626, abs=5e-6) and ev[1] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(T_z, [16.8032, 16.0765], atol=5e-5)


def test_entire_functions():
    u = np.array([-3.0, -0.9, -1e-3, 0.0, 1e-8, 0.5, 0.99, 1.01, 7.0])
    r = np.sqrt(np.abs(u))
    with np.errstate(invalid="ignore", divide="ignore"):
        S = np.where(u > 0, np.sin(r) / r, np.where(u < 0, np.sinh(r) / r, 1.0))
    C = np.where(u >= 0, np.cos(r), np.cosh(r))
    np.testing.assert_allclose(sw.S_sqrt(jnp.asarray(u)), S, rtol=2e-16, atol=2e-16)
    np.testing.assert_allclose(sw.C_sqrt(jnp.asarray(u)), C, rtol=2e-16, atol=3e-16)


# ---- the exact walker as γ → 0 ---------------------------------------------------------------


@pytest.fixture(scope="module")
def long_branch():
    from gaitcycle.theory.asymptotics import continue_to_zero

    return continue_to_zero("long")


def test_limit_theta_over_cbrt_slope(long_branch):
    # θ*/γ^{1/3} → θ0 = 0.970956 (Theorem 5.1, (5.6)); the approach is Θ0 + Θ1 γ^{2/3}
    b = long_branch
    assert b.slopes[0] == 1e-2 and b.slopes[-1] == pytest.approx(1e-8)
    theta0 = 0.9709561249640141  # zero of (5.6) from the autodiff checker (test_walker_table)
    err = np.abs(b.ratio - theta0)
    assert err[-1] < 2e-6
    assert b.ratio[-1] == pytest.approx(0.970956, abs=2e-6)
    assert np.all(np.diff(err) < 0)  # monotone approach
    # the two-term law θ0 + Θ1 δ (Θ1 = −0.186569 from Theorem A.1) removes the O(δ) error; what is left is
    # O(δ²) and the Newton residual (<= 2e-13) amplified by 1/(δ|λ*|) at the smallest slopes
    two_term = np.abs(b.ratio - (theta0 - 0.186569 * b.delta))
    small = b.slopes <= 1e-4
    assert np.all(two_term[small] < 5e-7)
    mid = small & (b.slopes >= 1e-7)
    assert np.all(two_term[mid] < 0.1 * err[mid])
    assert np.all(np.abs(b.multipliers[-1]) < 1)


def test_fitted_next_order_coefficients(long_branch):
    from gaitcycle.theory.asymptotics import fit_asymptotics

    f = fit_asymptotics(long_branch, max_slope=1e-3, degree=4)
    v = f.values
    # Garcia et al.'s table: matched
    assert v["Theta0"] == pytest.approx(0.970956, abs=5e-7)
    assert v["alpha"] == pytest.approx(-1.045203, abs=5e-7)
    assert v["c1"] == pytest.approx(1.062895, abs=2e-6)
    assert v["tau0"] == pytest.approx(3.812092, abs=5e-7)
    assert v["tau1"] == pytest.approx(1.579129, abs=5e-6)
    # ... and not matched (docs/melnikov.md): Theta1 and tau2 hang on the O(δ²) terms
    assert v["Theta1"] == pytest.approx(-0.186569, abs=1e-3)  # Theorem A.1 on the exact map
    assert abs(v["Theta1"] - (-0.270837)) > 0.05
    assert v["tau2"] == pytest.approx(1.2405, abs=1e-3)
    assert abs(v["tau2"] - 0.932019) > 0.2
    # multipliers → rho and 1 + δ λ*, λ* = z^T (P_δ)_z y = −66.842 (the paper prints −2.95323, see docs)
    assert v["rho"] == pytest.approx(0.48626, abs=2e-5)
    assert v["lambda_star"] == pytest.approx(-66.842, abs=0.05)


# ---- the walker through the checker (integrated map, second-order autodiff): slow ----------------


@pytest.fixture(scope="module")
def walker():
    from gaitcycle.theory.simplest_melnikov import analyse

    return analyse("long")


@pytest.mark.slow
def test_walker_table(walker):
    """Theorem 5.1's checker on the integrated scaled walker map (second-order autodiff through events): the
    paper's table (theta0, rho, z, y, lambda*, Theta1, c1, tau1), (5.4)-(5.9), and which three rows differ.
    The fast cases run the checker on analytic maps and fit the exact walker's branch, never this analysis."""
    from gaitcycle.theory.simplest_melnikov import PAPER, table_rows

    r = walker
    assert r.T == pytest.approx(3.81209, abs=5e-6) and r.T_integrated == pytest.approx(r.T, abs=1e-9)
    b = r.bifurcation
    np.testing.assert_allclose(b.point.jacobian, r.closed_form_jacobian, atol=1e-9)  # AD through events vs (4.2)+(6.1)
    assert r.analysis.z_constant and b.point.A4 < 1e-7  # (5.4), (A.4)
    assert r.theta0 == pytest.approx(PAPER["theta0"], abs=5e-7)
    assert r.rho == pytest.approx(PAPER["rho"], abs=5e-6)
    np.testing.assert_allclose(b.point.z, PAPER["z"], atol=5e-6)
    np.testing.assert_allclose(b.point.y, PAPER["y"], atol=5e-4)
    assert r.stable and b.conditions == {"family": True, "5.4": True, "5.6": True, "5.7": True, "5.8": True, "5.9": True}
    # λ* = M'(θ0)/(z·ξ') since y ∥ ξ' and z is constant; the paper's −2.95323 is λ*/|y|
    assert r.lambda_star == pytest.approx(b.point.dbifurcation / float(b.point.z @ b.point.dxi), rel=1e-9)
    assert r.lambda_star / np.linalg.norm(b.point.y) == pytest.approx(-2.95323, abs=5e-6)
    assert r.Theta1 == pytest.approx(-0.186569, abs=1e-6)
    assert r.c1 == pytest.approx(1.062895, abs=1e-6) and r.tau1 == pytest.approx(1.579129, abs=1e-6)
    rows = {x["key"]: x for x in table_rows(r)}
    differs = {k for k, x in rows.items() if x["status"] == "differs"}
    assert differs == {"X_t", "P_delta_z_family", "stability_coefficient"}
    assert all(rows[k]["note"] for k in differs)
    assert r.quantities["crossings"] == pytest.approx([r.T / 2], abs=1e-3)


@pytest.mark.slow
def test_walker_P_delta_against_differences(walker):
    """The checker's P_eps and P_eps_z of the integrated scaled walker map (first and mixed second derivatives
    by autodiff through the events) against central differences of that map. No fast case evaluates or
    differentiates the scaled walker map (walker_map)."""
    import jax

    from gaitcycle.theory.simplest_melnikov import walker_map

    b = walker.bifurcation
    z0 = jnp.asarray(b.point.xi)
    P = jax.jit(walker_map)
    h = 1e-4
    fd = (P(z0, h, None) - P(z0, -h, None)) / (2 * h)
    np.testing.assert_allclose(fd, b.point.P_eps, rtol=1e-5)
    Pd = jax.jit(lambda z: jax.jacfwd(walker_map, 1)(z, 0.0, None))
    fdz = np.stack([(Pd(z0 + h * e) - Pd(z0 - h * e)) / (2 * h) for e in jnp.eye(2)], axis=1)
    np.testing.assert_allclose(fdz, b.point.P_eps_z, rtol=1e-5)


@pytest.mark.slow
def test_scaled_map_is_conjugate_to_exact():
    """The integrated scaled walker map at delta = 0.04, scaled back by sqrt(delta), equals the exact simplest
    walker's return map at slope delta^(3/2) to 5e-11. The fast scaled-walker cases are delta = 0 closed forms
    without integration; only this one ties the scaled map to the exact one."""
    import jax

    import gaitcycle as gc
    from gaitcycle.maps.stride import return_map

    from gaitcycle.theory.simplest_melnikov import INTEGRATOR

    m = gc.models.simplest
    d = 0.04
    z = jnp.array([0.97, -1.01])
    Ps = jax.jit(sw.scaled_map, static_argnums=2)(z, d, INTEGRATOR)
    Pe = return_map(m.system, m.section, z * math.sqrt(d), {"slope": jnp.asarray(d**1.5)}, k=1, integrator=INTEGRATOR)[0]
    np.testing.assert_allclose(np.asarray(Ps) * math.sqrt(d), Pe, rtol=5e-11)  # integration error only


@pytest.mark.slow
def test_short_gait_unstable_by_theorem():
    """The short gait through the checker (rho = 2, (5.8) fails: unstable by the theorem) and continued to
    slope -> 0, its fitted rho, lambda*, Theta1 and tau1 agreeing with the checker's. The fast cases follow
    the long gait only."""
    from gaitcycle.theory.asymptotics import continue_to_zero, fit_asymptotics
    from gaitcycle.theory.simplest_melnikov import analyse

    r = analyse("short")
    assert r.theta0 == pytest.approx(0.943976, abs=5e-7)
    assert r.rho == pytest.approx(2.0, abs=1e-6)
    assert r.bifurcation.exists and not r.stable
    assert not r.bifurcation.conditions["5.8"] and r.bifurcation.conditions["5.9"]
    b = continue_to_zero("short")
    assert b.ratio[-1] == pytest.approx(0.943976, abs=2e-6)
    assert np.all(np.max(np.abs(b.multipliers), axis=1) > 1)
    f = fit_asymptotics(b)
    assert f.values["rho"] == pytest.approx(2.0, abs=1e-4)
    assert f.values["lambda_star"] == pytest.approx(r.lambda_star, abs=0.02)
    assert f.values["Theta1"] == pytest.approx(r.Theta1, abs=1e-3)
    assert f.values["tau1"] == pytest.approx(r.tau1, abs=1e-5)


# ---- CLI ------------------------------------------------------------------------------------


def test_cli_bad_gait():
    from typer.testing import CliRunner

    from gaitcycle.cli.main import app

    res = CliRunner().invoke(app, ["melnikov", "--gait", "medium"])
    assert res.exit_code == 2
    assert "error: --gait must be" in res.output and "hint:" in res.output and "Traceback" not in res.output


@pytest.mark.slow
def test_cli_json_keys(walker):
    """``gaitcycle melnikov --json`` run to the end: its keys, theta0, the paper's -2.95323 and the verdict. The
    only complete run of the command (the fast CLI case is the refusal of a bad --gait); the numbers behind it
    are test_walker_table's."""
    from typer.testing import CliRunner

    from gaitcycle.cli.main import app

    res = CliRunner().invoke(app, ["melnikov", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    for k in ("T2", "rho", "P_theta_omega", "z", "y", "theta0", "stability_coefficient", "verdict", "paper"):
        assert k in out
    assert out["theta0"] == pytest.approx(0.970956, abs=5e-7)
    assert out["paper"]["stability_coefficient"] == -2.95323
    assert "asymptotically stable" in out["verdict"]


@pytest.mark.slow
def test_paper_recipe_explains_printed_P_delta_z(walker):
    """The paper's recipe for P_delta_z, term by term, equals the walker map's autodiff P_eps_z, and its two
    shortcuts (T_delta at fixed T2, f'' for h'') give the printed matrix to 5e-6. It needs the checker's run
    on the integrated scaled walker (the walker fixture), which no fast case has."""
    from gaitcycle.theory.simplest_melnikov import PAPER, paper_recipe_P_delta_z

    th = walker.theta0
    full, fixed, as_printed = paper_recipe_P_delta_z(th)
    np.testing.assert_allclose(full, walker.bifurcation.point.P_eps_z, rtol=1e-6)  # term by term = the map's autodiff
    Cp = np.array(PAPER["P_delta_z_family"])
    printed = (Cp[..., 0] + Cp[..., 1] * th**3) / th
    np.testing.assert_allclose(fixed[0], printed[0], rtol=5e-6)  # row 1: T_δ differentiated at fixed T2
    np.testing.assert_allclose(as_printed, printed, rtol=5e-6)  # and f̈(T2) for ḧ(T2) in row 2
    xi_dot = np.array([1.0, walker.alpha])
    np.testing.assert_allclose(printed @ xi_dot, full @ xi_dot, rtol=5e-4)  # agree along the family tangent
