"""Freidovich et al. Prop. 1 (reduced gait search by a virtual holonomic constraint) and Section V (HZD invariance).

Oracles: the paper's closed forms of (9), (13)-(14) with p1..p7 (compass_oracle), the
full stride map (a fixed point to 1e-10), full shooting (find_gait) over slopes, and a
scipy trajectory of the full dynamics for the sign of D along the cycle.
"""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

import compass_oracle as oracle
import gaitcycle as gc
from gaitcycle.cli.main import app
from gaitcycle.theory import hzd_invariance as H
from gaitcycle.theory import vhc_search as V

PSI = math.radians(2.87)
PAPER_29 = np.array([0.21689, -0.31708, -1.08428, -0.39728])
runner = CliRunner()


@pytest.fixture(scope="module")
def model():
    return gc.get_model("compass")


@pytest.fixture(scope="module")
def p(model):
    return model.make_params({"slope": PSI})


@pytest.fixture(scope="module")
def prob(model):
    return V.VHCProblem.of(model)


@pytest.fixture(scope="module")
def cycles(model, p):
    return V.search(model, p)


@pytest.fixture(scope="module")
def stable(cycles):
    return next(c for c in cycles if c.d_root == 0)


@pytest.fixture(scope="module")
def unstable(cycles):
    return next(c for c in cycles if c.d_root == 1)


@pytest.fixture(scope="module")
def coef():
    return oracle.coefficients(**oracle.DEFAULTS)


# -- Proposition 1 -----------------------------------------------------------------------------


def test_search_returns_the_stable_cycle_29_and_the_unstable_one(cycles, stable, unstable):
    assert sorted(c.d_root for c in cycles) == [0, 1]  # one cycle per root of (22), nothing else
    assert np.all(np.abs(stable.state - PAPER_29) <= 0.5e-5)  # (29) to the printed digits
    assert stable.stable and not unstable.stable
    assert np.max(np.abs(unstable.multipliers)) > 4
    assert abs(stable.d) > abs(unstable.d)
    for c in (stable, unstable):
        assert c.stride_residual < 1e-10  # a fixed point of the full stride map
        assert c.residual_28 < 1e-11
        assert c.period == pytest.approx(c.stride_period, abs=1e-9)  # (e) against the strike time
        assert c.state[1] == pytest.approx(-c.state[0] - 2 * PSI, abs=1e-15)  # (9): e = -a - 2 psi
        assert abs(c.trivial_multipliers[0]) < 1e-10


def test_legs_together_root_of_28_is_refused(model, p):
    """(28) holds trivially where a = c (legs together, no step, T = 0): at a = -psi, e = a.

    Newton started exactly there converges at once; the result must be refused, with the reason,
    never returned as a cycle. (On one machine a seed of the scan reached this root by rounding;
    one ulp off the seed, Newton did not converge: the check, not luck, must decide.)"""
    b = -1.0299681287941926
    assert V.newton(model, (-PSI, b), 0, params=p) is None
    with pytest.raises(gc.errors.RefusedResult, match="degenerate step"):
        V.newton(model, (-PSI, b), 0, params=p, throw=True)


def test_search_refuses_and_reports_degenerate_candidates(model, p):
    refused = []
    found = V.search(model, p, refused=refused)
    assert [c.d_root for c in found] == [0, 1]
    for c in found:
        assert c.defect() == "" and abs(c.theta_span) > 0.4 and c.period > 0.5
    assert all(r["reason"] for r in refused)


def test_cycle_defect_checks_its_own_definition(stable):
    from dataclasses import replace

    assert stable.defect() == ""
    assert "degenerate" in replace(stable, theta_span=0.0).defect()
    assert "not positive" in replace(stable, period=0.0).defect()
    assert "does not return" in replace(stable, stride_residual=math.inf).defect()
    assert "not finite" in replace(stable, state=np.array([np.nan, 0, 0, 0])).defect()
    assert "takes" in replace(stable, stride_period=stable.period + 1e-3).defect()


def test_hzd_invariance_refuses_a_degenerate_cycle(model, stable):
    from dataclasses import replace

    with pytest.raises(gc.errors.RefusedResult, match="degenerate"):
        H.distance_curve(model, replace(stable, theta_span=0.0))


def test_local_minima_mask_non_finite_cells():
    v = np.array([[np.nan, 3.0, 2.0], [np.nan, 1.0, 2.5], [np.inf, 4.0, 0.5]])
    assert sorted(map(tuple, V._local_minima(v).tolist())) == [(2, 2)]
    v[2, 2] = np.nan  # (1, 1) now has only finite neighbours >= 1 (and non-finite ones, ignored)
    assert sorted(map(tuple, V._local_minima(v).tolist())) == [(1, 1)]
    assert V._local_minima(np.full((3, 3), np.nan)).size == 0


def test_stability_boundary_march_errors_say_where_and_why(model, stable):
    # towards level ground the passive family ends: the march says from where, to where, and Newton's reason
    with pytest.raises(gc.errors.ComputationError, match=r"lost on the way from slope = .* no solution at slope = .*"
                                                          r"last reason: Newton on \(28\)"):
        V.stability_boundary(model, stable, math.radians(-5.0), math.radians(-4.0))
    # at 40 deg the reduced equations still have a solution, but it is no gait of the model: refused
    with pytest.raises(gc.errors.RefusedResult, match="fails the full stride map"):
        V.stability_boundary(model, stable, math.radians(40.0), math.radians(41.0))


def test_unstable_cycle_agrees_with_full_shooting(model, unstable):
    g = gc.find_gait(model, gait="unstable", params={"slope": PSI})
    np.testing.assert_allclose(unstable.state, g.state, atol=3e-9)
    np.testing.assert_allclose(np.sort_complex(unstable.multipliers), np.sort_complex(g.multipliers), atol=1e-6)


def test_coefficients_13_14_match_the_papers_closed_forms(prob, p, coef):
    rng = np.random.default_rng(0)
    f = jax.jit(lambda t, a, b, c: V.coefficients(prob, t, a, b, c, p))
    for th, ph, dph, ddph in rng.uniform(-0.6, 0.6, size=(5, 4)):
        al, be, ga = (np.asarray(v) for v in f(th, ph, dph, ddph))
        cs, sn = math.cos(th - ph), math.sin(th - ph)
        assert al == pytest.approx([coef["p1"] - coef["p2"] * cs * dph, -coef["p2"] * cs + coef["p3"] * dph], abs=1e-12)
        assert be == pytest.approx([-coef["p2"] * sn * dph**2 - coef["p2"] * cs * ddph,
                                    coef["p2"] * sn + coef["p3"] * ddph], abs=1e-12)
        assert ga == pytest.approx([-coef["p4"] * math.sin(th), coef["p5"] * math.sin(ph)], abs=1e-12)


def test_reset_relations_9_f_and_the_energy_roots_22(prob, p, coef, model):
    from gaitcycle.models import _compass as compass

    a, b = 0.21, -1.1
    roots = np.asarray(V.energy_roots(prob, a, b, p))
    # the same roots (mechanics.energy_roots) from the compass's closed-form configurations (8)-(9)
    theirs, _ = compass.energy_relation_roots(jnp.asarray(a), jnp.asarray(b), p)
    np.testing.assert_allclose(roots, np.asarray(theirs), rtol=1e-12)
    for d in roots:
        q_plus, q_minus, f, h, _ = V.reset_relations(prob, a, b, d, p)
        assert np.asarray(q_minus) == pytest.approx([-a - 2 * PSI, a], abs=1e-15)  # (9): c = -a - 2psi, g = a
        f9 = (b * math.cos(2 * a + 2 * PSI) * coef["p2"] - coef["p6"] * d) / coef["p3"]  # (9), as printed
        assert float(f) == pytest.approx(f9, abs=1e-12)
        pre = np.array([*q_minus, d, h])
        post = oracle.reset(pre, coef)  # (3)-(4)
        assert post == pytest.approx([a, -a - 2 * PSI, b, float(f)], abs=1e-12)
        assert oracle.energy(pre, coef) == pytest.approx(oracle.energy(post, coef), abs=1e-10)  # (22)


def test_ode_26_is_the_full_dynamics_on_the_constraint(prob, p, coef):
    """(26) with theta_dot^2 from (25) reproduces q2'' - phi' q1'' = phi'' theta_dot^2 of (5)."""
    rng = np.random.default_rng(1)
    f = jax.jit(lambda t, a, b, E: V.constraint_ode(prob, t, a, b, E, p))
    for th, ph, dph in rng.uniform(-0.4, 0.4, size=(5, 3)):
        E0 = float(prob.walker.stance.potential(jnp.array([th, ph]), p)) + 20.0  # 20 J of kinetic energy
        dd, K, D = (float(v) for v in f(th, ph, dph, E0))
        x = np.array([th, ph, math.sqrt(K), dph * math.sqrt(K)])
        assert oracle.energy(x, coef) - oracle.V(x[:2], coef) == pytest.approx(20.0, rel=1e-12)  # (25) is (20)
        acc = oracle.rhs(0.0, x, coef)[2:]
        assert dd * K == pytest.approx(acc[1] - dph * acc[0], rel=1e-10, abs=1e-10)


def test_D_has_one_isolated_zero_on_the_stable_cycle(model, stable, prob, p, coef):
    """Case 2 is not met; D = beta1 alpha2 - beta2 alpha1 has one simple zero (near mid-stance)
    where alpha2 gamma1 = alpha1 gamma2 as well, and there phi' = f2 of (27). Checked on a scipy
    trajectory of (5) too, without the reduced ODE."""
    assert stable.case == 1 and stable.D_sign_changes == 1
    pr = V.profile(model, stable)
    i = int(np.nonzero(np.sign(pr["D"][1:]) != np.sign(pr["D"][:-1]))[0][0])
    gap = pr["dphi"] - pr["case2_slope"]  # zero exactly where alpha2 gamma1 - alpha1 gamma2 = -K D is
    assert np.sign(gap[i]) != np.sign(gap[i + 1])
    assert np.all(pr["theta_dot_sq"] > 0)
    np.testing.assert_allclose(pr["theta"][[0, -1]], [stable.state[0], -stable.state[0] - 2 * PSI], atol=1e-15)
    sol = solve_ivp(oracle.rhs, (0, stable.period), stable.state, args=(coef,), rtol=1e-11, atol=1e-12,
                    dense_output=True, method="DOP853")
    X = sol.sol(np.linspace(0, stable.period, 400)).T
    num = []
    for q1, q2, w1, w2 in X:
        al = oracle.M(np.array([q1, q2]), coef) @ np.array([1.0, w2 / w1])
        num.append(al[1] * (-coef["p4"] * math.sin(q1)) - al[0] * coef["p5"] * math.sin(q2))
    assert int(np.sum(np.diff(np.sign(num)) != 0)) == 1
    np.testing.assert_allclose(sol.sol(stable.period)[:2], [-stable.state[0] - 2 * PSI, stable.state[0]], atol=1e-8)


def test_newton_input_errors(model):
    with pytest.raises(ValueError, match="d_root"):
        V.newton(model, (0.2, -1.0), 2)
    with pytest.raises(ValueError, match="guess"):
        V.newton(model, (0.2, math.nan), 0)
    with pytest.raises(ValueError, match="2-DOF"):
        V.VHCProblem.of(gc.get_model("torso3"))


def test_cross_validation_reduced_grid(model):
    # marched 0.25 deg at a time: full shooting takes one Newton solve per slope (no step
    # halving), and 0.5 deg steps at low slopes can leave its basin; the slow test covers (0, 5 deg]
    out = V.cross_validate(model, np.radians([2.0, 2.25, 2.5, 3.25, 3.5, 3.75]))
    assert len(out["rows"]) == 12 and all(r["ok"] for r in out["rows"]), [r for r in out["rows"] if not r["ok"]]
    for r in out["rows"]:
        assert r["state_diff"] < 1e-8 and r["period_diff"] < 1e-8, r
    c = out["cost"]
    assert (c["reduced"]["unknowns"], c["reduced"]["ode_order"], c["full"]["unknowns"], c["full"]["ode_order"]) == (2, 2, 3, 4)


@pytest.mark.slow
def test_cross_validation_full_grid(model):
    """The reduced search against full shooting at 20 slopes from 0.25 deg to 5 deg (both gaits: 40 rows), the
    worst state and period difference below 1e-8. The fast case covers six slopes between 2 deg and 3.75 deg;
    the low slopes, and those from 4 deg past the stable gait's doubling near 4.4 deg, are only here."""
    out = V.cross_validate(model, np.radians(np.linspace(0.25, 5.0, 20)))
    assert len(out["rows"]) == 40 and all(r["ok"] for r in out["rows"])
    worst = max(max(r["state_diff"], r["period_diff"]) for r in out["rows"])
    assert worst < 1e-8


# -- Section V -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def invariance(model, stable):
    return H.distance_curve(model, stable)


def test_lemma2_impact_maps_gamma_minus_into_gamma_plus(invariance):
    assert invariance.lemma2 < 1e-12


def test_zero_dynamics_not_invariant_under_the_flow(invariance, stable):
    off, dist = invariance.offsets, invariance.distance
    assert np.all(invariance.status == 0)
    assert dist[off == 0][0] < 1e-9  # the cycle itself lands on gamma-
    far = np.abs(off) >= 0.01 * abs(stable.state[2])
    assert np.all(dist[far] > 1e-3)  # clearly off gamma- elsewhere
    assert np.all(dist[off != 0] > 1e-7)
    assert invariance.behaviour == "linear" and invariance.order == pytest.approx(1.0, abs=0.01)
    assert invariance.slope > 1.0


# -- CLI and the reproduction rows ----------------------------------------------------------------


def test_cli_vhc_json(stable):
    r = runner.invoke(app, ["vhc", "compass", "--set", "slope=2.87deg", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert len(out["cycles"]) == 2  # exactly the stable and the unstable cycle
    assert all(abs(c["theta_span"]) > 0.4 and c["period"] > 0.5 for c in out["cycles"])
    for c in out["cycles"]:
        for key in ("state", "period", "stable", "multipliers", "d_root"):
            assert key in c
    s = next(c for c in out["cycles"] if c["d_root"] == 0)
    assert s["stable"] is True and s["state"] == pytest.approx(stable.state.tolist(), abs=1e-12)


def test_cli_hzd_invariance_json():
    r = runner.invoke(app, ["hzd-invariance", "compass", "--set", "slope=2.87deg", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    for key in ("offsets", "distance", "behaviour", "lemma2_distance", "cycle"):
        assert key in out
    assert out["behaviour"] == "linear"


@pytest.mark.parametrize(
    "args, needle",
    [
        (["vhc", "torso3"], "2-DOF"),
        (["vhc", "nosuch"], "unknown model"),
        (["vhc", "compass", "--set", "slope=-2deg"], "downhill"),
        (["vhc", "compass", "--set", "slope=abc"], "not a number"),
        (["vhc", "compass", "--set", "mass=3"], "no parameter"),
        (["hzd-invariance", "compass", "--plot", "fig.txt"], ".png, .svg, .pdf"),  # PDF and SVG are figures now
        (["hzd-invariance", "compass", "--plot", "fig.pdf", "--format", "svg"], "--format is svg"),
    ],
)
def test_cli_bad_input(args, needle):
    r = runner.invoke(app, args)
    assert r.exit_code == 2
    assert "error:" in r.output and needle in r.output and "Traceback" not in r.output


def test_reproduction_rows(cycles):
    from gaitcycle.report.reproduce import MATCH, make_row

    from gaitcycle.report.freidovich import reproduction_rows

    assert V.reproduction_rows is reproduction_rows  # the deprecated path still works
    rows = reproduction_rows(cycles)
    assert {"quantity", "location", "printed", "ours", "explanation"} <= set(rows[0])
    for r in rows:
        assert make_row(r["quantity"], r["location"], r["printed"], r["ours"], r["explanation"]).verdict == MATCH or r["explanation"]


@pytest.mark.slow
def test_reduced_search_is_general_torso_walker():
    """A 2-DOF walker defined only by its energies (examples/user_walker.py): reduced = full shooting."""
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).parents[1] / "examples" / "user_walker.py"
    spec = importlib.util.spec_from_file_location("user_walker", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    g = gc.find_gait(mod.model, gait="walk")
    c = V.newton(mod.model, (g.state[0] + 0.003, g.state[2] - 0.01), V.energy_root_index(mod.model, g.state, g.params),
                 params=g.params)
    assert c is not None
    np.testing.assert_allclose(c.state, g.state, atol=3e-9)
    assert c.period == pytest.approx(g.period, abs=3e-9)
