"""Shared set-up of the test suite: one kernel cache for every process, and no compiled program
carried from one test module to the next.

The slow tier (``@pytest.mark.slow``, left out with ``-m 'not slow'``) is kept, and each slow test
earns its mark in its docstring: it says what it checks and what it checks that no fast case can
(another model, a larger count, a real subprocess, signal or kill, a second process, a paper's full
table). A slow test whose docstring cannot say that is covered by a fast one.
"""

import os

import pytest

os.environ.setdefault("GAITCYCLE_CACHE", os.path.join(os.path.dirname(__file__), "..", ".cache", "jax"))
# the suite's `gaitcycle` subprocesses run their commands themselves, never in a developer's
# running `gaitcycle serve` (tests/test_serve.py starts its own)
os.environ["GAITCYCLE_SERVE"] = "off"

import gaitcycle  # noqa: E402,F401  (float64 before any test builds arrays)
from gaitcycle._config import relax_gc  # noqa: E402

# the suite is a gaitcycle process: tracing allocates, and the default collector spent 12 % of a
# test file rescanning the heap (gaitcycle._config.relax_gc)
relax_gc()


@pytest.fixture(autouse=True, scope="module")
def _fresh_compiled_programs():
    """Each test module starts with no compiled program held in memory (they come back from the
    disk caches). The whole suite in one process once held thousands of executables, and XLA's
    CPU runtime aborted while serializing one of them for the persistent cache, in
    tests/test_vhc.py, after 25 minutes, on two fresh machines; the module alone passes."""
    yield
    from gaitcycle import _kernels

    _kernels.forget()
