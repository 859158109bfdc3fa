"""What identifies this installation, read without importing JAX: the package's sources and
the versions of the libraries that shape its results.

Used as part of every key that lets one process reuse another's work: the exported kernels
on disk (``_kernels``) and the resident server of ``gaitcycle serve`` (``cli/_client``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

# The libraries that shape a kernel besides JAX: the integrators' (diffrax, equinox, ...)
# and SymPy's, whose printed code is the walkers' equations of motion (``mechanics.symbolic``).
DEPENDENCIES = ("jax", "jaxlib", "diffrax", "equinox", "optimistix", "lineax", "sympy")
_ENGINE: list[str] = []
_VERSIONS: list[str] = []


def engine_hash() -> str:
    """Hash of every source file of the package, loaded or not, so that processes that
    imported different modules (CLI, tests, Dask workers) agree."""
    if not _ENGINE:
        root = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
        _ENGINE.append(h.hexdigest())
    return _ENGINE[0]


def dependency_versions() -> str:
    """The installed versions of ``DEPENDENCIES``, read from the package metadata (nothing is
    imported)."""
    if not _VERSIONS:
        from importlib.metadata import PackageNotFoundError, version

        def one(name):
            try:
                return f"{name}={version(name)}"
            except PackageNotFoundError:
                return f"{name}=none"

        _VERSIONS.append(",".join(one(n) for n in DEPENDENCIES))
    return _VERSIONS[0]
