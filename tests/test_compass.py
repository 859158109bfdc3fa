"""Compass-gait biped: both symmetric gaits at ψ = 2.87° against scipy and the paper; guard; physics.

Reference: Freidovich, Mettin, Shiriaev & Spong, stable gait (29); the unstable gait is
the other root of (22). The scipy oracle (compass_oracle.py) uses the closed forms.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import compass_oracle as oracle
import gaitcycle as gc

from gaitcycle.models import _compass as C
PSI = math.radians(2.87)
PAPER_29 = np.array([0.21689, -0.31708, -1.08428, -0.39728])  # q(0+), q̇(0+), 5 decimals
UNSTABLE_GUESS = np.array([0.203, -1.197, -0.721])  # z = (q1, q̇1, q̇2), rounded


@pytest.fixture(scope="module")
def model():
    return gc.get_model("compass")


@pytest.fixture(scope="module")
def p(model):
    return model.make_params({"slope": PSI})


@pytest.fixture(scope="module")
def gaits(model):
    return {name: gc.find_gait(model, gait=name, params={"slope": PSI}) for name in ("stable", "unstable")}


@pytest.fixture(scope="module")
def scipy_gaits():
    c = oracle.coefficients(**oracle.DEFAULTS)
    return {
        "stable": oracle.gait(PAPER_29[[0, 2, 3]], PSI, c),
        "unstable": oracle.gait(UNSTABLE_GUESS, PSI, c),
    }


@pytest.mark.parametrize("name", ["stable", "unstable"])
def test_gait_matches_scipy(gaits, scipy_gaits, name):
    g = gaits[name]
    z, times, mu, _ = scipy_gaits[name]
    assert g.converged and g.k == 1
    # Newton stops at |R| <= 1e-10 (scaled); |dz| <= |(DP - I)^-1| |R|, about 10 |R| here
    np.testing.assert_allclose(g.section_state, z, rtol=0, atol=3e-9)
    np.testing.assert_allclose(g.step_times, times, rtol=3e-9)
    np.testing.assert_allclose(np.sort_complex(g.multipliers), np.sort_complex(mu), rtol=1e-5, atol=1e-6)
    # on the post-impact set q2 = −q1 − 2ψ; one trivial (zero) multiplier
    assert g.state[1] == pytest.approx(-g.state[0] - 2 * PSI, abs=1e-15)
    assert g.trivial_multipliers.shape == (1,) and abs(g.trivial_multipliers[0]) < 1e-10


def test_stable_gait_matches_paper_29(gaits):
    g = gaits["stable"]
    assert np.all(np.abs(g.state - PAPER_29) <= 0.5e-5)
    assert g.stable and np.max(np.abs(g.multipliers)) < 0.6


def test_unstable_gait_is_unstable_and_faster(gaits):
    s, u = gaits["stable"], gaits["unstable"]
    assert not u.stable and np.max(np.abs(u.multipliers)) > 4
    assert u.step_times[0] < s.step_times[0]
    assert np.linalg.norm(u.state - s.state) > 0.1


def test_gaits_are_the_two_roots_of_energy_relation_22(gaits, p):
    """(22): E0(c, d) = E0(a, b), quadratic in d; stable on the larger-|d| root, unstable on the other."""
    c = oracle.coefficients(**oracle.DEFAULTS)
    for name, expected in (("stable", 0), ("unstable", 1)):
        x = gaits[name].state
        assert C.branch(x, p) == expected
        # the cycle's own pre-impact stance velocity d, by inverting the closed-form reset (4)
        q_minus = x[[1, 0]]
        d, h = np.linalg.solve(oracle.Pq(q_minus, c), x[2:])
        assert oracle.energy(np.r_[q_minus, d, h], c) == pytest.approx(oracle.energy(x, c), rel=1e-9)
        # (9): f = (b cos(2a + 2ψ) p2 − p6 d) / p3  (the printed h of (9) does not check; (4) is used)
        a, b = x[0], x[2]
        assert x[3] == pytest.approx((b * np.cos(2 * a + 2 * PSI) * c["p2"] - c["p6"] * d) / c["p3"], rel=1e-9)
        roots, _ = C.energy_relation_roots(x[0], x[2], p)
        assert float(roots[expected]) == pytest.approx(d, rel=1e-9)
        # the other root also satisfies (22) with the closed forms
        d2 = float(roots[1 - expected])
        A = oracle.Pq(q_minus, c)
        h2 = (x[2] - A[0, 0] * d2) / A[0, 1]
        f2 = A[1, 0] * d2 + A[1, 1] * h2
        post2 = np.r_[x[:2], x[2], f2]
        assert oracle.energy(np.r_[q_minus, d2, h2], c) == pytest.approx(oracle.energy(post2, c), rel=1e-9)


def test_ad_jacobian_vs_central_differences(gaits, scipy_gaits):
    """DP in section coordinates from jacfwd through the events vs scipy central differences."""
    for name in ("stable", "unstable"):
        J_fd = scipy_gaits[name][3]
        np.testing.assert_allclose(gaits[name].jacobian, J_fd, rtol=1e-5, atol=2e-6)


# -- guard, energy, scuffing ------------------------------------------------------------------


@pytest.fixture(scope="module")
def walks(model, gaits):
    out = {}
    start = jnp.array([0.25, -1.2, -0.3])  # a push on level ground and uphill: one step, then it slows
    for name, slope in (("down", PSI), ("level", 0.0), ("up", -0.02)):
        p = model.make_params({"slope": slope})
        x0 = gaits["stable"].state if name == "down" else C.lift(start, p)
        out[name] = (p, x0, gc.simulate(model.system, x0, p, 3 if name == "down" else 1, samples_per_phase=80))
    return out


def test_energy_conserved_between_impacts(walks):
    p, _, walk = walks["down"]
    energy = jax.jit(jax.vmap(C.walker.energy, in_axes=(0, None)))
    E = np.asarray(energy(jnp.asarray(walk.x), p))
    for i in range(walk.steps):
        Ei = E[walk.stride_index == i]
        assert np.ptp(Ei) < 1e-9 * np.max(np.abs(Ei))
    # the stable gait repeats: the strikes lose exactly what the slope gives
    np.testing.assert_allclose(walk.post_impact[1:], np.tile(walk.post_impact[0], (walk.steps, 1)), atol=1e-9)


@pytest.mark.parametrize("where", ["down", "level", "up"])
def test_guard_rule_skips_scuffing_and_finds_heel_strike(walks, where):
    p, x0, walk = walks[where]
    assert walk.fell_at is None
    slope = float(p["slope"])
    prm = {k: float(v) for k, v in p.items()}
    xm = walk.pre_impact[0]
    # at the strike: on the strike branch, swing leg in front, foot on the slope and ahead
    assert abs(xm[0] + xm[1] + 2 * slope) < 1e-10 and xm[1] - xm[0] > 0.1
    foot = oracle.points(xm[:2], **prm)[3]
    along = np.array([math.cos(slope), -math.sin(slope)])
    assert foot @ along > 0.1 and abs(foot @ np.array([math.sin(slope), math.cos(slope)])) < 1e-10
    # the foot went through the ground at mid-stance (the crossing the rule must skip)
    xs = walk.x[walk.stride_index == 0]
    height = np.cos(xs[:, 0] + slope) - np.cos(xs[:, 1] + slope)
    assert height.min() < -1e-6
    # and the strike agrees with the scipy oracle's two-event rule
    c = oracle.coefficients(**prm)
    _, T, xm_ref = oracle.stride(np.asarray(x0), slope, c)
    assert walk.strike_times[0] == pytest.approx(T, rel=1e-9)
    np.testing.assert_allclose(xm, xm_ref, rtol=1e-8, atol=1e-9)


def test_guard_sign_cases(p):
    x_post = C.lift(jnp.array([0.2, -1.0, -0.4]), p)
    assert float(C.heel_strike(x_post, p)) == pytest.approx(0.0, abs=1e-15)
    assert float(C.legs_cross(x_post, p)) < 0 and float(C.foot_height(x_post, p)) == pytest.approx(0.0, abs=1e-15)
    x_pre = jnp.array([x_post[1], x_post[0], -1.4, -1.7])
    assert float(C.legs_cross(x_pre, p)) > 0 and float(C.foot_height(x_pre, p)) == pytest.approx(0.0, abs=1e-15)
    # the factorisation of (2): height = 2 l sin(s/2) sin(φ/2)
    for x in (jnp.array([0.1, -0.4, 0, 0]), jnp.array([-0.3, 0.25, 0, 0]), jnp.array([0.05, 0.1, 0, 0])):
        s, phi = float(C.heel_strike(x, p)), float(C.legs_cross(x, p))
        assert float(C.foot_height(x, p)) == pytest.approx(2 * math.sin(s / 2) * math.sin(phi / 2), rel=1e-13)


# -- parameters -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bad,match",
    [
        ({"hip_mass": 0.0}, "hip_mass"),
        ({"leg_mass": -1.0}, "leg_mass"),
        ({"a": 0.0, "leg_length": 0.5}, "a = 0"),
        ({"b": 0.3}, r"a \+ b"),
        ({"leg_length": -1.0}, "leg_length"),
        ({"gravity": 0.0}, "gravity"),
        ({"slope": math.pi / 2}, "slope"),
        ({"slope": -2.0}, "slope"),
    ],
)
def test_bad_parameters_raise(model, bad, match):
    with pytest.raises(ValueError, match=match):
        model.make_params(bad)


def test_a_plus_b_error_names_values_and_remedy(model):
    with pytest.raises(ValueError) as e:
        model.make_params({"a": 0.6})
    msg = str(e.value)
    assert "0.6" in msg and "leg_length" in msg and "set b = 0.4" in msg


# -- slow: period-2, other slopes, Jacobian paths, CLI ---------------------------------------


@pytest.mark.slow
def test_asymmetric_period_two_gait(model):
    """The asymmetric (period-2) gait at 4.5 deg against the scipy oracle's k = 2 fixed point (state, both step
    times, multipliers), and the symmetric gait there unstable through a multiplier below -1. test_sensitivity
    finds this gait fast (at 0.085 rad) but checks no k = 2 compass gait against an independent oracle."""
    slope = math.radians(4.5)
    g = gc.find_gait(model, gait="asymmetric", params={"slope": slope})
    assert g.converged and g.k == 2 and abs(g.step_times[0] - g.step_times[1]) > 0.01
    c = oracle.coefficients(**oracle.DEFAULTS)
    z, times, mu, _ = oracle.gait(g.section_state + 1e-4, slope, c, k=2)
    np.testing.assert_allclose(g.section_state, z, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(g.step_times, times, rtol=1e-8)
    np.testing.assert_allclose(np.sort_complex(g.multipliers), np.sort_complex(mu), rtol=1e-4, atol=1e-5)
    assert g.stable
    # the symmetric gait at the same slope has gone unstable through a multiplier below −1
    s = gc.find_gait(model, gait="stable", params={"slope": slope})
    assert not s.stable and np.min(np.real(s.multipliers)) < -1


@pytest.mark.slow
def test_stride_jacobian_and_saltation_agree_with_central_differences(model, gaits, p):
    """The full 4-state stride Jacobian (jacfwd through the events) at a state off the cycle against central
    differences of the scipy oracle's stride, and the saltation formula against it. The fast case checks only
    find_gait's section Jacobian at the two gaits; no fast case runs the compass's saltation_jacobian."""
    x = jnp.asarray(gaits["stable"].state) + jnp.array([0.003, -0.003, 0.01, -0.02])
    _, J_ad = gc.stride_jacobian(model.system, x, p)
    J_salt = gc.saltation_jacobian(model.system, x, p)
    c = oracle.coefficients(**oracle.DEFAULTS)
    h = 1e-6
    x = np.asarray(x)
    J_fd = np.column_stack(
        [(oracle.stride(x + h * e, PSI, c)[0] - oracle.stride(x - h * e, PSI, c)[0]) / (2 * h) for e in np.eye(4)]
    )
    np.testing.assert_allclose(np.asarray(J_ad), J_fd, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(J_salt), np.asarray(J_ad), rtol=1e-6, atol=1e-7)  # two integrations at rtol 1e-10


@pytest.mark.slow
@pytest.mark.parametrize("deg", [1.0, 4.0])
def test_both_gaits_at_other_slopes(model, deg):
    """Both symmetric gaits at 1 deg and 4 deg against the scipy oracle, each on its own root of the energy
    relation (22). The fast cases check both gaits against scipy only at 2.87 deg (and the unstable one at
    0.25 deg)."""
    slope = math.radians(deg)
    c = oracle.coefficients(**oracle.DEFAULTS)
    for name, i in (("stable", 0), ("unstable", 1)):
        g = gc.find_gait(model, gait=name, params={"slope": slope})
        assert C.branch(g.state, model.make_params({"slope": slope})) == i
        z, times, _, _ = oracle.gait(g.section_state * (1 + 1e-4), slope, c)
        np.testing.assert_allclose(g.section_state, z, rtol=1e-8, atol=1e-9)


# -- CLI ----------------------------------------------------------------------------------------


def test_cli_cycle_compass_json(gaits):
    from typer.testing import CliRunner

    from gaitcycle.cli.main import app

    r = CliRunner().invoke(app, ["cycle", "compass", "--set", "slope=2.87deg", "--json"])
    assert r.exit_code == 0, r.output
    import json

    out = json.loads(r.stdout)
    for key in ("model", "params", "state", "period", "k", "step_times", "multipliers", "trivial_multipliers",
                "stable", "residual", "iterations"):
        assert key in out
    assert out["model"] == "compass" and out["stable"] is True and out["params"]["slope"] == pytest.approx(PSI)
    np.testing.assert_allclose(out["state"], gaits["stable"].state, atol=1e-12)
    assert len(out["multipliers"]) == 3 and len(out["trivial_multipliers"]) == 1


@pytest.mark.parametrize(
    "setting,words",
    [("a=0.6", "must equal leg_length"), ("slope=90deg", "slope"), ("hip_mass=-1", "hip_mass"),
     ("leg_length=0", "leg_length")],
)
def test_cli_rejects_unphysical_parameters(setting, words):
    from typer.testing import CliRunner

    from gaitcycle.cli.main import app

    r = CliRunner().invoke(app, ["cycle", "compass", "--set", setting, "--json"])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "error:" in r.output and words in r.output


def test_newton_stops_at_the_noise_floor_of_the_stride_map(model):
    # the unstable gait at 0.25°: at the default tolerances the residual's integration noise
    # (~1e-10..1e-9) exceeds tol (1e-10 (1 + |z|)), so near the gait no damped step reduces it.
    # Newton must stop there by its step criterion, not report a line-search failure (it did for
    # 3 of these 40 guesses, and for the cross-validation march on one machine), and every
    # answer must be the scipy oracle's gait
    slope = math.radians(0.25)
    p = model.make_params({"slope": slope})
    guess = np.array([0.0986857, -0.10741235, -0.54322925, -0.53444228])  # the reduced (VHC) cycle, 8 digits
    g0 = gc.find_gait(model, guess, params={"slope": slope})
    z, _, _, _ = oracle.gait(g0.section_state * (1 + 1e-4), slope, oracle.coefficients(**oracle.DEFAULTS))
    np.testing.assert_allclose(g0.section_state, z, rtol=1e-8, atol=1e-9)
    assert C.branch(g0.state, p) == 1
    rng = np.random.default_rng(0)
    for _ in range(40):
        d = rng.standard_normal(4)
        g = gc.find_gait(model, g0.state + 10 ** rng.uniform(-9, -5) * d / np.linalg.norm(d), params={"slope": slope},
                         throw=False)
        assert g.converged, g.reason
        np.testing.assert_allclose(g.section_state, z, rtol=1e-8, atol=1e-9)
