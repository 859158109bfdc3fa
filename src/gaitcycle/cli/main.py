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
    from .._config import lapack_tables_alone, relax_gc

    relax_gc()  # this process is the command's: tracing allocates, the default collector rescans the heap
    lapack_tables_alone()  # and jaxlib's LAPACK tables load without all of scipy.linalg
    from .app import app

    try:
        app()
    except SystemExit as done:
        code = done.code
    else:
        code = 0
    finally:
        _ignore_late_ctrl_c()
    _exit(code)


def _exit_status(code: object) -> int:
    """The status ``sys.exit(code)`` gives: None is 0, an int itself, anything else is printed
    and is 1."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


def _exit(code: object) -> None:
    """End the process with the command's status, without the interpreter's teardown.

    Once a command is over, Python's finalization (destroying every module and object, the
    XLA client and its compiled programs) took 0.4-0.5 s after the last exit handler of each
    call that computed. Ending without it, warm calls (min of 4, interleaved, 2 cores) went
    from 1.34 to 1.13 s (``cycle simplest --json``), 1.91 to 1.47 s (``gaits compass``),
    2.92 to 2.19 s (``report simplest``) (issue 17). So the exit handlers run (``atexit``: logging,
    matplotlib, the kernel builder's drain, multiprocessing), stdout and stderr are flushed,
    and the process ends with ``os._exit``. The interpreter's own way is kept where that could
    lose work or a result: a profiler or tracer is active (``python -m cProfile``, coverage),
    a thread that is not a daemon still runs, or the command used Dask or Zarr (their
    finalizers close workers and stores), and where JAX was never imported (nothing to win).
    """
    import threading

    if ("jax" not in sys.modules or sys.getprofile() is not None or sys.gettrace() is not None
            or any(m in sys.modules for m in ("distributed", "zarr"))):
        sys.exit(code)
    import atexit

    run_handlers = getattr(atexit, "_run_exitfuncs", None)  # CPython's; elsewhere the interpreter's own exit
    if run_handlers is None:
        sys.exit(code)
    run_handlers()
    if any(t.is_alive() and not t.daemon for t in threading.enumerate() if t is not threading.main_thread()):
        sys.exit(code)
    status = _exit_status(code)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (`| head`): what was written is all there is
            pass
    os._exit(status)


if __name__ == "__main__":
    main()
