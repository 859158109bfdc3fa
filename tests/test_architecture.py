"""The ring: import-linter's layers contract in pyproject.toml holds, covers every subpackage,
and does catch an upward import; the old locations of moved modules re-export the same objects.

No JAX tracing here: the contract reads the import graph from the source (about a second).
"""

import os
import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import gaitcycle

ROOT = Path(__file__).resolve().parents[1]


def _lint_imports(cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("lint-imports")  # the venv's, beside this interpreter
    if exe.exists():
        cmd = [str(exe)]
    else:  # no script beside this interpreter: the same command from the module (import-linter
        # is in the test extra; without it this fails, never skips: the ring must be checked)
        cmd = [sys.executable, "-c", "from importlinter.cli import lint_imports_command; lint_imports_command()"]
    return subprocess.run([*cmd, "--no-cache"], cwd=cwd, capture_output=True, text=True, env=env, timeout=120)


def _contract() -> dict:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (contract,) = [c for c in config["contracts"] if c["type"] == "layers"]
    return contract


def test_the_ring_contract_is_kept():
    res = _lint_imports(ROOT)
    assert res.returncode == 0, "an import points outward (pyproject.toml [tool.importlinter]):\n" + res.stdout + res.stderr
    assert "0 broken" in res.stdout


def test_every_subpackage_is_in_a_layer():
    """A new subpackage (say ``verify``) must be placed in the ring, or nothing checks it."""
    layered = {name.strip() for layer in _contract()["layers"] for name in layer.replace("|", ":").split(":")}
    subpackages = {m.name for m in pkgutil.iter_modules(gaitcycle.__path__) if m.ispkg}
    assert subpackages == layered


def test_the_order_is_inner_to_outer_as_documented():
    layers = [layer.replace(" ", "") for layer in _contract()["layers"]][::-1]  # inner first
    assert layers[:8] == ["hybrid", "mechanics", "models", "maps", "cycles", "verify", "families", "theory"]
    assert {n for layer in layers[8:] for n in layer.split(":")} == {"io", "plot", "report", "cli"}


def test_the_contract_catches_an_upward_import(tmp_path):
    """The same kind of contract on a two-ring package whose inner ring imports its outer one."""
    pkg = tmp_path / "ringprobe"
    for sub in ("", "inner", "outer"):
        (pkg / sub).mkdir(exist_ok=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "outer" / "b.py").write_text("from ..inner import a\n")  # inward: allowed
    (pkg / "inner" / "a.py").write_text("def f():\n    from ..outer import b  # upward, even lazily\n")
    (tmp_path / ".importlinter").write_text(
        "[importlinter]\nroot_package = ringprobe\n\n[importlinter:contract:ring]\nname = ring\n"
        "type = layers\ncontainers = ringprobe\nlayers =\n    outer\n    inner\n"
    )
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    res = _lint_imports(tmp_path, env)
    assert res.returncode != 0
    assert "ringprobe.inner.a -> ringprobe.outer.b" in res.stdout
    assert "1 broken" in res.stdout


def test_moved_modules_reexport_the_same_objects():
    from gaitcycle import hybrid, maps
    from gaitcycle.hybrid import section
    from gaitcycle.maps import section as old_section
    from gaitcycle.mechanics import virtual_constraints, zero_dynamics
    from gaitcycle.theory import hzd, virtual_constraints as old_vc

    for name in ("Section", "FullState", "PostImpactSection"):
        assert getattr(old_section, name) is getattr(section, name) is getattr(hybrid, name) is getattr(maps, name)
        assert getattr(gaitcycle, name) is getattr(section, name)
    assert hzd.ZeroDynamics is zero_dynamics.ZeroDynamics
    for name in virtual_constraints.__all__:
        assert getattr(old_vc, name) is getattr(virtual_constraints, name)


def test_walker_model_is_built_from_the_mechanics_fields(monkeypatch):
    """mechanics returns a walker's Model fields; the Model class comes from models (registered)."""
    from gaitcycle.mechanics import walker as walker_mod

    from gaitcycle.models import _compass as compass

    fields = compass.walker.model_fields("probe", guard=compass.model.system.guard, params=compass.model.params)
    assert fields["section"].names == compass.model.system.state_names  # default: the full state
    m = compass.walker.model("probe", guard=compass.model.system.guard, params=compass.model.params)
    assert isinstance(m, gaitcycle.Model) and m.name == "probe" and m.params == compass.model.params
    monkeypatch.setattr(walker_mod, "_MODEL_CLASS", None)
    with pytest.raises(RuntimeError, match="import gaitcycle"):
        compass.walker.model("probe", guard=compass.model.system.guard, params=compass.model.params)
