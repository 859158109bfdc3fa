"""``gaitcycle serve``: a served call prints, writes and exits exactly as the same call run in its
own process; it is used only by callers of the same identity; Ctrl-C and bad input behave as
they do without it (issue 17's warm-call lever).

Each test runs the installed entry point in real subprocesses, against one server started for
the module with its own kernel cache. That a call was served, and not run by the caller after
a silent fall-back, is read from the server's log of the commands it ran.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ENTRY = "import sys; sys.argv[0] = 'gaitcycle'; from gaitcycle.cli.main import main; main()"


def _env(cache, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_") and k != "GAITCYCLE_SET_JAX_VARIABLES"}
    env.pop("GAITCYCLE_SERVE", None)  # the suite's own "off" (conftest)
    env.update(GAITCYCLE_CACHE=str(cache), **extra)
    return env


def _socket(cache) -> Path:
    """Where a client with this cache looks for its server (computed as a client computes it)."""
    code = "from gaitcycle.cli._client import socket_path; print(socket_path())"
    r = subprocess.run([sys.executable, "-c", code], env=_env(cache), capture_output=True, text=True, check=True)
    return Path(r.stdout.strip())


def _as_from_a_terminal() -> None:
    """SIGINT at its default in the child, as a terminal starts a command: a CI that runs the
    suite as a background job hands its children SIGINT ignored, and Ctrl-C would not reach them."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _call(argv, cache, cwd, **extra) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", ENTRY, *argv], cwd=cwd, env=_env(cache, **extra),
                          capture_output=True, timeout=600)


class _Server:
    def __init__(self, cache: Path, log: Path, *args: str):
        self.log = log
        self.proc = subprocess.Popen([sys.executable, "-c", ENTRY, "serve", *args], env=_env(cache),
                                     stdout=subprocess.DEVNULL, stderr=open(log, "wb"))
        deadline = time.monotonic() + 300
        while "ready" not in self.text():
            assert self.proc.poll() is None, f"the server exited: {self.text()}"
            assert time.monotonic() < deadline, "the server did not get ready in 300 s"
            time.sleep(0.2)

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def ran(self, argv) -> int:
        return self.text().count(f"`gaitcycle {' '.join(argv)}` exit")

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        return self.proc.wait(timeout=60)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    root = tmp_path_factory.mktemp("serve")
    cache = root / "cache"
    s = _Server(cache, root / "server.log")
    s.cache = cache
    assert _socket(cache).exists()
    yield s
    assert s.stop() == 0, s.text()
    assert not _socket(cache).exists(), "the server left its socket behind"


CASES = [
    ["cycle", "simplest", "--json"],
    ["cycle", "simplest", "--set", "slope=0.0105"],
    ["cycle", "nosuchmodel"],  # usage error: exit 2 and its message
    ["cycle", "simplest", "--max-iter", "0"],  # bad value
    ["models"],
    ["--version"],
    ["--help"],  # click writes help through the binary stream
    ["cycle", "--help"],
    [],  # the help, exit 2
    ["cycle", "simplest", "--json", "--nosuchoption"],  # a parse error, in JSON mode
]


@pytest.mark.parametrize("argv", CASES, ids=[" ".join(a) or "(none)" for a in CASES])
def test_a_served_call_prints_and_exits_as_it_does_in_its_own_process(server, tmp_path, argv):
    before = server.ran(argv)
    served = _call(argv, server.cache, tmp_path)
    assert server.ran(argv) == before + 1, f"not served: {server.text()}"
    own = _call(argv, server.cache, tmp_path, GAITCYCLE_SERVE="off")
    assert server.ran(argv) == before + 1, "GAITCYCLE_SERVE=off still used the server"
    assert (served.returncode, served.stdout, served.stderr) == (own.returncode, own.stdout, own.stderr)
    assert served.returncode in (0, 2)
    assert served.stdout or served.stderr
    assert b"Traceback" not in served.stderr


def test_a_served_command_writes_its_files_in_the_callers_directory(server, tmp_path):
    argv = ["simulate", "simplest", "--steps", "3", "--out", "walk.csv"]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    served = _call(argv, server.cache, tmp_path / "a")
    own = _call(argv, server.cache, tmp_path / "b", GAITCYCLE_SERVE="off")
    assert served.returncode == own.returncode == 0, served.stderr
    assert server.ran(argv) == 1
    assert (tmp_path / "a" / "walk.csv").read_bytes() == (tmp_path / "b" / "walk.csv").read_bytes()
    assert served.stdout == own.stdout


def test_a_caller_with_other_settings_runs_its_command_itself(server, tmp_path):
    """A setting that shapes results (here the number of CPU devices) is part of the identity."""
    argv = ["models", "--json"]
    r = _call(argv, server.cache, tmp_path, GAITCYCLE_CPU_DEVICES="1")
    assert r.returncode == 0, r.stderr
    assert server.ran(argv) == 0
    assert b'"simplest"' in r.stdout
    r = _call(argv, server.cache, tmp_path)
    assert r.returncode == 0 and server.ran(argv) == 1


LONG = ["orbit-diagram", "simplest", "--param", "slope", "--range", "0.009", "0.05", "--n", "400", "--transient", "400"]


def _start_served(server, argv, cwd) -> subprocess.Popen:
    """A caller of ``argv`` started, once the server is running its command (seconds of work)."""
    p = subprocess.Popen([sys.executable, "-c", ENTRY, *argv], cwd=cwd, env=_env(server.cache),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=_as_from_a_terminal)
    deadline = time.monotonic() + 120
    while f"running `gaitcycle {' '.join(argv)}`" not in server.text():
        assert p.poll() is None and time.monotonic() < deadline, "the command did not reach the server"
        time.sleep(0.2)
    return p


def test_ctrl_c_stops_a_served_command_with_its_own_message_and_the_server_goes_on(server, tmp_path):
    argv = LONG + ["--keep", "16"]
    p = _start_served(server, argv, tmp_path)
    time.sleep(2.0)  # under way there
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 130, (out, err)
    assert b"interrupted: `gaitcycle orbit-diagram` stopped by Ctrl-C" in err
    assert b"Traceback" not in err
    assert server.ran(argv) == 1
    assert f"`gaitcycle {' '.join(argv)}` exit 130" in server.text()
    after = _call(["--version"], server.cache, tmp_path)
    assert after.returncode == 0 and after.stdout.startswith(b"gaitcycle ")


def test_a_caller_that_finds_the_server_busy_runs_its_command_itself_and_only_there(server, tmp_path):
    """While the server runs a long command, a second call runs in its own process; its request,
    left in the server's queue, is never run there afterwards (it would run twice)."""
    p = _start_served(server, LONG + ["--keep", "8"], tmp_path)
    argv = ["cycle", "simplest", "--json", "--set", "slope=0.0101"]
    r = _call(argv, server.cache, tmp_path)
    assert r.returncode == 0 and b'"slope": 0.0101' in r.stdout, r.stderr
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=300)
    time.sleep(3.0)  # time for the server to take its queue after the long command
    assert server.ran(argv) == 0, server.text()


def test_a_second_server_of_the_same_identity_is_refused(server, tmp_path):
    r = _call(["serve"], server.cache, tmp_path)
    assert r.returncode == 2
    assert b"error: a `gaitcycle serve` for this installation and these settings is already running" in r.stderr


def test_bad_idle_value_is_a_usage_error(tmp_path):
    r = _call(["serve", "--idle", "-1"], tmp_path / "cache", tmp_path)
    assert r.returncode == 2
    assert b"error: --idle must be a positive number of minutes" in r.stderr


def test_the_server_stops_when_idle_and_removes_its_socket(tmp_path):
    cache = tmp_path / "cache"
    s = _Server(cache, tmp_path / "server.log", "--idle", "0.02")
    assert s.proc.wait(timeout=120) == 0
    assert "idle for 0.02 min, stopped after 0 commands" in s.text()
    assert not _socket(cache).exists()
    r = _call(["--version"], cache, tmp_path)  # no server: the caller runs it
    assert r.returncode == 0 and r.stdout.startswith(b"gaitcycle ")
