"""The plain C floor: a DOP853 stride in C, generated from a model's own equations.

Reference only (benchmarks, never imported by gaitcycle). For a gaitcycle model with one
domain, ``build(model)`` reads the model's JAX functions -- the vector field f(x, p), each
guard phase's surface s_k(x, p), the fall surface and the reset Delta(x-, p) -- into SymPy
with ``gaitcycle.mechanics.symbolic`` (the reader the library derives its equations
with), prints them with SymPy's C99 code printer (common subexpressions eliminated), and
compiles them with the stepper below (``gcc -O3 -march=native -fopenmp``) into a shared
library loaded with ctypes. Nothing is copied by hand: a change of the model's equations
changes the generated C.

The stepper is ``numba_dop853``'s, line for line: Dormand-Prince 8(5,3) with Hairer's
starting step and PI controller (beta = 0.04), the arming phases in order and the fall
watched in every phase at the step ends, a step whose ends show a crossing extended by the
three dense stages and its event located on the degree-7 dense output X(theta) by Illinois
regula falsi. The strike ends the stride; the reset gives x+.

A linear solve in a reset (the compass's impact map solves M+ [qd+; lambda] = b for the
velocities and the contact impulse) is not unrolled symbolically: its matrix and right-hand
side are generated, and the C code solves the system at run time by Gaussian elimination
with partial pivoting (the LU that JAX's solve uses). The primitives that the library's
reader has no rule for because energies never need them (``abs`` of the fall surface; the
``split``/``unstack``/``pad``/``rev``/``add_any`` of an autodiff-derived field; the LU factors
that feed the solve) get rules here, passed to the reader for this reading only (its `rules`).

``build`` raises ``CompilerMissing`` where no C compiler is found; callers print a notice
and skip the C rows.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import scipy.integrate._ivp.dop853_coefficients as _c

from gaitcycle.mechanics import symbolic as _sym

STRIKE, FELL, NO_STRIKE, SOLVER_FAILED = 0, 1, 2, 3


class CompilerMissing(RuntimeError):
    """No C compiler (``$CC`` or gcc) on this machine: the C floor is skipped."""


# -- reading the model into SymPy -------------------------------------------------------------


def _extra_rules(solves):
    """Rules for primitives the library's reader declines (see the module docstring)."""
    import sympy as sp

    def _abs(x, **_):
        return [np.vectorize(sp.Abs, otypes=[object])(x)]

    def _add(x, y, **_):
        return [np.add(x, y)]

    def _split(x, *, sizes, axis, **_):
        cuts = np.cumsum([int(s) for s in sizes])[:-1]
        return list(np.split(x, cuts, axis=int(axis)))

    def _unstack(x, *, axis, **_):
        return [np.take(x, i, axis=int(axis)) for i in range(x.shape[int(axis)])]

    def _pad(x, v, *, padding_config, **_):
        out = x
        for ax, (lo, hi, interior) in enumerate(padding_config):
            if interior:
                raise _sym.Declined("interior padding")
            if lo < 0 or hi < 0:
                sl = [slice(None)] * out.ndim
                sl[ax] = slice(max(0, -lo), out.shape[ax] - max(0, -hi))
                out = out[tuple(sl)]
            pads = [(0, 0)] * out.ndim
            pads[ax] = (max(0, lo), max(0, hi))
            out = np.pad(out, pads, mode="constant", constant_values=sp.Integer(0))
            if v.item() != 0:
                raise _sym.Declined("padding with a nonzero value")
        return [out]

    def _lu(a, **_):
        # the factors only feed custom_linear_solve, which is read from its matrix: placeholders
        n = a.shape[-1]
        return [np.full(a.shape, sp.Integer(0), dtype=object), _sym._const(np.arange(n, dtype=np.int32)),
                _sym._const(np.arange(n, dtype=np.int32))]

    def _linear_solve(*args, const_lengths, jaxprs, **_):
        """x with A x = b, A the matvec's matrix: fresh symbols, (A, b) kept to be solved in C."""
        mv = jaxprs.matvec
        consts = args[: const_lengths.matvec]
        b = args[-1]
        n = b.shape[0]
        cols = []
        for j in range(n):
            e = np.array([sp.Integer(int(i == j)) for i in range(n)], dtype=object)
            cols.append(_sym._eval_jaxpr(mv.jaxpr, mv.consts, [*consts, e], rules)[0])
        A = np.stack(cols, axis=1)
        k = len(solves)
        xs = np.array([sp.Symbol(f"sol{k}_{i}", real=True) for i in range(n)], dtype=object)
        solves.append((A, b, xs))
        return [xs]

    def _rev(x, *, dimensions, **_):
        return [np.flip(x, axis=tuple(int(d) for d in dimensions))]

    rules = {"abs": _abs, "add_any": _add, "rev": _rev, "split": _split, "unstack": _unstack, "pad": _pad, "lu": _lu,
             "custom_linear_solve": _linear_solve, "stop_gradient": lambda x, **_: [x]}
    return rules  # _linear_solve reads its matvec with them too


def flat_params(model, p=None):
    """The parameter pytree's leaves, in tree order, as the float64 vector the C code reads."""
    p = model.make_params() if p is None else p
    return np.array([float(v) for v in jax.tree.leaves(p)], dtype=np.float64)


def read_model(model):
    """SymPy expressions of the model's f, surfaces, fall and reset, in symbols x_i, p_i.

    Each function is traced by JAX first, outside the extra rules (so that the library's own
    derivation of the flow runs, and is cached, exactly as in a gaitcycle stride), then read.
    """
    import sympy as sp

    s = model.system
    if len(getattr(s, "domains", (s,))) != 1 or not hasattr(s, "guard"):
        raise ValueError(f"c_floor: {model.name} has more than one domain; the C floor takes one-domain models")
    p = model.make_params()
    leaves, treedef = jax.tree.flatten(p)
    psym = [sp.Symbol(f"p_{i}", real=True) for i in range(len(leaves))]
    p_syms = jax.tree.unflatten(treedef, [np.array(v, dtype=object) for v in psym])
    n = len(s.state_names)
    xsym = np.array([sp.Symbol(f"x_{i}", real=True) for i in range(n)], dtype=object)
    x0 = jnp.zeros(n)
    fns = {"flow": s.flow, "reset": s.reset, "fall": s.fall}
    fns.update({f"surface{k}": c.surface for k, c in enumerate(s.guard.phases)})
    closed = {k: _sym._trace(fn, (x0, p)) for k, fn in fns.items() if fn is not None}
    solves: list = []
    out = {}
    rules = _extra_rules(solves)  # beside the library's own, for this reading only
    for k, cj in closed.items():
        e = _sym._read(cj, (xsym, p_syms), rules)[0]
        out[k] = [sp.sympify(v) for v in np.ravel(e)]
    dirs = [int(c.direction) for c in s.guard.phases]
    return dict(exprs=out, solves=solves, n=n, n_params=len(leaves), dirs=dirs, xsym=list(xsym), psym=psym)


# -- printing C -------------------------------------------------------------------------------


def _c_body(exprs, outputs, read, solves=()):
    """C statements computing ``outputs[i] = exprs[i]`` after CSE; linear solves first."""
    import sympy as sp
    from sympy.printing.c import C99CodePrinter

    pr = C99CodePrinter()
    lines = list(read)
    used = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
    for k, (A, b, xs) in enumerate(solves):
        if not any(x in used for x in xs):
            continue
        m = len(xs)
        entries = [sp.sympify(a) for a in np.ravel(A)] + [sp.sympify(v) for v in b]
        reps, red = sp.cse(entries, symbols=sp.numbered_symbols(f"ls{k}_"))
        lines += [f"  const double {pr.doprint(s)} = {pr.doprint(v)};" for s, v in reps]
        lines.append(f"  double A{k}[{m}][{m}], b{k}[{m}];")
        for i in range(m):
            for j in range(m):
                lines.append(f"  A{k}[{i}][{j}] = {pr.doprint(red[i * m + j])};")
        for i in range(m):
            lines.append(f"  b{k}[{i}] = {pr.doprint(red[m * m + i])};")
        lines.append(f"  solve_pivot({m}, &A{k}[0][0], b{k});")
        lines += [f"  const double {x.name} = b{k}[{i}];" for i, x in enumerate(xs)]
    reps, red = sp.cse(exprs, symbols=sp.numbered_symbols("t_"))
    lines += [f"  const double {pr.doprint(s)} = {pr.doprint(v)};" for s, v in reps]
    lines += [f"  {o} = {pr.doprint(e)};" for o, e in zip(outputs, red)]
    return "\n".join(lines)


def generate(model, simplify: bool = False) -> str:
    """The C source of the model's functions and the DOP853 stride (see the module docstring).

    ``simplify``: the vector field through ``sympy.trigsimp`` first (exact identities such as
    sin^2 + cos^2 = 1; seconds for the compass), to measure what a smaller expression gains
    (for the compass, nothing: trigsimp writes sin(2 q1 - q2) terms that cost more)."""
    import sympy as sp

    r = read_model(model)
    n, e = r["n"], r["exprs"]
    if simplify:
        e = dict(e, flow=[sp.trigsimp(v) for v in e["flow"]])
    read = [f"  const double x_{i} = x[{i}];" for i in range(n)] + \
           [f"  const double p_{i} = p[{i}];" for i in range(r["n_params"])]
    dirs = ", ".join(f"{d:.1f}" for d in r["dirs"])
    out = [f"#define N {n}", f"#define NPH {len(r['dirs'])}", f"static const double DIRS[NPH] = {{{dirs}}};",
           _coefficients(), SOLVE_C]
    out.append("static void rhs(const double *x, const double *p, double *out) {\n"
               + _c_body(e["flow"], [f"out[{i}]" for i in range(n)], read) + "\n}")
    out.append("static void reset(const double *x, const double *p, double *out) {\n"
               + _c_body(e["reset"], [f"out[{i}]" for i in range(n)], read, r["solves"]) + "\n}")
    cases, dcases = [], []
    for k in range(len(r["dirs"])):
        s = e[f"surface{k}"]
        cases.append(f"  if (phase == {k}) {{\n  double v;\n" + _c_body(s, ["v"], read) + "\n  return v;\n  }")
        g, H = _derivatives(s[0], r["xsym"])
        dcases.append(f"  if (phase == {k}) {{\n" + _c_body(g + H, _grad_hess_outputs(n), read) + "\n  return;\n  }")
    out.append("static double surface(int phase, const double *x, const double *p) {\n" + "\n".join(cases)
               + "\n  return 0.0;\n}")
    out.append("/* grad s and Hess s of the phase's surface (the slopes of u(theta) on the dense output) */\n"
               "static void surface_d(int phase, const double *x, const double *p, double *g, double *H) {\n"
               + "\n".join(dcases) + "\n}")
    if "fall" in e:
        g, H = _derivatives(e["fall"][0], r["xsym"])
        out.append("static double fall(const double *x, const double *p) {\n  double v;\n"
                   + _c_body(e["fall"], ["v"], read) + "\n  return v;\n}\n#define HAS_FALL 1")
        out.append("static void fall_d(const double *x, const double *p, double *g, double *H) {\n"
                   + _c_body(g + H, _grad_hess_outputs(n), read) + "\n}")
    else:
        out.append("static double fall(const double *x, const double *p) { return -1.0; }\n#define HAS_FALL 0\n"
                   "static void fall_d(const double *x, const double *p, double *g, double *H) {\n"
                   "  for (int i = 0; i < N; i++) g[i] = 0.0;\n  for (int i = 0; i < N * N; i++) H[i] = 0.0;\n}")
    out.append(STEPPER_C)
    return "\n\n".join(out) + "\n"


def _derivatives(s, xsym):
    """grad s and Hess s (row-major) in SymPy; the Dirac delta of a kink (|.| in a fall
    surface) is dropped: on either side of the kink the Hessian is zero."""
    import sympy as sp

    g = [sp.diff(s, xi) for xi in xsym]
    H = [sp.diff(gi, xj).replace(sp.DiracDelta, lambda *a: sp.Integer(0)) for gi in g for xj in xsym]
    return g, H


def _grad_hess_outputs(n):
    return [f"g[{i}]" for i in range(n)] + [f"H[{i}]" for i in range(n * n)]


def _array(name, a):
    a = np.asarray(a, dtype=np.float64)
    body = ", ".join(repr(float(v)) for v in a.ravel())
    dims = "".join(f"[{d}]" for d in a.shape)
    return f"static const double {name}{dims} = {{{body}}};"


def _coefficients():
    return "\n".join([_array("A", _c.A), _array("E3", _c.E3[:12]), _array("E5", _c.E5[:12]), _array("D", _c.D)])


SOLVE_C = r"""
#include <math.h>
#include <string.h>
#include <omp.h>

/* A x = b in place (b becomes x): Gaussian elimination with partial pivoting. */
static void solve_pivot(int m, double *A, double *b) {
  for (int k = 0; k < m; k++) {
    int piv = k;
    double best = fabs(A[k * m + k]);
    for (int i = k + 1; i < m; i++) if (fabs(A[i * m + k]) > best) { best = fabs(A[i * m + k]); piv = i; }
    if (piv != k) {
      for (int j = 0; j < m; j++) { double t = A[k * m + j]; A[k * m + j] = A[piv * m + j]; A[piv * m + j] = t; }
      double t = b[k]; b[k] = b[piv]; b[piv] = t;
    }
    for (int i = k + 1; i < m; i++) {
      double l = A[i * m + k] / A[k * m + k];
      for (int j = k; j < m; j++) A[i * m + j] -= l * A[k * m + j];
      b[i] -= l * b[k];
    }
  }
  for (int i = m - 1; i >= 0; i--) {
    double acc = b[i];
    for (int j = i + 1; j < m; j++) acc -= A[i * m + j] * b[j];
    b[i] = acc / A[i * m + i];
  }
}
"""

STEPPER_C = r"""
enum { STRIKE = 0, FELL = 1, NO_STRIKE = 2, SOLVER_FAILED = 3 };
#define ROOT_ITERS 16
#define ROOT_TOL 1e-8
#define CUBIC_ITERS 4
#define SCREEN_MARGIN 0.05

static void stage_input(const double *x, double h, double K[16][N], int s, double *out) {
  for (int i = 0; i < N; i++) {
    double acc = 0.0;
    for (int j = 0; j < s; j++) acc += A[s][j] * K[j][i];
    out[i] = x[i] + h * acc;
  }
}

/* X(th), X'(th), X''(th) of the degree-7 dense output (Hairer's contd8, nested as in lean._interp) */
static void interp2(const double *x0, double F[7][N], double th, double *X, double *X1, double *X2) {
  for (int i = 0; i < N; i++) {
    double y = F[6][i] * th, y1 = F[6][i], y2 = 0.0;
    for (int k = 5; k >= 0; k--) {
      double w = (k % 2 == 0) ? th : 1.0 - th, dw = (k % 2 == 0) ? 1.0 : -1.0;
      double a = F[k][i] + y;
      y2 = y2 * w + 2.0 * y1 * dw;
      y1 = y1 * w + a * dw;
      y = a * w;
    }
    X[i] = x0[i] + y;
    if (X1) X1[i] = y1;
    if (X2) X2[i] = y2;
  }
}

/* The located surface: kind 0 the phase's (signed: its after side > 0), kind 1 the fall's. */
typedef struct { int kind, phase; double sign; const double *p; } Surf;

static double surf_value(const Surf *S, const double *x) {
  return S->sign * (S->kind == 0 ? surface(S->phase, x, S->p) : fall(x, S->p));
}

static double surf_slope(const Surf *S, const double *x, const double *v) {  /* grad s(x) . v */
  double g[N], H[N][N], acc = 0.0;
  if (S->kind == 0) surface_d(S->phase, x, S->p, g, &H[0][0]); else fall_d(x, S->p, g, &H[0][0]);
  for (int i = 0; i < N; i++) acc += g[i] * v[i];
  return S->sign * acc;
}

/* u(th) = s(X(th)) and its derivatives in th, on the step's dense output */
static void u_theta(const Surf *S, const double *x0, double F[7][N], double th, double *u, double *du, double *ddu) {
  double X[N], X1[N], X2[N], g[N], H[N][N];
  interp2(x0, F, th, X, X1, X2);
  if (S->kind == 0) surface_d(S->phase, X, S->p, g, &H[0][0]); else fall_d(X, S->p, g, &H[0][0]);
  double a = 0.0, b = 0.0;
  for (int i = 0; i < N; i++) {
    a += g[i] * X1[i];
    double hv = 0.0;
    for (int j = 0; j < N; j++) hv += H[i][j] * X1[j];
    b += X1[i] * hv + g[i] * X2[i];
  }
  *u = S->sign * (S->kind == 0 ? surface(S->phase, X, S->p) : fall(X, S->p));
  if (du) *du = S->sign * a;
  if (ddu) *ddu = S->sign * b;
}

/* crossing._root: theta in [lo, hi] with w(theta) = 0 by Newton kept inside the bracket;
   order 0: w = u, order 1: w = sig u' (the critical point) */
static double newton_root(const Surf *S, const double *x0, double F[7][N], int order, double sig,
                          double lo, double hi, double start) {
  double th = fmin(fmax(start, lo), hi), a = lo, b = hi;
  for (int it = 0; it < ROOT_ITERS; it++) {
    double u, du, ddu, v, dv;
    u_theta(S, x0, F, th, &u, &du, order ? &ddu : 0);
    if (order) { v = sig * du; dv = sig * ddu; } else { v = u; dv = du; }
    if (v <= 0) a = th;
    if (v > 0) b = th;
    double tn = th - v / dv;
    int ok = isfinite(tn) && tn >= a && tn <= b;
    tn = (v == 0) ? th : (ok ? tn : 0.5 * (a + b));
    int done = (v == 0) || (ok && fabs(tn - th) <= ROOT_TOL) || (b - a <= 1e-15);
    th = tn;
    if (done) break;
  }
  return th;
}

static void tangents(double u0, double d0, double u1, double d1, double *th, double *v) {
  double den = d0 - d1;
  double t = (u1 - u0 - d1) / (den != 0 ? den : 1.0);
  t = isfinite(t) ? t : 0.5;
  t = fmin(fmax(t, 0.0), 1.0);
  *th = t;
  *v = u0 + d0 * t;
}

/* crossing.screen: may u pass from <= 0 to > 0 inside the step where its ends do not show it? */
static int screen(double u0, double d0, double u1, double d1) {
  double th, v;
  tangents(u0, d0, u1, d1, &th, &v);
  double m = SCREEN_MARGIN * (fabs(d0) + fabs(d1));
  int top = (d0 > -m) && (d1 < m) && (u1 <= 0) && (fmax(v, fmax(u0, u1)) > -m);
  int bottom = (d0 < m) && (d1 > -m) && (u1 > 0) && (fmin(v, fmin(u0, u1)) <= m);
  return top || bottom;
}

/* crossing.first_crossing: the first passage of u from <= 0 to > 0 on [0, 1] */
static int first_crossing(const Surf *S, const double *x0, double F[7][N], double u0, double d0, double u1,
                          double d1, double *theta) {
  int top = d0 > 0 && d1 < 0, bottom = d0 < 0 && d1 > 0;
  int need = (top && u0 <= 0 && u1 <= 0) || (bottom && u0 >= 0 && u1 > 0);
  double th_e, v_e;
  tangents(u0, d0, u1, d1, &th_e, &v_e);
  double sig = d1 > 0 ? 1.0 : -1.0;
  double th_c = 1.0, u_c = u1;
  if (need) {
    th_c = newton_root(S, x0, F, 1, sig, 0.0, 1.0, th_e);
    u_theta(S, x0, F, th_c, &u_c, 0, 0);
  }
  int first = u0 <= 0 && u_c > 0;
  int second = need && u_c <= 0 && u1 > 0;
  int found = first || second;
  double a = first ? 0.0 : th_c, b = first ? th_c : 1.0;
  double ua = first ? u0 : u_c, ub = first ? u_c : u1;
  double D = u1 - u0, c2 = 3.0 * D - 2.0 * d0 - d1, c3 = d0 + d1 - 2.0 * D;
  double frac = ua / (ua - ub);
  double th = fmin(fmax(a + (isfinite(frac) ? frac : 0.5) * (b - a), a), b);
  for (int i = 0; i < CUBIC_ITERS; i++) {
    double Hc = u0 + th * (d0 + th * (c2 + th * c3));
    double dH = d0 + th * (2.0 * c2 + 3.0 * th * c3);
    double tn = th - Hc / dH;
    if (isfinite(tn)) th = fmin(fmax(tn, a), b);
  }
  if (found) th = newton_root(S, x0, F, 0, 1.0, a, b, th);
  *theta = th;
  return found;
}

static int stride_one(const double *x0, const double *p, double rtol, double atol, double t_max, int max_steps,
                      double *out) {
  double K[16][N], F[7][N];
  double x[N], y[N], y1[N], tmp[N], v[N];
  memcpy(x, x0, sizeof x);
  rhs(x, p, K[0]);
  double d0 = 0.0, d1 = 0.0;
  for (int i = 0; i < N; i++) {
    double sc = atol + fabs(x[i]) * rtol;
    d0 += (x[i] / sc) * (x[i] / sc);
    d1 += (K[0][i] / sc) * (K[0][i] / sc);
  }
  d0 = sqrt(d0 / N); d1 = sqrt(d1 / N);
  double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
  h0 = fmin(h0, t_max);
  for (int i = 0; i < N; i++) y[i] = x[i] + h0 * K[0][i];
  rhs(y, p, K[1]);
  double d2 = 0.0;
  for (int i = 0; i < N; i++) {
    double sc = atol + fabs(x[i]) * rtol;
    d2 += ((K[1][i] - K[0][i]) / sc) * ((K[1][i] - K[0][i]) / sc);
  }
  d2 = sqrt(d2 / N) / h0;
  double h1 = (d1 <= 1e-15 && d2 <= 1e-15) ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / fmax(d1, d2), 0.125);
  double h = fmin(fmin(100 * h0, h1), t_max);
  double t = 0.0, err_prev = 1e-4;
  int phase = 0, rejected = 0, status = SOLVER_FAILED;
  for (int step = 0; step < max_steps; step++) {
    rhs(x, p, K[0]);
    for (int s = 1; s < 12; s++) { stage_input(x, h, K, s, y); rhs(y, p, K[s]); }
    double n5 = 0.0, n3 = 0.0;
    int ok = 1;
    for (int i = 0; i < N; i++) {
      double acc = 0.0, e5 = 0.0, e3 = 0.0;
      for (int j = 0; j < 12; j++) { acc += A[12][j] * K[j][i]; e5 += E5[j] * K[j][i]; e3 += E3[j] * K[j][i]; }
      y1[i] = x[i] + h * acc;
      double sc = atol + rtol * fmax(fabs(x[i]), fabs(y1[i]));
      n5 += (e5 / sc) * (e5 / sc);
      n3 += (e3 / sc) * (e3 / sc);
      ok = ok && isfinite(y1[i]);
    }
    double den = sqrt((n5 + 0.01 * n3) * N);
    double err = den > 0 ? fabs(h) * n5 / den : 1.0 * fabs(h) * n5;
    ok = ok && isfinite(err);
    if (!ok || !(err <= 1.0)) {
      double fac = ok ? fmax(0.2, fmin(1.0, 0.9 * pow(fmax(err, 1e-300), -0.125))) : 0.2;
      h *= fac;
      rejected = 1;
      if (h <= 1e-14 * fmax(1.0, fabs(t))) break;
      continue;
    }
    double e = fmax(err, 1e-300);
    double fac = fmin(10.0, fmax(0.2, 0.9 * pow(e, -(0.125 - 0.2 * 0.04)) * pow(err_prev, 0.04)));
    if (rejected) fac = fmin(fac, 1.0);
    double h_next = h * fac;
    err_prev = fmax(err, 1e-4);
    rejected = 0;
    /* the phase's surface, signed, and its slopes at the step's ends (K[11], the stage at c = 1,
       standing in for f(y1)); the fall at the step's ends */
    Surf P = {0, phase, DIRS[phase], p}, Fl = {1, 0, 1.0, p};
    for (int i = 0; i < N; i++) v[i] = K[0][i] * h;
    double u0 = surf_value(&P, x), s0 = surf_slope(&P, x, v);
    for (int i = 0; i < N; i++) v[i] = K[11][i] * h;
    double u1 = surf_value(&P, y1), s1 = surf_slope(&P, y1, v);
    int cross_p = u0 <= 0 && u1 > 0;
    int cross_f = HAS_FALL && fall(x, p) <= 0 && fall(y1, p) > 0;
    int graze_p = screen(u0, s0, u1, s1);
    double t_new = t + h;
    if (cross_p || cross_f || graze_p) {
      int live_p = cross_p || graze_p, live_f = cross_f;
      rhs(y1, p, K[12]);
      for (int s = 13; s < 16; s++) { stage_input(x, h, K, s, y); rhs(y, p, K[s]); }
      for (int i = 0; i < N; i++) {
        double dl = y1[i] - x[i];
        F[0][i] = dl;
        F[1][i] = h * K[0][i] - dl;
        F[2][i] = 2 * dl - h * (K[12][i] + K[0][i]);
        for (int r = 0; r < 4; r++) {
          double acc = 0.0;
          for (int j = 0; j < 16; j++) acc += D[r][j] * K[j][i];
          F[3 + r][i] = h * acc;
        }
      }
      /* one surface per step: the fall's if it may cross, else the phase's (lean.locate) */
      int use_fall = live_f;
      const Surf *C = use_fall ? &Fl : &P;
      for (int i = 0; i < N; i++) v[i] = K[0][i] * h;
      double c0 = surf_value(C, x), e0 = surf_slope(C, x, v);
      for (int i = 0; i < N; i++) v[i] = K[12][i] * h;
      double c1 = surf_value(C, y1), e1 = surf_slope(C, y1, v);
      double th_r = 1.0;
      int found = first_crossing(C, x, F, c0, e0, c1, e1, &th_r);
      int retry = 0, fell = 0;
      double th_end = found ? th_r : 1.0;
      if (HAS_FALL) {
        for (int i = 0; i < N; i++) v[i] = K[0][i] * h;
        double p0 = surf_value(&P, x), pd0 = surf_slope(&P, x, v), pe, pde;
        u_theta(&P, x, F, th_end, &pe, &pde, 0);
        retry = live_p && live_f && screen(p0, pd0 * th_end, pe, pde * th_end);
        fell = use_fall && found && !retry;
      }
      int hit = !use_fall && found;
      if (retry) { h = 0.5 * th_end * h; continue; }
      if (hit || fell) {
        interp2(x, F, th_r, tmp, 0, 0);
        t_new = t + th_r * h;
        memcpy(x, tmp, sizeof x);
      } else {
        memcpy(x, y1, sizeof x);
      }
      t = t_new;
      if (fell) { status = FELL; goto done; }
      if (hit && phase == NPH - 1) { status = STRIKE; goto done; }
      if (hit) phase += 1;
      else if (t >= t_max * (1 - 1e-15)) { status = NO_STRIKE; goto done; }
    } else {
      t = t_new;
      memcpy(x, y1, sizeof x);
      if (t >= t_max * (1 - 1e-15)) { status = NO_STRIKE; goto done; }
    }
    h = fmin(h_next, t_max - t);
  }
done:
  /* out = (t, x-, x+): x+ = Delta(x-) after a strike, else x- again */
  out[0] = t;
  memcpy(out + 1, x, sizeof x);
  if (status == STRIKE) reset(x, p, out + 1 + N); else memcpy(out + 1 + N, x, sizeof x);
  return status;
}

int c_stride(const double *x0, const double *p, double rtol, double atol, double t_max, int max_steps, double *out) {
  return stride_one(x0, p, rtol, atol, t_max, max_steps, out);
}

void c_batch(int m, const double *xs, const double *p, double rtol, double atol, double t_max, int max_steps,
             int threads, double *out, int *status) {
  #pragma omp parallel for num_threads(threads) schedule(dynamic, 64)
  for (int k = 0; k < m; k++)
    status[k] = stride_one(xs + (long)k * N, p, rtol, atol, t_max, max_steps, out + (long)k * (1 + 2 * N));
}

/* the vector field alone over m states: the compiled floor of one evaluation */
void c_rhs_batch(int m, const double *xs, const double *p, int threads, double *out) {
  #pragma omp parallel for num_threads(threads) schedule(static)
  for (int k = 0; k < m; k++) rhs(xs + (long)k * N, p, out + (long)k * N);
}

int c_n(void) { return N; }
"""


# -- compiling and calling -----------------------------------------------------------------


def compiler() -> str | None:
    """The C compiler: $CC if set, else gcc on the PATH, else None."""
    cc = os.environ.get("CC", "gcc")
    return shutil.which(cc)


FLAGS = ("-O3", "-march=native", "-fopenmp", "-shared", "-fPIC", "-std=c99")


class CStride:
    """A compiled C stride of one model: ``stride(x0, prm)`` and ``batch(xs, prm)``.

    Both return ``(t, x_minus, x_plus, status)``; x_plus = Delta(x_minus) after a strike.
    """

    def __init__(self, model, *, simplify=False, extra_flags=(), workdir=None):
        cc = compiler()
        if cc is None:
            raise CompilerMissing("no C compiler found (set CC or install gcc)")
        self.model = model
        self.source = generate(model, simplify)
        tag = hashlib.sha256(self.source.encode()).hexdigest()[:12]
        work = Path(workdir or tempfile.mkdtemp(prefix="c-floor-"))
        src, lib = work / f"{model.name}_{tag}.c", work / f"{model.name}_{tag}.so"
        src.write_text(self.source)
        try:
            r = subprocess.run([cc, *FLAGS, *extra_flags, str(src), "-o", str(lib), "-lm"], capture_output=True, text=True)
            if r.returncode != 0:
                raise RuntimeError(f"c_floor: {cc} failed on {src.name}:\n{r.stderr[-2000:]}")
            self.lib = ctypes.CDLL(str(lib))  # loaded: the file may go
        finally:
            if workdir is None:
                shutil.rmtree(work, ignore_errors=True)
        dp, ip = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
        self.lib.c_stride.argtypes = [dp, dp, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_int, dp]
        self.lib.c_stride.restype = ctypes.c_int
        self.lib.c_batch.argtypes = [ctypes.c_int, dp, dp, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                     ctypes.c_int, ctypes.c_int, dp, ip]
        self.lib.c_batch.restype = None
        self.lib.c_rhs_batch.argtypes = [ctypes.c_int, dp, dp, ctypes.c_int, dp]
        self.lib.c_rhs_batch.restype = None
        self.n = int(self.lib.c_n())
        self._dp = dp

    def _ptr(self, a):
        return a.ctypes.data_as(self._dp)

    def stride(self, x0, prm, rtol=1e-10, atol=1e-12, t_max=20.0, max_steps=4096, out=None):
        x0 = np.ascontiguousarray(x0, dtype=np.float64)
        out = np.empty(1 + 2 * self.n) if out is None else out
        st = self.lib.c_stride(self._ptr(x0), self._ptr(prm), rtol, atol, t_max, max_steps, self._ptr(out))
        return out[0], out[1:1 + self.n], out[1 + self.n:], st

    def batch(self, xs, prm, rtol=1e-10, atol=1e-12, t_max=20.0, max_steps=4096, threads=2, out=None, status=None):
        xs = np.ascontiguousarray(xs, dtype=np.float64)
        m = xs.shape[0]
        out = np.empty((m, 1 + 2 * self.n)) if out is None else out
        status = np.empty(m, np.int32) if status is None else status
        self.lib.c_batch(m, self._ptr(xs), self._ptr(prm), rtol, atol, t_max, max_steps, threads, self._ptr(out),
                         status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)))
        return out[:, 0], out[:, 1:1 + self.n], out[:, 1 + self.n:], status


    def rhs_batch(self, xs, prm, threads=2, out=None):
        """f(x, p) for every row of xs (the generated vector field alone)."""
        xs = np.ascontiguousarray(xs, dtype=np.float64)
        out = np.empty_like(xs) if out is None else out
        self.lib.c_rhs_batch(xs.shape[0], self._ptr(xs), self._ptr(prm), threads, self._ptr(out))
        return out


def build(model, **kw) -> CStride:
    return CStride(model, **kw)


if __name__ == "__main__":  # print the generated source of a model: python benchmarks/c_floor.py compass
    import sys

    import gaitcycle as gc

    print(generate(gc.get_model(sys.argv[1] if len(sys.argv) > 1 else "simplest")))
