"""Closed forms of the compass gait (Freidovich et al. (1)-(4)) in numpy/scipy: the tests' oracle.

Nothing here imports gaitcycle or JAX.
"""

import numpy as np
from scipy.integrate import solve_ivp

DEFAULTS = dict(hip_mass=10.0, leg_mass=5.0, a=0.5, b=0.5, leg_length=1.0, gravity=9.81)


def coefficients(hip_mass, leg_mass, a, b, leg_length, gravity, **_):
    """p1..p7 of the paper (after (1) and (4))."""
    mH, m, l, g = hip_mass, leg_mass, leg_length, gravity
    return dict(
        p1=(mH + m) * l**2 + m * a**2,
        p2=m * l * b,
        p3=m * b**2,
        p4=(mH * l + m * a + m * l) * g,
        p5=m * b * g,
        p6=m * a * b,
        p7=mH * l**2 + 2 * m * a * l,
    )


def M(q, c):
    k = -c["p2"] * np.cos(q[0] - q[1])
    return np.array([[c["p1"], k], [k, c["p3"]]])


def V(q, c):
    return c["p4"] * (np.cos(q[0]) - 1) + c["p5"] * (1 - np.cos(q[1]))


def energy(x, c):
    return 0.5 * x[2:] @ M(x[:2], c) @ x[2:] + V(x[:2], c)


def rhs(t, x, c):
    """(5): M q̈ = −C q̇ − G, C q̇ = (−p2 sin(q1 − q2) q̇2², p2 sin(q1 − q2) q̇1²), G = ∇V."""
    q1, q2, w1, w2 = x
    s = np.sin(q1 - q2)
    Cqd = np.array([-c["p2"] * s * w2**2, c["p2"] * s * w1**2])
    G = np.array([-c["p4"] * np.sin(q1), c["p5"] * np.sin(q2)])
    return np.concatenate([[w1, w2], np.linalg.solve(M(x[:2], c), -Cqd - G)])


def Pq(q_minus, c):
    """The velocity reset (4)."""
    k = np.cos(q_minus[0] - q_minus[1])
    plus = np.array([[c["p1"] - c["p2"] * k, c["p3"] - c["p2"] * k], [-c["p2"] * k, c["p3"]]])
    minus = np.array([[-c["p6"] + c["p7"] * k, -c["p6"]], [-c["p6"], 0.0]])
    return np.linalg.solve(plus, minus)


def reset(x, c):
    """(3)-(4): q⁺ = P q⁻, q̇⁺ = P_q(q⁻) q̇⁻."""
    return np.concatenate([x[[1, 0]], Pq(x[:2], c) @ x[2:]])


def stride(x0, slope, c, rtol=1e-12, atol=1e-12):
    """Legs cross (q2 − q1 rising through 0), then heel strike (q1 + q2 + 2ψ falling through 0)."""

    def cross(t, x, c):
        return x[1] - x[0]

    def strike(t, x, c):
        return x[0] + x[1] + 2 * slope

    cross.terminal, cross.direction = True, 1
    strike.terminal, strike.direction = True, -1
    s1 = solve_ivp(rhs, (0, 10), x0, args=(c,), method="DOP853", rtol=rtol, atol=atol, events=cross)
    t1, x1 = s1.t_events[0][0], s1.y_events[0][0]
    s2 = solve_ivp(rhs, (t1, 10), x1, args=(c,), method="DOP853", rtol=rtol, atol=atol, events=strike)
    T, xm = s2.t_events[0][0], s2.y_events[0][0]
    return reset(xm, c), T, xm


def lift(z, slope):
    return np.array([z[0], -z[0] - 2 * slope, z[1], z[2]])


def gait(z0, slope, c, k=1, h=1e-6):
    """Newton on z = (q1, q̇1, q̇2) for P^k with a central-difference Jacobian: z, step times, multipliers."""

    def P(z):
        x, times = lift(z, slope), []
        for _ in range(k):
            x, T, _ = stride(x, slope, c)
            times.append(T)
        return x[[0, 2, 3]], np.array(times)

    def jac(z):
        return np.column_stack([(P(z + h * e)[0] - P(z - h * e)[0]) / (2 * h) for e in np.eye(3)])

    z = np.array(z0, float)
    for _ in range(20):
        dz = np.linalg.solve(jac(z) - np.eye(3), -(P(z)[0] - z))
        z = z + dz
        if np.linalg.norm(dz) < 1e-13:
            break
    J = jac(z)
    return z, P(z)[1], np.linalg.eigvals(J), J


def points(q, a, b, leg_length, **_):
    """Stance-leg mass, hip, swing-leg mass and swing foot, stance foot at the origin."""
    q1, q2 = q
    up1 = np.array([-np.sin(q1), np.cos(q1)])
    down2 = np.array([np.sin(q2), -np.cos(q2)])
    hip = leg_length * up1
    return np.array([a * up1, hip, hip + b * down2, hip + leg_length * down2])


def point_velocities(x, a, b, leg_length, **_):
    q1, q2, w1, w2 = x
    d1 = np.array([-np.cos(q1), -np.sin(q1)]) * w1
    d2 = np.array([np.cos(q2), np.sin(q2)]) * w2
    return np.array([a * d1, leg_length * d1, leg_length * d1 + b * d2, leg_length * (d1 + d2)])


def angular_momentum(x, about, prm):
    """Σ mᵢ (rᵢ − about) × vᵢ of the three point masses, stance foot at the origin."""
    r = points(x[:2], **prm)[:3] - about
    v = point_velocities(x, **prm)[:3]
    m = np.array([prm["leg_mass"], prm["hip_mass"], prm["leg_mass"]])
    return float(np.sum(m * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0])))
