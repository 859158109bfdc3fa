"""No work at import: the package, the help, the version and the model list load no JAX (nor
numpy), and the process-wide settings (float64, the persistent compilation cache) still hold
for every computation, whoever imports JAX first. Each case runs in a fresh interpreter; what
is loaded is read from its ``sys.modules``, never from timings."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

ENGINE = ("jax", "jaxlib", "numpy", "equinox", "diffrax", "scipy")


def _run(code: str, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """``python -c code args`` without the JAX variables this process's own gaitcycle import set."""
    clean = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300,
                          env={**clean, **(env or {})})


def _cli_in_process(*argv: str, env: dict | None = None, modules=ENGINE) -> tuple[int, str, list[str]]:
    """Run the installed script's entry point ``gaitcycle.cli.main:main`` in a fresh interpreter;
    its exit code, stdout, and which of ``modules`` it loaded (printed on stderr at exit)."""
    probe = (
        "import atexit, json, sys\n"
        f"atexit.register(lambda: print(json.dumps([m for m in {tuple(modules)!r} if m in sys.modules]), file=sys.stderr))\n"
        "sys.argv = ['gaitcycle', *sys.argv[1:]]\n"
        "from gaitcycle.cli.main import main\n"
        "main()\n"
    )
    r = _run(probe, *argv, env=env)
    return r.returncode, r.stdout, json.loads(r.stderr.strip().splitlines()[-1])


def test_the_script_is_the_real_entry_point():
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "gaitcycle"]
    assert ep.value == "gaitcycle.cli.main:main"


def test_import_gaitcycle_loads_no_engine():
    r = _run(f"import sys, gaitcycle\nprint([m for m in {ENGINE!r} if m in sys.modules])")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_the_collector_is_relaxed_in_a_command_and_left_alone_on_import():
    """``relax_gc`` (issue 17): the CLI's process collects less often; ``import gaitcycle`` leaves
    its host's collector as it was."""
    r = _run("import gc\nbefore = gc.get_threshold()\nimport gaitcycle\nprint(before == gc.get_threshold())")
    assert r.returncode == 0 and r.stdout.strip() == "True", r.stderr
    probe = ("import atexit, gc, sys\n"
             "atexit.register(lambda: print(list(gc.get_threshold()), file=sys.stderr))\n"
             "sys.argv = ['gaitcycle', 'models']\n"
             "from gaitcycle.cli.main import main\n"
             "main()\n")
    r = _run(probe, env={"GAITCYCLE_SERVE": "off"})
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stderr.strip().splitlines()[-1]) == [50_000, 20, 100]


@pytest.mark.parametrize("argv, code, expect", [
    (["--help"], 0, "Usage"),
    (["--version"], 0, "gaitcycle "),
    (["models"], 0, "torso3: Three-link biped"),
    (["cycle", "--help"], 0, "--guess"),
    (["models", "--help"], 0, "--model-file"),
    ([], 2, "Usage"),
])
def test_help_version_and_models_load_no_jax(argv, code, expect):
    rc, out, loaded = _cli_in_process(*argv)
    assert rc == code
    assert expect in out
    assert loaded == [], f"gaitcycle {' '.join(argv)} loaded {loaded}"


def test_models_lists_the_catalogue_equal_to_the_built_models():
    """`gaitcycle models --json` (no JAX) against the descriptions of the models built in this process."""
    import gaitcycle as gc

    rc, out, loaded = _cli_in_process("models", "--json")
    assert rc == 0 and loaded == []
    listed = {m["name"]: m for m in json.loads(out)}
    for name in ("simplest", "rimless", "compass", "torso3"):
        m = gc.get_model(name)
        assert listed[name]["state"] == list(m.state_names)
        assert [(p["name"], p["default"], p["unit"], p["range"]) for p in listed[name]["params"]] == [
            (p.name, p.default, p.unit, p.range_text) for p in m.params]
        assert listed[name]["gaits"] == {k: {"k": e.k, "doc": e.doc} for k, e in m.gaits.items()}


def test_builtin_models_are_built_from_their_catalogue_entry():
    from gaitcycle.models import _catalogue, describe_models, get_model

    for name, (info, _) in _catalogue.BUILTIN.items():
        assert get_model(name).info == info
    assert [m.name for m in describe_models()] == sorted(m.name for m in describe_models())


def test_model_modules_are_private():
    """`gaitcycle.models.compass` is the Model; no public module of that name exists."""
    import importlib

    import gaitcycle as gc

    for name in ("simplest", "rimless", "compass", "torso3"):
        assert isinstance(getattr(gc.models, name), gc.Model)
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(f"gaitcycle.models.{name}")


def test_a_computation_after_import_gaitcycle_runs_in_float64(tmp_path):
    code = (
        "import gaitcycle as gc\n"
        "import jax, jax.numpy as jnp\n"
        "m = gc.models.simplest\n"
        "x = gc.stride(m.system, m.guess('long', m.make_params()), m.make_params()).x_plus\n"
        "print(jnp.asarray(x).dtype, jnp.ones(1).dtype, jax.config.jax_enable_x64,\n"
        "      jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs)\n"
    )
    cache = tmp_path / "cache"
    r = _run(code, env={"GAITCYCLE_CACHE": str(cache), "JAX_ENABLE_X64": "0"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["float64", "float64", "True", str(cache), "0.0"]


def test_jax_imported_first_still_gets_float64_and_the_cache(tmp_path):
    code = (
        "import jax, jax.numpy as jnp\n"
        "before = jnp.ones(1).dtype\n"
        "import gaitcycle as gc\n"
        "from gaitcycle.hybrid import HybridSystem  # an engine subpackage imported directly\n"
        "print(before, jnp.ones(1).dtype, jax.config.jax_compilation_cache_dir,\n"
        "      jax.config.jax_persistent_cache_min_compile_time_secs, jax.config.jax_persistent_cache_min_entry_size_bytes)\n"
    )
    cache = tmp_path / "cache"
    r = _run(code, env={"GAITCYCLE_CACHE": str(cache)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["float32", "float64", str(cache), "0.0", "-1"]


def test_the_cache_can_be_switched_off(tmp_path):
    r = _run("import gaitcycle, jax\nprint(jax.config.jax_compilation_cache_dir, jax.config.jax_enable_x64)",
             env={"GAITCYCLE_CACHE": "off"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["None", "True"]


def test_every_public_name_resolves_and_star_import_works():
    code = (
        "import gaitcycle as gc\n"
        "names = {n: getattr(gc, n) for n in gc.__all__}\n"
        "ns = {}\n"
        "exec('from gaitcycle import *', ns)\n"
        "assert set(gc.__all__) <= set(ns) and set(gc.__all__) <= set(dir(gc))\n"
        "assert gc.Model is gc.models.Model and gc.Param is gc.models.Param and gc.find_gait is ns['find_gait']\n"
        "assert isinstance(gc.models.compass, gc.Model) and gc.get_model('compass') is gc.models.compass\n"
        "print('ok')\n"
    )
    r = _run(code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"


SPAWNER = """
import multiprocessing as mp
import signal
import gaitcycle.cli.main  # the script's first line


def child(q):
    q.put(signal.getsignal(signal.SIGINT) is signal.SIG_IGN)


if __name__ == "__main__":
    q = mp.get_context("spawn").Queue()
    p = mp.get_context("spawn").Process(target=child, args=(q,))
    p.start()
    print(q.get(), signal.getsignal(signal.SIGINT) is signal.SIG_IGN)
    p.join()
"""


@pytest.mark.parametrize("script, expect", [("gaitcycle", ["True", "False"]), ("other", ["False", "False"])])
def test_the_script_ignores_ctrl_c_only_in_its_own_spawned_workers(tmp_path, script, expect):
    """A process that multiprocessing spawns from the ``gaitcycle`` script (a local Dask worker)
    reruns the script, whose first line imports ``cli/main.py``: from then on it ignores SIGINT,
    which the CLI handles for the whole group. The CLI itself, and a child spawned from another
    main, keep the default handler."""
    path = tmp_path / script
    path.write_text(SPAWNER)
    # started as from a terminal: SIGINT at its default (a shell's background job, such as a CI
    # run started with `&`, inherits it ignored, and Python then leaves it ignored)
    r = subprocess.run([sys.executable, str(path)], capture_output=True, text=True, timeout=300, cwd=tmp_path,
                       preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == expect


@pytest.mark.parametrize("first", ["gaitcycle, jax", "jax, gaitcycle"])
def test_a_child_of_a_gaitcycle_process_follows_its_own_settings(tmp_path, first):
    """The JAX variables a gaitcycle process set are inherited by its children, marked as
    gaitcycle's: a child with GAITCYCLE_CPU_DEVICES=1 or GAITCYCLE_CACHE=off gets what it asks for,
    also when it imports JAX before gaitcycle (JAX then read the parent's variables)."""
    code = (
        "import os, subprocess, sys\n"
        "import gaitcycle\n"
        f"child = 'import {first}; print(len(jax.devices(\"cpu\")), jax.config.jax_compilation_cache_dir, jax.config.jax_enable_x64)'\n"
        "env = {**os.environ, 'GAITCYCLE_CPU_DEVICES': '1', 'GAITCYCLE_CACHE': 'off'}\n"
        "print(subprocess.run([sys.executable, '-c', child], env=env, capture_output=True, text=True, check=True).stdout)\n"
    )
    r = _run(code, env={"GAITCYCLE_CACHE": str(tmp_path / "cache"), "GAITCYCLE_CPU_DEVICES": "2"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["1", "None", "True"]


def test_integrators_and_the_default_problems_are_made_without_diffrax():
    """``Integrator()`` (its default solver is Dopri8, built where a stride is traced), the VHC's
    module-level integrators, a ``GaitProblem`` and the ``vhc`` package import no diffrax: a warm
    command, its kernels on disk, never needs it (``SCAN``, Tsit5, is built on first use)."""
    code = (
        "import sys, gaitcycle as gc\n"
        "from gaitcycle.families import GaitProblem\n"
        "import gaitcycle.theory.vhc as vhc\n"
        "i = gc.Integrator(rtol=1e-9)\n"
        "prob = GaitProblem(gc.models.simplest, 'slope')\n"
        "print(i.solver_name, prob.integrator, vhc.REDUCED.solver_name, 'diffrax' in sys.modules)\n"
        "print(vhc.SCAN.solver_name, 'diffrax' in sys.modules)\n"
    )
    r = _run(code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split("\n")[:2] == ["Dopri8 None Dopri8 False", "Tsit5 True"]


def test_a_warm_continuation_loads_no_diffrax(tmp_path):
    """The second ``continue`` with the same shapes reads its kernels from disk and imports no
    diffrax (``GaitProblem``'s integrator was once built eagerly: 0.3 s of every warm call)."""
    argv = ("continue", "simplest", "--param", "slope", "--from", "0.009", "--to", "0.0095")
    env = {"GAITCYCLE_CACHE": str(tmp_path / "cache")}
    cold, warm = (_cli_in_process(*argv, env=env) for _ in range(2))
    assert cold[0] == 0 and warm[0] == 0
    assert cold[1] == warm[1] and "period-1 branch in slope" in warm[1]
    assert "diffrax" in cold[2]  # the cold call traced with it
    assert "diffrax" not in warm[2]


def test_a_command_loads_jaxlibs_lapack_tables_without_scipy_linalg(tmp_path):
    """jaxlib's LAPACK kernels take their function pointers from ``scipy.linalg.cython_blas`` and
    ``cython_lapack``. A command loads those two modules alone (``_config.load_lapack_tables``),
    not the ``scipy.linalg`` package (0.2 s of a warm call of about 1.5 s, issue 17), both when
    it compiles (cold) and when it reads its executables back (warm): the compass's reset solves
    with LU. A library process imports them the ordinary way, and after the tables alone
    ``scipy.linalg`` imports and solves as usual."""
    env = {"GAITCYCLE_CACHE": str(tmp_path / "cache"), "GAITCYCLE_SERVE": "off"}
    tables = ["scipy.linalg.cython_blas", "scipy.linalg.cython_lapack"]
    outs = []
    for _ in range(2):  # cold, then warm
        code, out, loaded = _cli_in_process("cycle", "compass", "--json", env=env, modules=["scipy.linalg", *tables])
        assert code == 0, out
        assert loaded == tables
        outs.append(json.loads(out))
    assert outs[0] == outs[1]
    r = _run("import sys, gaitcycle as gc\ngc.find_gait('compass')\nprint('scipy.linalg' in sys.modules)", env=env)
    assert r.returncode == 0 and r.stdout.strip() == "True", r.stderr
    r = _run("import sys\n"
             "from gaitcycle._config import lapack_tables_alone, load_lapack_tables\n"
             "lapack_tables_alone()\nload_lapack_tables()\n"
             "assert 'scipy.linalg' not in sys.modules and 'scipy.linalg.cython_lapack' in sys.modules\n"
             "import numpy as np, scipy.linalg\nfrom scipy.linalg import cython_blas\n"
             "assert cython_blas is sys.modules['scipy.linalg.cython_blas']\n"
             "print(scipy.linalg.solve(2 * np.eye(2), np.ones(2)).tolist())")
    assert r.returncode == 0 and r.stdout.strip() == "[0.5, 0.5]", r.stderr
