"""Simplest walker: both gaits at γ = 0.009 against scipy and the literature."""

import numpy as np
import pytest

import gaitcycle as gc
from oracles import simplest_gait

GAMMA = 0.009
# printed in the issue/Garcia et al. 1998 (θ, θ̇, step time, multipliers)
LONG = (0.2003109005, -0.1998324730, 3.882464, [-0.19010 + 0.55760j, -0.19010 - 0.55760j])
SHORT = (0.1939373698, -0.2038669274, 3.096106, [4.00386, 0.45959])
GARCIA_CODE_LONG = -0.19121 + 0.55633j  # Garcia's code comments; off (see docs/simplest.md)


@pytest.fixture(scope="module")
def gaits():
    m = gc.models.simplest
    return {name: gc.find_gait(m, gait=name, params={"slope": GAMMA}) for name in ("long", "short")}


@pytest.fixture(scope="module")
def scipy_gaits():
    return {"long": simplest_gait(LONG[:2], GAMMA), "short": simplest_gait(SHORT[:2], GAMMA)}


@pytest.mark.parametrize("name", ["long", "short"])
def test_gait_matches_scipy_to_7_digits(gaits, scipy_gaits, name):
    g = gaits[name]
    z_ref, T_ref, mu_ref = scipy_gaits[name]
    assert g.converged
    np.testing.assert_allclose(g.state[:2], z_ref, rtol=1e-7)
    np.testing.assert_allclose(g.period, T_ref, rtol=1e-8)
    ours = np.sort_complex(g.multipliers)
    np.testing.assert_allclose(ours, np.sort_complex(mu_ref), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name,ref", [("long", LONG), ("short", SHORT)])
def test_gait_matches_printed_values(gaits, name, ref):
    g = gaits[name]
    np.testing.assert_allclose(g.state[:2], ref[:2], rtol=2e-8)
    assert abs(g.period - ref[2]) < 1e-6
    np.testing.assert_allclose(np.sort_complex(g.multipliers), np.sort_complex(ref[3]), atol=1e-5)
    # the post-impact set: φ = 2θ, φ̇ = (1 − cos 2θ) θ̇
    th, thd, ph, phd = g.state
    assert ph == pytest.approx(2 * th, abs=1e-15)
    assert phd == pytest.approx((1 - np.cos(2 * th)) * thd, abs=1e-15)


def test_stability_and_trivial_multipliers(gaits):
    assert gaits["long"].stable and not gaits["short"].stable
    for g in gaits.values():
        assert g.trivial_multipliers.shape == (2,)
        assert np.all(np.abs(g.trivial_multipliers) < 1e-12)


def test_garcia_code_comment_multiplier_is_off(gaits):
    ours = gaits["long"].multipliers[0]
    assert abs(ours - GARCIA_CODE_LONG) > 1e-3  # ours: −0.19010 + 0.55760i
    assert abs(ours - LONG[3][0]) < 1e-5


def test_gait_at_other_slopes_reached_from_asymptotics():
    m = gc.models.simplest
    for gamma in (0.0005, 0.004, 0.013):
        g = gc.find_gait(m, gait="long", params={"slope": gamma})
        assert g.converged and g.step_times[0] > 3.4
        assert abs(g.state[0] / gamma ** (1 / 3) - 0.970956) < 0.1


def test_period_two_search_finds_the_period_one_gait_twice():
    g1 = gc.find_gait(gc.models.simplest, gait="long", params={"slope": GAMMA})
    g2 = gc.find_gait(gc.models.simplest, g1.state * 1.01, params={"slope": GAMMA}, k=2)
    assert g2.k == 2 and g2.step_times.shape == (2,)
    np.testing.assert_allclose(g2.state, g1.state, atol=1e-8)
    np.testing.assert_allclose(np.sort_complex(g2.multipliers), np.sort_complex(g1.multipliers**2), atol=1e-6)


def test_newton_failure_is_reported_not_hidden():
    m = gc.models.simplest
    # far past the end of the period-doubling cascade: no period-1 gait can be found
    with pytest.raises(gc.GaitNotFound) as info:
        gc.find_gait(m, [0.5, -0.1, 1.0, 0.0], params={"slope": 0.009})
    assert info.value.reason
    res = gc.find_gait(m, [0.5, -0.1, 1.0, 0.0], params={"slope": 0.009}, throw=False)
    assert not res.converged and not res.stable


def test_bad_arguments_raise_value_errors():
    m = gc.models.simplest
    with pytest.raises(ValueError, match="slope"):
        m.make_params({"slope": -0.01})
    with pytest.raises(ValueError, match="no parameter"):
        m.make_params({"slop": 0.01})
    with pytest.raises(ValueError, match="4 values"):
        gc.find_gait(m, [0.2, -0.2], params={"slope": GAMMA})
    with pytest.raises(ValueError, match="integer"):
        gc.find_gait(m, gait="long", params={"slope": GAMMA}, k=0)


def test_garcia_value_is_a_forward_difference_with_h_1e_5(scipy_gaits):
    from oracles import simplest_lift, simplest_stride

    z0 = scipy_gaits["long"][0]
    f0 = simplest_stride(simplest_lift(z0), GAMMA)[0][:2]
    h = 1e-5
    J = np.column_stack([(simplest_stride(simplest_lift(z0 + h * e), GAMMA)[0][:2] - f0) / h for e in np.eye(2)])
    mu = np.linalg.eigvals(J)
    mu = mu[np.argmax(mu.imag)]
    assert abs(mu - GARCIA_CODE_LONG) < 2e-5
