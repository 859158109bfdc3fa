"""Process-wide JAX settings: float64 and the persistent compilation cache.

Imported first by ``gaitcycle/__init__.py``. The cache directory is
``$GAITCYCLE_CACHE`` or ``~/.cache/gaitcycle/jax``; set ``GAITCYCLE_CACHE=off``
to disable it.
"""

import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)


def _enable_cache() -> None:
    where = os.environ.get("GAITCYCLE_CACHE", str(Path.home() / ".cache" / "gaitcycle" / "jax"))
    if where.lower() == "off":
        return
    try:
        Path(where).mkdir(parents=True, exist_ok=True)
    except OSError:  # read-only home: run without the cache rather than fail
        return
    jax.config.update("jax_compilation_cache_dir", where)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


_enable_cache()
