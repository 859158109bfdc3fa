"""Property-based tests: the CLI's parsers and the API's entry points on generated inputs.

The only outcomes allowed are a result, a documented status, or a documented exception
(``CliError`` for the parsers, ``gc.UsageError`` for the API). The parser tests need no
JAX at all; the API tests reuse one compiled kernel each and vary only traced values
(states and parameter values), so no example compiles anything.

Examples per run (``max_examples``): parse_number 3000, its round trip 2000, parse_vector
2000, parse_sets 2000, parse_ranges 2000, parse_shape 2000 (13 000 parser examples); stride
300, stride_batch 100 (800 states), simulate 60, find_gait 40 (500 API examples): 13 500 in all.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gaitcycle.cli.common import CliError, parse_number, parse_ranges, parse_sets, parse_shape, parse_vector

FAST = dict(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
junk = st.text(alphabet=st.sampled_from(list("0123456789.,+-eEdgrainfNa x=_\t")), max_size=24)
number_text = st.one_of(
    floats.map(repr),
    floats.map(lambda v: f"{v}deg"),
    st.integers(-10**30, 10**30).map(str),
    junk,
    st.text(max_size=12),
)


# ----------------------------------------------------------------------------- parsers (no JAX)


@settings(max_examples=3000, **FAST)
@given(number_text, st.booleans())
def test_parse_number(text, angle_ok):
    try:
        v = parse_number(text, what="x", angle_ok=angle_ok)
    except CliError as e:
        assert e.reason and e.hint and e.exit_code == 2
        return
    assert isinstance(v, float) and math.isfinite(v)


@settings(max_examples=2000, **FAST)
@given(finite)
def test_parse_number_round_trips_every_finite_float(v):
    assert parse_number(repr(v), what="x") == v


@settings(max_examples=2000, **FAST)
@given(st.lists(st.one_of(floats.map(repr), junk), max_size=6), st.integers(1, 5))
def test_parse_vector(parts, n):
    text = ",".join(parts)
    try:
        vals = parse_vector(text, n, what="--guess")
    except CliError as e:
        assert e.reason and e.hint
        return
    assert len(vals) == n and all(math.isfinite(v) for v in vals)


@pytest.fixture(scope="module")
def models():
    import gaitcycle as gc  # the models' parameter tables; nothing is compiled

    return [gc.models.simplest, gc.models.compass, gc.models.rimless, gc.models.torso3]


names = st.sampled_from(["slope", "a", "b", "leg_length", "hip_mass", "alpha", "gravity", "m3", "mass", "", " slope", "x"])


@settings(max_examples=2000, **FAST)
@given(st.lists(st.one_of(st.tuples(names, number_text).map(lambda t: f"{t[0]}={t[1]}"), junk), max_size=4),
       st.integers(0, 3))
def test_parse_sets(models, items, which):
    m = models[which]
    try:
        out = parse_sets(m, items)
    except CliError as e:
        assert e.reason and e.hint
        return
    known = {p.name for p in m.params}
    assert set(out) <= known and all(math.isfinite(v) for v in out.values())
    assert len(out) == len(items)


@settings(max_examples=2000, **FAST)
@given(st.integers(1, 3), st.lists(st.one_of(finite, floats), min_size=0, max_size=7), st.booleans())
def test_parse_ranges(n, vals, mangle):
    text = ",".join(repr(v) for v in vals)
    if mangle:
        text = text.replace(",", ",,", 1) if text else "lo,hi"
    try:
        out = parse_ranges(text, n)
    except CliError as e:
        assert e.reason and e.hint
        ok = not mangle and len(vals) == 2 * n and all(math.isfinite(v) for v in vals) and all(
            lo < hi for lo, hi in zip(vals[0::2], vals[1::2]))
        assert not ok, f"a valid range was refused: {text!r}: {e.reason}"
        return
    assert len(out) == n and all(math.isfinite(lo) and math.isfinite(hi) and lo < hi for lo, hi in out)


@settings(max_examples=2000, **FAST)
@given(st.integers(1, 3), st.lists(st.one_of(st.integers(-10**20, 10**20).map(str), floats.map(repr), junk), max_size=4))
def test_parse_shape(n, parts):
    text = ",".join(parts)
    try:
        shp = parse_shape(text, n)
    except CliError as e:
        assert e.reason and e.hint
        return
    assert len(shp) == n and all(isinstance(s, int) and s >= 2 for s in shp)


# ----------------------------------------------------------------------------- API entry points (one kernel each)

GAIT = np.array([0.2003109005, -0.1998324730, 0.4006218010, -0.0158233])
slopes = st.one_of(st.floats(-0.05, 0.05), st.floats(-1.0, 1.0), st.sampled_from([0.009, 0.0, -0.5, 0.6]))
states = st.one_of(
    st.tuples(*[st.floats(-1e-3, 1e-3)] * 4).map(lambda d: GAIT + np.array(d)),  # near the long gait
    st.tuples(*[st.floats(-0.05, 0.05)] * 4).map(lambda d: GAIT + np.array(d)),
    st.tuples(*[st.floats(-3.0, 3.0)] * 4).map(np.array),  # far from any gait
    st.tuples(*[st.sampled_from([0.0, 0.2, math.nan, math.inf, -1e6])] * 4).map(np.array),
)


@pytest.fixture(scope="module")
def walker():
    import jax
    import jax.numpy as jnp

    import gaitcycle as gc

    M = gc.models.simplest
    lean = gc.LeanDOP853()
    one = jax.jit(lambda x, p: gc.stride(M.system, x, p, integrator=lean))
    batch = jax.jit(lambda xs, p: gc.stride_batch(M.system, xs, p, integrator=lean, lanes=4))
    return gc, M, one, batch, jnp


def _check_stride(gc, x_plus, t, status):
    status = int(status)
    assert status in {int(s) for s in gc.StrideStatus}
    x_plus = np.asarray(x_plus)
    if status == gc.StrideStatus.STRIKE:
        assert np.all(np.isfinite(x_plus)) and float(t) > 0
    else:
        assert np.all(np.isnan(x_plus))


@settings(max_examples=300, **FAST)
@given(states, slopes)
def test_stride(walker, x, slope):
    gc, M, one, _, jnp = walker
    s = one(jnp.asarray(x, dtype=float), {"slope": jnp.asarray(slope, dtype=float)})  # params outside their range too
    _check_stride(gc, s.x_plus, s.time, s.status)


@settings(max_examples=100, **FAST)
@given(st.lists(states, min_size=8, max_size=8), slopes)
def test_stride_batch(walker, xs, slope):
    gc, M, _, batch, jnp = walker
    s = batch(jnp.asarray(np.stack(xs), dtype=float), {"slope": jnp.asarray(slope, dtype=float)})
    for i in range(8):
        _check_stride(gc, s.x_plus[i], s.time[i], s.status[i])


@settings(max_examples=60, **FAST)
@given(states, slopes, st.integers(1, 3))
def test_simulate(walker, x, slope, steps):
    gc, M, _, _, jnp = walker
    p = {"slope": jnp.asarray(slope, dtype=float)}
    try:
        walk = gc.simulate(M.system, x, p, steps, integrator=gc.LeanDOP853())
    except gc.UsageError as e:
        assert not np.all(np.isfinite(x)), e  # the only bad input generated here: a non-finite start
        return
    assert walk.steps <= steps and (walk.fell_at is None) == (walk.steps == steps)
    assert walk.reason and np.all(np.diff(walk.strike_times) > 0)


@settings(max_examples=40, **FAST)
@given(states, st.one_of(st.floats(-0.01, 0.03), st.sampled_from([0.009, 0.5, -0.01])))
def test_find_gait(walker, x, slope):
    gc, M, _, _, _ = walker
    try:
        g = gc.find_gait(M, x, params={"slope": slope}, throw=False)
    except gc.UsageError as e:
        assert not (np.all(np.isfinite(x)) and 0 < slope < 0.5), e  # a non-finite guess or a slope out of range
        return
    if g.converged:
        assert g.residual < 1e-8 and g.period > 0 and np.all(np.isfinite(g.multipliers)) and g.reason == "converged"
    else:
        assert g.reason and g.reason != "converged"
