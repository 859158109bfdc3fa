"""The compiled floor: a hand-written DOP853 stride in numba, with dense-output event location.

Reference only (benchmarks, never imported by gaitcycle). The algorithm is the one of
``gaitcycle.hybrid.lean`` -- Dormand-Prince 8(5,3), Hairer's PI controller (beta = 0.04),
arming phases in order, fall watched in every phase, events located by safeguarded
Newton on the degree-7 dense output -- written as plain loops over arrays, so that it
measures what a compiled language gives for the same work.

``make_stride(rhs, surface, fall, directions)`` builds ``stride(x0, prm, rtol, atol,
t_max, out) -> status`` (out[0] = t, out[1:] = x at the strike) and ``batch(xs, prm,
...)``, which spreads the states over all cores (``prange``).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.integrate._ivp.dop853_coefficients as _c

A = np.ascontiguousarray(_c.A)  # (16, 16): rows 1-11 stages, 12 the solution, 13-15 dense stages
C = np.ascontiguousarray(_c.C)
E3 = np.ascontiguousarray(_c.E3[:12])
E5 = np.ascontiguousarray(_c.E5[:12])
D = np.ascontiguousarray(_c.D)
STRIKE, FELL, NO_STRIKE, SOLVER_FAILED = 0, 1, 2, 3


@nb.njit
def stage_input(x, h, K, s, out):
    """out = x + h sum_{j<s} A[s, j] K[j]: the input of stage s (or of dense stage s >= 13)."""
    for i in range(x.shape[0]):
        acc = 0.0
        for j in range(s):
            acc += A[s, j] * K[j, i]
        out[i] = x[i] + h * acc


def make_stride(rhs, surface, fall, directions, max_steps=4096):
    """``rhs(x, prm, out)``, ``surface(phase, x, prm) -> float``, ``fall(x, prm) -> float``."""
    dirs = np.asarray(directions, dtype=np.float64)
    n_ph = len(directions)

    @nb.njit
    def interp(x0, F, th, out):
        n = x0.shape[0]
        for i in range(n):
            y = F[6, i] * th
            for k in range(5, -1, -1):
                y = (F[k, i] + y) * (th if k % 2 == 0 else 1.0 - th)
            out[i] = x0[i] + y

    @nb.njit
    def value(kind, phase, sign, x0, F, th, prm, tmp):
        interp(x0, F, th, tmp)
        return sign * (surface(phase, tmp, prm) if kind == 0 else fall(tmp, prm))

    @nb.njit
    def root(kind, phase, sign, x0, F, prm, tmp):
        """theta with u(theta) = sign s(X(theta)) = 0, u(0) <= 0 < u(1): Illinois regula falsi."""
        a, b = 0.0, 1.0
        ua = value(kind, phase, sign, x0, F, a, prm, tmp)
        ub = value(kind, phase, sign, x0, F, b, prm, tmp)
        side = 0
        th = a
        for _ in range(60):
            th = b - ub * (b - a) / (ub - ua)
            if not (a < th < b):
                th = 0.5 * (a + b)
            u = value(kind, phase, sign, x0, F, th, prm, tmp)
            if u == 0.0 or b - a < 1e-16:
                break
            if u <= 0:
                a, ua = th, u
                if side == -1:
                    ub *= 0.5
                side = -1
            else:
                b, ub = th, u
                if side == 1:
                    ua *= 0.5
                side = 1
        return th

    @nb.njit
    def stride(x0, prm, rtol, atol, t_max, out):
        n = x0.shape[0]
        K = np.empty((16, n))
        x = x0.copy()
        y = np.empty(n)
        y1 = np.empty(n)
        tmp = np.empty(n)
        F = np.empty((7, n))
        rhs(x, prm, K[0])
        # starting step (Hairer)
        d0 = d1 = 0.0
        for i in range(n):
            sc = atol + abs(x[i]) * rtol
            d0 += (x[i] / sc) ** 2
            d1 += (K[0, i] / sc) ** 2
        d0, d1 = np.sqrt(d0 / n), np.sqrt(d1 / n)
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        h0 = min(h0, t_max)
        for i in range(n):
            y[i] = x[i] + h0 * K[0, i]
        rhs(y, prm, K[1])
        d2 = 0.0
        for i in range(n):
            sc = atol + abs(x[i]) * rtol
            d2 += ((K[1, i] - K[0, i]) / sc) ** 2
        d2 = np.sqrt(d2 / n) / h0
        h1 = max(1e-6, h0 * 1e-3) if (d1 <= 1e-15 and d2 <= 1e-15) else (0.01 / max(d1, d2)) ** 0.125
        h = min(100 * h0, h1, t_max)
        t, phase, err_prev, rejected = 0.0, 0, 1e-4, False
        for _ in range(max_steps):
            rhs(x, prm, K[0])
            for s in range(1, 12):
                stage_input(x, h, K, s, y)
                rhs(y, prm, K[s])
            n5 = n3 = 0.0
            ok = True
            for i in range(n):
                acc = e5 = e3 = 0.0
                for j in range(12):
                    acc += A[12, j] * K[j, i]
                    e5 += E5[j] * K[j, i]
                    e3 += E3[j] * K[j, i]
                y1[i] = x[i] + h * acc
                sc = atol + rtol * max(abs(x[i]), abs(y1[i]))
                n5 += (e5 / sc) ** 2
                n3 += (e3 / sc) ** 2
                ok = ok and np.isfinite(y1[i])
            den = np.sqrt((n5 + 0.01 * n3) * n)
            err = abs(h) * n5 / den if den > 0 else 0.0
            if not ok or not err <= 1.0:
                fac = max(0.2, min(1.0, 0.9 * err ** -0.125)) if ok else 0.2
                h *= fac
                rejected = True
                if h <= 1e-14 * max(1.0, abs(t)):
                    break
                continue
            e = max(err, 1e-300)
            fac = min(10.0, max(0.2, 0.9 * e ** -(0.125 - 0.2 * 0.04) * err_prev ** 0.04))
            if rejected:
                fac = min(fac, 1.0)
            h_next = h * fac
            err_prev, rejected = max(err, 1e-4), False
            sp0 = surface(phase, x, prm)
            sp1 = surface(phase, y1, prm)
            d = dirs[phase]
            cp = (sp0 <= 0 and sp1 > 0) if d > 0 else (sp0 >= 0 and sp1 < 0)
            cf = fall(x, prm) <= 0 and fall(y1, prm) > 0
            if cp or cf:
                rhs(y1, prm, K[12])
                for s in range(13, 16):
                    stage_input(x, h, K, s, y)
                    rhs(y, prm, K[s])
                for i in range(n):
                    dl = y1[i] - x[i]
                    F[0, i] = dl
                    F[1, i] = h * K[0, i] - dl
                    F[2, i] = 2 * dl - h * (K[12, i] + K[0, i])
                    for r in range(4):
                        acc = 0.0
                        for j in range(16):
                            acc += D[r, j] * K[j, i]
                        F[3 + r, i] = h * acc
                th_p = root(0, phase, d, x, F, prm, tmp) if cp else 2.0
                th_f = root(1, phase, 1.0, x, F, prm, tmp) if cf else 2.0
                th = min(th_p, th_f)
                interp(x, F, th, tmp)
                t += th * h
                x[:] = tmp
                if cf and th_f <= th_p:
                    out[0] = t
                    out[1:] = x
                    return FELL
                if phase == n_ph - 1:
                    out[0] = t
                    out[1:] = x
                    return STRIKE
                phase += 1
            else:
                t += h
                x[:] = y1
                if t >= t_max * (1 - 1e-15):
                    out[0] = t
                    out[1:] = x
                    return NO_STRIKE
            h = min(h_next, t_max - t)
        out[0] = t
        out[1:] = x
        return SOLVER_FAILED

    @nb.njit(parallel=True)
    def batch(xs, prm, rtol, atol, t_max, out, status):
        for k in nb.prange(xs.shape[0]):
            status[k] = stride(xs[k], prm, rtol, atol, t_max, out[k])

    return stride, batch


# -- models --------------------------------------------------------------------------


@nb.njit(cache=True)
def simplest_rhs(x, prm, out):
    g = prm[0]
    thdd = np.sin(x[0] - g)
    out[0] = x[1]
    out[1] = thdd
    out[2] = x[3]
    out[3] = thdd + x[1] ** 2 * np.sin(x[2]) - np.cos(x[0] - g) * np.sin(x[2])


@nb.njit(cache=True)
def simplest_surface(phase, x, prm):
    return x[2] - 2.0 * x[0]


@nb.njit(cache=True)
def simplest_fall(x, prm):
    return abs(x[0] - prm[0]) - 0.5 * np.pi


def simplest_params(slope):
    return np.array([slope])


@nb.njit(cache=True)
def compass_rhs(x, prm, out):
    """Freidovich et al. (5): M(q) q'' = -C q' - G with p1..p5 in prm[1:6]."""
    p1, p2, p3, p4, p5 = prm[1], prm[2], prm[3], prm[4], prm[5]
    q1, q2, w1, w2 = x[0], x[1], x[2], x[3]
    s = np.sin(q1 - q2)
    k = -p2 * np.cos(q1 - q2)
    r1 = p2 * s * w2 * w2 + p4 * np.sin(q1)
    r2 = -p2 * s * w1 * w1 - p5 * np.sin(q2)
    det = p1 * p3 - k * k
    out[0] = w1
    out[1] = w2
    out[2] = (p3 * r1 - k * r2) / det
    out[3] = (p1 * r2 - k * r1) / det


@nb.njit(cache=True)
def compass_surface(phase, x, prm):
    return x[1] - x[0] if phase == 0 else x[0] + x[1] + 2.0 * prm[0]


@nb.njit(cache=True)
def compass_fall(x, prm):
    return abs(x[0] + prm[0]) - 0.5 * np.pi


def compass_params(slope, hip_mass=10.0, leg_mass=5.0, a=0.5, b=0.5, leg_length=1.0, gravity=9.81):
    mH, m, l, g = hip_mass, leg_mass, leg_length, gravity
    p1 = (mH + m) * l**2 + m * a**2
    p2, p3 = m * l * b, m * b**2
    p4, p5 = (mH * l + m * a + m * l) * g, m * b * g
    return np.array([slope, p1, p2, p3, p4, p5])


simplest_stride, simplest_batch = make_stride(simplest_rhs, simplest_surface, simplest_fall, (-1, +1))
compass_stride, compass_batch = make_stride(compass_rhs, compass_surface, compass_fall, (+1, -1))
