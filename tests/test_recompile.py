"""Changing a value never recompiles (issue 17): a parameter, a tolerance, an iteration
limit, a guess, a range. Only a change of shape or model may.

Each case runs one CLI command three times in this process (typer's CliRunner on the
real app) with three different values. The first call may trace and compile; the second
and the third must trace nothing and compile nothing: every kernel they run must already
be in memory. The counter listens to JAX's own monitoring events:

- ``/jax/core/compile/jaxpr_trace_duration``: a Python function traced to a jaxpr;
- ``/jax/core/compile/backend_compile_duration``: an XLA executable obtained for a lowered
  program. It fires for a real compilation *and* for a hit in the persistent (disk)
  compilation cache, since both go through the same compile step (jax's
  ``pxla._cached_compilation``); only a kernel found in memory skips it. A value made
  static therefore shows up here even when its executable is already on disk, and
  ``test_counter_sees_a_static_value`` checks that it does.
"""

from __future__ import annotations

import contextlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax import monitoring
from typer.testing import CliRunner

from gaitcycle.cli.main import app

TRACE = "/jax/core/compile/jaxpr_trace_duration"
COMPILE = "/jax/core/compile/backend_compile_duration"

_events: list[tuple[str, str]] = []
_listening = [False]


def _listener(event: str, duration: float, **kw) -> None:
    if _listening[0] and event in (TRACE, COMPILE):
        _events.append((event, str(kw.get("fun_name", "?"))))


monitoring.register_event_duration_secs_listener(_listener)


def test_event_names_are_jax_own():
    """The two names are the ones the installed JAX records (else the counter would count nothing)."""
    from jax._src import dispatch

    assert dispatch.JAXPR_TRACE_EVENT == TRACE
    assert dispatch.BACKEND_COMPILE_EVENT == COMPILE


@contextlib.contextmanager
def counting():
    """Collect (event, function) pairs of traces and compilations inside the block."""
    _events.clear()
    _listening[0] = True
    try:
        yield _events
    finally:
        _listening[0] = False


def _counts(events) -> dict:
    return {"traces": sum(e == TRACE for e, _ in events), "compiles": sum(e == COMPILE for e, _ in events)}


def test_counter_sees_a_static_value():
    """The counter fails a value made static: three values of a static float are three programs,
    and a program that comes back from the persistent disk cache is counted too."""

    def f(x, scale):
        return jnp.sin(x) * scale

    g = jax.jit(f, static_argnums=1)
    x = jnp.linspace(0.0, 1.0, 7)
    g(x, 1.0).block_until_ready()
    for scale in (2.0, 3.0):
        with counting() as ev:
            g(x, scale).block_until_ready()
        assert _counts(ev) == {"traces": 1, "compiles": 1}, ev
    with counting() as ev:  # the same value again: found in memory, nothing counted
        g(x, 3.0).block_until_ready()
    assert _counts(ev) == {"traces": 0, "compiles": 0}, ev
    jax.clear_caches()  # memory emptied; the executable is still in the persistent cache (if enabled)
    with counting() as ev:
        g(x, 3.0).block_until_ready()
    assert _counts(ev)["compiles"] == 1, ev


def _three(args_list):
    """Run the three commands; return the events of the 2nd and 3rd (after checking exit codes)."""
    runner = CliRunner()
    seen = []
    for i, args in enumerate(args_list):
        with counting() as ev:
            res = runner.invoke(app, args)
        assert res.exit_code == 0, (args, res.output)
        if i:
            seen.append((args, list(ev)))
    return seen


CASES = {
    "cycle simplest, a parameter": [
        ["cycle", "simplest", "--json", "--set", f"slope={v}"] for v in ("0.009", "0.0095", "0.0105")
    ],
    "cycle simplest, a tolerance": [
        ["cycle", "simplest", "--json", "--tol", v] for v in ("1e-10", "1e-9", "3e-11")
    ],
    "cycle simplest, an iteration limit": [
        ["cycle", "simplest", "--json", "--max-iter", v] for v in ("30", "25", "40")
    ],
    "cycle simplest, a guess": [
        ["cycle", "simplest", "--json", "--guess", g]
        for g in ("0.2,-0.2,0.4,-0.0158", "0.201,-0.2,0.402,-0.0159", "0.199,-0.199,0.398,-0.0157")
    ],
    "continue simplest, a range": [
        ["continue", "simplest", "--param", "slope", "--from", "0.009", "--to", v, "--max-points", "12"]
        for v in ("0.0095", "0.0098", "0.0092")
    ],
    "cycle compass, a parameter": [
        ["cycle", "compass", "--json", "--set", f"slope={v}deg"] for v in ("2.87", "2.9", "2.8")
    ],
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_changed_value_does_not_recompile(case):
    for args, ev in _three(CASES[case]):
        assert _counts(ev) == {"traces": 0, "compiles": 0}, (
            f"{' '.join(args)} traced or compiled again: {sorted(set(ev))}"
        )


def _find(integ):
    import gaitcycle as gc

    g = gc.find_gait("simplest", integrator=integ)
    assert g.converged
    return tuple(g.multipliers.tolist())


def _batch(integ):
    import gaitcycle as gc

    m = gc.models.as_model("simplest")
    xs = jnp.tile(jnp.asarray(gc.find_gait(m).state), (6, 1)) * jnp.linspace(0.97, 1.03, 6)[:, None]
    return tuple(jnp.ravel(gc.stride_batch(m.system, xs, m.make_params({}), integrator=integ).x_plus).tolist())


def _walk(integ):
    import gaitcycle as gc

    w = gc.simulate("simplest", gc.find_gait("simplest").state, steps=2, integrator=integ)
    return tuple(w.strike_times)


def _integrators(kind):
    import gaitcycle as gc

    cls = {"diffrax": gc.Integrator, "lean": gc.LeanDOP853}[kind]
    return [cls(rtol=r, atol=r * 1e-2, t_max=t) for r, t in ((1e-10, 20.0), (1e-8, 19.0), (3e-11, 21.0))]


LIBRARY = {
    f"{name}, {kind} tolerances and time limit": (call, kind)
    for name, call in (("find_gait", _find), ("stride_batch", _batch), ("simulate", _walk))
    for kind in ("diffrax", "lean")
}


@pytest.mark.parametrize("case", list(LIBRARY))
def test_a_changed_integrator_tolerance_does_not_recompile(case):
    """An integrator's rtol, atol and t_max are runtime values (issue 17): the library's
    entry points run three tolerances on one set of kernels, and the tolerance reaches them
    (the three results differ)."""
    call, kind = LIBRARY[case]
    results = []
    for i, integ in enumerate(_integrators(kind)):
        with counting() as ev:
            results.append(call(integ))
        if i:
            assert _counts(ev) == {"traces": 0, "compiles": 0}, f"{case}: {integ} traced or compiled again: {sorted(set(ev))}"
    assert len(set(results)) == 3, f"{case}: the tolerance did not reach the kernel: {results}"


def _eager_calls():
    """The engine's single-state verbs as a researcher calls them, outside any jit."""
    import gaitcycle as gc

    m = gc.models.as_model("simplest")
    x0 = jnp.asarray(gc.find_gait(m).state)
    return {
        "stride": lambda x, p, integ, t: gc.stride(m.system, x, p, integrator=integ).x_plus,
        "iterate": lambda x, p, integ, t: gc.iterate(m.system, x, p, k=2, integrator=integ).x,
        "stride_jacobian": lambda x, p, integ, t: gc.stride_jacobian(m.system, x, p, integrator=integ)[1],
        "saltation_jacobian": lambda x, p, integ, t: gc.saltation_jacobian(m.system, x, p, integrator=integ),
        "flow_map": lambda x, p, integ, t: gc.maps.flow_map(m.system, x, p, t, integrator=integ),
    }, x0, m


@pytest.mark.parametrize("verb", ["stride", "iterate", "stride_jacobian", "saltation_jacobian", "flow_map"])
def test_eager_engine_calls_do_not_recompile_for_new_values(verb):
    """Called eagerly, ``stride``, ``iterate``, ``stride_jacobian``, ``saltation_jacobian`` and
    ``flow_map`` run one kernel for every state, parameter value, tolerance (and time, for the
    flow map): op by op, diffrax's loop was compiled with the parameters as constants, again
    for every new value (2.6-4.1 s per domain for the SLIP runner), and the saltation
    Jacobian and the flow map compiled their loops again at every call (0.2-1.6 s each).
    Three values each, after a first call; the results differ, so the values reach the
    kernel."""
    import gaitcycle as gc

    calls, x0, m = _eager_calls()
    f = calls[verb]
    values = [(x0, 0.009, 1e-10, 0.5), (x0 * 1.01, 0.0095, 1e-9, 0.7), (x0 * 0.99, 0.0105, 3e-11, 0.3)]
    results = []
    for i, (x, slope, rtol, t) in enumerate(values):
        p = m.make_params({"slope": slope})
        integ = gc.LeanDOP853(rtol=rtol, atol=rtol * 1e-2)
        with counting() as ev:
            results.append(tuple(jnp.ravel(f(x, p, integ, t)).tolist()))
        if i:
            assert _counts(ev) == {"traces": 0, "compiles": 0}, f"{verb}: {sorted(set(ev))}"
    assert len(set(results)) == 3


def _placement_probe(x):
    return (jnp.sin(x) * 2.0 + jnp.cumsum(x),)


def test_a_committed_argument_runs_the_same_program():
    """A kernel called with a fresh array and then with one committed to a device (what
    ``jax.device_put`` returns, and ``stride_batch`` over several devices) runs one program.
    ``jax.jit`` specializes to the placement of its arguments, and the second program, with
    its other sharding annotation, missed the persistent cache as well: ``reproduce fridman``
    compiled the torso biped's gait kernel twice, 30 s each."""
    from gaitcycle import _kernels

    x = np.linspace(0.0, 1.0, 5)
    (first,) = _kernels.disk_jit(_placement_probe, (), (x,))
    for dev in jax.devices("cpu")[:2]:
        with counting() as ev:
            (out,) = _kernels.disk_jit(_placement_probe, (), (jax.device_put(x, dev),))
        assert _counts(ev) == {"traces": 0, "compiles": 0}, (dev, ev)
        assert np.asarray(out).tobytes() == np.asarray(first).tobytes()


def test_a_catalogued_guess_is_one_program():
    """``Model.guess`` evaluates the catalogue's guess as one compiled program: the torso
    biped's guess (the section's lift of its guess numbers) ran 267 small programs eagerly,
    9 s of ``check_section`` in the suite. A second call with another parameter value runs
    the same program: nothing is traced or compiled; and the guess is the eager one."""
    import gaitcycle as gc

    m = gc.get_model("torso3")
    p = m.make_params()
    with counting() as ev:
        x = np.asarray(m.guess("nominal", p))
    # one program, and in a fresh process the reduced model's quadrature tables, built on
    # their first use (a few small programs); the eager guess ran some 340
    assert _counts(ev)["compiles"] <= 8, ev
    with counting() as ev:
        x2 = np.asarray(m.guess("nominal", m.make_params(q1_0=0.9 * float(p["q1_0"]))))
    assert _counts(ev) == {"traces": 0, "compiles": 0}, ev
    assert not np.array_equal(x, x2)
    np.testing.assert_allclose(x, np.asarray(m.gaits["nominal"].guess(p)), rtol=1e-13, atol=1e-14)


_CLOSURE_MODULE = '''
import jax
import jax.numpy as jnp


def factory(scale, coefficients):
    def control(x, p):
        n = x.shape[0] // 2
        q, qd = x[:n], x[n:]
        a = coefficients(p)
        ref, dref = (jax.vmap(jnp.polyval, (0, None))(c, q[0]) for c in (a, a))
        return scale * (-p["kp"] * (q[1:] - ref) - p["kd"] * (qd[1:] - dref))

    return control


def coefficients(p):
    return p["a"]
'''


def test_a_closure_has_one_kernel_key_from_source_and_from_the_bytecode_cache(tmp_path):
    """A kernel keyed on a closure (the torso biped's controller) has the same disk key in a process
    that compiled its module from source and in one that loaded the ``.pyc``. ``marshal.dumps`` of
    the closure's code, the key's former digest, differs between those two (its reference flags
    follow reference counts), and the first call after the bytecode cache was written traced and
    exported the kernel again. Both digests are computed in each process, so the case is shown to be
    one that tells them apart."""
    import json
    import os
    import subprocess
    import sys

    (tmp_path / "closure_mod.py").write_text(_CLOSURE_MODULE)
    probe = ("import hashlib, json, marshal, closure_mod\n"
             "from gaitcycle import _kernels\n"
             "f = closure_mod.factory(2.0, closure_mod.coefficients)\n"
             "print(json.dumps([_kernels._describe(f), hashlib.sha256(marshal.dumps(f.__code__)).hexdigest()]))\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}

    def run():
        r = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True, env=env,
                           timeout=120)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)

    from_source = run()
    assert (tmp_path / "__pycache__").is_dir()
    from_pyc = run()
    assert from_source[1] != from_pyc[1]  # marshal's bytes: what the key must not depend on
    assert from_source[0] == from_pyc[0]
