"""``_kernels.prefetch``: a command's next kernels compiled on the second core (issue 17).

A prefetched kernel is traced once (by the worker or by the caller, never by both), runs
the same program as one built by ``disk_jit`` alone (the same bits), and a build that fails
is done again by the caller, whose own error is raised. A prefetch never raises, and every
kernel a command prefetches is one it then runs: a prefetch whose shapes differ from the real
call's would compile a program nobody uses, which no result would show.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import textwrap

import jax.numpy as jnp
import numpy as np
import pytest
from jax import monitoring
from typer.testing import CliRunner

from gaitcycle import _kernels
from gaitcycle.cli.main import app

TRACE = "/jax/core/compile/jaxpr_trace_duration"
_traces: list[str] = []


def _listener(event: str, duration: float, **kw) -> None:
    if event == TRACE:  # from any thread: the worker's traces count too
        _traces.append(str(kw.get("fun_name", "?")))


monitoring.register_event_duration_secs_listener(_listener)


def _kernel(scale, x, y):
    return (jnp.sin(x) * scale + jnp.cumsum(y) / (1.0 + x * x),)


def _refusing(x):
    raise ValueError("refused while tracing")


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """An empty export cache, prefetching on (as on any machine with two cores or more)."""
    monkeypatch.setenv("GAITCYCLE_CACHE", str(tmp_path / "kernels"))
    monkeypatch.delenv("GAITCYCLE_PREFETCH", raising=False)
    monkeypatch.setattr(_kernels, "_cores", lambda: 2)
    _kernels.forget()
    yield tmp_path
    _kernels.forget()


def test_a_prefetched_kernel_is_traced_once_and_runs_the_same_program(fresh, monkeypatch):
    x, y = np.linspace(0.0, 2.0, 9), np.arange(9.0) ** 1.5
    _traces.clear()
    _kernels.prefetch(_kernel, (2.5,), (np.zeros(9), np.zeros(9)))  # placeholders: shapes only
    (job,) = _kernels._pending.values()
    job.result(timeout=120)  # built by the worker thread, before the call asks for it
    (with_prefetch,) = _kernels.disk_jit(_kernel, (2.5,), (x, y))
    assert _traces.count("_flat_call") == 1, _traces
    assert not _kernels._pending
    # the same kernel built by disk_jit alone, in an empty cache: the same bits
    _kernels.forget()
    monkeypatch.setenv("GAITCYCLE_CACHE", str(fresh / "other"))
    monkeypatch.setenv("GAITCYCLE_PREFETCH", "off")
    (alone,) = _kernels.disk_jit(_kernel, (2.5,), (x, y))
    assert np.asarray(with_prefetch).tobytes() == np.asarray(alone).tobytes()
    np.testing.assert_allclose(np.asarray(alone), np.sin(x) * 2.5 + np.cumsum(y) / (1.0 + x * x), rtol=1e-14)


def test_a_failed_build_is_done_again_by_the_caller_whose_error_is_raised(fresh):
    _kernels.prefetch(_refusing, (), (np.zeros(3),))
    with pytest.raises(ValueError, match="refused while tracing"):
        _kernels.disk_jit(_refusing, (), (np.zeros(3),))
    assert not _kernels._pending


def test_a_prefetch_never_raises_and_starts_nothing_it_cannot_key(fresh):
    _kernels.prefetch(_kernel, (object(),), (np.zeros(3), np.zeros(3)))  # no stable key
    _kernels.prefetch(_kernel, (2.0,), ("not an array", np.zeros(3)))  # bad argument: the real call reports it
    assert not _kernels._pending


def test_nothing_is_prefetched_on_one_core_or_when_switched_off(fresh, monkeypatch):
    monkeypatch.setenv("GAITCYCLE_PREFETCH", "off")
    _kernels.prefetch(_kernel, (3.0,), (np.zeros(4), np.zeros(4)))
    assert not _kernels._pending
    monkeypatch.delenv("GAITCYCLE_PREFETCH")
    monkeypatch.setattr(_kernels, "_cores", lambda: 1)
    _kernels.prefetch(_kernel, (3.0,), (np.zeros(4), np.zeros(4)))
    assert not _kernels._pending


def test_a_build_not_yet_started_is_taken_by_the_caller():
    """The caller that needs a kernel whose build is still queued builds it itself (the worker
    is busy with another), and the queued build is dropped."""
    import concurrent.futures

    job: concurrent.futures.Future = concurrent.futures.Future()
    _kernels._pending["queued-key"] = job
    assert _kernels._prefetched("queued-key") is None
    assert job.cancelled() and "queued-key" not in _kernels._pending


def test_a_process_that_exits_with_a_build_under_way_exits_cleanly(tmp_path):
    """The interpreter's exit waits for the build under way (XLA is not torn down under it),
    drops the queued ones, and the exit code is the program's own."""
    code = textwrap.dedent("""
        import sys
        from gaitcycle import _kernels
        from gaitcycle.cycles.gait import prefetch_solve
        _kernels._cores = lambda: 2
        prefetch_solve("compass", 2)   # seconds of compiling, under way at exit
        prefetch_solve("compass", 3)   # queued at exit: dropped
        sys.exit(3)
    """)
    env = {**os.environ, "GAITCYCLE_CACHE": str(tmp_path / "kernels")}
    env.pop("GAITCYCLE_PREFETCH", None)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr and "Fatal" not in r.stderr, r.stderr


COMMANDS = {
    "gaits compass": ["gaits", "compass", "--json"],
    "continue simplest": ["continue", "simplest", "--param", "slope", "--from", "0.009", "--to", "0.0095",
                          "--max-points", "6"],
    "orbit-diagram simplest": ["orbit-diagram", "simplest", "--param", "slope", "--range", "0.009", "0.012",
                               "--n", "4", "--transient", "10", "--keep", "4"],
    "animate simplest": ["animate", "simplest", "--steps", "2", "--out", "{tmp}/walk.gif"],
    "report simplest": ["report", "simplest", "--steps", "2", "--out", "{tmp}/report.html"],
    "vhc compass": ["vhc", "compass", "--json"],
    "melnikov": ["melnikov", "--json"],
}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_kernel_a_command_prefetches_is_one_it_runs(name, monkeypatch, tmp_path):
    """A prefetch keyed on other shapes than the real call's would build a program nobody runs
    (and hold the exit for it); here each one asked for is taken by the command."""
    monkeypatch.delenv("GAITCYCLE_PREFETCH", raising=False)
    monkeypatch.setattr(_kernels, "_cores", lambda: 2)
    _kernels.forget()
    asked: list[str] = []
    real = _kernels.prefetch

    def recording(fn, static, args):
        before = set(_kernels._pending)
        real(fn, static, args)
        asked.extend(set(_kernels._pending) - before)

    monkeypatch.setattr(_kernels, "prefetch", recording)
    for mod in ("gaitcycle.cycles.gait", "gaitcycle.families.kernel", "gaitcycle.families.orbit",
                "gaitcycle.maps.simulate", "gaitcycle.theory.melnikov", "gaitcycle.theory.simplest_melnikov",
                "gaitcycle.theory.vhc.search"):  # each module took the name at its import
        monkeypatch.setattr(importlib.import_module(mod), "prefetch", recording)
    args = [a.format(tmp=tmp_path) for a in COMMANDS[name]]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert asked, f"{name} prefetched nothing"
    assert not [k for k in asked if k in _kernels._pending], f"{name}: prefetched kernels it never ran"
    _kernels.forget()
