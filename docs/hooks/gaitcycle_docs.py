"""MkDocs hook for the gaitcycle site (mkdocs.yml, ``hooks:``).

1. The tutorials are the jupytext percent scripts ``examples/tour_*.py``; they are added to the
   site as ``tutorials/<name>.ipynb`` (converted by jupytext into a temporary folder, never
   into ``docs/``), which mkdocs-jupyter executes and renders (``execute: true``).
2. With ``GAITCYCLE_DOCS_NOTEBOOKS=DIR``, ``DIR/<name>.ipynb`` (notebooks already executed, e.g.
   by nbmake in ``tests/test_docs.py``) is rendered in place of the script, and mkdocs-jupyter
   does not execute anything: the suite runs each tutorial once, not twice.
3. ``cli`` is the click command behind the typer app, for mkdocs-click's ``::: mkdocs-click``
   directive in ``docs/cli.md`` (this module registers itself as ``gaitcycle_docs`` when MkDocs
   loads it as a hook).
4. ``changelog.md`` is the repository's ``CHANGELOG.md``, ``benchmarks.md`` includes
   ``benchmarks/RESULTS.md`` through pymdownx.snippets.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
TUTORIALS = ("tour_simplest", "tour_papers", "tour_own_walker")


def _click_command():
    import typer.main

    from gaitcycle.cli.main import app

    return typer.main.get_command(app)


cli = _click_command()
# MkDocs registers a hook under its path ("docs/hooks/gaitcycle_docs.py"); mkdocs-click imports
# its :module: by name
sys.modules.setdefault("gaitcycle_docs", sys.modules[__name__])


_staging: Path | None = None


def on_config(config):
    """Stage the tutorials as ``<tmp>/tutorials/<name>.ipynb``: converted from the scripts by
    jupytext (mkdocs-jupyter executes them), or copied from ``GAITCYCLE_DOCS_NOTEBOOKS``
    (already executed: mkdocs-jupyter only renders them)."""
    global _staging
    import jupytext

    executed = os.environ.get("GAITCYCLE_DOCS_NOTEBOOKS")
    _staging = Path(tempfile.mkdtemp(prefix="gaitcycle-docs-"))
    (_staging / "tutorials").mkdir()
    for name in TUTORIALS:
        target = _staging / "tutorials" / f"{name}.ipynb"
        if executed:
            src = Path(executed) / f"{name}.ipynb"
            if not src.is_file():
                raise FileNotFoundError(f"GAITCYCLE_DOCS_NOTEBOOKS={executed} has no executed {name}.ipynb")
            shutil.copyfile(src, target)
        else:
            jupytext.write(jupytext.read(EXAMPLES / f"{name}.py"), target)
    if executed:
        jupyter = config.plugins["mkdocs-jupyter"]
        jupyter.config["execute"] = False
        jupyter.config["cache"] = False
    return config


@event_priority(100)  # before mkdocs-jupyter's on_files wraps the notebooks
def on_files(files, config):
    for name in TUTORIALS:
        files.append(File(f"tutorials/{name}.ipynb", str(_staging), config["site_dir"], config["use_directory_urls"]))
    files.append(File.generated(config, "changelog.md", abs_src_path=str(ROOT / "CHANGELOG.md")))
    return files


def on_post_build(config):
    if _staging is not None:
        shutil.rmtree(_staging, ignore_errors=True)
