"""Fridman et al.'s heavy-torso biped: which printed numbers cannot hold together (issue 21).

The δ bound over random physical models, the two identifications side by side, the
misprints, the unilateral contact of the closed loop and its basin.
"""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

from gaitcycle.cli.main import app
from gaitcycle.report.reproduce import EXPLAINED, MATCH, UNEXPLAINED
from gaitcycle.theory import torso3 as th

from gaitcycle.models import _torso3 as m
zd = m.zero_dynamics()
runner = CliRunner()

READINGS = {"tq": ("tq", 0.406), "impact406": ("impact", 0.406), "impact0406": ("impact", 0.0406)}


@pytest.fixture(scope="module")
def res():
    return {k: th.assess(th.reading_params(*v), table=False) for k, v in READINGS.items()}


# -- the δ bound of (39) ----------------------------------------------------------------------------
_delta_batch = jax.jit(jax.vmap(th.delta_model))


def _random_models(n, seed):
    rng = np.random.default_rng(seed)
    p = th.params()
    L = float(p["L"])
    draws = {
        "I": rng.uniform(0.0, 0.5, n) * rng.integers(0, 2, n),  # half of them I = 0 exactly: the edge
        "r": rng.uniform(0.0, L, n),
        "I3": rng.uniform(0.0, 1.0, n),
        "r3": rng.uniform(0.0, 0.8, n) * rng.integers(0, 2, n),
        "q3_0": rng.uniform(-0.6, 0.6, n),
        "q3_mid": rng.uniform(-0.5, 0.5, n),
    }
    return {k: jnp.full(n, float(v)) for k, v in p.items()} | {k: jnp.asarray(v) for k, v in draws.items()}


def _check_random(n, seed):
    P = _random_models(n, seed)
    # in chunks of 2000: one vmapped program over 5000 or more models never returned here (XLA CPU,
    # idle, with 1 or 2 CPU devices); 2000 at a time returns in about a second
    d = np.concatenate([np.asarray(_delta_batch({k: v[i:i + 2000] for k, v in P.items()})) for i in range(0, n, 2000)])
    b = th.delta_bound(th.params())
    assert np.all(np.isfinite(d))
    assert d.min() >= b["delta_min"] - 1e-12  # no physical model goes below the bound
    # the closed form of (39) is what the model computes (impact map and f_σ on the reference)
    for k in range(0, n, max(1, n // 50)):
        pk = {key: float(v[k]) for key, v in P.items()}
        assert th.delta_closed_form(pk) == pytest.approx(float(d[k]), rel=1e-11)
    return d.min(), b


def test_delta_bound_over_random_physical_models():
    dmin, b = _check_random(2000, 21)
    assert b["delta_min"] == pytest.approx(0.89155, abs=5e-5)
    assert b["delta_min_printed_r"] == pytest.approx(0.89489, abs=5e-5)
    assert th.PRINTED["delta"] < b["delta_min"] - 0.05 and not b["printed_possible"]
    assert b["delta_min"] < dmin < 0.91  # the search comes close to the bound from above


def test_delta_bound_is_attained_and_covers_a_hip_mass():
    b = th.delta_bound(th.params())
    edge = th.params(I=0.0, r3=0.0, r=b["r_star"])  # the minimiser of f_σ(T)
    assert float(th.delta_model(edge)) == pytest.approx(b["delta_min"], rel=1e-11)
    rng = np.random.default_rng(3)
    for _ in range(200):
        p = th.params(I=rng.uniform(0, 0.5), r=rng.uniform(0, 0.679), r3=rng.uniform(0, 0.8))
        for mh in (0.0, rng.uniform(0, 5), rng.uniform(5, 1e4)):
            assert th.delta_closed_form(p, hip_mass=mh) >= b["delta_min"] - 1e-12
    assert th.delta_closed_form(edge, hip_mass=1e9) == pytest.approx(b["limit_heavy_hip"], abs=1e-8)


@pytest.mark.slow
def test_delta_bound_over_twenty_thousand_models():
    """The delta bound over 20 000 random physical models (ten vmapped chunks of 2000, seed 2021): none below
    it, the closest within 0.01 of it. The fast case draws 2000 models (one chunk) and asks only for a minimum
    below 0.91; this one shows the random search closing in on the bound."""
    dmin, b = _check_random(20000, 2021)
    assert b["delta_min"] <= dmin < b["delta_min"] + 0.01


# -- the two identifications ---------------------------------------------------------------------------
@pytest.mark.parametrize("I", [0.406, 0.0406])
def test_impact_identification_reproduces_the_stored_torso(I):
    r = th.identify(I, reading="impact")
    I3, r3 = m.IDENTIFIED[("impact", I)]
    assert r["I3"] == pytest.approx(I3, rel=1e-9) and r["r3"] == pytest.approx(r3, rel=1e-9)
    r2, q3r, J = (float(v) for v in m.impact_ratios(th.reading_params("impact", I)))
    assert J == pytest.approx(1.5623 / 1.8599, abs=1e-12) and q3r == pytest.approx(0.8015 / 1.5623, abs=1e-12)


def test_default_is_the_impact_reading_with_the_physical_leg_inertia():
    p, q = th.params(), th.reading_params()
    assert all(float(p[k]) == float(q[k]) for k in p)
    assert float(p["I"]) == 0.0406 and th.DEFAULT_READING == ("impact", 0.0406)


def test_tq_reading_is_near_singular_and_pulls_the_walker_into_the_ground(res):
    a = res["tq"]
    assert a["step_time"] == pytest.approx(0.2310, abs=1e-9) and a["Q_star"] == pytest.approx(2.4408, abs=1e-9)
    assert 0 < a["f_sigma_ratio"] < 0.05  # f_σ dips to 4.4 % of its start value
    assert a["R_N_min"] < -3e4  # about −3.5e4 N: the walker would be pulled into the ground
    assert a["basin"] is None and not a["valid"]
    # it misses the impact group
    assert abs(a["J"] / th.J_PRINTED - 1) > 0.02 and abs(a["qdot3_ratio"] / th.QDOT3_RATIO_PRINTED - 1) > 0.2


def test_impact_readings_miss_the_tq_group(res):
    for k in ("impact406", "impact0406"):
        a = res[k]
        assert a["J"] == pytest.approx(th.J_PRINTED, abs=1e-12)
        assert 1.3 < a["Q_star"] < 1.6 and 0.30 < a["step_time"] < 0.41
        assert a["regular"] and a["f_sigma_ratio"] > 0.3
    # I = 0.406: regular, but the nominal step needs a negative reaction; its basin misses the gait
    a = res["impact406"]
    assert a["R_N_min"] < 0 and not a["fixed_point_inside_basin"] and not a["valid"]
    assert a["basin"] == pytest.approx([-1.0598, -0.5566], abs=2e-4)


def test_default_reading_is_physically_valid(res):
    a = res["impact0406"]
    assert a["valid"] and a["f_sigma_ratio"] >= 0.5 and a["R_N_min"] > 40
    assert a["basin"] == pytest.approx([-1.4973, -0.6571], abs=2e-4)
    assert a["basin"][0] < a["qdot1_0"] < a["basin"][1]
    assert 0.6 < a["friction_needed"] < float(th.params()["friction"])  # the stated μ_f = 0.8 suffices


def test_slope_is_within_three_percent_of_the_printed_delta(res):
    for k, tol in (("tq", 0.03), ("impact406", 0.015), ("impact0406", 0.015)):
        a = res[k]
        assert abs(a["slope"] / th.PRINTED["delta"] - 1) < tol
        assert a["delta"] >= a["delta_bound"] and a["delta"] == pytest.approx(a["delta_closed_form"], rel=1e-10)


# -- misprints ---------------------------------------------------------------------------------------
def test_printed_misprints():
    mp = th.printed_misprints()
    assert mp["m3_reference"] == pytest.approx(2e5) and mp["m3_reference"] != 20000
    assert -4.6 < mp["table_Q_slope"] < -4.4  # a minus, not the text's "+ 4μ"
    # the T/Q*/Table I group holds together: Table I extrapolated to m3 = 10 kg gives the printed gait
    assert mp["extrapolated_T"] == pytest.approx(0.2310, rel=6e-3)
    assert mp["extrapolated_Q"] == pytest.approx(2.4408, rel=1e-2)
    assert mp["extrapolated_Q_last_two"] == pytest.approx(2.4408, rel=1e-2)
    assert mp["I_bound"] == pytest.approx(0.0400, abs=5e-5) and 10 * mp["I_bound"] < 0.406
    assert 0.016 < 1 - mp["basin_slow_Q"] / th.PRINTED["Q_star"] < 0.018


def test_equal_post_impact_leg_velocities_need_another_inertia():
    r = th.equal_velocity_inertia()
    assert r["residual"] < 1e-12 and 0.069 < r["I"] < 0.073
    for I in th.LEG_INERTIAS:
        r2 = float(m.impact_ratios(th.reading_params("impact", I))[0])
        assert abs(r2 - 1) > 0.05  # the printed q̇2(0) = q̇1(0) holds in neither reading


def test_fast_end_can_never_be_a_fall_back(res):
    """σ² = f_σ²(q1(0)) Q + F(q1) grows with Q: only slow starts fall back, in every reading."""
    for k, v in READINGS.items():
        p = th.reading_params(*v)
        Qmin = th.predict(p)["Q_min"]
        Ts = [float(zd.step_time(Q, p)) for Q in (0.99 * Qmin, 1.01 * Qmin, 4.0, 6.52, 50.0)]
        assert np.isnan(Ts[0]) and all(np.isfinite(Ts[1:]) & (np.asarray(Ts[1:]) > 0))


# -- the closed loop with unilateral contact ------------------------------------------------------------
def test_nominal_step_keeps_unilateral_contact(res):
    a = res["impact0406"]
    r = th.closed_loop(a["qdot1_0"], steps=2)
    assert r["ended"] == "walks" and r["failure"] is None
    assert np.all(r["min_reaction"] > 40) and r["min_reaction"][0] == pytest.approx(a["R_N_min"], rel=2e-2)
    np.testing.assert_allclose(r["qdot1_plus"], a["qdot1_0"], rtol=1e-8)


def test_fast_start_loses_contact_slow_start_falls_back():
    fast = th.closed_loop(-1.8, steps=2)
    assert fast["ended"] == "lost contact" and fast["failure"]["step"] == 0
    f = fast["failure"]
    assert f["kind"] == "slip" and 0 < f["time"] < 0.1
    assert abs(f["R_T"]) == pytest.approx(0.8 * f["R_N"], rel=1e-6)  # at the friction cone's edge
    slow = th.closed_loop(-0.4, steps=2)
    assert slow["ended"] == "falls back" and slow["failure"]["R_N"] > 0
    both = th.closed_loop(-1.8, steps=1, contact="bilateral")  # the pinned foot goes on
    assert both["ended"] == "walks" and not both["fell_back"]


def test_lift_off_without_friction_limit():
    p = th.params(friction=1e6)
    r = th.closed_loop(-1.7, p, steps=1)  # above sqrt(Q_max) = 1.497: R_N reaches zero mid-step
    assert r["ended"] == "lost contact" and r["failure"]["kind"] == "lift-off"
    assert abs(r["failure"]["R_N"]) < 1e-6 * float(m.total_mass(p) * p["g"])
    assert 0.1 < float(m.heel_strike(r["walk"].x[-1], p)) + 1  # finite end state


def test_bad_protocol_and_contact_are_usage_errors():
    from gaitcycle.errors import UsageError

    with pytest.raises(UsageError, match="start"):
        th.start_state(-1.0, th.params(), "sideways")
    with pytest.raises(UsageError, match="contact"):
        th.closed_loop(-1.0, contact="sticky")
    with pytest.raises(UsageError, match="reading"):
        th.reading_params("qt")


# -- the CLI and the reproduction table -------------------------------------------------------------------
def test_cli_readings():
    r = runner.invoke(app, ["torso3", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["reading"] == "impact" and out["valid"] and out["params"]["I"] == 0.0406
    assert out["J"] == pytest.approx(th.J_PRINTED, abs=1e-12) and out["R_N_min"] > 0
    assert min(out["reaction_along_step"]["R_N"]) > 0 and len(out["table_one"]) == len(th.TABLE_I)
    r = runner.invoke(app, ["torso3", "--reading", "tq", "--leg-inertia", "0.406", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["Q_star"] == pytest.approx(2.4408, abs=1e-9) and not out["valid"] and out["f_sigma_ratio"] < 0.1
    assert out["basin"] is None


@pytest.mark.parametrize("args, text", [
    (["torso3", "--reading", "both"], "--reading"),
    (["torso3", "--leg-inertia", "-1"], "--leg-inertia"),
    (["torso3", "--set", "I=0.4"], "--leg-inertia"),
])
def test_cli_reading_errors(args, text):
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and text in r.output and "Traceback" not in r.output


def test_reproduce_fridman_two_readings_no_unexplained_row():
    from gaitcycle.report.reproduce import _fridman

    t = _fridman(True)
    assert t.unexplained == 0 and t.default == "impact, I=0.0406" and len(t.columns) == 3
    causes = ("δ bound", "two-group inconsistency", "misprint")
    for r in t.rows:
        assert r.verdict in (MATCH, EXPLAINED)
        verdicts = [v["verdict"] for v in r.readings.values()] or [r.verdict]
        assert UNEXPLAINED not in verdicts
        if any(v != MATCH for v in verdicts):
            assert any(r.note.startswith(c) for c in causes), r.quantity
    rows = {r.quantity: r for r in t.rows}
    d = rows["contraction δ (39)"]
    assert all(v["verdict"] == EXPLAINED for v in d.readings.values()) and d.note.startswith("δ bound")
    J = rows["J = q̇1(0)/q̇1(T) (34) (printed ratio)"]
    assert J.readings["impact, I=0.0406"]["verdict"] == MATCH and J.readings["tq, I=0.406"]["verdict"] == EXPLAINED
    T = rows["step time T [s]"]
    assert T.readings["tq, I=0.406"]["verdict"] == MATCH and T.verdict == EXPLAINED


# -- the closed-loop basin (long) --------------------------------------------------------------------------
@pytest.mark.slow
def test_closed_loop_basin_on_the_surface_equals_the_1d_map():
    """On the constraint surface and without a friction limit the full closed loop walks exactly
    where the 1-D map says: its edges lie within one grid step of [-sqrt(Q_max), -sqrt(Q_min)].
    Slow because it sweeps 57 closed-loop starts; the fast cases run single starts and the 1-D map's basin."""
    p = th.params(friction=1e6)
    b = th.closed_loop_basin(p, start="surface")
    lo, hi = th.assess(p, table=False)["basin"]
    assert b["contiguous"] and b["counts"] == {"walks": 16, "falls back": 10, "lost contact": 31, "undecided": 0}
    assert lo <= b["basin"][0] < lo + 0.05 and hi - 0.05 < b["basin"][1] <= hi
    labels = dict(zip(np.round(b["grid"], 2), b["labels"]))
    assert labels[-2.0] == "lost contact" and labels[-0.5] == "falls back"


@pytest.mark.slow
def test_closed_loop_basin_printed_protocol():
    """Off the surface (the printed q̇2(0) = q̇1(0)), unilateral contact with μ_f = 0.8: the basin is
    [-1.25, -0.70] on the 0.05 grid; faster starts slip, slower ones fall back. Slow because it is
    the only sweep with unilateral contact and friction, the paper's protocol; no fast case has it."""
    b = th.closed_loop_basin(th.params(), start="printed")
    assert b["basin"] == pytest.approx([-1.25, -0.70], abs=1e-9) and b["contiguous"]
    assert b["basin"][0] < b["qdot1_star"] < b["basin"][1]
    assert b["counts"] == {"walks": 12, "falls back": 10, "lost contact": 35, "undecided": 0}
    fails = [f for f, lab in zip(b["failures"], b["labels"]) if lab == "lost contact"]
    assert all(f["kind"] == "slip" and f["R_N"] > 0 for f in fails)  # friction gives out before R_N does
    assert b["basin"][0] > -2.5534  # the printed fast end is not reached


def test_cli_failed_identification_exits_1():
    r = runner.invoke(app, ["torso3", "--leg-inertia", "100"])
    assert r.exit_code == 1 and "error: identify" in r.output and "Traceback" not in r.output


def test_closed_loop_with_given_parameters_runs_the_default_parameters_program():
    """The same programs whatever form the parameters come in: the defaults (None), a plain dict
    and the model's Params with other values. Before, a given mapping became a plain dict while
    the defaults were a Params: two pytree structures, and the walk kernel (40-80 s of compile)
    was built twice. The second and third calls trace and compile nothing."""
    from jax import monitoring

    events = []
    listening = [False]

    def listen(event, duration, **kw):
        if listening[0] and event in ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/backend_compile_duration"):
            events.append((event, kw.get("fun_name")))

    monitoring.register_event_duration_secs_listener(listen)
    first = th.closed_loop(-1.53, steps=1)
    listening[0] = True
    try:
        as_dict = th.closed_loop(-1.53, {k: float(v) for k, v in th.params().items()}, steps=1)
        other = th.closed_loop(-1.6, th.params(kp=float(th.params()["kp"]) * 1.1, friction=1e6), steps=1)
    finally:
        listening[0] = False
    assert events == []
    np.testing.assert_array_equal(as_dict["qdot1_plus"], first["qdot1_plus"])
    assert other["ended"] in ("walks", "lost contact", "falls back")
