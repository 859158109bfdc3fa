"""Exact sensitivities of gaits (``gc.sensitivity``) against independent computations.

Oracles:
- central differences of ``find_gait`` itself (Newton re-solved at p ± h): the walkers;
- closed forms on maps run through the whole engine (``families.discrete``): the quadratic
  map z ↦ z² + c, with z* = (1 − √(1 − 4c))/2, dz*/dc = 1/√(1 − 4c), μ = 2z* and a fold
  at c = 1/4; linear maps with a repeated multiplier and with a pair of multipliers that
  meet on the real axis and leave as a complex pair (ρ = √(a² + t) for t > 0);
- the continuation tangent (``families.kernel``'s null vector of [G_z, G_λ]) along a branch.

Tolerances of the central differences. A difference quotient of a gait quantity f has
error h²|f'''|/6 + ε/h, where ε is the noise of the re-solved gait: Newton stops at
‖R‖ ≤ 1e-10 (1 + ‖z‖), and the strike state carries the integrator's error (rtol 1e-10), so
ε ≈ 1e-10 times the quantity's amplification ‖(I − A)⁻¹‖ (≈ 10-100 here). With h = 1e-5
on parameters of order 1e-2 ... 1 the noise term dominates: ε/h ≈ 1e-5 ... 1e-4 of the
quantity's scale, the truncation term ≤ 1e-6. Each check is therefore
|AD − FD| ≤ tol (1 + |FD|) with tol 5e-5 for states and periods and 5e-4 for multipliers
(their noise adds the eigenvalue's own conditioning); the exact comparisons (closed forms,
the continuation tangent) are held to 1e-8.
"""

import json
import math
from dataclasses import replace

import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

import gaitcycle as gc
from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, continuation
from gaitcycle.families.continuation import Runner
from gaitcycle.families.discrete import discrete_map_model
from gaitcycle.models import Param

QUAD = discrete_map_model("quadratic-s", lambda z, p: z**2 + p["c"], ("z",),
                          (Param("c", 0.0, "", "shift", low=-2.5, high=1.0),))
# A = [[a, 1], [-t, a]]: multipliers a ± √(−t) (real, t < 0), a ± i√t (complex, t > 0); a Jordan block at t = 0
PAIR = discrete_map_model(
    "pair-s",
    lambda z, p: jnp.stack([p["a"] * z[0] + z[1] + 1.0, -p["t"] * z[0] + p["a"] * z[1]]),
    ("x", "y"),
    (Param("a", 0.5, "", "diagonal", low=-0.9, high=0.9), Param("t", 0.04, "", "coupling", low=-0.2, high=0.2)),
)
# A = s I: one multiplier s, repeated (semi-simple)
DOUBLE = discrete_map_model(
    "double-s", lambda z, p: p["s"] * z + jnp.array([1.0, 2.0]), ("x", "y"), (Param("s", 0.3, "", "gain", low=-0.9, high=0.9),)
)


def _fd(model, g, step: dict, *, newton=None):
    """Central differences of find_gait along the parameter step ``step`` ({name: h}): state, period, multipliers."""
    def at(sign):
        p = {**g.params, **{a: g.params[a] + sign * h for a, h in step.items()}}
        return gc.find_gait(model, g.state, params=p, k=g.k, newton=newton)

    hp, hm = at(+1), at(-1)
    h = next(iter(step.values()))
    mu_p, mu_m = hp.multipliers, hm.multipliers
    return {
        "state": (hp.state - hm.state) / (2 * h),
        "period": (hp.period - hm.period) / (2 * h),
        "multipliers": (mu_p - mu_m) / (2 * h),
        "spectral_radius": (np.max(np.abs(mu_p)) - np.max(np.abs(mu_m))) / (2 * h),
    }


def _close(ad, fd, tol):
    ad, fd = np.asarray(ad), np.asarray(fd)
    err = float(np.max(np.abs(ad - fd)))
    assert err <= tol * (1.0 + float(np.max(np.abs(fd)))), (ad, fd, err)


def _check(s, j, fd, tol_state=5e-5, tol_mu=5e-4):
    _close(s.state[j], fd["state"], tol_state)
    _close(s.period[j], fd["period"], tol_state)
    _close(s.multipliers[j], fd["multipliers"], tol_mu)
    _close(s.spectral_radius[j], fd["spectral_radius"], tol_mu)


# ------------------------------------------------------------------ walkers against central differences


def test_simplest_walker_against_central_differences():
    m = gc.models.simplest
    g = gc.find_gait(m, params={"slope": 0.009})
    s = gc.sensitivity(g, wrt=("slope",))
    assert s.wrt == ("slope",) and s.state.shape == (1, 4) and s.multipliers.shape == (1, 2)
    assert s.multiplier_reasons == ("", "") and s.spectral_radius_reason == ""
    np.testing.assert_allclose(s.values, g.multipliers, rtol=0, atol=1e-9)  # the same multipliers, in the same order
    _check(s, 0, _fd(m, g, {"slope": 1e-5}))
    # the complex pair's derivatives are conjugate, as A and dA are real
    assert s.multipliers[0, 0] == pytest.approx(np.conj(s.multipliers[0, 1]), rel=1e-12)


def test_period_two_gait_against_central_differences():
    """The compass gait's asymmetric (period-2) gait past its doubling: k = 2 through the same code."""
    m = gc.models.compass
    g = gc.find_gait(m, gait="asymmetric", params={"slope": 0.085})
    assert g.k == 2
    s = gc.sensitivity(g, wrt="slope")
    assert s.step_times.shape == (1, 2)
    _check(s, 0, _fd(m, g, {"slope": 1e-5}))


@pytest.fixture(scope="module")
def compass():
    m = gc.models.compass
    g = gc.find_gait(m, gait="stable")
    names = tuple(p.name for p in m.params)
    return m, g, names, gc.sensitivity(g, wrt=names)


@pytest.mark.parametrize("step", [{"hip_mass": 1e-4}, {"slope": 1e-5}, {"leg_mass": 1e-4}])
def test_compass_gait_against_central_differences(compass, step):
    m, g, names, s = compass
    (name,) = step
    _check(s, names.index(name), _fd(m, g, step))


def test_compass_gait_along_the_leg_constraint(compass):
    """a + b = leg_length: the derivative along the constraint (a up, b down) is d/da − d/db."""
    m, g, names, s = compass
    # h = 1e-3, not 1e-5: at 1e-5 the re-solved gaits' noise (eps/h) moved the spectral radius's quotient by
    # 6.6e-4 (0.14875 against AD 0.148088; h = 1e-3, 3e-4, 1e-4 give 0.148089, 0.148094, 0.148086),
    # while the truncation h^2 |f^(3)| / 6 at 1e-3 is ~1e-7
    fd = _fd(m, g, {"a": 1e-3, "b": -1e-3})
    ia, ib = names.index("a"), names.index("b")
    diff = replace(s, state=s.state[[ia]] - s.state[[ib]], period=s.period[[ia]] - s.period[[ib]],
                   multipliers=s.multipliers[[ia]] - s.multipliers[[ib]],
                   spectral_radius=s.spectral_radius[[ia]] - s.spectral_radius[[ib]])
    _check(diff, 0, fd)


@pytest.mark.slow  # about 80 s on a loaded 2-core machine, mostly compiling the 6-state torso biped's kernels
def test_torso_biped_against_central_differences():
    """gc.sensitivity on the heavy-torso biped (6 states) in m3 against central differences of find_gait, with
    the tracking law's clustered ~1e-9 multipliers refused as not simple. The fast cases are 2-DOF walkers and
    maps: only here are a walker's multipliers refused, and the sensitivity of a 6-state gait taken."""
    m = gc.models.torso3
    g = gc.find_gait(m)
    s = gc.sensitivity(g, wrt=("m3",))
    fd = _fd(m, g, {"m3": 1e-4})
    _close(s.state[0], fd["state"], 5e-5)
    _close(s.period[0], fd["period"], 5e-5)
    # one multiplier from the torso's (hybrid zero) dynamics; the tracking law's are ~1e-9 and
    # cluster within their error radii: refused as not simple (their differences are noise, ~1e-9)
    assert s.multiplier_reasons[0] == "" and all("not simple" in r for r in s.multiplier_reasons[1:])
    _close(s.multipliers[0, 0], fd["multipliers"][0], 5e-4)
    _close(s.spectral_radius[0], fd["spectral_radius"], 5e-4)


# ------------------------------------------------------------------ exact answers on maps


def test_quadratic_map_closed_form():
    c = 0.2
    g = gc.find_gait(QUAD, [0.0, 0.5 * (1 - math.sqrt(1 - 4 * c))], params={"c": c})
    s = gc.sensitivity(g, wrt="c", model=QUAD)
    dz = 1.0 / math.sqrt(1.0 - 4.0 * c)
    assert s.section_state[0, 0] == pytest.approx(dz, rel=1e-8)
    np.testing.assert_allclose(s.state[0], [0.0, dz], rtol=1e-8, atol=1e-12)  # the clock s = 0 on the section
    assert s.multipliers[0, 0] == pytest.approx(2.0 * dz, rel=1e-8)  # μ = 2z*
    assert s.spectral_radius[0] == pytest.approx(2.0 * dz, rel=1e-8)
    assert s.period[0] == pytest.approx(0.0, abs=1e-10)  # the clock's stride takes time 1 for every c


def test_refused_at_and_near_the_fold():
    g = gc.find_gait(QUAD, [0.0, 0.45], params={"c": 0.2})
    at_fold = replace(g, params={"c": 0.25}, section_state=np.array([0.5]), state=np.array([0.0, 0.5]))
    with pytest.raises(gc.NotDifferentiable, match="fold"):
        gc.sensitivity(at_fold, wrt="c", model=QUAD)
    # 1e-12 below the fold: sigma_min(I - A) = 2 sqrt(1e-12) = 2e-6, so max(1,|A|)/sigma = 5e5 > rtol^(-1/2) = 1e5
    c = 0.25 - 1e-12
    near = replace(g, params={"c": c}, section_state=np.array([0.5 * (1 - math.sqrt(1 - 4 * c))]))
    with pytest.raises(gc.NotDifferentiable) as e:
        gc.sensitivity(near, wrt="c", model=QUAD)
    assert e.value.exit_code == 1 and "sigma_min" in e.value.reason
    # 1e-8 below it: sigma = 2e-4, margin 5e3 < 1e5: returned, and exact
    c = 0.25 - 1e-8
    ok = replace(g, params={"c": c}, section_state=np.array([0.5 * (1 - math.sqrt(1 - 4 * c))]))
    s = gc.sensitivity(ok, wrt="c", model=QUAD)
    assert s.section_state[0, 0] == pytest.approx(1.0 / math.sqrt(1.0 - 4.0 * c), rel=1e-6)


def _pair_gait(a, t):
    A = np.array([[a, 1.0], [-t, a]])
    z = np.linalg.solve(np.eye(2) - A, [1.0, 0.0])
    return gc.find_gait(PAIR, [0.0, *z], params={"a": a, "t": t})


@pytest.mark.parametrize("t", [0.04, -0.04])
def test_multipliers_and_spectral_radius_closed_form(t):
    a = 0.5
    s = gc.sensitivity(_pair_gait(a, t), wrt=("t", "a"), model=PAIR)
    r = math.sqrt(abs(t))
    if t > 0:  # a ± i√t: dμ/dt = ±i/(2√t), dμ/da = 1; ρ = √(a² + t)
        want_t, rho_t, rho_a = [0.5j / r, -0.5j / r], 0.5 / math.sqrt(a * a + t), a / math.sqrt(a * a + t)
    else:  # a ± √(−t): dμ/dt = ∓1/(2√(−t)); ρ = a + √(−t)
        want_t, rho_t, rho_a = [-0.5 / r, 0.5 / r], -0.5 / r, 1.0
    np.testing.assert_allclose(s.multipliers[0], want_t, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(s.multipliers[1], [1.0, 1.0], rtol=1e-8, atol=1e-10)
    assert s.spectral_radius == pytest.approx([rho_t, rho_a], rel=1e-8)


def test_refused_at_the_complex_pair_crossing():
    """t = 0: a Jordan block, where two real multipliers meet and leave as a complex pair."""
    s = gc.sensitivity(_pair_gait(0.5, 0.0), wrt="t", model=PAIR)
    assert all("not simple" in r or "defective" in r for r in s.multiplier_reasons)
    assert np.all(np.isnan(s.multipliers)) and np.isnan(s.spectral_radius[0])
    assert "refused" in s.spectral_radius_reason
    assert np.all(np.isfinite(s.state)) and np.isfinite(s.period[0])  # the fixed point itself is differentiable


def test_refused_for_a_repeated_multiplier():
    s = gc.sensitivity(gc.find_gait(DOUBLE, [0.0, 1 / 0.7, 2 / 0.7], params={"s": 0.3}), wrt="s", model=DOUBLE)
    assert all("not simple" in r for r in s.multiplier_reasons) and np.isnan(s.spectral_radius[0])
    # the fixed point z* = b / (1 − s): dz*/ds = b / (1 − s)²
    np.testing.assert_allclose(s.section_state[0], np.array([1.0, 2.0]) / 0.49, rtol=1e-8)
    from gaitcycle.cli.common import strict_json

    out = json.loads(json.dumps(strict_json(s.to_dict())))
    assert out["spectral_radius"] == [None] and out["multipliers"][0][0] == [None, None]


# ------------------------------------------------------------------ the continuation tangent


def test_fixed_point_derivative_is_the_continuation_tangent():
    m = gc.models.simplest
    opts = ContinuationOptions(p_max=0.0115, ds=1e-3, ds_max=1e-3)
    prob = GaitProblem(m, "slope", params={"slope": 0.009})
    br = continuation(prob, PseudoArclength(), opts)
    assert len(br) >= 3
    runner = Runner(prob, PseudoArclength(), opts, m.make_params({"slope": 0.009}), 1)
    for i in (1, len(br) - 1):
        lam = float(br.param[i])
        u = np.concatenate([br.section_state[i], [lam]])
        pt = runner.corr(u, runner.e, runner.e)  # corrected at this λ; its tangent, the null vector of [G_z, G_λ]
        t = np.asarray(pt.tangent)
        g = gc.find_gait(m, br.state[i], params={"slope": lam})
        s = gc.sensitivity(g, wrt="slope")
        np.testing.assert_allclose(s.section_state[0], t[:-1] / t[-1], rtol=1e-7)


# ------------------------------------------------------------------ functions, errors, CLI


def test_user_functions_chain_rule():
    m = gc.models.simplest
    g = gc.find_gait(m, params={"slope": 0.009})
    fns = {"period": lambda x, T, p: T, "slope_time": lambda x, T, p: p["slope"] * T,
           "theta": lambda x, T, p: x[:2] * 2.0}
    s = gc.sensitivity(g, wrt=("slope",), functions=fns)
    assert s.functions["period"][0] == pytest.approx(s.period[0], rel=1e-12)
    assert s.functions["slope_time"][0] == pytest.approx(g.period + 0.009 * s.period[0], rel=1e-12)
    np.testing.assert_allclose(s.functions["theta"][0], 2.0 * s.state[0, :2], rtol=1e-12)
    assert s.function_values["slope_time"] == pytest.approx(0.009 * g.period, rel=1e-12)


def test_bad_arguments():
    g = gc.find_gait(gc.models.simplest, params={"slope": 0.009})
    with pytest.raises(gc.UsageError, match="no parameter 'hip_mass'"):
        gc.sensitivity(g, wrt=("hip_mass",))
    with pytest.raises(gc.UsageError, match="twice"):
        gc.sensitivity(g, wrt=("slope", "slope"))
    with pytest.raises(gc.UsageError, match="at least one"):
        gc.sensitivity(g, wrt=())
    with pytest.raises(gc.UsageError, match="did not converge"):
        gc.sensitivity(replace(g, converged=False, reason="x"), wrt="slope")
    with pytest.raises(gc.UsageError, match="not registered"):
        gc.sensitivity(replace(g, model="nobody"), wrt="slope")
    with pytest.raises(gc.UsageError, match="functions"):
        gc.sensitivity(g, wrt="slope", functions=3)


def _cli(*args):
    from gaitcycle.cli.main import app

    return CliRunner().invoke(app, list(args))


def test_cli_json_shape():
    r = _cli("sensitivity", "compass", "--wrt", "hip_mass,slope", "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    c = json.loads(_cli("cycle", "compass", "--json").stdout)
    assert out["wrt"] == ["hip_mass", "slope"]
    assert [len(row) for row in out["state"]] == [len(c["state"])] * 2
    assert len(out["period"]) == 2 and len(out["spectral_radius"]) == 2
    assert [len(row) for row in out["multipliers"]] == [len(c["multipliers"])] * 2
    assert all(len(v) == 2 for row in out["multipliers"] for v in row)
    s = gc.sensitivity(gc.find_gait(gc.models.compass), wrt=("hip_mass", "slope"))
    np.testing.assert_allclose(out["state"], s.state, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("args, code, words", [
    (("sensitivity", "simplest", "--wrt", "hip_mass", "--json"), 2, "no parameter 'hip_mass'"),
    (("sensitivity", "simplest", "--json"), 2, "--wrt"),
    (("sensitivity", "simplest", "--wrt", "slope,slope", "--json"), 2, "twice"),
    (("sensitivity", "simplest", "--wrt", "slope", "--guess", "0.5,-0.1,1.0,0.0", "--json"), 1, "no gait found"),
])
def test_cli_errors(args, code, words):
    r = _cli(*args)
    assert r.exit_code == code, r.output
    out = json.loads(r.stdout)
    assert words in out["error"] and "Traceback" not in r.output


# ------------------------------------------------------------------ identification


def test_identify_recovers_the_slope_of_a_synthetic_gait():
    m = gc.models.simplest
    target = gc.find_gait(m, params={"slope": 0.012})
    fit = gc.identify(m, {"period": target.period}, ["slope"], params={"slope": 0.009})
    assert fit.success and fit.fitted["slope"] == pytest.approx(0.012, rel=1e-7)
    assert fit.path[0] == {"slope": 0.009} and len(fit.path) >= 2
    assert abs(fit.residuals["period"]) < 1e-9


def test_identify_recovers_two_compass_parameters():
    """Hip mass and slope from the period and the post-impact stance angle of a synthetic gait."""
    m = gc.models.compass
    t = gc.find_gait(m, params={"hip_mass": 12.0, "slope": 0.06})
    fit = gc.identify(m, {"period": t.period, "q1": float(t.state[0])}, ["hip_mass", "slope"])
    assert fit.success
    assert fit.fitted["hip_mass"] == pytest.approx(12.0, rel=1e-7)
    assert fit.fitted["slope"] == pytest.approx(0.06, rel=1e-7)
    assert fit.params["leg_mass"] == 5.0  # the others kept


def test_identify_reduced_quantities_with_a_tie():
    """``reduced=``: quantities of the parameters alone (no gait), here closed forms whose roots are
    known: m_H/m = 3 and a·b = 0.21 with b = l − a give m_H = 15 and a = 0.7 (from a = 0.6)."""
    m = gc.models.compass
    seen = []
    fit = gc.identify(m, {"ratio": 3.0, "ab": 0.21}, ["hip_mass", "a"], params={"a": 0.6, "b": 0.4},
                      tied={"b": "leg_length - a"}, tol=1e-14,
                      reduced=lambda p: {"ratio": p["hip_mass"] / p["leg_mass"], "ab": p["a"] * p["b"]},
                      progress=lambda at, values: seen.append(values))
    assert fit.success and fit.gait is None and fit.to_dict()["gait"] is None
    assert fit.fitted["hip_mass"] == pytest.approx(15.0, rel=1e-12)
    assert fit.fitted["a"] == pytest.approx(0.7, rel=1e-12) and fit.params["b"] == pytest.approx(0.3, rel=1e-12)
    assert fit.path[0] == {"hip_mass": 10.0, "a": 0.6} and len(seen) == len(fit.path) >= 2
    with pytest.raises(gc.UsageError, match="reduced gives no 'speed'"):
        gc.identify(m, {"speed": 1.0}, ["slope"], reduced=lambda p: {"ratio": p["slope"]})
    with pytest.raises(gc.UsageError, match="without functions, guess, gait or k"):
        gc.identify(m, {"ratio": 1.0}, ["slope"], gait="stable", reduced=lambda p: {"ratio": p["slope"]})


def test_identify_bad_arguments():
    m = gc.models.compass
    with pytest.raises(gc.UsageError, match="unknown target 'speed'"):
        gc.identify(m, {"speed": 1.0}, ["slope"])
    with pytest.raises(gc.UsageError, match="no parameter"):
        gc.identify(m, {"period": 1.0}, ["mass"])
    with pytest.raises(gc.UsageError, match="parameter rules"):  # a alone breaks a + b = leg_length
        gc.identify(m, {"period": 0.8}, ["a"])


def test_docstring_examples():
    import doctest

    import importlib

    mod = importlib.import_module("gaitcycle.cycles.sensitivity")

    assert doctest.testmod(mod).failed == 0


def test_cli_identify():
    target = gc.find_gait(gc.models.simplest, params={"slope": 0.012}).period
    r = _cli("identify", "simplest", "--target", f"period={target!r}", "--vary", "slope", "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["fitted"]["slope"] == pytest.approx(0.012, rel=1e-7)
    assert out["path"][0] == {"slope": 0.009} and out["status"] > 0
    r = _cli("identify", "simplest", "--target", "speed=1", "--vary", "slope", "--json")
    assert r.exit_code == 2 and "unknown target" in json.loads(r.stdout)["error"]
