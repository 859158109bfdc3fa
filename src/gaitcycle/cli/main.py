"""``gaitcycle``'s entry point (the installed script runs ``main``).

``main`` hands the call to a running ``gaitcycle serve`` of this installation and settings
when there is one (``cli/_client``: the same command, run by a process that has JAX and
its kernels loaded), else runs the Typer app (``cli/app``) in this process. Nothing here
imports Typer, JAX or a command until one of the two is chosen. ``app`` is importable from
here as before (``from gaitcycle.cli.main import app``).
"""

from __future__ import annotations

import os
import sys


def _spawned_from_script() -> bool:
    """True in a process that multiprocessing spawned from the ``gaitcycle`` script (a local Dask
    worker of ``gaitcycle basin``): it reruns the script as ``__mp_main__``, whose first line
    imports this module, before anything else."""
    if "multiprocessing.spawn" not in sys.modules:
        return False
    from multiprocessing import process

    if not getattr(process.current_process(), "_inheriting", False):  # set only while a child prepares its main
        return False
    main = sys.modules.get("__mp_main__")
    return os.path.basename(getattr(main, "__file__", None) or "").startswith("gaitcycle")


if _spawned_from_script():
    # Ctrl-C reaches the whole process group; the CLI alone handles it (it stops the run at a
    # chunk boundary and closes the workers), so its workers ignore it from here on. Under
    # ``python -m gaitcycle`` multiprocessing does not rerun the main module; the workers'
    # preload (``cli/_dask_worker``) does the same once they run.
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def __getattr__(name: str):
    if name in ("app", "COMMAND_MODULES"):  # the Typer app, built on first use
        from . import app as _app

        return getattr(_app, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _ignore_late_ctrl_c() -> None:
    """The command is over and its exit code chosen: a Ctrl-C while the interpreter winds down
    (Dask's and Zarr's finalizers) would only print a traceback."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def main() -> None:
    from ._client import forward

    code = forward(sys.argv[1:])
    if code is not None:  # a running `gaitcycle serve` ran it
        sys.exit(code)
    from .._config import relax_gc

    relax_gc()  # this process is the command's: tracing allocates, the default collector rescans the heap
    from .app import app

    try:
        app()
    finally:
        _ignore_late_ctrl_c()


if __name__ == "__main__":
    main()
