"""Compiled kernels kept on disk, so a warm process skips tracing as well as compiling.

JAX's persistent cache stores XLA executables, but tracing and lowering a diffrax
solve with events take seconds by themselves. ``disk_jit`` exports the lowered kernel
(``jax.export``) under a key made of the function's identity, the static arguments,
the argument shapes, the source of every module involved and the versions of JAX and of the libraries
that shape a kernel (diffrax, equinox, SymPy, ...), and
reloads it in later processes; the executable compiled from it is kept beside it (``exec/``,
keyed by the host too) and read back without lowering or compiling anything. Any failure falls
back to ordinary ``jax.jit``.

A static argument that is an equinox Module keeps its static fields in the key, while its
pytree leaves (an integrator's ``rtol``, ``atol`` and ``t_max``) are passed to the kernel as
runtime values: one compiled kernel serves every tolerance (issue 17).
"""

from __future__ import annotations

import atexit
import collections
import concurrent.futures
import contextlib
import dataclasses
import functools
import hashlib
import inspect
import os
import sys
import threading
import warnings
import zlib
from collections.abc import Callable

import jax

from ._config import cache_dir, load_lapack_tables
from ._files import write_atomic
from ._fingerprint import dependency_versions, engine_hash

__all__ = ["Deferred", "KernelCacheWarning", "disk_jit", "forget", "held", "keeps_on_disk", "prefetch"]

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


class _NoKey(Exception):
    """No stable description; ``args[0]`` (if any) says which object and why."""


class KernelCacheWarning(UserWarning):
    """A compiled kernel cannot be kept on disk (it is compiled again in every process)."""


_WARNED: set[str] = set()


@dataclasses.dataclass(frozen=True)
class Deferred:
    """A static argument built only when the kernel is traced; ``key`` stands for it in the
    disk key. Lets a warm process skip imports (diffrax) that only tracing needs.

    ``leaves``: the built object's pytree leaves, known without building it (an equinox
    Module's defaults, :meth:`module`); they are runtime values, as a Module's are (``_lift``),
    so the deferred default and the same object passed explicitly run the same program."""

    key: str
    build: Callable
    leaves: tuple = ()

    @classmethod
    def module(cls, module_cls: type) -> Deferred:
        """``module_cls()`` deferred, with the defaults of its leaf (non-static) fields as leaves."""
        fields = [f for f in dataclasses.fields(module_cls) if not f.metadata.get("static", False)]
        if any(f.default is dataclasses.MISSING for f in fields):
            raise TypeError(f"Deferred.module: {module_cls.__qualname__} has a leaf field without a plain default")
        return cls(f"{module_cls.__module__}.{module_cls.__qualname__}()", module_cls, tuple(f.default for f in fields))


def _built(static: tuple) -> tuple:
    return tuple(s.build() if isinstance(s, Deferred) else s for s in static)


def _name(obj) -> str:
    return f"{getattr(obj, '__module__', '?')}.{getattr(obj, '__qualname__', type(obj).__qualname__)}"


def _code_digest(code) -> str:
    """Hash of a code object: its bytecode, constants (nested code included), names and place.

    Two lambdas on one source line differ here. Written out field by field, not with
    ``marshal.dumps``: marshal marks an object by its reference count (``FLAG_REF``), so the
    same function gave other bytes when its module was compiled from source than when it was
    loaded from the bytecode cache, and a kernel keyed on a closure (the torso biped's
    controller) was traced and exported again on the first call after the cache was written."""
    import types

    def const(k) -> str:
        if isinstance(k, types.CodeType):
            return "code:" + _code_digest(k)
        if isinstance(k, tuple):
            return "(" + ",".join(const(v) for v in k) + ")"
        if isinstance(k, frozenset):  # its order follows string hashing, which varies by process
            return "frozenset(" + ",".join(sorted(const(v) for v in k)) + ")"
        return f"{type(k).__name__}:{k!r}"

    parts = [code.co_code.hex(), code.co_qualname, str(code.co_firstlineno), str(code.co_flags),
             str((code.co_argcount, code.co_posonlyargcount, code.co_kwonlyargcount)),
             repr(code.co_names), repr(code.co_varnames), repr(code.co_freevars), repr(code.co_cellvars),
             *(const(k) for k in code.co_consts)]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


def _describe_function(obj, depth: int) -> str:
    """A module-level function by module, name and the module's source; a lambda or a closure
    (``<locals>``) also by its code and the descriptions of its closure cells and defaults,
    so that two closures of one factory over different values get different keys."""
    h = _module_hash(obj.__module__)
    if not h:
        raise _NoKey(f"{_name(obj)}: the source of module {obj.__module__!r} is not available "
                     "(the module is not in sys.modules or has no source file)")
    text = f"{obj.__module__}.{obj.__qualname__}:{h}"
    if obj.__name__ != "<lambda>" and "<locals>" not in obj.__qualname__:
        return text
    code = obj.__code__
    parts = [text, _code_digest(code)]
    for name, cell in zip(code.co_freevars, obj.__closure__ or ()):
        try:
            value = cell.cell_contents
        except ValueError:
            raise _NoKey(f"{_name(obj)}: its closure variable {name!r} is not yet assigned") from None
        try:
            parts.append(f"{name}={_describe(value, depth + 1)}")
        except _NoKey as e:
            why = f" ({e.args[0]})" if e.args else ""
            raise _NoKey(f"{_name(obj)}: its closure variable {name!r} = {type(value).__name__} has no stable "
                         f"description{why}") from None
    if obj.__defaults__:
        parts.append("defaults=" + _describe(tuple(obj.__defaults__), depth + 1))
    if obj.__kwdefaults__:
        parts.append("kwdefaults=" + _describe(dict(obj.__kwdefaults__), depth + 1))
    return "|".join(parts)


def _describe_array(obj) -> str:
    import numpy as np

    try:
        a = np.asarray(obj)
    except Exception:  # a tracer, or an object numpy cannot read
        raise _NoKey(f"an array-like {type(obj).__name__} that numpy cannot read") from None
    if a.dtype == object:
        raise _NoKey(f"an object array {type(obj).__name__}")
    a = np.ascontiguousarray(a)
    return f"array({a.dtype.str},{a.shape},{hashlib.sha256(a.tobytes()).hexdigest()[:16]})"


def _describe(obj, depth: int = 0) -> str:
    """Stable text for a static argument: dataclass fields recursively, functions by source
    (closures also by their cells' values), arrays by dtype, shape and bytes."""
    if depth > 50:
        raise _NoKey("nested too deeply (a cycle?)")
    if isinstance(obj, Deferred):
        return f"Deferred({obj.key})"
    if inspect.ismethod(obj):  # the function and the object it is bound to
        return f"method({_describe(obj.__func__, depth + 1)},{_describe(obj.__self__, depth + 1)})"
    if isinstance(obj, functools.partial):
        return (f"partial({_describe(obj.func, depth + 1)},{_describe(tuple(obj.args), depth + 1)},"
                f"{_describe(dict(obj.keywords), depth + 1)})")
    if inspect.isfunction(obj):
        return _describe_function(obj, depth)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        inner = ",".join(f"{f.name}={_describe(getattr(obj, f.name), depth + 1)}" for f in dataclasses.fields(obj))
        return f"{type(obj).__module__}.{type(obj).__qualname__}({inner})"
    if isinstance(obj, (tuple, list)):
        return "(" + ",".join(_describe(o, depth + 1) for o in obj) + ")"
    if isinstance(obj, dict):
        return "{" + ",".join(f"{k!r}:{_describe(v, depth + 1)}" for k, v in sorted(obj.items())) + "}"
    if isinstance(obj, (int, float, str, bool, complex, type(None))):
        return repr(obj)
    if isinstance(obj, type):
        return f"type({obj.__module__}.{obj.__qualname__})"
    if hasattr(obj, "__array__") and hasattr(obj, "shape") and hasattr(obj, "dtype"):
        return _describe_array(obj)
    raise _NoKey(f"a {type(obj).__module__}.{type(obj).__qualname__} (not a function, dataclass, array or number)")


def _static_key(static, fn=None) -> str | None:
    """The description of ``static``, or None (with a one-time ``KernelCacheWarning``) when a
    part of it has no stable identity across processes."""
    try:
        return _describe(tuple(static))
    except _NoKey as e:
        why = e.args[0] if e.args else "an argument has no stable description"
        if why not in _WARNED:
            _WARNED.add(why)
            kernel = f"kernel {_name(fn)}" if fn is not None else "a kernel"
            warnings.warn(f"gaitcycle: {kernel} cannot be cached on disk and is compiled again in each process: {why}. "
                          "Use module-level functions, or closures over numbers, strings, tuples and arrays.",
                          KernelCacheWarning, stacklevel=4)
        return None


def keeps_on_disk(static: tuple, args: tuple) -> bool:
    """Whether ``disk_jit`` can keep this kernel on disk: every static part has a stable
    description and every argument leaf is an array or a number (no warning either way)."""
    try:
        _describe(tuple(static))
    except _NoKey:
        return False
    return all(hasattr(a, "shape") and hasattr(a, "dtype") or isinstance(a, (int, float)) and not isinstance(a, bool)
               for a in jax.tree.leaves(args))


def _lift(static: tuple) -> tuple[tuple, list]:
    """``static`` with each equinox Module's pytree leaves taken out, and those leaves.

    The Module's skeleton (its leaves replaced by None; its static fields kept) stays static
    and in the key; the leaves become kernel arguments, so their values never recompile."""
    import equinox as eqx

    skeletons, lifted = [], []
    for s in static:
        if isinstance(s, Deferred) and s.leaves:
            skeletons.append(s)
            lifted.append(tuple(s.leaves))
        elif isinstance(s, eqx.Module) and jax.tree.leaves(s):
            leaves, skel = eqx.partition(s, lambda _: True)
            skeletons.append(skel)
            lifted.append(leaves)
        else:
            skeletons.append(s)
            lifted.append(None)
    return tuple(skeletons), lifted


def _combined(skeletons: tuple, lifted: list) -> tuple:
    """The static arguments (Deferreds already built) rebuilt with their (traced) leaves:
    ``_lift``'s inverse."""
    import equinox as eqx

    out = []
    for sk, lv in zip(skeletons, lifted):
        if lv is None:
            out.append(sk)
        elif isinstance(lv, tuple):  # a Deferred's leaves, into the object it built
            out.append(jax.tree.unflatten(jax.tree.structure(sk), lv))
        else:
            out.append(eqx.combine(lv, sk))
    return tuple(out)


def _uncommitted(a):
    """A JAX array committed to a device (``jax.device_put``, or a result of ``stride_batch``
    over several devices) as its values, which a kernel places as it places any other
    argument. ``jax.jit`` specializes its program to the placement of its arguments, so the
    same kernel called once with a fresh array and once with a committed one compiled again,
    and the second program differs from the first by its sharding annotation, so the
    persistent cache missed too: 30 s of ``reproduce fridman``'s cold run went to compiling the
    torso biped's gait kernel twice."""
    try:
        committed = isinstance(a, jax.Array) and not isinstance(a, jax.core.Tracer) and a.committed
    except AttributeError:
        committed = False
    if not committed:
        return a
    import numpy as np

    return np.asarray(a)


def _spec(a) -> jax.ShapeDtypeStruct:
    """Shape and dtype of a kernel argument, read without running anything: ``jnp.asarray``
    on a numpy array, or on a Python number (an iteration limit, a tolerance), runs a small
    program of its own (a warm command traced, lowered and fetched it from JAX's cache). A
    number's dtype is JAX's for it (``jnp.result_type``: float64, int64, bool)."""
    if hasattr(a, "shape") and hasattr(a, "dtype"):
        return jax.ShapeDtypeStruct(a.shape, a.dtype)
    import numpy as np

    return jax.ShapeDtypeStruct(np.shape(a), jax.numpy.result_type(a))


def _keyed(fn: Callable, static: tuple, args: tuple, warn: bool = True):
    """``(key, flat, flat_fn, specs)`` for ``fn(*static, *args)``: the disk key (None when a
    static part has no stable description), the flat argument leaves, the kernel on them and
    their shapes and dtypes."""
    static, lifted = _lift(tuple(static))
    flat, tree = jax.tree.flatten((lifted, tuple(args)))
    flat = [_uncommitted(a) for a in flat]
    specs = [_spec(a) for a in flat]
    flat_fn = functools.partial(_flat_call, fn, static, tree)
    try:
        skey = _static_key(static, fn) if warn else _describe(tuple(static))
    except _NoKey:
        skey = None
    if skey is None:
        return None, flat, flat_fn, specs
    raw = "\n".join(
        [f"{fn.__module__}.{fn.__qualname__}", skey, str(tree), str(specs), jax.__version__, dependency_versions(), engine_hash()]
    )
    return hashlib.sha256(raw.encode()).hexdigest()[:32], flat, flat_fn, specs


def disk_jit(fn: Callable, static: tuple, args: tuple):
    """``fn(*static, *args)`` compiled once per static key; ``args`` are pytrees of arrays.

    ``fn`` must return a flat tuple of arrays. The leaves of a static equinox Module (an
    integrator's tolerances) are runtime values (``_lift``). A kernel that ``prefetch`` is
    building is waited for, not built twice.
    """
    load_lapack_tables()  # before anything lowers or reads back a program with a linear solve
    key, flat, flat_fn, specs = _keyed(fn, static, args)
    if key is None:  # no stable identity: an in-process cache keyed on the objects themselves
        key_local = (fn, flat_fn.args[1], flat_fn.args[2], tuple(map(str, specs)))
        call = _local.get(key_local)
        if call is None:
            call = _local[key_local] = jax.jit(flat_fn)
        return call(*flat)
    call = _memory.get(key)
    if call is None:
        call = _prefetched(key)
    if call is None:
        call = _load_or_export(key, flat_fn, specs) or jax.jit(flat_fn)
    _memory[key] = call
    return call(*flat)


# -- compiling the next kernels on the second core --------------------------------------------------

_pending: dict[str, concurrent.futures.Future] = {}
_queue: collections.deque = collections.deque()  # builds asked for and not started, in the order asked
_ready = threading.Condition()
_worker: threading.Thread | None = None


def prefetch(fn: Callable, static: tuple, args: tuple) -> None:
    """Start building ``disk_jit(fn, static, args)``'s kernel on a background thread.

    Only the shapes and dtypes of ``args`` count (numpy placeholders will do). Tracing holds
    Python's lock, but XLA compiles without it: a computation that knows its next kernels
    asks for them first, and they compile on the second core while it traces and compiles
    its first one (issue 17). The later ``disk_jit`` call of the same kernel takes the
    build: it builds the kernel itself if the build has not started, else it builds the
    other builds still waiting while it waits for its own. A build that failed is done
    again by that call, in the caller's thread, so its error is raised where it belongs; a
    prefetch itself never raises. The compiled program is the one ``disk_jit`` would build
    (the same key, module and options). Nothing is started on one core, for a kernel
    without a disk key, for one already held or asked for, or with ``GAITCYCLE_PREFETCH=off``
    in the environment.
    """
    global _worker
    load_lapack_tables()  # here, before the worker thread exists (it bypasses the import locks)
    if _cores() < 2 or os.environ.get("GAITCYCLE_PREFETCH", "").strip().lower() == "off":
        return
    try:
        key, _, flat_fn, specs = _keyed(fn, static, args, warn=False)
    except Exception:  # a hint only: the computation itself meets (and reports) what is wrong
        return
    if key is None or key in _memory or key in _pending:
        return
    job: concurrent.futures.Future = concurrent.futures.Future()
    _pending[key] = job
    with _ready:
        _queue.append((job, key, flat_fn, specs))
        _ready.notify()
    if _worker is None:  # a daemon: the interpreter's exit waits for the build under way alone (_drain)
        _worker = threading.Thread(target=_build_jobs, name="gaitcycle-prefetch", daemon=True)
        _worker.start()


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))  # the cores this process may run on, not the host's
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def _next_job(wait: bool):
    """The oldest build asked for and not started (marked running), or None: at once when
    ``wait`` is false, else when ``_drain`` stops the worker."""
    with _ready:
        while True:
            while _queue:
                item = _queue.popleft()
                if item[0] is None or item[0].set_running_or_notify_cancel():
                    return item
            if not wait:
                return None
            _ready.wait()


def _build(item) -> None:
    job, key, flat_fn, specs = item
    try:
        job.set_result(_load_or_export(key, flat_fn, specs) or jax.jit(flat_fn).lower(*specs).compile())
    except BaseException as e:  # done again, and raised, by the caller's own disk_jit
        job.set_exception(e)


def _build_jobs() -> None:
    while (item := _next_job(wait=True))[0] is not None:
        _build(item)


def _prefetched(key: str):
    """The program ``prefetch`` built for ``key``, or None where it was not asked for, its
    build had not started (the caller builds it now) or failed. While the worker builds it,
    the caller builds the other waiting builds, then waits."""
    job = _pending.pop(key, None)
    if job is None or job.cancel():
        return None
    while not job.done() and (item := _next_job(wait=False)) is not None:
        _build(item)
    try:
        return job.result()
    except KeyboardInterrupt:  # the caller's own Ctrl-C, while it waited
        raise
    except BaseException:
        return None


def _drop_pending() -> list:
    """Forget every build asked for: the queued ones are cancelled; returns those under way."""
    jobs = list(_pending.values())
    _pending.clear()
    return [job for job in jobs if not job.cancel()]


@atexit.register
def _drain() -> None:
    """At exit: builds not yet started are dropped; the one under way is waited for (XLA must
    not be torn down under it)."""
    _drop_pending()
    if _worker is not None and _worker.is_alive():
        with _ready:
            _queue.append((None, None, None, None))
            _ready.notify()
        _worker.join()


def _after_fork() -> None:  # a forked child has no worker thread: its queue and pending builds are its parent's
    global _worker, _ready
    _worker, _ready = None, threading.Condition()
    _queue.clear()
    _pending.clear()


os.register_at_fork(after_in_child=_after_fork)


def forget() -> None:
    """Drop every compiled program this process holds (kernels come back from the disk caches).
    A process that runs for long (the test suite, ``gaitcycle serve``) calls it now and then:
    the whole suite in one process once held thousands of executables, and XLA's CPU runtime
    aborted while serializing one of them for the persistent cache."""
    import gc

    concurrent.futures.wait(_drop_pending())  # JAX's caches are not cleared under a compile; its result is dropped
    _memory.clear()
    _local.clear()
    jax.clear_caches()
    gc.collect()


def held() -> int:
    """How many kernels ``disk_jit`` holds in memory."""
    return len(_memory) + len(_local)


def _flat_call(fn, static, tree, *leaves):
    """``fn`` on the static arguments (rebuilt with their lifted leaves) and the arguments."""
    lifted, args = jax.tree.unflatten(tree, leaves)
    return tuple(fn(*_combined(_built(static), lifted), *args))


def _load_or_export(key, flat_fn, specs):
    """The kernel for ``key``, compiled: its executable read from disk, or else its export (read
    from disk, or made and stored now) compiled, and the executable stored for the next process.
    None where there is no cache or anything fails (the caller compiles ``flat_fn`` itself).

    A warm process that reloaded only the export paid for lowering its call (a new module
    around the exported one), hashing that module for JAX's persistent cache and reading the
    executable back: 0.28 s for the simplest walker's gait kernel, 4.8 s for the twelve
    kernels of four warm commands; the executables alone read back in 0.16 s and 3.0 s (issue
    17). They are keyed by the host as well (``_host_key``): an executable holds machine code
    for this backend, device count and instruction set.
    """
    from jax import export

    root = cache_dir()
    if root is None:
        return None
    exe_path = root / "exec" / f"{key}-{_host_key()}.bin"
    call = _read_executable(exe_path)
    if call is not None:
        return call
    path = root / "export" / f"{key}.bin"
    try:
        if path.exists():
            exp = export.deserialize(bytearray(path.read_bytes()))
        else:
            checks = [export.DisabledSafetyCheck.custom_call(n) for n in _UNSTABLE_OK]
            exp = export.export(jax.jit(flat_fn), disabled_checks=checks)(*specs)
            write_atomic(path, exp.serialize())
        hits = _cache_hits()
        compiled = jax.jit(_named(exp.call, key)).lower(*specs).compile()
    except Exception:  # no flatbuffers, host callbacks, read-only disk: plain jit still works
        return None
    if _cache_hits() == hits:  # compiled here, not read from JAX's cache (see _cache_hits)
        _write_executable(exe_path, compiled, exp)
    return compiled


def _named(call: Callable, key: str) -> Callable:
    """``call`` under a name made of ``key``: the name of the program's module, which JAX's
    persistent cache key hashes. A new key (another source of gaitcycle, another version of a
    library) is then a miss in JAX's cache too, even where the program is the same, and the
    executable compiled here is stored; under one name for all, JAX's cache handed back the
    program compiled for the old key, which is not stored again (``_cache_hits``), and the
    kernel was never read as an executable. The name changes no instruction: same bits."""

    def kernel(*leaves):
        return call(*leaves)

    kernel.__name__ = kernel.__qualname__ = f"gaitcycle_{key}"
    return kernel


_CACHE_HIT = "/jax/compilation_cache/cache_hits"
_hits = threading.local()


def _count_hit(event: str, **kwargs) -> None:
    if event == _CACHE_HIT:
        _hits.n = getattr(_hits, "n", 0) + 1


@functools.cache
def _listening() -> None:
    jax.monitoring.register_event_listener(_count_hit)


def _cache_hits() -> int:
    """How many programs this thread has read from JAX's persistent cache so far.

    An executable that JAX's cache read back is not serialized again: it has lost its machine
    code, and the copy called a function that is not there (``NOT_FOUND: Function ... not
    found``). So only an executable compiled in this process is stored; a kernel whose
    program JAX's cache already held under its name (``_named``: its executable was lost) is
    read from there. JAX records the hit in the thread that compiles, so a prefetch on the
    other thread does not count here."""
    _listening()
    return getattr(_hits, "n", 0)


def _write_executable(path, compiled, exp) -> None:
    """Store ``compiled`` (a ``jax.stages.Compiled`` of ``exp``) at ``path``, with the devices it
    runs on (one, read back onto the same one: ``deserialize_and_load`` would load it on every
    device) and whether it may call LAPACK.

    The only custom calls an export holds are JAX's stable ones and ``_UNSTABLE_OK`` (the
    export checks it); on the CPU, jaxlib's LAPACK kernels are the ones whose handlers must be
    registered before they run. Lowering a program registers them; an executable read back
    was never lowered, and called an unset handler (a segmentation fault), so
    ``_read_executable`` registers them first. Compressed (zlib, level 1): an executable is
    about 8 times its compressed size, and decompressing takes some 3 % of reading it back. A
    kernel that cannot be serialized, or a disk that cannot be written, only loses the next
    process its speed."""
    import pickle

    from jax.experimental import serialize_executable

    try:
        lapack = b"lapack_" in exp.mlir_module_serialized  # the targets' names are plain strings in the bytecode
        if lapack and not _lapack_ready():
            return
        devices = [d.id for d in compiled.runtime_executable().local_devices()]
        if len(devices) != 1:  # a kernel is one device's program (stride_batch splits a batch over devices itself)
            return
        data = pickle.dumps((devices, bool(lapack), *serialize_executable.serialize(compiled)))
        write_atomic(path, zlib.compress(data, 1))
    except Exception:
        pass


@functools.cache
def _lapack_ready() -> bool:
    """Whether jaxlib's LAPACK handlers are registered (what ``jax.export``'s own call does before
    it lowers); False where this JAX has no such function, and then no executable that calls
    LAPACK is stored or read."""
    try:
        from jax._src.lax import linalg

        linalg.initialize_lapack()
    except Exception:
        return False
    return True


def _read_executable(path):
    """The kernel stored at ``path`` by ``_write_executable``, or None (none there, unreadable,
    or its LAPACK handlers cannot be set up). The cache directory is trusted as JAX's own
    persistent cache is: what it holds is loaded and run."""
    import pickle

    from jax.experimental import serialize_executable

    try:
        data = path.read_bytes()
    except OSError:
        return None
    try:
        ids, lapack, payload, in_tree, out_tree = pickle.loads(zlib.decompress(data))
        if lapack and not _lapack_ready():
            return None
        by_id = {d.id: d for d in jax.devices()}
        return serialize_executable.deserialize_and_load(
            payload, in_tree, out_tree, execution_devices=[by_id[i] for i in ids])
    except Exception:
        return None


@functools.cache
def _host_key() -> str:
    """What a compiled executable depends on beyond its program: the backend and its
    version, the devices, XLA's flags (the instruction set and the fusion emitters chosen,
    ``_config.cpu_isa`` and ``_config.cpu_emitters_flag``) and the
    processor's own features."""
    import platform

    devices = jax.devices()
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line for line in f if line.startswith(("flags", "Features"))), "")
    except OSError:
        cpu = platform.processor()
    raw = "\n".join([
        jax.__version__, dependency_versions(), devices[0].platform, devices[0].client.platform_version,
        str(len(devices)), str(jax.process_count()), os.environ.get("XLA_FLAGS", ""),
        platform.machine(), " ".join(sorted(cpu.split())),
    ])
    return hashlib.sha256(raw.encode()).hexdigest()[:16]
