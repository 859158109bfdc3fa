"""The kneed passive walker (McGeer 1990; Hsu Chen 2007): physics of both domains and both impacts,
the guard and fall rules, and the period-1 gait.

The oracle for the physics is written out here, independently of the model module: the
five point masses' positions in closed form (``points``), their velocities by forward
differentiation of those, and energy and angular momentum as sums over the points.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import gaitcycle as gc
from gaitcycle.models import _kneed as K

DEFAULTS = dict(a1=0.375, b1=0.125, a2=0.175, b2=0.325, hip_mass=0.5, thigh_mass=0.5, shank_mass=0.05,
                gravity=9.81, slope=0.0504)
Z_GUESS = np.array([0.1877, -1.1014, -0.0399])  # Hsu Chen's printed start (q1, q1_dot, q2_dot)


@pytest.fixture(scope="module")
def model():
    return gc.get_model("kneed")


@pytest.fixture(scope="module")
def p(model):
    return model.make_params()


def one_domain(d, *, keep=False):
    """Domain d alone as a one-domain system; ``keep``: the reset replaced by the identity (for dense
    samples of that domain only)."""
    return gc.HybridSystem(flow=d.flow, guard=d.guard, reset=(lambda x, p: x) if keep else d.jump, fall=d.fall,
                           state_names=d.state_names)


# ------------------------------------------------------------------------------- the oracle

def points(q, v=DEFAULTS, foot=(0.0, 0.0)):
    """(5, 2) positions in the model's order: stance shank mass, stance thigh mass, hip, swing thigh
    mass, swing shank mass; plus hip, knee, swing foot. q = (q1, q2, q3), absolute angles from the vertical."""
    q1, q2, q3 = q[0], q[1], q[2]
    ls, lt = v["a1"] + v["b1"], v["a2"] + v["b2"]
    fx, fy = foot
    up = lambda r, th: (fx - r * jnp.sin(th), fy + r * jnp.cos(th))  # noqa: E731  along the stance leg
    hip = up(ls + lt, q1)
    knee = (hip[0] + lt * jnp.sin(q2), hip[1] - lt * jnp.cos(q2))
    pts = [up(v["a1"], q1), up(ls + v["a2"], q1), hip,
           (hip[0] + v["b2"] * jnp.sin(q2), hip[1] - v["b2"] * jnp.cos(q2)),
           (knee[0] + v["b1"] * jnp.sin(q3), knee[1] - v["b1"] * jnp.cos(q3))]
    swing_foot = (knee[0] + ls * jnp.sin(q3), knee[1] - ls * jnp.cos(q3))
    arr = lambda ps: jnp.stack([jnp.stack(pp) for pp in ps])  # noqa: E731
    return arr(pts), arr([hip, knee, swing_foot])


MASSES = np.array([DEFAULTS[k] for k in ("shank_mass", "thigh_mass", "hip_mass", "thigh_mass", "shank_mass")])


def full_q(x, domain):
    """(q, q̇) with three angles: domain 1's locked knee has q3 = q2."""
    x = jnp.asarray(x)
    if domain == 0:
        return x[:3], x[3:]
    return jnp.stack([x[0], x[1], x[1]]), jnp.stack([x[2], x[3], x[3]])


def kinematics(x, domain, foot=(0.0, 0.0)):
    q, qd = full_q(x, domain)
    (r, joints), (v, vj) = jax.jvp(lambda q_: points(q_, foot=foot), (q,), (qd,))
    return np.asarray(r), np.asarray(v), np.asarray(joints), np.asarray(vj)


def energy(x, domain):
    r, v, _, _ = kinematics(x, domain)
    return float(0.5 * np.sum(MASSES * np.sum(v**2, axis=1)) + DEFAULTS["gravity"] * np.sum(MASSES * r[:, 1]))


def cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def momentum(r, v, about, which=slice(None)):
    """Angular momentum Σ m (r − about) × v of the points ``which``, absolute velocities."""
    return float(np.sum(MASSES[which] * cross(r[which] - about, v[which])))


# ------------------------------------------------------------------------------- the scipy oracle

def lever_arms(v, locked):
    """r_i = foot + Σ_k ℓ_ik e(q_k), e(θ) = (sin θ, −cos θ): the five masses' and the swing foot's
    lever arms along each link (absolute angles); locked: the shank's column added to the thigh's."""
    ls, lt = v["a1"] + v["b1"], v["a2"] + v["b2"]; L = ls + lt
    ell = np.array([[-v["a1"], 0, 0], [-(ls + v["a2"]), 0, 0], [-L, 0, 0], [-L, v["b2"], 0], [-L, lt, v["b1"]]])
    foot = np.array([-L, lt, ls])
    if locked:
        ell = np.column_stack([ell[:, 0], ell[:, 1] + ell[:, 2]]); foot = np.array([foot[0], foot[1] + foot[2]])
    return ell, foot

def chain(v, locked):
    """The chain's closed-form equations: with H_kj = Σ_i m_i ℓ_ik ℓ_ij, M_kj = H_kj cos(q_k − q_j),
    c_k = Σ_j H_kj sin(q_k − q_j) q̇_j², G_k = g Σ_i m_i ℓ_ik sin q_k."""
    ell, foot = lever_arms(v, locked)
    m = np.array([v["shank_mass"], v["thigh_mass"], v["hip_mass"], v["thigh_mass"], v["shank_mass"]])
    H = (ell * m[:, None]).T @ ell        # H_kj = sum_i m_i l_ik l_ij
    Gm = v["gravity"] * (m @ ell)          # G_k = g sum_i m_i l_ik sin q_k
    def rhs(t, x):
        n = len(x) // 2; q, qd = x[:n], x[n:]
        d = q[:, None] - q[None, :]
        M = H * np.cos(d); c = (H * np.sin(d)) @ (qd**2)
        return np.concatenate([qd, np.linalg.solve(M, -c - Gm * np.sin(q))])
    def energy(x):
        n = len(x) // 2; q, qd = x[:n], x[n:]
        return 0.5 * qd @ (H * np.cos(q[:, None] - q[None, :])) @ qd - Gm @ np.cos(q)
    def pos(q, origin=np.zeros(2)):
        e = np.stack([np.sin(q), -np.cos(q)], axis=1)
        return origin + ell @ e, origin + foot @ e
    def vel(q, qd):
        de = np.stack([np.cos(q), np.sin(q)], axis=1) * qd[:, None]
        return ell @ de
    return rhs, energy, pos, vel, m

def oracle_momentum(r, v, m, about):
    d = r - about
    return np.sum(m * (d[:, 0] * v[:, 1] - d[:, 1] * v[:, 0]))

def oracle_knee_lock(x, v):
    """(GᵀMG) u̇⁺ = GᵀM q̇⁻ on q = G u (the knee-lock impact, projected)."""
    ell, _ = lever_arms(v, False)
    m = np.array([v["shank_mass"], v["thigh_mass"], v["hip_mass"], v["thigh_mass"], v["shank_mass"]])
    H = (ell * m[:, None]).T @ ell
    q, qd = x[:3], x[3:]
    M = H * np.cos(q[:, None] - q[None, :])
    G = np.array([[1.0, 0], [0, 1], [0, 1]])
    u = np.linalg.solve(G.T @ M @ G, G.T @ M @ qd)
    return np.concatenate([q[:2], u])

def oracle_heel_strike(x, v):
    """Angular momentum of the whole walker about the new stance foot and of the new swing leg
    about the hip, conserved; both legs straight; returned in knee-free coordinates."""
    _, _, pos, vel, m = chain(v, True)
    q, qd = x[:2], x[2:]
    r, foot = pos(q); vv = vel(q, qd)
    hip = r[2]
    Hw = oracle_momentum(r, vv, m, foot); Hl = oracle_momentum(r[:2], vv[:2], m[:2], hip)
    qn = q[::-1]
    rn, _ = pos(qn, foot)
    A = np.zeros((2, 2))
    for j in range(2):
        e = np.zeros(2); e[j] = 1.0; vn = vel(qn, e)
        A[0, j] = oracle_momentum(rn, vn, m, foot); A[1, j] = oracle_momentum(rn[3:], vn[3:], m[3:], hip)
    w = np.linalg.solve(A, [Hw, Hl])
    return np.array([qn[0], qn[1], qn[1], w[0], w[1], w[1]])

def oracle_stride(z, v, rtol=1e-12, atol=1e-12):
    """The stride map z ↦ z' by scipy's DOP853 with events, and (knee-strike time, heel-strike time)."""
    g = v["slope"]
    q2 = -z[0] - 2 * g
    x = np.array([z[0], q2, q2, z[1], z[2], z[2]])
    rhs0, _, _, _, _ = chain(v, False); rhs1, _, _, _, _ = chain(v, True)
    arm = lambda t, x: x[1] - x[2] - K.KNEE_ARMING; arm.terminal = True; arm.direction = 1
    cross_ = lambda t, x: x[1] - x[0]; cross_.terminal = True; cross_.direction = 1
    ks = lambda t, x: x[1] - x[2]; ks.terminal = True; ks.direction = -1
    hs = lambda t, x: x[0] + x[1] + 2 * g; hs.terminal = True; hs.direction = -1
    a = solve_ivp(rhs0, (0, 5), x, method="DOP853", rtol=rtol, atol=atol, events=arm)
    t1 = a.t_events[0][0]
    a = solve_ivp(rhs0, (t1, 5), a.y_events[0][0], method="DOP853", rtol=rtol, atol=atol, events=cross_)
    t1 = a.t_events[0][0]
    b = solve_ivp(rhs0, (t1, 5), a.y_events[0][0], method="DOP853", rtol=rtol, atol=atol, events=ks)
    tk = b.t_events[0][0]; x1 = oracle_knee_lock(b.y_events[0][0], v)
    c = solve_ivp(rhs1, (0, 5), x1, method="DOP853", rtol=rtol, atol=atol, events=hs)
    th = c.t_events[0][0]; xp = oracle_heel_strike(c.y_events[0][0], v)
    return np.array([xp[0], xp[3], xp[4]]), (tk, th)


@pytest.fixture(scope="module")
def oracle_gait():
    """The period-1 gait of the scipy oracle from Hsu Chen's start: z*, domain times, multipliers
    (central differences, h = 1e-6)."""
    from scipy.optimize import fsolve

    z = fsolve(lambda z: oracle_stride(z, DEFAULTS)[0] - z, Z_GUESS, xtol=1e-13)
    h = 1e-6
    J = np.column_stack([(oracle_stride(z + h * e, DEFAULTS)[0] - oracle_stride(z - h * e, DEFAULTS)[0]) / (2 * h)
                         for e in np.eye(3)])
    return z, np.array(oracle_stride(z, DEFAULTS)[1]), J


# ------------------------------------------------------------------------------- model pieces

def test_positions_are_the_closed_form(p):
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, foot = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 2)
        r, j = points(q, foot=tuple(foot))
        np.testing.assert_allclose(K.positions(jnp.concatenate([q, foot]), p), r, atol=1e-15)
        np.testing.assert_allclose(K.swing_foot(jnp.concatenate([q, foot]), p), j[2], atol=1e-15)
        np.testing.assert_allclose(K.positions_locked(jnp.concatenate([q[:2], foot]), p),
                                   points(np.array([q[0], q[1], q[1]]), foot=tuple(foot))[0], atol=1e-15)


def test_parameters_and_the_leg(model):
    assert [q.name for q in model.params] == list(DEFAULTS)
    assert {q.name: q.default for q in model.params} == DEFAULTS
    assert model.state_names == ("q1", "q2", "q3", "q1_dot", "q2_dot", "q3_dot")
    assert [d.name for d in model.system.domains] == ["knee free", "knee locked"]
    assert [d.event for d in model.system.domains] == ["knee strike", "heel strike"]
    assert [d.dim for d in model.system.domains] == [6, 4]
    with pytest.raises(gc.UsageError, match="thigh_mass"):
        model.make_params(thigh_mass=-1.0)


def test_lift_is_on_both_guards_with_the_knee_straight(p):
    x = K.lift(jnp.asarray(Z_GUESS), p)
    assert float(K.heel_strike(jnp.stack([x[0], x[1], x[3], x[4]]), p)) == pytest.approx(0.0, abs=1e-15)
    assert float(K.knee_angle(x, p)) == 0.0 and float(x[5]) == float(x[4])
    assert float(K.foot_clearance(x, p, 0)) == pytest.approx(0.0, abs=1e-15)  # the new swing foot on the slope
    np.testing.assert_array_equal(K.chart(x, p), Z_GUESS)


# ------------------------------------------------------------------------------- energy within each domain

@pytest.fixture(scope="module")
def domain_walks(p):
    """Dense samples of one stride from Hsu Chen's start: domain 0 to the knee strike, the lock, domain 1."""
    d0, d1 = K.system.domains
    x0 = K.lift(jnp.asarray(Z_GUESS), p)
    w0 = gc.simulate(one_domain(d0, keep=True), x0, p, 1, samples_per_phase=80)
    x1 = K.knee_lock(jnp.asarray(w0.pre_impact[0]), p)
    w1 = gc.simulate(one_domain(d1, keep=True), x1, p, 1, samples_per_phase=80)
    assert not w0.fell and not w1.fell
    return w0, w1


@pytest.mark.parametrize("domain", [0, 1])
def test_energy_conserved_within_each_domain(domain_walks, p, domain):
    w = domain_walks[domain]
    E = np.array([energy(x, domain) for x in w.x])
    model_E = (K.walker_free if domain == 0 else K.walker_locked).energy
    np.testing.assert_allclose([float(model_E(jnp.asarray(x), p)) for x in w.x[::40]], E[::40], rtol=1e-13)
    # the default integrator's tolerance is 1e-10 relative
    assert np.max(np.abs(E - E[0])) < 1e-8 * abs(E[0])


def test_impacts_lose_energy(domain_walks, p):
    w0, w1 = domain_walks
    assert energy(w0.pre_impact[0], 0) > energy(K.knee_lock(jnp.asarray(w0.pre_impact[0]), p), 1) + 1e-3
    x_plus = K.heel_strike_reset(jnp.asarray(w1.pre_impact[0]), p)
    foot = kinematics(w1.pre_impact[0], 1)[2][2]  # the new stance foot: the heel-strike point
    r, v, _, _ = kinematics(x_plus, 0, foot=tuple(foot))
    E_plus = float(0.5 * np.sum(MASSES * np.sum(v**2, axis=1)) + DEFAULTS["gravity"] * np.sum(MASSES * r[:, 1]))
    assert energy(w1.pre_impact[0], 1) > E_plus + 1e-3


# ------------------------------------------------------------------------------- the knee strike

def test_knee_strike_conserves_angular_momentum(domain_walks, p):
    """About the stance foot for the whole walker, and about the hip for the swing leg (thigh and
    shank): the stop's couples are internal to the swing leg, the hip's and the foot's impulses act
    through those points. The shank alone about the knee is not conserved: it changes by the stop's
    couple impulse λ (the generalized impulse on q3)."""
    x_minus = jnp.asarray(domain_walks[0].pre_impact[0])
    assert abs(float(K.knee_angle(x_minus, p))) < 1e-10 and float(x_minus[4] - x_minus[5]) < 0  # extending
    x_plus = K.knee_lock(x_minus, p)
    r0, v0, j0, vj0 = kinematics(x_minus, 0)
    r1, v1, j1, vj1 = kinematics(x_plus, 1)
    np.testing.assert_allclose(r1, r0, atol=1e-15)  # an impact: positions do not jump
    H = lambda r, v, about, which=slice(None): momentum(r, v, about, which)  # noqa: E731
    whole = H(r0, v0, np.zeros(2))
    assert H(r1, v1, np.zeros(2)) == pytest.approx(whole, rel=1e-12, abs=1e-13)
    leg = H(r0, v0, j0[0], slice(3, 5))  # swing thigh and shank masses about the hip
    assert H(r1, v1, j1[0], slice(3, 5)) == pytest.approx(leg, rel=1e-12, abs=1e-13)
    # the shank about the knee: changed, by the couple impulse on the shank (q3's component of Aᵀλ = -λ)
    _, lam = K.knee_lock.impact(x_minus, p)
    shank0, shank1 = H(r0, v0, j0[1], slice(4, 5)), H(r1, v1, j1[1], slice(4, 5))
    assert abs(shank1 - shank0) > 1e-3
    # the stop's force at the knee passes through the knee; its couple is -λ on the shank (A = (0, 1, -1))
    assert shank1 - shank0 == pytest.approx(-float(lam[0]), rel=1e-10)


def test_joint_lock_docstring_example_and_bad_arguments():
    import doctest

    import gaitcycle.mechanics.chain as mod
    from gaitcycle.mechanics.chain import JointLock

    assert doctest.testmod(mod).failed == 0
    with pytest.raises(ValueError, match="lagrangian must be a Lagrangian"):
        JointLock(lambda q, p: q, K.lock_constraint, K.reduce_locked)
    with pytest.raises(ValueError, match="constraint must be a function"):
        JointLock(K.walker_free.stance, None, K.reduce_locked)


def test_knee_lock_is_the_constrained_plastic_impact(p):
    """An independent solve: with q = G u on the lock (G = ∂(q1, q2, q2)/∂(q1, q2)) and A G = 0, the
    impact M (q̇⁺ − q̇⁻) = Aᵀ λ projected by Gᵀ gives (Gᵀ M G) u̇⁺ = Gᵀ M q̇⁻: the locked chain's mass
    matrix (from its own energies) times the locked velocities is the projected momentum."""
    rng = np.random.default_rng(2)
    G = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    for _ in range(4):
        q = np.array([rng.uniform(-0.3, 0.3), *(2 * [rng.uniform(-0.4, 0.4)])])
        qd = rng.uniform(-3, 3, 3)
        M = np.asarray(K.walker_free.mass_matrix(jnp.asarray(q), p))
        M_locked = np.asarray(K.walker_locked.mass_matrix(jnp.asarray(q[:2]), p))
        np.testing.assert_allclose(G.T @ M @ G, M_locked, rtol=1e-13)
        expected = np.linalg.solve(M_locked, G.T @ M @ qd)
        x_plus = np.asarray(K.knee_lock(jnp.asarray(np.concatenate([q, qd])), p))
        np.testing.assert_allclose(x_plus, np.concatenate([q[:2], expected]), rtol=1e-12, atol=1e-13)


# ------------------------------------------------------------------------------- the heel strike

def test_heel_strike_conserves_angular_momentum_about_the_new_stance_foot(domain_walks, p):
    x_minus = jnp.asarray(domain_walks[1].pre_impact[0])
    assert abs(float(K.heel_strike(x_minus, p))) < 1e-10
    x_plus = np.asarray(K.heel_strike_reset(x_minus, p))
    r0, v0, j0, _ = kinematics(x_minus, 1)
    foot = j0[2]
    assert float(K.foot_clearance(x_minus, p, 1)) == pytest.approx(0.0, abs=1e-10)
    r1, v1, j1, _ = kinematics(x_plus, 0, foot=tuple(foot))
    # relabelled: the new stance leg's masses are the old swing leg's, and the reverse
    order = [4, 3, 2, 1, 0]
    np.testing.assert_allclose(r1, r0[order], atol=1e-14)
    assert momentum(r1, v1, foot) == pytest.approx(momentum(r0[order], v0[order], foot), rel=1e-12)
    # the old stance leg (the new swing leg) about the hip: the hip's impulse passes through it
    hip = j0[0]
    assert momentum(r1, v1, hip, slice(3, 5)) == pytest.approx(momentum(r0, v0, hip, slice(0, 2)), rel=1e-12)
    # the new swing knee leaves straight and unlocked
    assert x_plus[1] == x_plus[2] and x_plus[4] == x_plus[5]
    np.testing.assert_allclose(K.chart(jnp.asarray(x_plus), p), K.chart(K.lift(K.chart(jnp.asarray(x_plus), p), p), p))
    np.testing.assert_allclose(K.lift(K.chart(jnp.asarray(x_plus), p), p), x_plus, atol=1e-14)


# ------------------------------------------------------------------------------- jit, vmap, jacfwd

@pytest.mark.parametrize("domain", [0, 1])
def test_flow_reset_guard_under_jit_vmap_jacfwd(p, domain):
    d = K.system.domains[domain]
    rng = np.random.default_rng(3 + domain)
    xs = jnp.asarray(rng.uniform(-0.4, 0.4, (5, d.dim)))
    for fn in (d.flow, d.jump, lambda x, p: d.guard.surface(x, p)[None], lambda x, p: d.fall(x, p)[None]):
        eager = np.stack([np.asarray(fn(x, p)) for x in xs])
        np.testing.assert_allclose(jax.jit(fn)(xs[0], p), eager[0], rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(jax.vmap(fn, in_axes=(0, None))(xs, p), eager, rtol=1e-13, atol=1e-14)
        J = np.asarray(jax.jacfwd(fn)(xs[0], p))
        h = 1e-6
        fd = np.stack([(np.asarray(fn(xs[0] + h * e, p)) - np.asarray(fn(xs[0] - h * e, p))) / (2 * h)
                       for e in np.eye(d.dim)], axis=-1)
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-7)
    # and with respect to the slope, a parameter
    dslope = jax.jacfwd(lambda s: d.flow(xs[0], p.replace(slope=s)))(jnp.asarray(p["slope"]))
    h = 1e-6
    fd = (np.asarray(d.flow(xs[0], p.replace(slope=float(p["slope"]) + h)))
          - np.asarray(d.flow(xs[0], p.replace(slope=float(p["slope"]) - h)))) / (2 * h)
    np.testing.assert_allclose(dslope, fd, rtol=1e-6, atol=1e-7)


# ------------------------------------------------------------------------------- guards and falls

def test_guard_sign_cases(p):
    slope = DEFAULTS["slope"]
    # knee angle κ = q2 − q3: positive when the shank trails the thigh (the foot behind the knee)
    bent = jnp.array([0.1, 0.2, -0.1, 0, 0, 0])
    assert float(K.knee_angle(bent, p)) > 0
    _, j = points(np.array([0.1, 0.2, -0.1]))
    assert float(j[2][0]) < float(j[1][0] + 0.5 * np.sin(0.2))  # the foot behind the straight-leg foot
    g0 = K.knee_strike_guard
    assert g0.direction == gc.DOWN and [c.direction for c in g0.armed_after] == [gc.UP, gc.UP]
    assert g0.surface is K.knee_angle and [c.surface for c in g0.armed_after] == [K.knee_bent, K.legs_cross]
    assert float(K.legs_cross(bent, p)) == pytest.approx(0.1, abs=1e-15)  # φ = q2 − q1: the thigh in front
    assert float(K.knee_bent(bent, p)) == pytest.approx(0.3 - K.KNEE_ARMING, abs=1e-15)
    # heel strike: s = q1 + q2 + 2γ crossing DOWN, no arming; the foot height is 2 L sin(s/2) sin(φ/2)
    g1 = K.heel_strike_guard
    assert g1.direction == gc.DOWN and g1.armed_after == ()
    rng = np.random.default_rng(5)
    for q1, q2 in rng.uniform(-0.5, 0.5, (6, 2)):
        x = jnp.array([q1, q2, 0.0, 0.0])
        s, phi = q1 + q2 + 2 * slope, q2 - q1
        assert float(K.heel_strike(x, p)) == pytest.approx(s, abs=1e-15)
        assert float(K.foot_clearance(x, p, 1)) == pytest.approx(2 * math.sin(s / 2) * math.sin(phi / 2), abs=1e-14)
        # in domain 0, the clearance is the foot's distance along the slope's normal
        q3 = rng.uniform(-0.5, 0.5)
        foot = np.asarray(points(np.array([q1, q2, q3]))[1][2])
        assert float(K.foot_clearance(jnp.array([q1, q2, q3, 0, 0, 0]), p, 0)) == pytest.approx(
            foot[0] * math.sin(slope) + foot[1] * math.cos(slope), abs=1e-14)
    # swing leg in front and above the slope: s > 0, φ > 0, the fall predicate negative
    front = jnp.array([-0.1, 0.25, 0.0, 0.0])
    assert float(K.heel_strike(front, p)) > 0 and float(K.fall_locked(front, p)) < 0
    # a locked swing leg behind the stance leg: a fall (it swung back)
    behind = jnp.array([0.05, -0.02, 0.0, 0.0])
    assert float(K.fall_locked(behind, p)) == pytest.approx(0.07, abs=1e-15)
    # the hip on the slope: a fall in both domains
    down = jnp.array([0.5 * math.pi - slope + 0.01, 0.0, 0.0, 0.0])
    assert float(K.fall_locked(down, p)) > 0 and float(K.fall_free(jnp.concatenate([down[:2], jnp.zeros(4)]), p)) > 0


def test_knee_strike_is_armed_by_the_knee_bending(domain_walks, p):
    """The stride starts on κ = 0 with κ̇ = 0; the knee strike is the later return of κ to zero."""
    w0 = domain_walks[0]
    kappa = w0.x[:, 1] - w0.x[:, 2]
    assert kappa[0] == 0.0 and kappa.max() > 0.4  # bent by about 30 deg
    assert 0.3 < w0.strike_times[0] < 0.4
    xm = w0.pre_impact[0]
    assert abs(xm[1] - xm[2]) < 1e-10 and xm[4] - xm[5] < -1.0  # the shank swings through, extending


def test_a_straight_start_is_not_a_knee_strike(p):
    """From a start on the guard (κ = 0) the knee-free domain does not end at t = 0; a knee that
    starts by extending a little (κ̇(0) < 0, κ dipping below zero by less than KNEE_HYPEREXTENSION)
    and then bends does not strike at that first DOWN crossing, only after it has bent."""
    d0 = K.system.domains[0]
    st = gc.stride(one_domain(d0), K.lift(jnp.asarray(Z_GUESS), p), p)
    assert int(st.status) == 0 and float(st.time) > 0.3
    x = K.lift(jnp.asarray(Z_GUESS), p).at[5].add(0.05)  # κ̇(0) = −0.05 rad/s
    w = gc.simulate(one_domain(d0, keep=True), x, p, 1, samples_per_phase=40)
    kappa = w.x[:, 1] - w.x[:, 2]
    assert not w.fell and -K.KNEE_HYPEREXTENSION < kappa.min() < -1e-5 and kappa.max() > 0.4
    assert 0.3 < w.strike_times[0] < 0.4


def test_knee_strike_jacobian_is_finite(p):
    """The arming surface κ − KNEE_ARMING is crossed transversally: the Jacobian of the knee-free
    domain's flow to the knee strike is finite and matches central differences."""
    d0 = K.system.domains[0]
    sys0 = one_domain(d0)
    x = K.lift(jnp.asarray(Z_GUESS), p)
    J = np.asarray(jax.jacfwd(lambda y: gc.stride(sys0, y, p).x_plus)(x))
    h = 1e-6
    fd = np.stack([(np.asarray(gc.stride(sys0, x + h * e, p).x_plus) - np.asarray(gc.stride(sys0, x - h * e, p).x_plus))
                   / (2 * h) for e in np.eye(6)], axis=-1)
    assert np.all(np.isfinite(J))
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-5 * np.max(np.abs(fd)))


def test_scuffing_is_ignored(p):
    """The rule: the swing foot's clearance is neither a guard nor a fall. A start whose new swing
    foot moves into the slope (the swing leg flung forward, q̇2 = 3 rad/s) walks through it: its
    knee-free phase ends at the knee strike, with the foot below the slope on the way."""
    d0 = K.system.domains[0]
    x = K.lift(jnp.asarray([Z_GUESS[0], Z_GUESS[1], 3.0]), p)
    foot_speed = jax.jvp(lambda y: K.foot_clearance(y, p, 0), (x,), (d0.flow(x, p),))[1]
    assert float(foot_speed) < 0  # into the slope
    w = gc.simulate(one_domain(d0, keep=True), x, p, 1, samples_per_phase=40)
    clearance = np.array([float(K.foot_clearance(jnp.asarray(y), p, 0)) for y in w.x])
    assert not w.fell and clearance.min() < -0.01
    # Hsu Chen's start lifts the foot off the slope
    x = K.lift(jnp.asarray(Z_GUESS), p)
    assert float(jax.jvp(lambda y: K.foot_clearance(y, p, 0), (x,), (d0.flow(x, p),))[1]) > 0.2
    assert float(K.fall_free(x, p)) < 0


def test_gait_clears_the_slope(domain_walks, p):
    """The knee clears the foot: above the slope all through the stride, by about 1.7 cm at the dip
    before the knee strike (and at least 4 cm in the locked phase until it comes down to strike)."""
    w0, w1 = domain_walks
    c0 = np.array([float(K.foot_clearance(jnp.asarray(x), p, 0)) for x in w0.x])
    c1 = np.array([float(K.foot_clearance(jnp.asarray(x), p, 1)) for x in w1.x])
    assert c0.min() > -1e-12 and c0[w0.t > 1e-6].min() > 0
    t, c = w0.t[w0.t > 1e-6], c0[w0.t > 1e-6]
    dips = [i for i in range(1, len(c) - 1) if c[i - 1] > c[i] < c[i + 1]]  # the local minima
    assert len(dips) == 1 and 0.01 < c[dips[0]] < 0.025 and t[dips[0]] > 0.25  # one dip, before the knee strike
    assert c1[:-1].min() > 0 and abs(c1[-1]) < 1e-10


def test_hyperextending_knee_is_a_fall(p):
    """A start with the shank swinging forward of the thigh (κ̇ < 0) would hyperextend the free knee:
    refused as a fall at κ = −KNEE_HYPEREXTENSION."""
    d0 = K.system.domains[0]
    x = K.lift(jnp.asarray(Z_GUESS), p).at[5].add(2.0)
    st = gc.stride(one_domain(d0), x, p)
    assert int(st.status) == int(gc.StrideStatus.FELL)
    assert float(K.knee_angle(st.x_minus, p)) == pytest.approx(-K.KNEE_HYPEREXTENSION, abs=1e-9)


# ------------------------------------------------------------------------------- the stride, domain by domain

def composed_stride(z, p):
    """P(z) by the one-domain engine, domain by domain: lift, knee free to the knee strike and the lock,
    knee locked to the heel strike and the relabelling, chart."""
    d0, d1 = K.system.domains
    a = gc.stride(one_domain(d0), K.lift(z, p), p)
    b = gc.stride(one_domain(d1), a.x_plus, p)
    return K.chart(b.x_plus, p), jnp.stack([a.time, b.time]), jnp.stack([a.status, b.status])


def test_oracle_conserves_energy_and_matches_the_model_equations(p):
    rng = np.random.default_rng(7)
    for locked, d in ((False, K.system.domains[0]), (True, K.system.domains[1])):
        rhs, E, _, _, _ = chain(DEFAULTS, locked)
        for _ in range(3):
            x = rng.uniform(-0.5, 0.5, d.dim)
            np.testing.assert_allclose(d.flow(jnp.asarray(x), p), rhs(0.0, x), rtol=1e-12, atol=1e-12)
            assert E(x) == pytest.approx(energy(x, 1 if locked else 0), rel=1e-13, abs=1e-13)


def test_composed_stride_matches_the_oracle_gait(oracle_gait, p):
    """The fixed point of the scipy oracle is one of the model's stride map, domain by domain, with
    the same domain times; the multipliers of jacfwd through both domains match the oracle's central
    differences."""
    z, times, J_fd = oracle_gait
    z_next, t, status = composed_stride(jnp.asarray(z), p)
    assert np.all(np.asarray(status) == 0)
    np.testing.assert_allclose(z_next, z, atol=1e-9)
    np.testing.assert_allclose(t, times, rtol=1e-9)
    J = np.asarray(jax.jacfwd(lambda y: composed_stride(y, p)[0])(jnp.asarray(z)))
    np.testing.assert_allclose(J, J_fd, atol=2e-6)
    mu, mu_fd = np.sort_complex(np.linalg.eigvals(J)), np.sort_complex(np.linalg.eigvals(J_fd))
    np.testing.assert_allclose(mu, mu_fd, atol=2e-6)
    assert np.max(np.abs(mu)) < 0.7  # stable: |μ| ≈ 0.655, 0.655, 0.144


# ------------------------------------------------------------------------------- the gait, by the engine

@pytest.fixture(scope="module")
def gait(model):
    return gc.find_gait(model)


def test_find_gait_is_the_oracle_gait(gait, oracle_gait):
    """``find_gait(get_model("kneed"))``: Hsu Chen's period-1 gait, stable, against the scipy oracle."""
    z, times, J_fd = oracle_gait
    assert gait.converged and gait.k == 1 and gait.domain_names == ("knee free", "knee locked")
    # Newton stops at |R| <= 1e-10 (scaled); (DP − I)⁻¹ is of order 1 here
    np.testing.assert_allclose(gait.section_state, z, atol=1e-9)
    np.testing.assert_allclose(gait.domain_times[0], times, rtol=1e-9)
    assert gait.step_times[0] == pytest.approx(gait.domain_times[0].sum(), rel=1e-12)
    assert gait.step_times[0] == pytest.approx(times.sum(), rel=1e-9)
    np.testing.assert_allclose(np.sort_complex(gait.multipliers), np.sort_complex(np.linalg.eigvals(J_fd)), atol=2e-6)
    assert np.max(np.abs(gait.multipliers)) < 0.7  # stable
    # the 6-D state on the section: three trivial multipliers, zero
    assert gait.trivial_multipliers.shape == (3,) and np.max(np.abs(gait.trivial_multipliers)) < 1e-10
    x = gait.state
    assert x[1] == x[2] and x[4] == x[5] and x[1] == pytest.approx(-x[0] - 2 * DEFAULTS["slope"], abs=1e-15)
    # the printed start is near: within 0.001 in q1 and 0.01 in q1_dot, 0.02 in q2_dot
    assert np.all(np.abs(gait.section_state - Z_GUESS) < [1e-3, 1e-2, 2e-2])


def test_gait_jacobian_against_central_differences(model, gait, p):
    def P(z):
        return np.asarray(gc.return_map(model.system, model.section, jnp.asarray(z), p)[0])

    h = 1e-6
    z = gait.section_state
    fd = np.column_stack([(P(z + h * e) - P(z - h * e)) / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(gait.jacobian, fd, atol=1e-6 * np.max(np.abs(fd)))


def test_one_stride_crosses_both_events(model, gait, p):
    w = gc.simulate(model.system, gait.state, p, 2, samples_per_phase=30)
    assert not w.fell and w.domain_names == ("knee free", "knee locked") and w.domain_dims == (6, 4)
    assert [e[3] for e in w.events] == ["knee strike", "heel strike"] * 2
    t_knee, t_heel = w.events[0][0], w.events[1][0]
    assert t_knee == pytest.approx(gait.domain_times[0][0], rel=1e-9)
    assert t_heel == pytest.approx(gait.step_times[0], rel=1e-9)
    assert set(np.unique(w.domain)) == {0, 1}
    locked = w.x[w.domain == 1]
    assert np.all(np.isnan(locked[:, 4:])) and np.all(np.isfinite(locked[:, :4]))
    # the walk repeats: the state after each stride is the gait's
    np.testing.assert_allclose(w.post_impact[-1], gait.state, atol=1e-9)


def test_one_gait_from_several_starts(model, p):
    """From Hsu Chen's start and three starts around it Newton finds one and the same gait."""
    found = []
    for dz in ([0, 0, 0], [0.01, 0.05, 0.05], [-0.01, -0.05, 0.1], [0.005, 0.1, -0.1]):
        g = gc.find_gait(model, K.lift(jnp.asarray(Z_GUESS + np.asarray(dz)), p))
        assert g.converged
        if not any(np.max(np.abs(g.section_state - f)) < 1e-8 for f in found):
            found.append(g.section_state)
    assert len(found) == 1


def test_cli_cycle_kneed_json(gait):
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "gaitcycle", "cycle", "kneed", "--json"], capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert {"model", "params", "state", "period", "k", "step_times", "multipliers", "trivial_multipliers", "stable",
            "residual", "iterations", "domain_times"} <= set(d)
    assert d["stable"] is True
    np.testing.assert_allclose(d["state"], gait.state, atol=1e-12)
    assert d["domain_times"][0]["knee free"] == pytest.approx(gait.domain_times[0][0], rel=1e-12)
    assert d["domain_times"][0]["knee locked"] == pytest.approx(gait.domain_times[0][1], rel=1e-12)


def test_stride_jacobian_is_the_product_of_the_saltation_jacobians(model, gait, p):
    """DP by forward mode through both events and resets equals the product of the per-domain
    saltation Jacobians (6×4 heel strike ∘ 4×6 knee lock); its nonzero eigenvalues are the gait's
    multipliers, the other three zero (the section has dimension 3)."""
    x_end, J_ad = gc.stride_jacobian(model.system, gait.state, p)
    J_salt = np.asarray(gc.saltation_jacobian(model.system, gait.state, p))
    np.testing.assert_allclose(x_end, gait.state, atol=1e-9)
    np.testing.assert_allclose(J_ad, J_salt, atol=1e-6 * np.max(np.abs(J_salt)))
    mu = np.linalg.eigvals(np.asarray(J_ad))
    mu = mu[np.argsort(-np.abs(mu))]
    np.testing.assert_allclose(np.sort_complex(mu[:3]), np.sort_complex(gait.multipliers), atol=1e-7)
    assert np.max(np.abs(mu[3:])) < 1e-7


def test_section_is_the_reset_image(model):
    report = model.check_section()
    assert report.ok and report.guard_samples > 0


def test_locked_leg_behind_the_stance_leg_falls(p):
    """Domain 1 entered with the locked leg behind the stance leg (φ < 0) falls at once, and a locked
    leg that swings back through φ = 0 falls there; neither is taken for a heel strike."""
    d1 = K.system.domains[1]
    st = gc.stride(one_domain(d1), jnp.array([0.1, -0.05, -1.0, 0.0]), p)
    assert int(st.status) == int(gc.StrideStatus.FELL) and float(st.time) < 1e-9
    # in front (φ = 0.1), swinging back fast: falls where φ = 0, before any s crossing
    x = jnp.array([0.05, 0.15, 0.0, -6.0])
    st = gc.stride(one_domain(d1), x, p)
    assert int(st.status) == int(gc.StrideStatus.FELL)
    assert float(K.legs_cross(st.x_minus, p)) == pytest.approx(0.0, abs=1e-9)
