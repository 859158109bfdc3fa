"""Compiled kernels kept on disk, so a warm process skips tracing as well as compiling.

JAX's persistent cache stores XLA executables, but tracing and lowering a diffrax
solve with events take seconds by themselves. ``disk_jit`` exports the lowered kernel
(``jax.export``) under a key made of the function's identity, the static arguments,
the argument shapes, the source of every module involved and the JAX version, and
reloads it in later processes. Any failure falls back to ordinary ``jax.jit``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import sys
from pathlib import Path
from collections.abc import Callable

import jax

from ._config import cache_dir

__all__ = ["Deferred", "disk_jit"]

_UNSTABLE_OK = tuple(
    "lapack_" + n + "_ffi"
    for n in ("dormqr", "dgeqrf", "dtrsm", "dgetrf", "dgesdd", "dgeev", "dorgqr", "dpotrf", "dsyevd", "dgesvd")
)
_memory: dict[str, Callable] = {}
_local: dict = {}
_source_hashes: dict[str, str] = {}


def _module_hash(mod_name: str) -> str:
    if mod_name not in _source_hashes:
        mod = sys.modules.get(mod_name)
        try:
            text = inspect.getsource(mod) if mod is not None else ""
        except (OSError, TypeError):
            text = ""
        _source_hashes[mod_name] = hashlib.sha256(text.encode()).hexdigest() if text else ""
    return _source_hashes[mod_name]


_ENGINE: list[str] = []


def _engine_hash() -> str:
    """Hash of every source file of the package, loaded or not, so that processes that
    imported different modules (CLI, tests, Dask workers) share their exported kernels."""
    if not _ENGINE:
        root = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
        _ENGINE.append(h.hexdigest())
    return _ENGINE[0]


class _NoKey(Exception):
    pass


@dataclasses.dataclass(frozen=True)
class Deferred:
    """A static argument built only when the kernel is traced; ``key`` stands for it in the
    disk key. Lets a warm process skip imports (diffrax) that only tracing needs."""

    key: str
    build: Callable


def _built(static: tuple) -> tuple:
    return tuple(s.build() if isinstance(s, Deferred) else s for s in static)


def _describe(obj) -> str:
    """Stable text for a static argument: dataclass fields recursively, functions by source."""
    if isinstance(obj, Deferred):
        return f"Deferred({obj.key})"
    if callable(obj) and hasattr(obj, "__code__"):
        h = _module_hash(obj.__module__)
        if not h or obj.__name__ == "<lambda>" or "<locals>" in obj.__qualname__:
            raise _NoKey  # no stable identity across processes
        return f"{obj.__module__}.{obj.__qualname__}:{h}"
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        inner = ",".join(f"{f.name}={_describe(getattr(obj, f.name))}" for f in dataclasses.fields(obj))
        return f"{type(obj).__module__}.{type(obj).__qualname__}({inner})"
    if isinstance(obj, (tuple, list)):
        return "(" + ",".join(_describe(o) for o in obj) + ")"
    if isinstance(obj, dict):
        return "{" + ",".join(f"{k!r}:{_describe(v)}" for k, v in sorted(obj.items())) + "}"
    if isinstance(obj, (int, float, str, bool, type(None))):
        return repr(obj)
    raise _NoKey


def _static_key(static) -> str | None:
    try:
        return _describe(tuple(static))
    except _NoKey:
        return None


def disk_jit(fn: Callable, static: tuple, args: tuple):
    """``fn(*static, *args)`` compiled once per static key; ``args`` are pytrees of arrays.

    ``fn`` must return a flat tuple of arrays.
    """
    flat, tree = jax.tree.flatten(args)
    specs = [jax.ShapeDtypeStruct(a.shape, a.dtype) for a in map(jax.numpy.asarray, flat)]
    skey = _static_key(static)
    key = None
    if skey is not None:
        raw = "\n".join(
            [f"{fn.__module__}.{fn.__qualname__}", skey, str(tree), str(specs), jax.__version__, _engine_hash()]
        )
        key = hashlib.sha256(raw.encode()).hexdigest()[:32]
    if key is not None and key in _memory:
        return _memory[key](*flat)
    if key is None:  # no stable identity: an in-process cache keyed on the objects themselves
        key_local = (fn, static, tree, tuple(map(str, specs)))
        call = _local.get(key_local)
        if call is None:
            call = _local[key_local] = jax.jit(
                lambda *leaves: tuple(fn(*_built(static), *jax.tree.unflatten(tree, leaves)))
            )
        return call(*flat)

    def flat_fn(*leaves):
        return tuple(fn(*_built(static), *jax.tree.unflatten(tree, leaves)))

    call = _load_or_export(key, flat_fn, specs) or jax.jit(flat_fn)
    _memory[key] = call
    return call(*flat)


def _load_or_export(key, flat_fn, specs):
    from jax import export

    root = cache_dir()
    if root is None:
        return None
    path = root / "export" / f"{key}.bin"
    try:
        if path.exists():
            exp = export.deserialize(bytearray(path.read_bytes()))
        else:
            checks = [export.DisabledSafetyCheck.custom_call(n) for n in _UNSTABLE_OK]
            exp = export.export(jax.jit(flat_fn), disabled_checks=checks)(*specs)
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_bytes(exp.serialize())
            tmp.replace(path)
        return jax.jit(exp.call)
    except Exception:  # no flatbuffers, host callbacks, read-only disk: plain jit still works
        return None
