"""Stride map properties: energy between impacts, Jacobians, jit/vmap, determinism, tolerances."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gaitcycle as gc

M = gc.models.simplest
P = M.make_params({"slope": 0.009})
X_LONG = M.section.lift(jnp.array([0.2003109005, -0.1998324730]), P)
X_SHORT = M.section.lift(jnp.array([0.1939373698, -0.2038669274]), P)


@pytest.fixture(scope="module")
def jstride():
    return jax.jit(lambda x, p: gc.stride(M.system, x, p))


def test_stance_energy_conserved_between_impacts():
    # the stance equation θ̈ = sin(θ − γ) conserves E = θ̇²/2 + cos(θ − γ)
    walk = gc.simulate(M.system, X_LONG, P, 2)
    E = 0.5 * walk.x[:, 1] ** 2 + np.cos(walk.x[:, 0] - 0.009)
    for i in range(2):
        Ei = E[walk.stride_index == i]
        assert np.ptp(Ei) < 1e-9 * np.abs(Ei).max()
    # the impact removes energy: cos 2θ < 1 scales θ̇
    assert E[walk.stride_index == 1][0] < E[walk.stride_index == 0][-1]


def test_rimless_energy_conserved_between_impacts():
    m = gc.models.rimless
    p = m.make_params()
    walk = gc.simulate(m.system, m.guess("steady", p), p, 3)
    E = 0.5 * walk.x[:, 1] ** 2 + 9.81 * np.cos(walk.x[:, 0])
    for i in range(3):
        assert np.ptp(E[walk.stride_index == i]) < 1e-8


@pytest.mark.parametrize("x0", [X_LONG, X_SHORT], ids=["long", "short"])
def test_ad_jacobian_matches_saltation_formula(x0):
    _, J = gc.stride_jacobian(M.system, x0, P)
    S = gc.saltation_jacobian(M.system, x0, P, integrator=gc.Integrator(rtol=1e-12, atol=1e-14))
    np.testing.assert_allclose(J, S, atol=2e-6 * np.abs(S).max())


def test_ad_jacobian_matches_central_differences(jstride):
    _, J = gc.stride_jacobian(M.system, X_LONG, P)
    h = 1e-5
    cols = []
    for e in np.eye(4):
        up = jstride(X_LONG + h * e, P).x_plus
        dn = jstride(X_LONG - h * e, P).x_plus
        cols.append((up - dn) / (2 * h))
    # truncation O(h²·P''') plus roundoff O(tol/h) ≈ 1e-5 relative
    np.testing.assert_allclose(J, np.column_stack(cols), atol=5e-5 * np.abs(J).max())


def test_parameter_derivative_through_event_matches_central_differences(jstride):
    d = jax.jacfwd(lambda g: gc.stride(M.system, X_LONG, {"slope": g}).x_plus)(P["slope"])
    h = 1e-6
    fd = (jstride(X_LONG, {"slope": P["slope"] + h}).x_plus - jstride(X_LONG, {"slope": P["slope"] - h}).x_plus) / (2 * h)
    np.testing.assert_allclose(d, fd, atol=1e-4 * np.abs(d).max())


def test_jit_vmap_and_plain_agree(jstride):
    xs = jnp.stack([X_LONG, X_SHORT, X_LONG * 1.01])
    batched = jax.vmap(lambda x: gc.stride(M.system, x, P))(xs)
    for i in range(3):
        single = jstride(xs[i], P)
        np.testing.assert_allclose(batched.x_plus[i], single.x_plus, rtol=1e-12, atol=1e-14)
        assert batched.time[i] == pytest.approx(float(single.time), rel=1e-12)
    plain = gc.stride(M.system, X_LONG, P)
    np.testing.assert_allclose(plain.x_plus, batched.x_plus[0], rtol=1e-12)


def test_vmap_over_parameters(jstride):
    slopes = jnp.array([0.008, 0.009, 0.010])
    out = jax.vmap(lambda g: gc.stride(M.system, X_LONG, {"slope": g}))(slopes)
    for i, g in enumerate(slopes):
        np.testing.assert_allclose(out.x_plus[i], jstride(X_LONG, {"slope": g}).x_plus, rtol=1e-12)


def test_deterministic(jstride):
    a, b = jstride(X_LONG, P), jstride(X_LONG, P)
    assert np.array_equal(np.asarray(a.x_plus), np.asarray(b.x_plus)) and float(a.time) == float(b.time)


def test_a_falling_state_in_a_batch_does_not_spoil_the_others():
    falling = M.section.lift(jnp.array([0.2, 0.3]), P)  # moving backwards: falls
    out = jax.vmap(lambda x: gc.stride(M.system, x, P))(jnp.stack([X_LONG, falling]))
    assert list(np.asarray(out.status)) == [gc.StrideStatus.STRIKE, gc.StrideStatus.FELL]
    assert np.all(np.isfinite(np.asarray(out.x_plus[0]))) and np.all(np.isnan(np.asarray(out.x_plus[1])))


def test_simulation_reports_a_fall():
    falling = M.section.lift(jnp.array([0.2, 0.3]), P)
    walk = gc.simulate(M.system, falling, P, 5, fall_text=M.fall_text)
    assert walk.fell and walk.fell_at == 0 and walk.steps == 0
    assert "fell" in walk.reason
    assert abs(abs(walk.x[-1, 0] - 0.009) - np.pi / 2) < 1e-8  # ended on the fall surface


def test_simulation_walks_the_gait():
    g = gc.find_gait(M, gait="long", params={"slope": 0.009})
    walk = gc.simulate(M.system, g.state, P, 4)
    assert not walk.fell and walk.steps == 4
    np.testing.assert_allclose(np.diff(np.r_[0, walk.strike_times]), g.period, rtol=1e-8)
    np.testing.assert_allclose(walk.post_impact[-1], g.state, atol=1e-8)


@pytest.mark.slow
def test_tolerance_study_state_and_multipliers_converge():
    """The long gait at rtol 1e-7, 1e-9 and 1e-11 against rtol 1e-13: state errors within 100 rtol and smallest
    at the tightest, multipliers converging. Every fast case finds gaits at one tolerance; only this one shows
    the gait and its multipliers converging as the integrator tightens."""
    errs_z, errs_mu = [], []
    ref = gc.find_gait(M, gait="long", params={"slope": 0.009}, integrator=gc.Integrator(rtol=1e-13, atol=1e-15))
    for rtol in (1e-7, 1e-9, 1e-11):
        g = gc.find_gait(M, gait="long", params={"slope": 0.009}, integrator=gc.Integrator(rtol=rtol, atol=rtol * 1e-2))
        errs_z.append(np.abs(g.state - ref.state).max())
        errs_mu.append(np.abs(g.multipliers - ref.multipliers).max())
    # converges: the tightest tolerance is the most accurate, and every error is bounded in units of
    # its tolerance (errors need not be monotone in between: since events are located on the dense
    # output, rtol 1e-7 happens to give 1.5e-9 in the state, rtol 1e-9 1.8e-9)
    assert errs_z[2] < min(errs_z[0], errs_z[1]) and errs_z[2] < 1e-10
    assert all(e <= 100 * r for e, r in zip(errs_z, (1e-7, 1e-9, 1e-11)))
    assert errs_mu[0] > errs_mu[2] and errs_mu[2] < 1e-7


def test_event_time_carries_second_derivatives_through_a_loop():
    # the root of a th² + b th - c found by stop-gradient Newton in a while loop; its first and
    # second derivatives against the closed form (a single Newton correction gets the second wrong)
    from gaitcycle.hybrid.crossing import event_time

    def root(q):
        a, b, c = q

        def body(s):
            th, k = s
            th_n = jax.lax.stop_gradient(th - (a * th**2 + b * th - c) / (2 * a * th + b))
            return event_time(lambda x: jnp.where(k >= 0, a * x**2 + b * x - c, 0.0), th_n), k + 1

        return jax.lax.while_loop(lambda s: s[1] < 30, body, (jnp.asarray(1.0), jnp.asarray(0)))[0]

    def exact(q):
        a, b, c = q
        return (-b + jnp.sqrt(b * b + 4 * a * c)) / (2 * a)

    q = jnp.array([1.3, 0.7, 2.1])
    assert float(root(q)) == pytest.approx(float(exact(q)), abs=1e-15)
    np.testing.assert_allclose(jax.jacfwd(root)(q), jax.jacfwd(exact)(q), atol=1e-14)
    np.testing.assert_allclose(jax.jacfwd(jax.jacfwd(root))(q), jax.jacfwd(jax.jacfwd(exact))(q), atol=1e-13)


@pytest.mark.parametrize("integ", [gc.Integrator(rtol=1e-12, atol=1e-13), gc.LeanDOP853(rtol=1e-12, atol=1e-13)],
                         ids=["diffrax", "lean"])
def test_second_derivatives_of_the_stride_match_differences_of_the_jacobian(integ):
    # d/dx (dP/dslope) by jacfwd of jacfwd against central differences of the exact jacfwd
    m = gc.models.compass
    p = m.make_params()
    x0 = jnp.array([0.2168948, -0.3170767, -1.0842765, -0.3972773])
    slope = p["slope"]

    def P(x, g):
        return gc.stride(m.system, x, {**p, "slope": g}, integrator=integ).x_plus

    dP = jax.jit(jax.jacfwd(P, 1))
    H = jax.jit(jax.jacfwd(jax.jacfwd(P, 1), 0))(x0, slope)
    h = 1e-5
    fd = np.column_stack([(dP(x0 + h * e, slope) - dP(x0 - h * e, slope)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(H, fd, atol=1e-5 * np.abs(H).max())


@pytest.mark.parametrize("name", ["simplest", "compass", "torso3", "rimless"])
@pytest.mark.parametrize("integ", [gc.Integrator(), gc.LeanDOP853()], ids=["diffrax", "lean"])
def test_dense_samples_are_finite_and_end_where_each_phase_ends(name, integ):
    # regression: begin + (end - begin) * 1.0 rounded one ulp past the phase's end, and diffrax
    # returned inf for every sample of torso3's second phase
    m = gc.get_model(name)
    p = m.make_params()
    g = gc.find_gait(m, params=p)
    walk = gc.simulate(m.system, g.state, p, 2, integrator=integ)
    assert walk.steps == 2 and np.all(np.isfinite(walk.x))
    for i in range(2):
        xi = walk.x[walk.stride_index == i]
        np.testing.assert_allclose(xi[0], walk.post_impact[i], atol=1e-12)
        np.testing.assert_allclose(xi[-1], walk.pre_impact[i], atol=1e-6 * (1 + np.abs(xi).max()))


def test_integrator_and_k_are_keywords_with_a_deprecated_positional_form():
    integ = gc.Integrator()
    new = gc.stride(M.system, X_LONG, P, integrator=integ)
    with pytest.warns(DeprecationWarning, match="integrator= by keyword"):
        old = gc.stride(M.system, X_LONG, P, integ)
    np.testing.assert_array_equal(new.x_plus, old.x_plus)
    z = M.section.chart(X_LONG, P)
    with pytest.warns(DeprecationWarning, match="k=, integrator= by keyword"):
        old = gc.return_map(M.system, M.section, z, P, 2, integ)
    np.testing.assert_array_equal(gc.return_map(M.system, M.section, z, P, k=2, integrator=integ)[0], old[0])
    with pytest.raises(gc.UsageError, match="given twice"):
        gc.stride_jacobian(M.system, X_LONG, P, integ, integrator=integ)


def _plain_loop(which):
    """The stride's loop with the jvp that JAX gives it, unprimed: its state at the end."""
    from gaitcycle.hybrid import integrate, lean

    if which == "lean":
        return lambda x, p: lean._run(M.system, gc.LeanDOP853(), x, p, 0, True, False)[1]
    return lambda x, p: integrate._stride_loop(M.system, gc.Integrator(), x, p)[1]


@pytest.mark.parametrize("argnums", [0, 1], ids=["state", "parameters"])
@pytest.mark.parametrize("which", ["lean", "diffrax"])
def test_jacfwd_of_a_stride_traces_the_loop_body_once_per_rule(monkeypatch, which, argnums):
    """``lax.while_loop``'s jvp rule finds the carries that take a tangent, and its batching rule
    those that are batched, by transforming the loop's body until nothing changes: each pass is
    a trace of the whole step. A stride's jvp starts the loop with those tangents written out
    (``hybrid.tangents.primed_jvp``), so that a ``jacfwd`` in the state or in the parameters
    transforms the body of the stride's loop once in each rule, where the unprimed loop takes
    more. Counted on JAX's own ``jvp_jaxpr`` and ``batch_jaxpr``, for the loop with the most
    carries in each rule; the Jacobian is the unprimed loop's to the bit."""
    from jax._src.interpreters import ad, batching
    from jax._src.lax.control_flow import loops

    integ = gc.LeanDOP853() if which == "lean" else gc.Integrator()
    bodies, passes = {}, {"jvp": [], "batch": []}  # each rule's loop bodies, by their carries' count

    def rule(kind, table):
        fn = table[loops.while_p]

        def spy(*args, body_jaxpr, body_nconsts, **params):
            bodies.setdefault(kind, {})[id(body_jaxpr)] = len(body_jaxpr.jaxpr.invars) - body_nconsts
            return fn(*args, body_jaxpr=body_jaxpr, body_nconsts=body_nconsts, **params)
        monkeypatch.setitem(table, loops.while_p, spy)

    def transform(kind, name, module):
        fn = getattr(module, name)

        def spy(jaxpr, *args, **kwargs):
            passes[kind].append(id(jaxpr))
            return fn(jaxpr, *args, **kwargs)
        monkeypatch.setattr(module, name, spy)

    rule("jvp", ad.primitive_jvps)
    rule("batch", batching.fancy_primitive_batchers)
    transform("jvp", "jvp_jaxpr", ad)
    transform("batch", "batch_jaxpr", batching)

    def counts(f):
        bodies.clear()
        for v in passes.values():
            v.clear()
        jax.make_jaxpr(jax.jacfwd(f, argnums=argnums))(X_LONG, P)
        out = {}
        for kind, seen in bodies.items():
            widest = max(seen.values())
            out[kind] = sum(passes[kind].count(b) for b, n in seen.items() if n == widest)
        return out

    primed = lambda x, p: integ.flow_to_guard(M.system, x, p)[1]  # noqa: E731
    assert counts(primed) == {"jvp": 1, "batch": 1}
    plain = counts(_plain_loop(which))
    assert plain["jvp"] + plain["batch"] > 2  # what the priming saves
    jac = [jax.jit(jax.jacfwd(f, argnums=argnums))(X_LONG, P) for f in (primed, _plain_loop(which))]
    assert all(np.array_equal(u, v) for u, v in zip(jax.tree.leaves(jac[0]), jax.tree.leaves(jac[1])))
