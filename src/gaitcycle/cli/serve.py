"""``serve``: one resident process that runs the ``gaitcycle`` commands of this installation.

A warm call of the script (its kernels on disk) spends most of its time importing JAX and
the engine and lowering those kernels again; the command itself takes milliseconds
(``benchmarks/RESULTS.md``). While ``gaitcycle serve`` runs, every ``gaitcycle`` call of
the same installation and settings is handed to it (``cli/_client``) and runs there, in
its main thread, one at a time, with the caller's arguments and working directory; what it
prints goes back to the caller's terminal, with the exit code. The command's code, kernels,
error boundary and exit codes are the ones it has in its own process; what differs is only
where it runs. Ctrl-C in the caller's terminal stops the command as it would stop it there.

What the server keeps between commands: imported modules and compiled kernels (that is its
purpose). What it resets for each: the working directory, ``sys.argv``, the standard
streams, the warning filters (a warning shown by one command is shown again by the next)
and the CLI's own state. Output written by child processes straight to the terminal's file
descriptors (a Dask worker's log) appears in the server's terminal, not the caller's.
"""

from __future__ import annotations

import io
import json
import os
import socket
import sys
import threading
import time
import warnings
from typing import Annotated

import typer

from . import _client
from .common import CliError, STATE

_IDLE_MIN = 30.0
_HELD_MAX = 48  # compiled kernels kept in memory between commands before they are dropped (_kernels.forget)


class _Bytes(io.RawIOBase):
    """The binary side of a ``_Stream`` (``sys.stdout.buffer``: click writes there)."""

    def __init__(self, conn: socket.socket, tag: bytes, lock: threading.Lock):
        self._conn, self._tag, self._lock = conn, tag, lock

    def writable(self) -> bool:
        return True

    def write(self, b) -> int:
        data = bytes(b)
        if data:
            with self._lock:
                _client.send(self._conn, self._tag, data)
        return len(data)


class _Stream(io.TextIOBase):
    """A text stream whose writes go to the caller as ``O`` or ``E`` frames."""

    def __init__(self, conn: socket.socket, tag: bytes, tty: bool, lock: threading.Lock):
        self._conn, self._tag, self._tty, self._lock = conn, tag, tty, lock
        self.buffer = _Bytes(conn, tag, lock)

    def writable(self) -> bool:
        return True

    def isatty(self) -> bool:
        return self._tty

    @property
    def encoding(self) -> str:
        return "utf-8"

    def write(self, s: str) -> int:
        return self.buffer.write(s.encode("utf-8", "replace")) and len(s)


class _Request:
    """One command's connection: Ctrl-C (an ``I`` frame) or the caller leaving interrupts it.

    The interrupt is SIGINT in the server's main thread (``_thread.interrupt_main``), so the
    command stops as Ctrl-C stops it in its own process. Python raises the KeyboardInterrupt
    wherever the main thread is, and one raised inside a finalizer is only printed and
    dropped; so while Ctrl-C means KeyboardInterrupt (no command's own handler is set) it is
    raised again each second until the CLI's boundary has taken it (``STATE.interrupted``).
    A command with its own handler (``basin`` stops at a chunk boundary) gets one per Ctrl-C."""

    def __init__(self, conn: socket.socket):
        self.conn, self.lock, self.running = conn, threading.Lock(), True
        self._watcher = threading.Thread(target=self._watch, daemon=True)

    def start(self) -> None:
        self._watcher.start()

    def _interrupt(self) -> None:
        import _thread

        with self.lock:
            if self.running and not STATE.interrupted:
                _thread.interrupt_main()

    def _watch(self) -> None:
        import select
        import signal

        stop = False  # asked for, or the caller is gone
        gone = False
        while True:
            with self.lock:
                if not self.running:
                    return
            if gone:
                time.sleep(1.0)
            elif select.select([self.conn], [], [], 1.0)[0]:
                try:
                    frame = _client.receive(self.conn)
                except OSError:
                    frame = None
                gone = frame is None
                if gone or frame[0] == b"I":
                    stop = True
                    self._interrupt()
                continue
            if stop and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
                self._interrupt()

    def finish(self, code: int) -> None:
        with self.lock:
            self.running = False
        try:
            _client.send(self.conn, b"X", json.dumps({"code": int(code)}).encode())
        except OSError:
            pass
        try:
            self.conn.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._watcher.join(timeout=5)
        self.conn.close()


def _unraisable(u) -> None:
    """A caller's Ctrl-C that landed in a finalizer or a gc callback (XLA's) is dropped there by
    Python; ``_Request`` raises it again, so its "Exception ignored" report is noise. Any other
    unraisable exception is reported as usual."""
    if isinstance(u.exc_value, KeyboardInterrupt):
        return
    sys.__unraisablehook__(u)


def _run(app, request: dict, conn: socket.socket) -> int:
    """``gaitcycle *argv`` in this process, as the caller would have run it in its own."""
    import signal

    lock = threading.Lock()
    saved = sys.stdout, sys.stderr, sys.argv, os.getcwd(), signal.getsignal(signal.SIGINT), sys.unraisablehook
    terminal = {k: os.environ.get(k) for k in _client.TERMINAL}
    state = dict(vars(STATE))
    try:
        sys.stdout = _Stream(conn, b"O", bool(request["tty"][0]), lock)
        sys.stderr = _Stream(conn, b"E", bool(request["tty"][1]), lock)
        try:
            os.chdir(request["cwd"])
        except OSError as e:  # the caller's directory is gone, or not readable by the server
            print(f"error: cannot run in the directory {request['cwd']!r}: {e.strerror or e}", file=sys.stderr)
            print("hint: run it again from an existing directory, or with GAITCYCLE_SERVE=off", file=sys.stderr)
            return _client.EXIT_FAILED
        for k in terminal:
            os.environ.pop(k, None)
        os.environ.update({k: str(v) for k, v in request.get("terminal", {}).items() if k in terminal})
        sys.argv = ["gaitcycle", *request["argv"]]
        sys.unraisablehook = _unraisable
        STATE.interrupted = False
        with warnings.catch_warnings():  # entering it also re-arms every "shown once" warning
            return app(args=list(request["argv"]), prog_name="gaitcycle", standalone_mode=False)
    finally:
        sys.stdout, sys.stderr, sys.argv = saved[:3]
        sys.unraisablehook = saved[5]
        os.chdir(saved[3])
        if saved[4] is not None:
            signal.signal(signal.SIGINT, saved[4])  # a command's own Ctrl-C handler (basin's) ends with it
        for k, v in terminal.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        for k, v in state.items():
            setattr(STATE, k, v)


def _warm_up() -> None:
    """What the commands need first: JAX with its CPU devices, the engine and the libraries the
    commands load on demand (each one's import is paid here once, not by a caller)."""
    import importlib

    import jax
    import jax.numpy as jnp

    for name in ("diffrax", "optimistix", "lineax", "gaitcycle.models", "gaitcycle.maps", "gaitcycle.cycles",
                 "gaitcycle.families"):
        importlib.import_module(name)
    from ..plot._mpl import pyplot

    pyplot()  # the backend chosen as every figure command chooses it
    jnp.zeros(1).block_until_ready()
    jax.devices()


def _listen(path) -> socket.socket:
    """A socket bound at ``path``, refused while another server of this identity answers there."""
    if path.parent.name == "serve":  # the cache's own directory for it: made private if it is not
        path.parent.mkdir(parents=True, exist_ok=True)
        os.chmod(path.parent, 0o700)
    if not _client.private_dir(path.parent):  # only this user may hand commands to the server
        raise CliError(f"the directory for the server's socket, {path.parent}, is not this user's alone",
                       "remove it, or set GAITCYCLE_CACHE to a directory of your own")
    if path.exists():
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        probe.settimeout(1.0)
        try:
            probe.connect(os.fspath(path))
        except OSError:
            pass  # a stale socket, left by a server that was killed
        else:
            raise CliError("a `gaitcycle serve` for this installation and these settings is already running",
                           "stop it first (Ctrl-C in its terminal), or use that one")
        finally:
            probe.close()
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp")
    tmp.unlink(missing_ok=True)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.bind(os.fspath(tmp))
    sock.listen(16)
    os.replace(tmp, path)  # in one step: a client sees no socket, or a listening one
    return sock


def serve(idle_s: float) -> int:
    """Run commands handed over by ``gaitcycle`` calls until idle for ``idle_s`` or Ctrl-C."""
    from .app import app

    path = _client.socket_path()
    if path is None:
        raise CliError("serve needs the kernel cache and a platform with Unix sockets",
                       "unset GAITCYCLE_CACHE=off")
    import signal

    # a caller's Ctrl-C arrives as SIGINT (``_Request``); a server started in the background of a
    # script inherits SIGINT ignored, and would then never stop a command
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sock = _listen(path)
    ino = path.stat().st_ino
    key = _client.server_key()
    err = sys.stderr
    try:
        _warm_up()
        print(f"gaitcycle serve: ready; `gaitcycle` calls of this installation and settings run here "
                 f"(stops after {idle_s / 60:g} min idle, or Ctrl-C)", file=err, flush=True)
        sock.settimeout(idle_s)
        served = 0
        while True:
            try:
                conn, _ = sock.accept()
            except TimeoutError:
                print(f"gaitcycle serve: idle for {idle_s / 60:g} min, stopped after {served} commands", file=err)
                return 0
            _, argv = _serve_one(app, conn, key)
            _bounded_memory()
            served += argv is not None
    except KeyboardInterrupt:
        print("gaitcycle serve: stopped by Ctrl-C", file=err)
        return 0
    finally:
        sock.close()
        try:
            if path.stat().st_ino == ino:  # still ours (not a newer server's)
                path.unlink()
        except OSError:
            pass


def _bounded_memory() -> None:
    from .. import _kernels

    if _kernels.held() > _HELD_MAX:
        _kernels.forget()


def _serve_one(app, conn: socket.socket, key: str) -> tuple[int, list[str] | None]:
    conn.settimeout(_client.READY_S * 4)
    try:
        frame = _client.receive(conn)
        request = json.loads(frame[1]) if frame is not None and frame[0] == b"R" else None
        if request is None or request.get("key") != key:  # not a caller of this identity: it runs the command itself
            conn.close()
            return 0, None
        _client.send(conn, b"K")
        go = _client.receive(conn)
        if go is None or go[0] != b"G":  # the caller gave up waiting and runs the command itself
            conn.close()
            return 0, None
    except (OSError, ValueError):  # the caller gave up waiting (it runs the command itself)
        conn.close()
        return 0, None
    conn.settimeout(None)
    print(f"gaitcycle serve: running `gaitcycle {' '.join(request['argv'])}`", file=sys.stderr, flush=True)
    req = _Request(conn)
    req.start()
    code = _client.EXIT_FAILED
    try:
        code = _run(app, request, conn)
    except KeyboardInterrupt:  # a Ctrl-C that arrived just as the command ended
        code = _client.EXIT_INTERRUPTED
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else _client.EXIT_FAILED
    except Exception as e:  # past the command's own boundary (its caller gone mid-report): the server goes on
        print(f"gaitcycle serve: `gaitcycle {' '.join(request['argv'])}` failed outside the command: "
              f"{type(e).__name__}: {e}", file=sys.stderr, flush=True)
    finally:
        try:  # logged before the caller has its exit code: whoever reads the log after the call finds it
            print(f"gaitcycle serve: `gaitcycle {' '.join(request['argv'])}` exit {code}", file=sys.stderr, flush=True)
            req.finish(code)
        except KeyboardInterrupt:
            req.finish(code)
    return code, list(request["argv"])


def serve_cmd(
    idle: Annotated[float, typer.Option("--idle", help="Minutes without a command after which the server stops.")] = _IDLE_MIN,
):
    """Keep one process with JAX and the compiled kernels loaded, and run every `gaitcycle` call here.

    While it runs, each `gaitcycle` command of this installation and these settings (the
    same sources, libraries, Python and GAITCYCLE_/JAX_/XLA_ variables) is handed to it and
    answers without the start-up time: the same code and kernels, the same output and exit
    codes, in the caller's working directory and terminal. A caller whose identity differs,
    or that finds the server busy, runs its command itself. GAITCYCLE_SERVE=off makes a
    caller never use it. Stops after --idle minutes without a command, or on Ctrl-C (exit 0).
    """
    if not (idle > 0 and idle == idle):
        raise CliError(f"--idle must be a positive number of minutes, got {idle!r}", "e.g. --idle 30")
    raise typer.Exit(serve(idle * 60.0))


def register(app: typer.Typer) -> None:
    app.command("serve")(serve_cmd)
