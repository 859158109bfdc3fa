"""Preloaded into the local Dask nannies and workers that ``gaitcycle basin`` starts.

Ctrl-C in a terminal reaches every process of the foreground group, the workers too.
They leave it to the CLI, which stops the run at a chunk boundary and closes them, so a
Ctrl-C prints one line instead of a traceback and warnings from each worker. (Started
from the ``gaitcycle`` script, a worker ignores SIGINT from its first line on: see
``gaitcycle.cli.main``; this preload covers ``python -m gaitcycle`` too, once the worker runs.)
"""

import logging
import signal


def dask_setup(worker) -> None:
    from .._config import relax_gc

    relax_gc()  # the worker traces and compiles the basin's kernels
    # a worker's warnings while the CLI closes the cluster (cancelled tasks, a slow event loop) are noise;
    # a task's own errors still reach the CLI as exceptions
    logging.getLogger("distributed").setLevel(logging.ERROR)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread of the process
        pass
