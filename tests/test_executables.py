"""Compiled executables kept on disk (``_kernels``, issue 17): a warm process reads a kernel's
executable back and neither traces, lowers nor compiles it, with the same bits as the process
that compiled it; an executable JAX's own cache handed back is never stored again (its copy
has lost its machine code); a damaged or foreign one is passed over, never run.

Each case runs real processes: only a fresh one shows what a warm start reads from disk.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys

import pytest

# a process that finds the simplest walker's gait (a kernel with LAPACK calls: its Newton step
# solves with an LU factorization) and reports the state's bits and JAX's compile events
_CHILD = r"""
import json, sys
from jax import monitoring
events = []
monitoring.register_event_duration_secs_listener(
    lambda e, d, **kw: events.append([e.rsplit("/", 1)[-1], str(kw.get("fun_name", ""))]))
monitoring.register_event_listener(lambda e, **kw: events.append([e.rsplit("/", 1)[-1], ""]))
import numpy as np
import gaitcycle as gc
if len(sys.argv) > 2:  # another installation of the same program: only the engine's hash differs
    from gaitcycle import _fingerprint
    _fingerprint._ENGINE[:] = [sys.argv[2]]
g = gc.find_gait("simplest", params={"slope": float(sys.argv[1])})
print(json.dumps({"state": np.asarray(g.state).tobytes().hex(), "events": events}))
"""


def _is_kernel(name: str) -> bool:  # the gait kernel's own programs: its export's and its executable's
    return name.removeprefix("jit(").startswith(("gaitcycle_", "_flat_call", "call"))


def _run(cache, slope="0.009", env=None, engine=None):
    e = {**os.environ, "GAITCYCLE_CACHE": str(cache), "GAITCYCLE_PREFETCH": "off", **(env or {})}
    argv = [sys.executable, "-c", _CHILD, slope, *([engine] if engine else [])]
    r = subprocess.run(argv, capture_output=True, text=True, env=e, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _executables(cache):
    d = cache / "exec"
    return sorted(d.glob("*.bin")) if d.exists() else []


def _kernel_events(out):
    return [e for e in out["events"] if _is_kernel(e[1])]


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """One cold process's cache (its exported kernel, JAX's cache, its executable) and output."""
    cache = tmp_path_factory.mktemp("cold") / "kernels"
    return cache, _run(cache)


@pytest.fixture
def cache(compiled, tmp_path):
    """A copy of the cold process's cache, and the cold output."""
    copy = tmp_path / "kernels"
    shutil.copytree(compiled[0], copy)
    return copy, compiled[1]


def test_a_warm_process_runs_the_stored_executable_with_the_same_bits(cache):
    """The cold process compiles the gait kernel and stores its executable; the warm one
    traces, lowers and compiles nothing (no compile event at all), reads nothing from JAX's
    cache, and returns the same state to the bit, for a new parameter value too
    (one executable serves every value)."""
    cache, cold = cache
    assert len(_executables(cache)) == 1
    assert any(e[0] == "backend_compile_duration" for e in _kernel_events(cold))
    warm = _run(cache)
    assert warm["state"] == cold["state"]
    assert warm["events"] == []  # nor any other program: no argument's shape is read by running one (_spec)
    other = _run(cache, slope="0.0095")
    assert _kernel_events(other) == [] and other["state"] != cold["state"]
    assert len(_executables(cache)) == 1


def test_an_executable_from_jax_cache_is_not_stored_again(tmp_path):
    """With the exported kernel and JAX's persistent cache warm but no executable of ours,
    the program comes from JAX's cache, and that copy is not stored: serialized again it
    lacks its machine code, and the next process failed with ``NOT_FOUND: Function ... not
    found``. The next processes still read the kernel (from JAX's cache) and agree to the bit."""
    cache = tmp_path / "kernels"  # its own (JAX's cache does not follow a copy to another directory)
    cold = _run(cache)
    for f in _executables(cache):
        f.unlink()
    second = _run(cache)
    assert "cache_hits" in [e[0] for e in second["events"]]
    assert _executables(cache) == []
    third = _run(cache)
    assert second["state"] == third["state"] == cold["state"]


def test_a_new_installation_of_the_same_program_stores_its_own_executable(tmp_path):
    """Another engine hash (a new source of gaitcycle, as after an upgrade or an edit) with the
    same program is a new key: JAX's cache misses too (the program's module is named after the
    key), so the program is compiled and its executable stored, and the process after reads
    it. Under one module name for every key, JAX's cache handed back the old key's program,
    which is not stored again, and the new key never got an executable."""
    cache = tmp_path / "kernels"
    cold = _run(cache)
    moved = _run(cache, engine="another installation")
    assert len(_executables(cache)) == 2  # compiled here: a program from JAX's cache is not stored
    again = _run(cache, engine="another installation")
    assert _kernel_events(again) == []
    assert cold["state"] == moved["state"] == again["state"]


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_a_damaged_executable_is_passed_over(cache, damage):
    """An unreadable executable (not in the stored format, or cut short) is not run: the
    kernel is compiled from its export, with the same bits."""
    cache, cold = cache
    (f,) = _executables(cache)
    data = f.read_bytes()
    f.write_bytes(b"not an executable" * 10 if damage == "garbage" else data[: len(data) // 2])
    again = _run(cache)
    assert again["state"] == cold["state"]


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                    reason="GAITCYCLE_CPU_ISA chooses XLA's instruction set on x86-64 only")
def test_an_executable_is_keyed_by_the_host(cache):
    """Another instruction-set flag for XLA is another host key: the executable stored under
    the first is not read by the second, which compiles and stores its own."""
    cache, _ = cache
    (first,) = _executables(cache)
    other = _run(cache, env={"GAITCYCLE_CPU_ISA": "SSE4_2"})
    assert any(e[0] == "backend_compile_duration" for e in _kernel_events(other))
    keys = {f.name.rsplit("-", 1)[-1] for f in _executables(cache)}
    assert len(keys) == 2 and first.exists()
