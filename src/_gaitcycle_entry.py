"""The ``gaitcycle`` script: ``--version`` and ``-h`` answered without importing JAX.

Importing anything inside the ``gaitcycle`` package runs ``gaitcycle/__init__``, which
sets JAX up (float64, devices, compilation cache) and so imports JAX: seconds on a cold
machine. This module lives outside the package so that ``gaitcycle --version`` needs only
``importlib.metadata``, and ``gaitcycle -h`` / ``gaitcycle CMD -h`` build the help from the
CLI modules alone (they import no engine code at module level). Every other call, and
any surprise on the fast path, goes to the real entry point ``gaitcycle.cli.main:main``.
"""

from __future__ import annotations

import sys



def _spawned_child() -> bool:
    """True in a process that multiprocessing spawned from this script: it reruns the script as
    ``__mp_main__`` before anything else (a local Dask worker of ``gaitcycle basin``)."""
    if "multiprocessing.spawn" not in sys.modules:
        return False
    f = sys._getframe(1)
    while f is not None:
        if f.f_globals.get("__name__") == "__mp_main__":
            return True
        f = f.f_back
    return False


if _spawned_child():
    # Ctrl-C reaches the whole process group; the CLI alone handles it (it stops the run at a
    # chunk boundary and closes the workers), so its workers ignore it from their first line on.
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)

_HELP = ("-h", "--help")
_VERSION = ("-V", "--version")


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("gaitcycle")
    except Exception:
        return "unknown"


class _NoEngine:
    """A meta-path finder that refuses JAX (and so any engine module) while the help is built."""

    @staticmethod
    def find_spec(name, path=None, target=None):
        if name.split(".")[0] in ("jax", "jaxlib", "numpy", "diffrax", "equinox"):
            raise ImportError(f"{name} is not loaded for the help")
        return None


def _help_without_engine(args: list[str]) -> int | None:
    """Print the help with the CLI modules loaded under an uninitialised ``gaitcycle``; None to fall back."""
    import importlib.util
    import types

    spec = importlib.util.find_spec("gaitcycle")
    if spec is None or not spec.submodule_search_locations:
        return None
    stub = types.ModuleType("gaitcycle")
    stub.__path__ = list(spec.submodule_search_locations)
    stub.__spec__ = spec
    stub.__file__ = spec.origin
    saved = dict(sys.modules)
    sys.modules["gaitcycle"] = stub
    sys.meta_path.insert(0, _NoEngine)
    try:
        from gaitcycle.cli.main import app  # an engine import at module level raises ImportError here
    except Exception:
        app = None
    finally:
        sys.meta_path.remove(_NoEngine)
    if app is not None:
        try:
            app(args, prog_name="gaitcycle", standalone_mode=True)
        except SystemExit as e:
            return e.code if isinstance(e.code, int) else 0
        except Exception:
            pass
    for name in set(sys.modules) - set(saved):  # undo, and take the ordinary path
        del sys.modules[name]
    sys.modules.update(saved)
    return None


def main() -> None:
    args = sys.argv[1:]
    if len(args) == 1 and args[0] in _VERSION:
        print(f"gaitcycle {_version()}")
        sys.exit(0)
    if (len(args) == 1 and args[0] in _HELP) or (len(args) == 2 and args[1] in _HELP and not args[0].startswith("-")):
        code = _help_without_engine(args)
        if code is not None:
            sys.exit(code)
    from gaitcycle.cli.main import main as real_main

    real_main()


if __name__ == "__main__":
    main()
