"""Preloaded into the local Dask workers that ``gaitcycle basin`` starts.

Ctrl-C in a terminal reaches every process of the foreground group, the workers too.
They leave it to the CLI, which stops the run at a chunk boundary and closes them, so a
Ctrl-C prints one line instead of a traceback from each worker.
"""

import signal


def dask_setup(worker) -> None:
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread of the process: leave the default
        pass
