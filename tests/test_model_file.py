"""A newcomer's walker in one file: --model-file, entry points, gravity by name, the default
stick figure, Model.check_section, disk-kernel keys for closures, --k, GaitEntry.admits."""

import json
import warnings
from pathlib import Path
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

import gaitcycle as gc
import gaitcycle.models as M
from gaitcycle import _kernels as K
from gaitcycle.cli.common import load_model_file, resolve_model
from gaitcycle.cli.main import app
from gaitcycle.errors import UsageError
from gaitcycle.maps.section import PostImpactSection
from gaitcycle.mechanics import point_masses
from gaitcycle.mechanics.walker import StickFigure
from gaitcycle.models import GaitEntry

runner = CliRunner()
USER_WALKER = Path(__file__).resolve().parent.parent / "examples" / "user_walker.py"


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def walker_model():
    return load_model_file(USER_WALKER)


# --------------------------------------------------------------------------- --model-file


def test_cycle_model_file_finds_the_user_walkers_gait():
    r = run("cycle", "--model-file", USER_WALKER, "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["model"] == "compass_torso" and out["stable"] is True
    # the digits of examples/user_walker.py's docstring
    assert out["state"] == pytest.approx([0.227112, -0.327294, -1.077313, -0.434024], abs=1e-6)
    assert out["period"] == pytest.approx(0.766398, abs=1e-6)


def test_model_file_runs_once_and_matches_its_name(walker_model):
    assert load_model_file(USER_WALKER) is walker_model
    assert resolve_model("compass_torso", USER_WALKER) is walker_model
    with pytest.raises(UsageError, match="defines the model 'compass_torso', not 'simplest'"):
        resolve_model("simplest", USER_WALKER)
    with pytest.raises(UsageError, match="no model given"):
        resolve_model(None, None)
    with pytest.raises(UsageError, match="unknown model 'nope'"):
        resolve_model("nope")


def test_models_lists_a_model_file():
    r = run("models", "--model-file", USER_WALKER, "--json")
    assert r.exit_code == 0, r.output
    (m,) = json.loads(r.stdout)
    assert m["name"] == "compass_torso" and "torso_mass" in [p["name"] for p in m["params"]]


BROKEN = {
    "no_model.py": ("x = 1\n", "defines no module-level `model`"),
    "raises.py": ("import math\n\nraise RuntimeError('boom at load')\n", "failed while running (line 3): RuntimeError: boom at load"),
    "syntax.py": ("def f(:\n", "failed while running (line 1): SyntaxError"),
    "not_model.py": ("model = 42\n", "`model` is a int, not a gaitcycle Model"),
    "exits.py": ("import sys\nsys.exit(3)\n", "SystemExit"),
    "imports.py": ("import gaitcycle_no_such_module\n", "ModuleNotFoundError"),
}


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_a_broken_model_file_is_a_usage_error(tmp_path, name):
    text, message = BROKEN[name]
    f = tmp_path / name
    f.write_text(text)
    r = run("cycle", "--model-file", f, "--json")
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    assert message in r.stderr and str(f) in r.stderr
    assert json.loads(r.stdout)["kind"] == "usage"


@pytest.mark.parametrize("what", ["missing", "directory", "suffix"])
def test_a_model_file_that_is_not_a_python_file(tmp_path, what):
    path = {"missing": tmp_path / "nope.py", "directory": tmp_path, "suffix": tmp_path / "w.txt"}[what]
    if what == "suffix":
        path.write_text("model = 1\n")
    r = run("gaits", "--model-file", path)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    assert {"missing": "does not exist", "directory": "is a directory", "suffix": "not a Python file"}[what] in r.stderr


def test_a_command_without_model_or_file_is_a_usage_error():
    r = run("simulate")
    assert r.exit_code == 2 and "no model given" in r.stderr


# --------------------------------------------------------------------------- entry points


@pytest.fixture
def fresh_registry(monkeypatch):
    saved = dict(M._REGISTRY)
    # only the built-in models: a model that an earlier test registered (the user walker, by
    # tests/test_examples.py, under the name these entry points use) must not answer for them
    for name in set(M._REGISTRY) - {"simplest", "rimless", "compass", "torso3"}:
        del M._REGISTRY[name]
    monkeypatch.setattr(M, "_PLUGINS_LOADED", [])
    monkeypatch.setattr(M, "_BROKEN", {})
    yield
    M._REGISTRY.clear()
    M._REGISTRY.update(saved)


def _ep(name, obj=None, error=None):
    def load():
        if error is not None:
            raise error
        return obj

    return SimpleNamespace(name=name, value=f"pkg.{name}:model", load=load)


def test_entry_point_models_are_registered_and_listed(fresh_registry, monkeypatch, walker_model):
    monkeypatch.setattr(M, "_entry_points", lambda: [_ep("compass_torso", walker_model)])
    assert gc.get_model("compass_torso") is walker_model
    r = run("models", "--json")
    assert r.exit_code == 0, r.output
    assert "compass_torso" in [m["name"] for m in json.loads(r.stdout)]


def test_a_broken_entry_point_is_reported_not_raised_at_import(fresh_registry, monkeypatch, walker_model):
    monkeypatch.setattr(M, "_entry_points", lambda: [_ep("bad", error=ImportError("no module pkg")),
                                                    _ep("wrong", obj=3.0), _ep("factory", obj=lambda: walker_model)])
    with pytest.raises(ValueError, match="entry point 'bad' .* failed to load: ImportError: no module pkg"):
        gc.get_model("bad")
    with pytest.raises(ValueError, match="gives a float, not a gaitcycle Model"):
        gc.get_model("wrong")
    assert gc.get_model("compass_torso") is walker_model  # a function returning a Model
    with pytest.warns(UserWarning, match="entry point 'bad'"):
        names = [m.name for m in gc.list_models()]
    assert "simplest" in names and "compass_torso" in names
    r = run("cycle", "bad")
    assert r.exit_code == 2 and "failed to load" in r.stderr


# --------------------------------------------------------------------------- --k and --period


def test_k_is_the_stride_count_and_period_a_deprecated_alias():
    new = run("cycle", "simplest", "--k", "1", "--json")
    old = run("cycle", "simplest", "--period", "1", "--json")
    assert new.exit_code == 0 and old.exit_code == 0, old.output
    assert json.loads(new.stdout) == json.loads(old.stdout)  # stdout stays pure JSON
    assert "deprecated" in old.stderr and "--k" in old.stderr
    assert "deprecated" not in new.stderr
    both = run("cycle", "simplest", "--k", "1", "--period", "1")
    assert both.exit_code == 2 and "not both --k and --period" in both.stderr
    bad = run("cycle", "simplest", "--k", "0")
    assert bad.exit_code == 2 and "--k must be in 1..1000" in bad.stderr


# --------------------------------------------------------------------------- gravity by name


def _chain(qe, p):
    return jnp.stack([qe[2:] + p["l"] * jnp.stack([-jnp.sin(qe[0]), jnp.cos(qe[0])])])


def _mass(p):
    return jnp.stack([p["m"]])


def test_point_masses_reads_gravity_by_name():
    p = {"l": jnp.asarray(0.7), "m": jnp.asarray(2.0), "g": jnp.asarray(9.5)}
    qe = jnp.array([0.3, 0.0, 0.0])
    _, v_named = point_masses(_chain, _mass, gravity="g")
    with pytest.warns(DeprecationWarning, match='gravity="NAME"'):
        _, v_lambda = point_masses(_chain, _mass, lambda p: p["g"])
    assert float(v_named(qe, p)) == float(v_lambda(qe, p)) == pytest.approx(9.5 * 2.0 * 0.7 * np.cos(0.3), rel=1e-15)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        point_masses(_chain, _mass, gravity="g")  # the named form does not warn
    assert K._static_key((v_named,)) is not None
    with pytest.raises(ValueError, match="gravity must be a function.*name a parameter"):
        point_masses(_chain, _mass, 9.81)
    with pytest.raises(ValueError, match="must name a parameter"):
        point_masses(_chain, _mass, gravity="")


# --------------------------------------------------------------------------- the stick figure


def test_default_stick_figure_runs_from_the_stance_foot_through_the_masses(walker_model):
    assert isinstance(walker_model.geometry, StickFigure)
    p = walker_model.make_params()
    x = jnp.array([0.22, -0.32, -1.0, -0.4])
    g = walker_model.geometry(x, p)
    qe = jnp.concatenate([x[:2], jnp.zeros(2)])
    pts = np.asarray(walker_model.geometry.walker.kinetic.positions(qe, p))
    links = np.asarray(g["links"])
    assert links.shape == (len(pts) + 2, 2)
    np.testing.assert_array_equal(links[0], [0.0, 0.0])
    np.testing.assert_allclose(links[1:-1], pts, rtol=0, atol=1e-15)
    np.testing.assert_allclose(g["swing_foot"][0], links[-1], rtol=0, atol=0)
    # just after a strike (the gait's guess) the swing foot is on the slope, one step behind
    foot = np.asarray(walker_model.geometry(walker_model.guess("walk", p), p)["swing_foot"][0])
    assert foot[0] < -0.3 and foot[1] == pytest.approx(-np.tan(float(p["slope"])) * foot[0], abs=1e-4)
    assert {f"point_{i}" for i in range(1, len(pts) + 1)} <= set(g)


def test_report_and_animate_draw_a_walker_without_geometry(tmp_path):
    html, gif = tmp_path / "r.html", tmp_path / "w.gif"
    r = run("report", "--model-file", USER_WALKER, "--steps", "1", "--out", html, "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["gait_found"] is True and '"links"' in html.read_text()
    r = run("animate", "--model-file", USER_WALKER, "--steps", "1", "--fps", "10", "--out", gif, "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["frames"] > 3 and gif.read_bytes()[:3] == b"GIF"


# --------------------------------------------------------------------------- check_section


@pytest.mark.parametrize("name", ["compass", "rimless", "simplest", "torso3"])
def test_check_section_passes_on_the_built_in_models(name):
    rep = gc.get_model(name).check_section(samples=6)
    assert rep.ok and rep.guard_samples == 6
    assert rep.chart_lift_error <= 1e-12 and rep.reset_lift_error <= 1e-12
    assert "ok" in str(rep)


def test_check_section_passes_on_the_user_walker(walker_model):
    assert walker_model.check_section(samples=8).ok


def _with_section(model, section):
    import dataclasses

    return dataclasses.replace(model, section=section)


def test_check_section_catches_a_lift_off_the_resets_image():
    C = gc.get_model("compass")
    # lift forgets the slope: q2 = -q1 instead of -q1 - 2 slope, off the post-impact set
    bad = PostImpactSection(C.section.chart_fn, lambda z, p: jnp.stack([z[0], -z[0], z[1], z[2]]), C.section.coord_names)
    m = _with_section(C, bad)
    rep = m.check_section(samples=4, raise_on_failure=False)
    assert not rep.ok and rep.chart_lift_error == 0.0 and rep.reset_lift_error > 1e-3
    assert "lift(chart(reset(x))) != reset(x)" in str(rep)
    with pytest.raises(UsageError, match="lift\\(chart\\(reset\\(x\\)\\)\\) != reset\\(x\\)"):
        m.check_section(samples=4)


def test_check_section_catches_a_chart_that_is_not_the_lifts_inverse():
    C = gc.get_model("compass")
    bad = PostImpactSection(lambda x, p: jnp.stack([x[0], x[2], x[2]]), C.section.lift_fn, C.section.coord_names)
    rep = _with_section(C, bad).check_section(samples=4, raise_on_failure=False)
    assert not rep.ok and rep.chart_lift_error > 1e-3
    assert "chart(lift(z)) != z" in str(rep)
    with pytest.raises(UsageError, match="samples must be a positive integer"):
        C.check_section(samples=0)


# --------------------------------------------------------------------------- kernel keys


def _scaled(c):
    return lambda x: x * c


def test_closure_keys_follow_the_closed_over_values():
    assert K._static_key((_scaled(2.0),)) == K._static_key((_scaled(2.0),))
    assert K._static_key((_scaled(2.0),)) != K._static_key((_scaled(3.0),))
    assert K._static_key((_scaled(np.arange(3.0)),)) != K._static_key((_scaled(np.arange(4.0)),))
    f, g = (lambda x: x + 1.0), (lambda x: x + 2.0)  # one source line, two functions
    assert K._static_key((f,)) != K._static_key((g,))
    assert K._static_key((gc.get_model("torso3").system,)) is not None  # its lambdas are keyed now


def test_an_uncacheable_closure_warns_once_naming_the_function():
    class Opaque:
        pass

    fn = _scaled(Opaque())
    K._WARNED.clear()
    with pytest.warns(K.KernelCacheWarning, match=r"_scaled.<locals>.<lambda>.*closure variable 'c' = Opaque"):
        assert K._static_key((fn,), fn) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert K._static_key((fn,), fn) is None  # once


def _apply(f, x):
    return (f(x),)


def test_a_closure_kernel_is_exported_to_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("GAITCYCLE_CACHE", str(tmp_path))
    before = set((tmp_path / "export").glob("*.bin")) if (tmp_path / "export").exists() else set()
    (y,) = K.disk_jit(_apply, (_scaled(2.5),), (jnp.arange(3.0),))
    np.testing.assert_array_equal(np.asarray(y), [0.0, 2.5, 5.0])
    assert len(set((tmp_path / "export").glob("*.bin")) - before) == 1
    (y,) = K.disk_jit(_apply, (_scaled(4.0),), (jnp.arange(3.0),))  # another value, another kernel
    np.testing.assert_array_equal(np.asarray(y), [0.0, 4.0, 8.0])
    assert len(set((tmp_path / "export").glob("*.bin")) - before) == 2


# --------------------------------------------------------------------------- accepts(gait)


def test_gait_entry_admits_with_one_signature_and_the_legacy_ones():
    g = SimpleNamespace(step_times=np.array([1.0]), state=np.array([0.5, 0.1]), params={"slope": 0.01})
    new = GaitEntry(1, lambda p: None, accepts=lambda gait: gait.state[0] > 0)
    two = GaitEntry(1, lambda p: None, accepts=lambda t, x: x[0] < 0)
    three = GaitEntry(1, lambda p: None, accepts=lambda t, x, p: p["slope"] > 0)
    assert new.admits(g) is True and two.admits(g) is False and three.admits(g) is True
    assert GaitEntry(1, lambda p: None).admits(g) is True
