"""Kill ``gaitcycle basin`` with SIGKILL at random moments, resume each time: the same store, no chunk twice.

Each kill lands at a seeded random moment: during start-up, inside a chunk's computation
or its writes, between chunks, or after the last chunk (final discovery, consolidation).
After every kill the store must hold only whole chunks (a chunk marked done has all its
data), and the chunks that the next run computes (``chunks.log``, one line per chunk
written, with the writing process's pid) must all be chunks that were not done. At the
end the store equals an uninterrupted run's file for file, byte for byte (the log aside:
it records who did the work), and a rerun of the finished store computes nothing.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zarr

from gaitcycle.io.basin_store import LOG_NAME, chunk_log, open_basin

SLOPE = 0.009


def _cli(store, shape, chunk):
    return [
        sys.executable, "-m", "gaitcycle", "basin", "simplest", "--set", f"slope={SLOPE}",
        "--axes", "theta,theta_dot", "--range", "0.16,0.26,-0.26,-0.16", "--shape", f"{shape[0]},{shape[1]}",
        "--steps", "40", "--chunk", str(chunk), "--workers", "0", "--store", str(store), "--json",
    ]


def _env():
    # GAITCYCLE_CACHE (tests/conftest.py) is inherited: every run shares one kernel cache
    return {**os.environ, "PYTHONUNBUFFERED": "1", "GAITCYCLE_CPU_DEVICES": "1"}


def _done(store: Path) -> set:
    d = store / "chunk_done" / "c"
    if not d.exists():
        return set()
    return {tuple(int(s) for s in p.relative_to(d).parts) for p in d.rglob("*") if p.is_file() and not p.name.endswith(".partial")}


def _store_files(store: Path) -> dict:
    return {str(p.relative_to(store)): p.read_bytes() for p in sorted(store.rglob("*")) if p.is_file() and p.name != LOG_NAME}


def _check_whole_chunks(store: Path, done: set, block) -> None:
    """Every chunk marked done has every array written: no fill value left in it."""
    if not done:
        return
    g = zarr.open_group(str(store), mode="r", use_consolidated=False)
    label, end = np.asarray(g["label"][...]), np.asarray(g["end_state"][...])
    for i, j in done:
        sl = (slice(i * block[0], (i + 1) * block[0]), slice(j * block[1], (j + 1) * block[1]))
        assert np.all(label[sl] != -3), f"chunk {(i, j)} is marked done with labels missing"
        lab = label[sl]
        assert np.all(np.isfinite(end[sl][lab != -1])), f"chunk {(i, j)} is marked done with end states missing"


def _run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _kill_and_resume(tmp_path, kills: int, shape, chunk, seed):
    rng = np.random.default_rng(seed)
    ref, store = tmp_path / "ref.zarr", tmp_path / "killed.zarr"
    full = _run(_cli(ref, shape, chunk))
    block = (1, chunk) if chunk <= shape[1] else (chunk // shape[1], shape[1])
    total = -(-shape[0] // block[0]) * -(-shape[1] // block[1])
    assert full["chunks_computed"] == total
    t_chunks = full["timings_s"]["chunks"]
    t_chunk = t_chunks / total
    # Process start-up and gaits, measured warm: the reference run compiled the kernels (the
    # first test to run them in a fresh cache pays a compile of a minute under load), and
    # the killed runs find them on disk. A rerun of the finished reference computes nothing,
    # so its wall time is exactly the start-up a killed run goes through before its first chunk.
    t0 = time.perf_counter()
    assert _run(_cli(ref, shape, chunk))["chunks_computed"] == 0
    t_start = max(0.5, time.perf_counter() - t0)

    interrupted = 0
    for k in range(kills):
        before, n_log = _done(store), len(chunk_log(store))
        left = total - len(before)
        proc = subprocess.Popen(_cli(store, shape, chunk), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_env())
        t_begin = time.perf_counter()
        if k == kills - 1:  # the last kill: after the last chunk, in final discovery or consolidation
            target, delay = total, rng.uniform(0.0, 0.3)
        else:  # a random number of chunks on from here (none: in start-up or the first chunk), then part of one
            share = max(1, (left - 1) // (kills - k))
            extra = int(rng.integers(0, share))
            target = len(before) + extra
            delay = rng.uniform(0.0, t_start + t_chunk) if extra == 0 else rng.uniform(0.0, t_chunk)
        while len(_done(store)) < target and proc.poll() is None and time.perf_counter() - t_begin < 600:
            time.sleep(0.005)
        # then the delay, cut short when one more chunk finishes first: the kill lands inside
        # the chunk after the target (or in start-up / the first chunk), however the load moves
        # the timing, so a run cannot race to the end of the basin before it is killed
        t_kill = time.perf_counter() + delay
        while time.perf_counter() < t_kill and proc.poll() is None and (k == kills - 1 or len(_done(store)) <= target):
            time.sleep(0.005)
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            interrupted += 1
        proc.wait()
        after = _done(store)
        assert before <= after
        _check_whole_chunks(store, after, block)
        new = [idx for idx, _ in chunk_log(store)[n_log:]]
        assert not set(new) & before, f"kill {k}: finished chunks computed again: {sorted(set(new) & before)}"
        assert len(new) == len(set(new)), f"kill {k}: a chunk written twice in one run"
        assert set(new) <= after
    assert interrupted >= kills - 1, f"only {interrupted} of {kills} runs were killed before they finished"

    before, n_log = _done(store), len(chunk_log(store))
    resumed = _run(_cli(store, shape, chunk))
    new = [idx for idx, _ in chunk_log(store)[n_log:]]
    assert resumed["chunks_computed"] == total - len(before) == len(new)
    assert not set(new) & before
    log = [idx for idx, _ in chunk_log(store)]
    assert len(log) == len(set(log)), "a chunk was computed twice"
    assert len(log) >= total - kills  # a kill between a done flag and its log line loses only the line
    assert _done(store) == {tuple(int(v) for v in i) for i in np.ndindex(*(-(-s // b) for s, b in zip(shape, block)))}

    assert resumed["counts"] == full["counts"] and resumed["gaits"] == full["gaits"]
    assert resumed["label_counts"] == full["label_counts"] and resumed["strides"] == full["strides"]
    assert _store_files(store) == _store_files(ref)  # arrays, metadata and attributes, byte for byte
    assert open_basin(ref).load().identical(open_basin(store).load())
    # a rerun of a finished store computes nothing and changes nothing
    again = _run(_cli(store, shape, chunk))
    assert again["chunks_computed"] == 0 and len(chunk_log(store)) == len(log)
    assert _store_files(store) == _store_files(ref)
    return interrupted


def test_three_kills_resume_to_the_uninterrupted_store(tmp_path):
    _kill_and_resume(tmp_path, kills=3, shape=(6, 8), chunk=8, seed=3)


@pytest.mark.slow
def test_twenty_kills_resume_to_the_uninterrupted_store(tmp_path):
    """Twenty seeded SIGKILLs on a 24 x 24 grid in 48 chunks of 12 (two per row), then the uninterrupted store
    byte for byte. The fast case kills 3 times on 6 chunks of one whole row each: this one lands kills in
    many more places, and only here do chunks split a row."""
    _kill_and_resume(tmp_path, kills=20, shape=(24, 24), chunk=12, seed=20)
