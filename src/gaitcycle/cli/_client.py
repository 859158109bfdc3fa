"""The client side of ``gaitcycle serve``: hand a command to a resident process, if one runs.

A call of the ``gaitcycle`` script spends most of a warm call importing JAX (about 1 s on a
2-core machine) and lowering the kernels it loads from disk. ``gaitcycle serve`` keeps one
process with all of that loaded; ``forward`` sends it the command (arguments, working
directory, whether stdout and stderr are terminals, the terminal's width) over a Unix
socket, writes what it prints, and returns its exit code. The command runs there exactly as
it would here: the same code, the same kernels, the same error boundary and exit codes.

A server is used only by a client with the same identity (``server_key``): this package's
sources and the libraries that shape results (``_fingerprint``), the same Python, and the
same settings (every ``GAITCYCLE_*``, ``JAX_*``, ``XLA_*``, ``EQX_*``, ``PYTHON*`` and thread
variable, and ``HOME``). Editing a source file or changing a setting makes the client run
the command itself, as it does when no server runs, when the server is busy with another
command (it answers within ``READY_S``) or when ``GAITCYCLE_SERVE=off``.

This module imports neither Typer nor JAX: it is what a served call costs besides the command.

Frames, both ways: one tag byte, a 4-byte big-endian length, the payload. Client to server:
``R`` the request (JSON), ``G`` go (sent only if ``K`` came within ``READY_S``: a command is
never run both by a server that answered late and by the client that gave up on it), ``I``
Ctrl-C. Server to client: ``K`` accepted, ``O`` and ``E`` bytes for stdout and stderr, ``X``
the exit code (JSON).
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import struct
import sys
from pathlib import Path

from .._config import cache_dir
from .._fingerprint import dependency_versions, engine_hash

READY_S = 0.5  # how long a client waits for the server to take its command before running it itself
_SETTINGS = ("GAITCYCLE_", "JAX_", "XLA_", "EQX_", "PYTHON", "OMP_", "MKL_", "OPENBLAS_", "TF_")
_HEADER = struct.Struct(">cI")
EXIT_FAILED, EXIT_INTERRUPTED = 1, 130  # common.EXIT_*: this module does not import Typer
TERMINAL = ("COLUMNS", "LINES", "TERM", "NO_COLOR", "FORCE_COLOR")  # the caller's, set for its command


def _settings() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k.startswith(_SETTINGS) and k != "GAITCYCLE_SERVE"}
    env["HOME"] = os.environ.get("HOME", "")
    return dict(sorted(env.items()))


def server_key() -> str:
    """What a client and a server must share for the server to run the client's commands."""
    ident = {"engine": engine_hash(), "libraries": dependency_versions(), "python": sys.executable,
             "version": sys.version, "settings": _settings()}
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


def _socket_dirs() -> tuple[Path, Path] | None:
    """The two places a server's socket may be: the kernel cache's ``serve`` directory, and one of
    this user's own under the temporary directory (for a cache path too long for a socket)."""
    root = cache_dir()
    if root is None or not hasattr(socket, "AF_UNIX"):
        return None
    tmp = os.environ.get("TMPDIR") or "/tmp"  # not ``tempfile``: importing it costs a call 30 ms
    return root / "serve", Path(tmp) / f"gaitcycle-{os.getuid()}"


def socket_path() -> Path | None:
    """Where the server for this identity listens (``_socket_dirs``); None when the cache is off
    or the platform has no Unix sockets."""
    dirs = _socket_dirs()
    if dirs is None:
        return None
    name = f"{server_key()[:24]}.sock"
    path = dirs[0] / name
    if len(os.fsencode(path)) < 90:  # a socket's path has at most 107 bytes; the server binds a longer name first
        return path
    return dirs[1] / name


def _any_server() -> bool:
    """Whether any server's socket exists: cheap, and checked first, so that a call with no
    server running never hashes the package's sources (``server_key``: about 70 ms)."""
    dirs = _socket_dirs()
    return dirs is not None and any(next(d.glob("*.sock"), None) is not None for d in dirs if d.is_dir())


def private_dir(path: Path) -> bool:
    """Whether ``path`` is a directory that only this user can enter (created so if missing):
    a server listens, and a client connects, only there."""
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = path.lstat()
    except OSError:
        return False
    import stat

    return stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & 0o077


def send(sock: socket.socket, tag: bytes, payload: bytes = b"") -> None:
    sock.sendall(_HEADER.pack(tag, len(payload)) + payload)


def _exactly(sock: socket.socket, n: int) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


def receive(sock: socket.socket) -> tuple[bytes, bytes] | None:
    """The next frame (tag, payload), or None when the other side closed the connection."""
    head = _exactly(sock, _HEADER.size)
    if head is None:
        return None
    tag, n = _HEADER.unpack(head)
    payload = _exactly(sock, n) if n else b""
    return None if payload is None else (tag, payload)


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def _serve_command(argv: list[str]) -> bool:
    """Whether the command is ``serve`` itself (never forwarded): its first word that is not an option."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first == "serve"


def forward(argv: list[str]) -> int | None:
    """Run ``gaitcycle argv`` in a running server; its exit code, or None when no server of this
    identity takes it (the caller then runs the command itself)."""
    if os.environ.get("GAITCYCLE_SERVE", "").strip().lower() in ("off", "0", "no", "false") or _serve_command(argv):
        return None
    if not _any_server():
        return None
    path = socket_path()
    if path is None or not path.exists() or not private_dir(path.parent):
        return None
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.settimeout(READY_S)
        sock.connect(os.fspath(path))
        request = {"argv": list(argv), "cwd": os.getcwd(), "tty": [_isatty(sys.stdout), _isatty(sys.stderr)],
                   "terminal": {k: os.environ[k] for k in TERMINAL if k in os.environ},
                   "key": server_key()}
        send(sock, b"R", json.dumps(request).encode())
        frame = receive(sock)
        if frame is None or frame[0] != b"K":  # another identity, or shutting down
            sock.close()
            return None
        send(sock, b"G")  # taken in time: the server runs it (one that answers too late finds us gone, and does not)
    except (OSError, ValueError):  # no server (a stale socket), busy, or too slow to answer: run it here
        sock.close()
        return None
    sock.settimeout(None)
    try:
        return _relay(sock)
    finally:
        sock.close()


def _relay(sock: socket.socket) -> int:
    """Write the server's output as it comes; Ctrl-C is passed on (the command stops as it would
    here, with its own message); a third Ctrl-C leaves at once."""
    interrupted = 0
    while True:
        try:
            try:
                frame = receive(sock)
            except OSError:
                frame = None
            if frame is None:
                print("error: the `gaitcycle serve` process running this command stopped before it ended",
                      file=sys.stderr)
                print("hint: run the command again (it runs here when no server answers), or set GAITCYCLE_SERVE=off",
                      file=sys.stderr)
                return EXIT_FAILED
            tag, payload = frame
            if tag == b"X":
                return int(json.loads(payload)["code"])
            try:
                _write(sys.stdout if tag == b"O" else sys.stderr, payload)
            except BrokenPipeError:  # our reader went away (`... | head`): as the command itself would, stop quietly
                _quiet_stdout()
                try:
                    send(sock, b"I")
                except OSError:
                    pass
                return 0
        except KeyboardInterrupt:  # passed on; a third Ctrl-C leaves without waiting for the command to stop
            if interrupted >= 2:
                return EXIT_INTERRUPTED
            interrupted += 1
            try:
                send(sock, b"I")
            except OSError:
                return EXIT_INTERRUPTED


def _write(stream, payload: bytes) -> None:
    raw = getattr(stream, "buffer", None)
    if raw is not None:
        raw.write(payload)
        raw.flush()
    else:
        stream.write(payload.decode("utf-8", "replace"))
        stream.flush()


def _quiet_stdout() -> None:
    """stdout onto /dev/null, so that the interpreter's last flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
