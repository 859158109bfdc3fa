"""Hybrid systems with several domains: the stride goes once around the cycle of domains.

Two oracles. (1) The compass gait walked as two domains, split by a dummy switch with no
reset where the legs pass (its arming crossing), is the same physics as the one-domain
compass gait, so it has the same gait and multipliers. (2) A ball bouncing with restitution
c and a kick b, as two domains of different dimensions (2-D, then 3-D with the last impact
speed carried along), has the closed-form stride v ↦ b + c (b + c v): fixed point
v* = b / (1 − c), one multiplier c², each domain taking 2 v* / g.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gaitcycle as gc
from gaitcycle.errors import UsageError
from gaitcycle.hybrid.system import DOWN, Domain, Guard, MultiDomainSystem

COMPASS = gc.get_model("compass")
P = COMPASS.make_params()
TIGHT = gc.LeanDOP853(rtol=1e-12, atol=1e-14)


def _split_compass():
    """The compass gait as two domains: swing until the legs pass (the one-domain guard's arming
    crossing), a section with no reset, then swing to the heel strike."""
    system = MultiDomainSystem.by_phases(COMPASS.system, ("legs apart", "legs passed"), ("legs side by side", "heel strike"))
    first, second = system.domains
    assert first.reset is None and second.reset is COMPASS.system.reset  # a section, then the strike
    return dataclasses.replace(COMPASS, name="compass_split", system=system,
                               geometry=lambda x, p, domain: COMPASS.geometry(x, p))


SPLIT = _split_compass()

# --------------------------------------------------------------------------- the bouncing ball, closed form

G, C, B = 1.0, 0.6, 0.8  # gravity, restitution, kick


def _ballistic(x, p):
    return jnp.concatenate([jnp.stack([x[1], -p["g"]]), jnp.zeros(x.shape[0] - 2)])


def _height(x, p):
    return x[0]


def _bounce_up(x, p):  # 2-D -> 3-D: rebound, remember the impact speed
    return jnp.stack([jnp.zeros(()), p["b"] - p["c"] * x[1], -x[1]])


def _bounce_back(x, p):  # 3-D -> 2-D
    return jnp.stack([jnp.zeros(()), p["b"] - p["c"] * x[1]])


BALL = MultiDomainSystem((
    Domain(_ballistic, Guard.rearming(_height, DOWN), _bounce_up, None, ("y", "v"), "first hop", "bounce"),
    Domain(_ballistic, Guard.rearming(_height, DOWN), _bounce_back, None, ("y", "v", "w"), "second hop", "bounce"),
))
BALL_P = {"g": jnp.asarray(G), "c": jnp.asarray(C), "b": jnp.asarray(B)}
V_STAR = B / (1.0 - C)


def test_ball_closed_form_stride_through_a_change_of_dimension():
    for v in (0.5, V_STAR, 3.0):
        s = gc.stride(BALL, jnp.array([0.0, v]), BALL_P, integrator=TIGHT)
        v1 = B + C * v
        assert int(s.status) == gc.StrideStatus.STRIKE
        np.testing.assert_allclose(np.asarray(s.x_plus), [0.0, B + C * v1], atol=1e-10)
        np.testing.assert_allclose(np.asarray(s.domain_times), [2 * v / G, 2 * v1 / G], rtol=1e-10)
        assert s.x_minus.shape == (3,)  # the last domain's state before its event
        assert float(s.time) == pytest.approx(2 * (v + v1) / G, rel=1e-10)
        _, J = gc.stride_jacobian(BALL, jnp.array([0.0, v]), BALL_P, integrator=TIGHT)
        assert float(J[1, 1]) == pytest.approx(C * C, abs=1e-9)  # dv2/dv = c²


def test_ball_gait_found_with_its_multiplier():
    model = dataclasses.replace(COMPASS, name="ball", system=BALL, params=(), gaits={},
                                section=gc.PostImpactSection(lambda x, p: x[1:2], lambda z, p: jnp.stack([0.0 * z[0], z[0]]),
                                                             ("v",)), geometry=None, check=None)
    p = {"g": np.float64(G), "c": np.float64(C), "b": np.float64(B)}
    from gaitcycle.cycles.gait import _newton, _start
    from gaitcycle.cycles.newton import Newton

    g, _ = _newton(model, _start(model, z=np.array([1.0])), p, 1, TIGHT, Newton())
    assert g.converged
    assert g.state[1] == pytest.approx(V_STAR, abs=1e-10)
    np.testing.assert_allclose(g.multipliers, [C * C], atol=1e-9)
    np.testing.assert_allclose(g.domain_times, [[2 * V_STAR / G, 2 * V_STAR / G]], rtol=1e-10)
    assert g.to_dict()["domain_times"] == [{"first hop": pytest.approx(2 * V_STAR), "second hop": pytest.approx(2 * V_STAR)}]
    # exactly one trivial multiplier: the section y = 0 removes one direction (a zero)
    assert g.trivial_multipliers.shape == (1,) and abs(g.trivial_multipliers[0]) < 1e-9


# --------------------------------------------------------------------------- one domain or two: the same gait

def test_compass_as_two_domains_has_the_same_gait_and_multipliers():
    one = gc.find_gait(COMPASS, integrator=TIGHT)
    two = gc.find_gait(SPLIT, integrator=TIGHT)
    assert one.converged and two.converged
    np.testing.assert_allclose(two.state, one.state, rtol=0, atol=1e-10)
    np.testing.assert_allclose(two.multipliers, one.multipliers, rtol=0, atol=1e-10)
    np.testing.assert_allclose(two.step_times, one.step_times, rtol=0, atol=1e-10)
    assert two.domain_times.shape == (1, 2) and np.all(two.domain_times > 0)
    assert float(np.sum(two.domain_times)) == pytest.approx(float(one.step_times[0]), abs=1e-10)
    assert "domain_times" in two.to_dict() and "domain_times" not in one.to_dict()


def test_two_domain_jacobian_against_differences_and_saltation_product():
    g = gc.find_gait(COMPASS)
    x = jnp.asarray(g.state)
    _, J = gc.stride_jacobian(SPLIT.system, x, P)
    S = gc.saltation_jacobian(SPLIT.system, x, P)  # the product of the two domains' saltation Jacobians
    _, J_tight = gc.stride_jacobian(SPLIT.system, x, P, integrator=TIGHT)
    # the product against the Jacobian through the solver at tight tolerances; at the default
    # ones that Jacobian itself is off by 0.9e-7 (autodiff field) to 2.1e-7 (symbolic) while the
    # product is within 8e-10 of the tight one (measured), so the default pair gets its own bound
    np.testing.assert_allclose(np.asarray(J_tight), np.asarray(S), rtol=0, atol=1e-8)
    np.testing.assert_allclose(np.asarray(J), np.asarray(S), rtol=0, atol=1e-6)
    h = 1e-5  # central differences at tight tolerances (their noise ~ tol / h)
    fd = np.stack([(np.asarray(gc.stride(SPLIT.system, x + h * e, P, integrator=TIGHT).x_plus)
                    - np.asarray(gc.stride(SPLIT.system, x - h * e, P, integrator=TIGHT).x_plus)) / (2 * h)
                   for e in jnp.eye(4)], axis=1)
    np.testing.assert_allclose(np.asarray(J_tight), fd, rtol=0, atol=1e-6)
    # and the product really is a product: the first domain alone is a different map
    first = gc.HybridSystem(flow=SPLIT.system.domains[0].flow, guard=SPLIT.system.domains[0].guard,
                            reset=SPLIT.system.domains[0].jump, state_names=COMPASS.state_names)
    assert np.max(np.abs(np.asarray(gc.saltation_jacobian(first, x, P)) - np.asarray(S))) > 0.1


def test_failure_in_the_first_domain_is_the_stride_status_and_later_domains_are_not_entered():
    x = jnp.array([0.2, -0.3, 2.5, 0.0])  # falls forward before the legs pass
    for integ in (gc.Integrator(), gc.LeanDOP853()):
        s = gc.stride(SPLIT.system, x, P, integrator=integ)
        assert int(s.status) == gc.StrideStatus.FELL
        dt = np.asarray(s.domain_times)
        assert dt[0] > 0 and np.isnan(dt[1])
        assert float(s.time) == pytest.approx(dt[0])
        assert np.all(np.isnan(np.asarray(s.x_plus)))


def test_a_nan_state_ends_its_stride_at_once():
    nan = jnp.full((4,), jnp.nan)
    for integ in (gc.Integrator(), gc.LeanDOP853()):
        s = gc.stride(COMPASS.system, nan, P, integrator=integ)
        assert int(s.status) == gc.StrideStatus.SOLVER_FAILED and float(s.time) == 0.0


def test_batches_are_deterministic_and_agree_with_single_strides():
    g = gc.find_gait(COMPASS)
    xs = jnp.asarray(g.state) + 0.02 * jax.random.normal(jax.random.PRNGKey(1), (40, 4))
    xs = xs.at[5].set(jnp.array([0.2, -0.3, 2.5, 0.0]))  # falls in domain 0
    lean = gc.LeanDOP853()
    a = gc.stride_batch(SPLIT.system, xs, P, integrator=lean)
    b = gc.stride_batch(SPLIT.system, xs, P, integrator=lean, lanes=7)
    c = gc.stride_batch(SPLIT.system, xs[::-1], P, integrator=lean, lanes=3)
    for f in ("x_plus", "time", "status", "domain_times"):
        np.testing.assert_array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)))
        np.testing.assert_array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(c, f))[::-1])
    assert int(a.status[5]) == gc.StrideStatus.FELL and np.isnan(float(a.domain_times[5, 1]))
    d2 = gc.stride_batch(SPLIT.system, xs, P, integrator=lean, devices=2)  # split over two CPU devices
    np.testing.assert_array_equal(np.asarray(d2.x_plus), np.asarray(a.x_plus))
    np.testing.assert_array_equal(np.asarray(d2.domain_times), np.asarray(a.domain_times))
    single = jax.vmap(lambda x: gc.stride(SPLIT.system, x, P, integrator=lean))(xs)
    np.testing.assert_array_equal(np.asarray(single.status), np.asarray(a.status))
    np.testing.assert_allclose(np.asarray(single.x_plus), np.asarray(a.x_plus), rtol=0, atol=1e-9)
    one = gc.stride_batch(COMPASS.system, xs, P, integrator=lean)  # the same physics in one domain
    np.testing.assert_allclose(np.asarray(one.x_plus), np.asarray(a.x_plus), rtol=0, atol=1e-9)


def test_jit_and_vmap_give_the_eager_answer():
    x = jnp.asarray(gc.find_gait(COMPASS).state)
    eager = gc.stride(SPLIT.system, x, P)
    jitted = jax.jit(lambda y: gc.stride(SPLIT.system, y, P))(x)
    mapped = jax.vmap(lambda y: gc.stride(SPLIT.system, y, P))(x[None])
    np.testing.assert_allclose(np.asarray(jitted.x_plus), np.asarray(eager.x_plus), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(mapped.domain_times[0]), np.asarray(eager.domain_times), rtol=0, atol=1e-12)


def test_simulate_labels_every_event_and_keeps_each_domain_in_its_coordinates():
    w = gc.simulate(BALL, jnp.array([0.0, 1.5]), BALL_P, 3, integrator=TIGHT)
    assert w.steps == 3 and not w.fell
    assert [(i, j, label) for _, i, j, label in w.events] == [(i, j, "bounce") for i in range(3) for j in range(2)]
    assert w.x.shape[1] == 3 and w.domain_dims == (2, 3)
    t0, x0, _ = w.in_domain(0)
    t1, x1, _ = w.in_domain(1)
    assert x0.shape[1] == 2 and x1.shape[1] == 3 and np.all(np.isnan(w.x[w.domain == 0, 2]))
    # in the second hop w, the first hop's impact speed, stays constant
    for i in range(3):
        sel = w.stride_index[w.domain == 1] == i
        assert np.ptp(x1[sel, 2]) == 0.0
    assert w.pre_impact.shape == (3, 3) and w.post_impact.shape == (4, 2)
    durations, v = [], 1.5
    for _ in range(3):
        v1 = B + C * v
        durations.append(2 * (v + v1) / G)
        v = B + C * v1
    np.testing.assert_allclose(np.diff(np.concatenate([[0.0], w.strike_times])), durations, rtol=1e-9)


def test_split_compass_simulates_and_draws_like_the_one_domain_walker():
    from gaitcycle.plot.frames import walk_frames

    x = jnp.asarray(gc.find_gait(COMPASS).state)
    w1, w2 = gc.simulate(COMPASS.system, x, P, 2), gc.simulate(SPLIT.system, x, P, 2)
    np.testing.assert_allclose(w2.strike_times, w1.strike_times, atol=1e-9)
    assert [label for *_, label in w2.events] == ["legs side by side", "heel strike"] * 2
    f1, f2 = walk_frames(COMPASS, w1, P), walk_frames(SPLIT, w2, P)
    assert set(f1.lines) == set(f2.lines)
    np.testing.assert_allclose(f2.lines["swing_foot"][-1], f1.lines["swing_foot"][-1], atol=1e-6)


def test_check_section_on_the_last_domain():
    assert SPLIT.check_section().ok


def test_bad_systems_and_inputs_are_refused():
    with pytest.raises(ValueError, match="non-empty"):
        MultiDomainSystem(())
    d = BALL.domains[0]
    with pytest.raises(ValueError, match="distinct name"):
        MultiDomainSystem((d, d))
    with pytest.raises(ValueError, match="Domain objects"):
        MultiDomainSystem((d, COMPASS.system))
    with pytest.raises(UsageError, match="shape"):
        gc.stride(BALL, jnp.zeros(3), BALL_P)
    with pytest.raises(UsageError, match="MultiDomainSystem"):
        gc.stride(object(), jnp.zeros(2), BALL_P)
    with pytest.raises(UsageError, match="one flow per domain"):
        gc.maps.flow_map(BALL, jnp.zeros(2), BALL_P, 1.0)


def test_continuation_and_basin_see_the_same_physics_in_two_domains():
    from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, continuation
    from gaitcycle.families.basin import BasinGrid, compute_basin

    opts = ContinuationOptions(p_min=0.04, p_max=0.06, ds=4e-3, ds_max=4e-3, max_points=5)
    branches = [continuation(GaitProblem(m, "slope", params={"slope": 0.05}), PseudoArclength(), opts)
                for m in (COMPASS, SPLIT)]
    one, two = branches
    assert len(one) == len(two) == 5
    np.testing.assert_allclose(two.param, one.param, rtol=0, atol=1e-8)
    np.testing.assert_allclose(two.section_state, one.section_state, rtol=0, atol=1e-8)
    np.testing.assert_allclose(two.multipliers, one.multipliers, rtol=0, atol=1e-6)
    z = gc.find_gait(COMPASS).section_state
    grid = BasinGrid(("q1_dot",), (z[1] - 0.6,), (z[1] + 0.6,), (12,))
    b1, b2 = (compute_basin(m, grid, steps=25, workers=0, chunk=6) for m in (COMPASS, SPLIT))
    np.testing.assert_array_equal(b2.labels, b1.labels)
    assert len(set(np.asarray(b1.labels).tolist())) >= 2  # the slice has both a gait's points and falls


_BALL_STRIDE = jax.jit(lambda x, p: gc.stride(BALL, x, p, integrator=TIGHT))


@settings(max_examples=25, deadline=None, derandomize=True)
@given(c=st.floats(0.05, 0.95), b=st.floats(0.1, 2.0), v=st.floats(0.05, 3.0))
def test_ball_stride_is_the_closed_form_for_any_restitution_kick_and_speed(c, b, v):
    p = {"g": jnp.asarray(G), "c": jnp.asarray(c), "b": jnp.asarray(b)}
    s = _BALL_STRIDE(jnp.array([0.0, v]), p)
    v1 = b + c * v
    assert int(s.status) == gc.StrideStatus.STRIKE
    assert float(s.x_plus[1]) == pytest.approx(b + c * v1, rel=1e-10, abs=1e-12)
    np.testing.assert_allclose(np.asarray(s.domain_times), [2 * v / G, 2 * v1 / G], rtol=1e-9)


def test_a_domain_entered_already_fallen_ends_with_fell():
    # its fall surface is positive from the start, so it is never crossed upward: the rule is the start's sign
    fallen = gc.HybridSystem(flow=lambda x, p: jnp.stack([x[1], -1.0 + 0 * x[0]]), guard=Guard(lambda x, p: x[0] + 1.0, DOWN),
                             reset=lambda x, p: x, fall=lambda x, p: 1.0 + 0 * x[0], state_names=("y", "v"))
    p = {"a": jnp.asarray(0.0)}
    assert int(gc.stride(fallen, jnp.zeros(2), p).status) == gc.StrideStatus.FELL
    assert np.all(np.asarray(gc.stride_batch(fallen, jnp.zeros((3, 2)), p, integrator=gc.LeanDOP853()).status)
                  == gc.StrideStatus.FELL)
    second = MultiDomainSystem((BALL.domains[0], Domain(_ballistic, Guard.rearming(_height, DOWN), _bounce_back,
                                                        lambda x, p: x[2] - 1.0, ("y", "v", "w"), "second hop")))
    s_ok, s_fell = (gc.stride(second, jnp.array([0.0, v]), BALL_P) for v in (0.5, 1.5))  # w = v enters the second hop
    assert int(s_ok.status) == gc.StrideStatus.STRIKE
    assert int(s_fell.status) == gc.StrideStatus.FELL and float(s_fell.domain_times[1]) == 0.0
    w = gc.simulate(second, jnp.array([0.0, 1.5]), BALL_P, 2)  # simulate follows the same rule
    assert w.fell_at == 0 and w.fall_status == gc.StrideStatus.FELL and not np.any(w.domain == 1)


def test_an_arming_crossing_that_starts_on_its_surface_at_rest_keeps_the_jacobian_finite():
    # a knee that starts straight and still: the arming surface is 0 with zero slope at t = 0.
    # y'' = 1 from (y0, v0) = (0, 0); the strike y = 1 comes at speed sqrt(2 (1 - y0) + v0^2); x+ = x- / 2
    rest = gc.HybridSystem(flow=lambda x, p: jnp.stack([x[1], 1.0 + 0 * x[1]]),
                           guard=Guard(lambda x, p: x[0] - 1.0, gc.UP, armed_after=(gc.Crossing(lambda x, p: x[0], gc.UP),)),
                           reset=lambda x, p: 0.5 * x, state_names=("y", "v"))
    for integ in (gc.Integrator(), gc.LeanDOP853()):
        J = jax.jacfwd(lambda x: gc.stride(rest, x, {}, integrator=integ).x_plus)(jnp.zeros(2))
        np.testing.assert_allclose(np.asarray(J), [[0.0, 0.0], [-0.5 / np.sqrt(2.0), 0.0]], atol=1e-9)
