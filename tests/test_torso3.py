"""Three-link biped with a heavy torso (Fridman, Aoustin & Plestan): reference, zero dynamics, closed loop."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

from gaitcycle.cli.main import app
from gaitcycle.theory import torso3 as th
from gaitcycle.mechanics.virtual_constraints import polyder, polyval

from gaitcycle.models import _torso3 as m
zd = m.zero_dynamics()


@pytest.fixture(scope="module")
def p():
    return th.params()


@pytest.fixture(scope="module")
def a(p):
    return th.predict(p)


@pytest.fixture(scope="module")
def p_tq():
    """The reading fitted to the printed T and Q* (near-singular; docs/torso3.md)."""
    return th.reading_params("tq", 0.406)


@pytest.fixture(scope="module")
def walk(p):
    return th.closed_loop(-1.3, p, steps=3, contact="bilateral")


def _on_constraint(theta, thetadot, p):
    q, nu, _ = zd.config(jnp.asarray(theta), m.reference_coefficients(p))
    return jnp.concatenate([q, nu * thetadot])


# -- the reference polynomials (29) --------------------------------------------------------
def test_zero_dynamics_first_built_inside_a_trace_keeps_concrete_tables(p):
    """A ZeroDynamics first built while a function traces (the torso biped's guess, compiled
    by ``Model.guess`` in a fresh process) holds concrete quadrature tables: used afterwards,
    outside that trace, it gives what one built outside gives (its tables were once that
    trace's values, and the next use raised UnexpectedTracerError)."""
    from gaitcycle.mechanics.zero_dynamics import ZeroDynamics

    built = []

    def build(x):
        built.append(ZeroDynamics(m.walker, m.reference_coefficients, m.com, m.total_mass, m._gravity, m._bounds))
        return x

    jax.jit(build)(1.0)
    got, ref = built[0].analyse(p), m.zero_dynamics().analyse(p)
    assert set(got) == set(ref)
    for k in ref:
        np.testing.assert_array_equal(np.asarray(got[k]), np.asarray(ref[k]), err_msg=k)


def test_reference_satisfies_every_condition(p):
    a2, a3 = np.asarray(m.reference_coefficients(p))
    th0, thT = float(p["q1_0"]), -float(p["q1_0"])
    r2, r3, _ = (float(v) for v in m.impact_ratios(p))
    val = lambda c, x: float(polyval(jnp.asarray(c), x))  # noqa: E731
    der = lambda c, x: float(polyval(polyder(jnp.asarray(c)), x))  # noqa: E731
    assert val(a2, th0) == pytest.approx(thT, abs=1e-13)  # q2(0) = q1(T)
    assert val(a2, thT) == pytest.approx(th0, abs=1e-13)  # q2(T) = q1(0)
    assert val(a2, 0.0) == pytest.approx(0.0, abs=1e-15) and a2[0] == pytest.approx(0.0, abs=1e-15)  # a20 = 0
    assert val(a3, th0) == pytest.approx(-0.1396, abs=1e-13) and val(a3, thT) == pytest.approx(-0.1396, abs=1e-13)
    assert val(a3, 0.0) == pytest.approx(0.2094, abs=1e-13)
    assert der(a2, thT) == pytest.approx(1.0, abs=1e-12)  # q̇2(T) = q̇1(T)
    assert der(a3, thT) == pytest.approx(0.0, abs=1e-12)  # q̇3(T) = 0
    assert der(a2, th0) == pytest.approx(r2, abs=1e-12) and der(a3, th0) == pytest.approx(r3, abs=1e-12)


def test_constraint_surface_is_invariant_under_the_impact(p):
    x_minus = _on_constraint(-float(p["q1_0"]), -1.9, p)
    x_plus = m.walker.reset()(x_minus, p)
    y, yd = m.tracking_outputs(x_plus, p)
    np.testing.assert_allclose(np.asarray(x_plus[:3]), [0.2269, -0.2269, -0.1396], atol=1e-14)
    np.testing.assert_allclose(np.asarray(y), 0.0, atol=1e-13)
    np.testing.assert_allclose(np.asarray(yd), 0.0, atol=1e-12)
    assert float(m.heel_strike(x_minus, p)) == pytest.approx(0.0, abs=1e-14)


# -- the zero dynamics (31)-(39) -------------------------------------------------------------
def _angular_momentum(x, p, about):
    """Σ mᵢ (rᵢ − about) × ṙᵢ + Σ Iᵢ ωᵢ, from the positions alone (an independent oracle)."""
    qe, qde = m.walker.extend(x[:3]), m.walker.extend(x[3:])
    r, v = jax.jvp(lambda z: m.positions(z, p), (qe,), (qde,))
    d = r - about
    return float(jnp.sum(m.masses(p) * (d[:, 0] * v[:, 1] - d[:, 1] * v[:, 0])) + jnp.sum(m.inertias(p) * x[3:]))


def test_sigma_is_the_angular_momentum_and_obeys_31(p):
    theta, thetadot = 0.1, -1.7
    x = _on_constraint(theta, thetadot, p)
    f_s = zd.point(jnp.asarray(theta), p)[0]
    sigma = _angular_momentum(x, p, jnp.zeros(2))
    assert float(f_s) * thetadot == pytest.approx(sigma, rel=1e-12)
    # σ̇ = −M g x_G in the closed loop: the hip torques are internal (1ᵀ B = 0)
    xdot = m.closed_loop_flow(x, p)
    sdot = jax.jvp(lambda z: _angular_momentum_j(z, p), (x,), (xdot,))[1]
    assert float(sdot) == pytest.approx(-float(m.total_mass(p) * p["g"] * m.com(x[:3], p)[0]), rel=1e-9)


def _angular_momentum_j(x, p):
    qe, qde = m.walker.extend(x[:3]), m.walker.extend(x[3:])
    r, v = jax.jvp(lambda z: m.positions(z, p), (qe,), (qde,))
    return jnp.sum(m.masses(p) * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0])) + jnp.sum(m.inertias(p) * x[3:])


def test_delta_is_the_momentum_ratio_across_the_impact(p, a):
    """σ about the new stance foot is conserved by the impact; δ (39) = |σ⁺_S2| / |σ⁻_S1|."""
    x_minus = _on_constraint(-float(p["q1_0"]), a["qdot1_T"], p)
    x_plus = m.walker.reset()(x_minus, p)
    s2 = m.swing_foot(m.walker.extend(x_minus[:3]), p)
    before_S2 = _angular_momentum(x_minus, p, s2)
    after = _angular_momentum(x_plus, p, jnp.zeros(2))
    assert after == pytest.approx(before_S2, rel=1e-11)
    assert abs(after) / abs(_angular_momentum(x_minus, p, jnp.zeros(2))) == pytest.approx(a["delta"], rel=1e-10)
    assert a["slope"] == pytest.approx(a["delta"] ** 2, rel=1e-13)


def test_identified_parameters_reproduce_the_printed_step_time_and_fixed_point(p_tq):
    a = th.predict(p_tq)
    assert a["step_time"] == pytest.approx(th.PRINTED["step_time"], abs=1e-9)
    assert a["Q_star"] == pytest.approx(th.PRINTED["Q_star"], abs=1e-9)
    assert a["qdot1_0"] == pytest.approx(th.PRINTED["qdot1_0"], abs=1e-4)
    assert a["f_sigma_min"] > 0  # the reduced model (31) is regular on the whole step
    assert 0 < a["slope"] < 1


def test_quadrature_converged(p, a):
    fine = type(zd)(zd.walker, zd.coefficients, zd.com, zd.total_mass, zd.gravity, zd.bounds, nodes=80)
    b = fine.analyse(p)
    assert float(b["Q_star"]) == pytest.approx(a["Q_star"], rel=1e-11)
    assert float(b["step_time"]) == pytest.approx(a["step_time"], rel=1e-11)


def test_ground_reaction_of_the_reduced_model_equals_the_full_model(p, a):
    prof = zd.profile(p)
    R = zd.ground_reaction(a["Q_star"], p, prof)
    v = zd.velocity(a["Q_star"], p, prof)
    for i in (0, 7, 20, 33, 48):
        x = _on_constraint(prof["theta"][i], v[i], p)
        assert float(m.ground_reaction(x, p)) == pytest.approx(float(R[i]), rel=1e-9, abs=1e-9)


# -- the full closed loop through the engine ----------------------------------------------------
def test_closed_loop_follows_the_1d_map(p, a, walk):
    Q = walk["qdot1_plus"] ** 2
    assert not walk["fell_back"] and len(Q) == 4
    for n in range(3):
        assert Q[n + 1] == pytest.approx(float(zd.map(Q[n], p)), rel=1e-8)
        assert walk["step_times"][n] == pytest.approx(float(zd.step_time(Q[n], p)), rel=1e-8)
    assert np.max(walk["max_tracking_error"]) < 1e-8  # started on the constraint: y stays zero


def test_closed_loop_fixed_point_and_slope_agree_with_37_38(a, walk):
    """Two closed-loop steps give the affine return map Q ↦ s Q + b: slope s and fixed point b/(1 − s)."""
    Q = walk["qdot1_plus"] ** 2
    s = (Q[2] - Q[1]) / (Q[1] - Q[0])
    Q_fix = (Q[1] - s * Q[0]) / (1 - s)
    assert s == pytest.approx(a["slope"], rel=1e-6)
    assert Q_fix == pytest.approx(a["Q_star"], rel=1e-6)


def test_failure_modes_in_the_closed_loop(p, a, walk):
    fm = th.failure_modes(a)
    slow = fm["failure_modes"][0]
    assert slow["mode"] == "falls back" and slow["end"] == "slow"
    bound = slow["qdot1_0_above"]
    fell = th.closed_loop(bound + 0.02, p, steps=1, contact="bilateral")
    ok = th.closed_loop(bound - 0.02, p, steps=1, contact="bilateral")
    assert fell["fell_back"] and not ok["fell_back"]
    # lift-off is predicted for Q above Q_max, and seen in the (bilateral) closed loop
    fast = fm["failure_modes"][1]["qdot1_0_below"]
    assert walk["qdot1_plus"][0] ** 2 < a["Q_max"] and not walk["lost_contact"]
    over = th.closed_loop(fast - 0.05, p, steps=1, contact="bilateral")
    assert over["lost_contact"] and over["min_reaction"][0] < 0 and not over["fell_back"]


def test_table_one_smooth_in_mu(p_tq):
    rows = th.table_one(p_tq, scale_torso_inertia=True)
    assert all(r["regular"] for r in rows)
    k = [r["dQ"] / (r["mu"] - rows[0]["mu"]) for r in rows[1:]]
    assert np.ptp(k) < 0.15 * abs(np.mean(k))  # near-linear (the paper: about 1 %; here about 12 %, see docs)


def test_decomposition_period_error_is_order_mu(p_tq):
    d = th.decomposition(p_tq, mus=(4e-3, 2e-3, 1e-3))
    ratios = [r["T_err_over_mu"] for r in d["rows"]]
    assert d["A3"] and all(r["regular"] and r["A2"] for r in d["rows"])
    assert all(np.isfinite(ratios))
    assert abs(ratios[-1] - ratios[-2]) < abs(ratios[-2] - ratios[-3]) + 1e-9  # converging, bounded


# -- bad input ---------------------------------------------------------------------------------------
def test_bad_parameters_raise_clear_errors():
    with pytest.raises(ValueError, match="below L"):
        th.params(r=0.7)
    with pytest.raises(ValueError, match="m3"):
        th.params(m3=-1.0)
    with pytest.raises(ValueError, match="no parameter"):
        th.params(mass=1.0)
    with pytest.raises(ValueError, match="mu"):
        th.table_one(th.params(), mus=(0.0,))


runner = CliRunner()


@pytest.mark.parametrize("args, text", [
    (["torso3", "--set", "m3=-1"], "m3"),
    (["torso3", "--set", "nope=1"], "no parameter"),
    (["torso3", "--set", "r3=abc"], "not a number"),
    (["torso3-sweep", "--set", "r=0.9"], "below L"),
])
def test_cli_errors(args, text):
    res = runner.invoke(app, args)
    assert res.exit_code == 2
    assert "error:" in res.output and text in res.output and "Traceback" not in res.output


def test_cli_json(a):
    res = runner.invoke(app, ["torso3", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    for key in ("step_time", "Q_star", "qdot1_0", "delta", "basin", "failure_modes", "params"):
        assert key in out
    assert out["Q_star"] == pytest.approx(a["Q_star"])
    assert {f["mode"] for f in out["failure_modes"]} == {"falls back", "loses contact"}


@pytest.mark.slow
def test_find_gait_multiplier_is_the_1d_slope(a):
    """Newton shooting on the full 6-state closed loop (gc.find_gait) gives the reduced model's qdot1(0) and
    step time to 1e-7, a leading multiplier equal to the 1-D map's slope (37)-(38), small transverse ones. The
    fast case gets the slope from three simulated steps; no fast case checks find_gait's torso3 gait."""
    import gaitcycle as gc

    g = gc.find_gait(m.model, params={})
    assert g.state[3] == pytest.approx(a["qdot1_0"], rel=1e-7)
    assert g.step_times[0] == pytest.approx(a["step_time"], rel=1e-7)
    assert abs(g.multipliers[0]) == pytest.approx(a["slope"], rel=1e-6)
    assert np.all(np.abs(g.multipliers[1:]) < 1e-2)  # the transverse (output) multipliers are small


@pytest.mark.slow
def test_identification_for_both_readings_of_I():
    """The tq identification of (I3, r3), rerun from scratch for I = 0.406 and 0.0406, lands on the stored
    values to 1e-8, regular only for I = 0.406. The fast cases use the stored result (reading_params) or
    rerun the impact reading's identification; none reruns the tq least squares."""
    for I in (0.406, 0.0406):
        r = th.identify(I, reading="tq")
        I3, r3 = m.IDENTIFIED[("tq", I)]
        assert r["I3"] == pytest.approx(I3, rel=1e-8) and r["r3"] == pytest.approx(r3, rel=1e-8)
        assert r["regular"] == (I == 0.406)  # with I = 0.0406 f_sigma changes sign: (31) singular
        assert r["f_sigma_ratio"] < 0.05  # and with I = 0.406 it is near-singular
