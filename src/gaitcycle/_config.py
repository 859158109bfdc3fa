"""Process-wide JAX settings: float64, CPU devices and the persistent compilation cache.

Imported first by ``gaitcycle/__init__.py``, so before any engine module, and without
importing JAX: JAX reads its settings from the environment when it is imported, so they
are put there (``JAX_ENABLE_X64``, ``JAX_NUM_CPU_DEVICES``, ``JAX_COMPILATION_CACHE_DIR``,
``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS``, ``JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES``),
and whoever imports JAX first (an engine module on the first computation, or the user)
gets them. If JAX was imported before gaitcycle, the same settings are applied with
``jax.config.update``. Child processes inherit the variables (and ``GAITCYCLE_SET_JAX_VARIABLES``,
which names them, so that a child that imports gaitcycle recomputes them from its own
``GAITCYCLE_*`` variables).

- float64 always (``JAX_ENABLE_X64=1``, whatever it was).
- The host is split into one JAX CPU device per core (``$GAITCYCLE_CPU_DEVICES`` to choose
  the number), so that ``stride_batch(..., devices=None)`` can run a batch on all cores;
  everything else runs on the first device. Left alone if the number of devices is already
  chosen (``JAX_NUM_CPU_DEVICES``, ``XLA_FLAGS=--xla_force_host_platform_device_count``) or
  JAX already ran something.
- The cache directory is ``$GAITCYCLE_CACHE`` or ``~/.cache/gaitcycle/jax``; set
  ``GAITCYCLE_CACHE=off`` to disable it (then the JAX variables are left as they are).
- On x86-64, XLA's CPU code is built for the AVX instruction set at most
  (``XLA_FLAGS=--xla_cpu_max_isa=AVX``, added to the user's flags): same inputs, same bits
  in any batch size (tested); with no FMA left, other x86-64 machines should agree too (not
  checked on a second machine). With FMA instructions (AVX2 and later),
  LLVM contracts ``a*b + c`` in a fusion's vectorized loop but not in its scalar remainder,
  so a state's last bits depended on how many lanes ran beside it (the compass gait on an
  AVX2 machine: 43 of 64 strides differed by up to 1e-14 between 12 lanes and 1024) and on
  the machine. The cost, measured on a 2-core AVX2 machine: 5 % (simplest walker) and 8-12 %
  (compass gait) per batched stride. ``GAITCYCLE_CPU_ISA=native`` leaves XLA's choice (the
  machine's newest), any other value is passed as ``--xla_cpu_max_isa``; a
  ``--xla_cpu_max_isa`` already in ``XLA_FLAGS`` is the user's and is kept.
- XLA's CPU fusions are emitted by its older (elemental IR) emitters,
  ``--xla_cpu_use_fusion_emitters=false``, added the same way: the newer MLIR emitters
  took 1.3-2x as long to compile the same kernels, for the same bits in every result
  (issue 17; measured on a 2-core AVX-512 machine, jaxlib 0.10.2: the compass gait's
  ``find_gait`` kernel 5.2-5.8 s -> 2.7-3.5 s, its batch kernel 4.0-4.4 s -> 2.1-2.8 s,
  the torso biped's 9.5 s -> 7.0 s; ``benchmarks/RESULTS.md``, session 14). An unknown
  flag in ``XLA_FLAGS`` aborts the process, so it is added only for the jaxlib series
  this was checked on (``_EMITTER_FLAG_JAXLIB``, read from jaxlib's ``version.py``
  without importing it). ``GAITCYCLE_CPU_EMITTERS=xla`` leaves XLA's choice, and a
  ``--xla_cpu_use_fusion_emitters`` of the user's is kept.

XLA reads its flags when JAX first starts a computation: a process that computed with JAX
before importing gaitcycle keeps its own.
"""

import os
import platform
import sys
from pathlib import Path

# Equinox runtime checks as NaNs, not host callbacks: callbacks make compiled kernels
# impossible to cache on disk, and every numerical failure is a status in our results.
os.environ.setdefault("EQX_ON_ERROR", "nan")


def relax_gc() -> None:
    """Collect cyclic garbage less often, in a process that is gaitcycle's own: a CLI command
    (``gaitcycle.cli.main``, ``gaitcycle serve`` included), a Dask worker of ``basin``, the test
    suite. Never applied on import: a library does not choose its host's collector.

    Tracing and lowering a kernel allocate millions of short-lived objects. With Python's
    default thresholds (700, 10, 10) the collector then runs a full collection over the
    whole heap (JAX's, jaxlib's and equinox's objects: hundreds of MB in a test worker) every
    few hundred thousand allocations. Thresholds (50 000, 20, 100) still collect young cycles
    every 50 000 allocations, and make full collections rare; ``_kernels.forget`` collects
    in full when it drops the compiled programs. Measured on a 2-core machine (issue 17):
    the collector took 4.8 s of the 39 s of ``tests/test_stride.py``'s fast tier with the
    defaults and 0.45 s of 33 s with these; 0.18 s of a 2.2 s warm ``cycle simplest``,
    0.31 s of a cold one, and 0.07 s with these; peak memory the same within 2 %.
    """
    import gc

    gc.set_threshold(50_000, 20, 100)


_LAPACK_TABLES = {"alone": False, "done": False}


def lapack_tables_alone() -> None:
    """Let this process load SciPy's two Cython BLAS/LAPACK modules by themselves (see
    ``load_lapack_tables``), in a process that is gaitcycle's own: a CLI command. Never applied
    on import: it leaves ``scipy.linalg`` without its ``cython_blas`` attribute until the
    package is imported, which a library must not do to its host."""
    _LAPACK_TABLES["alone"] = True


def load_lapack_tables() -> None:
    """Load ``scipy.linalg.cython_blas`` and ``scipy.linalg.cython_lapack`` without the
    ``scipy.linalg`` package, once, where ``lapack_tables_alone`` allowed it.

    jaxlib takes its LAPACK kernels' function pointers from these two modules (jaxlib's
    ``_lapack.initialize``, called by every program with a linear solve, and by ``_kernels``
    before it reads such a program back). Importing them by name runs ``scipy/linalg/
    __init__.py`` first, which imports most of SciPy's linear algebra (and, through SciPy's
    array-API shim, ``numpy.f2py``): 0.20-0.23 s on a 2-core machine, against 0.02-0.03 s for
    the two extension modules alone (issue 17: a warm command runs in about 1.5 s). Once they
    are in ``sys.modules``, jaxlib's import finds them there. A later ``import scipy.linalg``
    works as usual; only the attribute ``scipy.linalg.cython_blas`` is missing (``from
    scipy.linalg import cython_blas`` still finds the module).

    This bypasses the import system's locks, so it runs before any other thread can import:
    ``_kernels.disk_jit`` and ``_kernels.prefetch`` call it first, on the thread that starts
    the prefetch worker, and each module enters ``sys.modules`` only once it is whole (a
    module seen half-made by jaxlib's import on another thread had no ``__pyx_capi__``).
    Anything unexpected (another layout of SciPy, a module that fails to load) leaves the
    ordinary import to jaxlib."""
    if _LAPACK_TABLES["done"] or not _LAPACK_TABLES["alone"]:
        return
    _LAPACK_TABLES["done"] = True
    if "scipy.linalg" in sys.modules:
        return
    import importlib.machinery
    import importlib.util

    try:
        spec = importlib.util.find_spec("scipy")
        folder = Path(next(iter(spec.submodule_search_locations))) / "linalg"
        for name in ("cython_blas", "cython_lapack"):
            full = f"scipy.linalg.{name}"
            if full in sys.modules:
                continue
            path = next(folder / (name + s) for s in importlib.machinery.EXTENSION_SUFFIXES if (folder / (name + s)).exists())
            mod_spec = importlib.util.spec_from_file_location(full, path)
            module = importlib.util.module_from_spec(mod_spec)
            mod_spec.loader.exec_module(module)
            sys.modules[full] = module
    except Exception:  # jaxlib imports them the ordinary way
        pass


def cache_dir() -> Path | None:
    """Where compiled and exported kernels are kept (None when disabled)."""
    where = os.environ.get("GAITCYCLE_CACHE", str(Path.home() / ".cache" / "gaitcycle" / "jax"))
    return None if where.lower() == "off" else Path(where)


def _cpu_devices() -> int | None:
    """How many CPU devices to split the host into, or None to leave JAX's choice."""
    if "JAX_NUM_CPU_DEVICES" in os.environ or "host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return None
    try:
        n = int(os.environ.get("GAITCYCLE_CPU_DEVICES", os.cpu_count() or 1))
    except ValueError:
        n = 1
    return n if n > 1 else None


_ISA_DEFAULT = "AVX"
# the XLA flags this package added to XLA_FLAGS (space-separated); a child process inherits
# both, and takes them out before choosing again from its own GAITCYCLE_CPU_* variables
_ADDED_FLAGS_MARK = "GAITCYCLE_ADDED_XLA_FLAG"
# [from, to) jaxlib (major, minor) series whose XLA knows --xla_cpu_use_fusion_emitters and
# gives the same bits with it (the suite's same-bits and literature tests ran on 0.10.2)
_EMITTER_FLAG_JAXLIB = ((0, 10), (0, 11))


def cpu_isa() -> str | None:
    """The ``--xla_cpu_max_isa`` value gaitcycle asks for, or None to leave XLA's choice
    (not an x86-64 machine, ``GAITCYCLE_CPU_ISA=native``, or the user's own flag)."""
    if "xla_cpu_max_isa" in os.environ.get("XLA_FLAGS", ""):
        return None
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    isa = os.environ.get("GAITCYCLE_CPU_ISA", _ISA_DEFAULT).strip()
    return None if isa.lower() == "native" or not isa else isa


def _jaxlib_version() -> tuple[int, ...] | None:
    """jaxlib's (major, minor, patch), read from its ``version.py`` without importing it
    (XLA's flags must be in the environment before); None if it cannot be read."""
    import importlib.util
    import re

    try:
        spec = importlib.util.find_spec("jaxlib")
        if spec is None or spec.origin is None:
            return None
        text = Path(spec.origin).with_name("version.py").read_text(encoding="utf-8")
    except (OSError, ImportError, ValueError):
        return None
    m = re.search(r'^_version\s*=\s*"(\d+)\.(\d+)\.(\d+)', text, re.MULTILINE)
    return tuple(int(g) for g in m.groups()) if m else None


def cpu_emitters_flag() -> str | None:
    """``--xla_cpu_use_fusion_emitters=false`` where gaitcycle asks for XLA's older fusion
    emitters (faster to compile, the same bits), or None: ``GAITCYCLE_CPU_EMITTERS=xla``,
    the user's own flag, or a jaxlib outside ``_EMITTER_FLAG_JAXLIB`` (whose XLA may not
    know the flag: an unknown flag aborts the process)."""
    if "xla_cpu_use_fusion_emitters" in os.environ.get("XLA_FLAGS", ""):
        return None
    if os.environ.get("GAITCYCLE_CPU_EMITTERS", "legacy").strip().lower() == "xla":
        return None
    version = _jaxlib_version()
    lo, hi = _EMITTER_FLAG_JAXLIB
    if version is None or not lo <= version[:2] < hi:
        return None
    return "--xla_cpu_use_fusion_emitters=false"


def _forget_inherited_flags() -> None:
    added = os.environ.pop(_ADDED_FLAGS_MARK, "").split()
    if added:
        flags = os.environ.get("XLA_FLAGS", "").split()
        kept = [f for f in flags if f not in added]
        if kept:
            os.environ["XLA_FLAGS"] = " ".join(kept)
        else:
            os.environ.pop("XLA_FLAGS", None)


def _add_xla_flags() -> None:
    isa = cpu_isa()
    added = [f"--xla_cpu_max_isa={isa}"] if isa is not None else []
    emitters = cpu_emitters_flag()
    if emitters is not None:
        added.append(emitters)
    if added:
        os.environ["XLA_FLAGS"] = " ".join([*os.environ.get("XLA_FLAGS", "").split(), *added])
        os.environ[_ADDED_FLAGS_MARK] = " ".join(added)


def _cache_settings() -> dict[str, object]:
    """The persistent-cache settings (config name -> value); none when disabled or not writable."""
    where = cache_dir()
    if where is None:
        return {}
    try:
        where.mkdir(parents=True, exist_ok=True)
    except OSError:  # read-only home: run without the cache rather than fail
        return {}
    return {"jax_compilation_cache_dir": str(where), "jax_persistent_cache_min_compile_time_secs": 0.0,
            "jax_persistent_cache_min_entry_size_bytes": -1}


def settings() -> dict[str, object]:
    """JAX config name -> value that gaitcycle runs with (``jax.config.<name>`` reads them back)."""
    out: dict[str, object] = {"jax_enable_x64": True}
    n = _cpu_devices()
    if n is not None:
        out["jax_num_cpu_devices"] = n
    out.update(_cache_settings())
    return out


# The JAX variables gaitcycle itself put in the environment. A child process inherits them
# with this list, and recomputes them from its own GAITCYCLE_* variables instead of taking
# them for the user's choice (GAITCYCLE_CPU_DEVICES=1 or GAITCYCLE_CACHE=off in a child of
# a gaitcycle process still count).
_MARK = "GAITCYCLE_SET_JAX_VARIABLES"


def _forget_inherited() -> set[str]:
    """Drop the JAX variables a gaitcycle parent process put in the environment; their names."""
    names = set(os.environ.pop(_MARK, "").split())
    for var in names:
        os.environ.pop(var, None)
    return names


def _to_environment(values: dict[str, object]) -> None:
    for name, value in values.items():
        os.environ[name.upper()] = "1" if value is True else str(value)
    os.environ[_MARK] = " ".join(name.upper() for name in values)


def _to_running_jax(values: dict[str, object], inherited: set[str]) -> None:
    """Apply ``values`` to an imported JAX. A setting JAX took from a variable that a
    gaitcycle parent process set (``inherited``: JAX was imported before gaitcycle in a
    child of a gaitcycle process, so it read the parent's choice) is set again from this
    process's own ``GAITCYCLE_*`` variables: one CPU device where the parent split the host,
    no persistent cache where this process has ``GAITCYCLE_CACHE=off``."""
    import jax

    values = dict(values)
    if "JAX_NUM_CPU_DEVICES" in inherited and "jax_num_cpu_devices" not in values and \
            "host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        values["jax_num_cpu_devices"] = 1
    if "JAX_COMPILATION_CACHE_DIR" in inherited and "jax_compilation_cache_dir" not in values:
        values["jax_compilation_cache_dir"] = None
    for name, value in values.items():
        if name == "jax_num_cpu_devices" and jax.config.jax_num_cpu_devices != -1 and name.upper() not in inherited:
            continue  # the user chose already
        try:
            jax.config.update(name, value)
        except RuntimeError:  # JAX already ran something: keep its devices
            pass


def _apply() -> None:
    _forget_inherited_flags()
    _add_xla_flags()
    inherited = _forget_inherited()
    values = settings()
    if "jax" in sys.modules:
        _to_running_jax(values, inherited)
    else:
        _to_environment(values)


_apply()
