"""The two guard traps: the strike at t = 0, and scuffing at mid-stance taken for a strike."""

import jax.numpy as jnp
import pytest

import gaitcycle as gc
from gaitcycle.models._simplest import heel_strike

M = gc.models.simplest
P = M.make_params({"slope": 0.009})
X = {
    "long": M.section.lift(jnp.array([0.2003109005, -0.1998324730]), P),
    "short": M.section.lift(jnp.array([0.1939373698, -0.2038669274]), P),
}
T = {"long": 3.882464, "short": 3.096106}


def theta(x, p):
    return x[0]


def with_guard(guard):
    s = M.system
    return gc.HybridSystem(s.flow, guard, s.reset, s.fall, s.state_names)


@pytest.mark.parametrize("name", ["long", "short"])
def test_armed_rule_finds_the_heel_strike(name):
    s = gc.stride(M.system, X[name], P)
    assert int(s.status) == gc.StrideStatus.STRIKE
    assert float(s.time) == pytest.approx(T[name], abs=1e-5)
    assert float(s.x_minus[0]) < 0  # the strike has the swing leg in front


def test_naive_guard_fires_at_t0():
    naive = with_guard(gc.Guard(heel_strike, gc.UP))  # no arming: the stride starts on the guard
    s = gc.stride(naive, X["long"], P)
    assert float(s.time) < 1e-3


def test_scuffing_of_short_gait_has_theta_negative():
    first_touch = with_guard(gc.Guard(heel_strike, gc.DOWN))  # the scuffing crossing itself
    s_short = gc.stride(first_touch, X["short"], P)
    assert 0.5 < float(s_short.time) < 2.5
    assert float(s_short.x_minus[0]) < 0  # already past mid-stance
    # so "strike = guard crossing with θ < 0" fires at the scuff, not at the strike
    naive = with_guard(gc.Guard(heel_strike, gc.DOWN, (gc.Crossing(theta, gc.DOWN),)))
    s = gc.stride(naive, X["short"], P)
    assert float(s.time) < 2.5 < T["short"]


def test_guard_validation():
    with pytest.raises(ValueError, match="direction"):
        gc.Guard(heel_strike, 0)
    with pytest.raises(ValueError, match="Crossing"):
        gc.Guard(heel_strike, gc.UP, (heel_strike,))
