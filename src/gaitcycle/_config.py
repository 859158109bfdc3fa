"""Process-wide JAX settings: float64, CPU devices and the persistent compilation cache.

Imported first by ``gaitcycle/__init__.py``. The cache directory is
``$GAITCYCLE_CACHE`` or ``~/.cache/gaitcycle/jax``; set ``GAITCYCLE_CACHE=off``
to disable it. The host is split into one JAX CPU device per core (``$GAITCYCLE_CPU_DEVICES``
to choose the number), so that ``stride_batch(..., devices=None)`` can run a batch on all
cores; everything else runs on the first device as before. If JAX was already in use
when gaitcycle was imported, its devices are left as they are.
"""

import os
from pathlib import Path

# Equinox runtime checks as NaNs, not host callbacks: callbacks make compiled kernels
# impossible to cache on disk, and every numerical failure is a status in our results.
os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)


def _split_host() -> None:
    try:
        n = int(os.environ.get("GAITCYCLE_CPU_DEVICES", os.cpu_count() or 1))
    except ValueError:
        n = 1
    if n > 1 and jax.config.jax_num_cpu_devices == -1 and "host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        try:
            jax.config.update("jax_num_cpu_devices", n)
        except RuntimeError:  # JAX already ran something: keep its devices
            pass


_split_host()


def cache_dir() -> Path | None:
    """Where compiled and exported kernels are kept (None when disabled)."""
    where = os.environ.get("GAITCYCLE_CACHE", str(Path.home() / ".cache" / "gaitcycle" / "jax"))
    return None if where.lower() == "off" else Path(where)


def _enable_cache() -> None:
    where = cache_dir()
    if where is None:
        return
    try:
        Path(where).mkdir(parents=True, exist_ok=True)
    except OSError:  # read-only home: run without the cache rather than fail
        return
    jax.config.update("jax_compilation_cache_dir", str(where))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


_enable_cache()
