"""Every CLI figure: axis labels carry units, SVG and PDF are written as vector files, and each
file records its caption and provenance (package version, model, parameters, integrator).

Each command runs once per format (svg, then pdf) with small parameters. The drawn figure is
read twice: its axes' labels from the Figure object as the command hands it to the writer,
and the same labels from the SVG text itself (text stays text: ``svg.fonttype: none``)."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET

import pytest
from typer.testing import CliRunner

from gaitcycle.cli import basin as basin_cli
from gaitcycle.cli import continuation as cont_cli
from gaitcycle.cli import vhc as vhc_cli
from gaitcycle.cli.main import app

runner = CliRunner()
UNIT = re.compile(r"\[[^\]]+\]|\(dimensionless\)|\(count\)")


def _labels(fig) -> list[str]:
    """The x and y labels of every visible axes (panels and colour bars) that has one."""
    out = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        out += [t for t in (ax.get_xlabel(), ax.get_ylabel()) if t]
        if hasattr(ax, "get_zlabel") and ax.get_zlabel():
            out.append(ax.get_zlabel())
    return out


@pytest.fixture
def drawn(monkeypatch):
    """The labels of each figure the commands write, captured on its way to the file."""
    seen = []
    for mod in (cont_cli, basin_cli, vhc_cli):
        original = mod.write_figure

        def spy(fig, *a, _orig=original, **kw):
            seen.append(_labels(fig))
            return _orig(fig, *a, **kw)

        monkeypatch.setattr(mod, "write_figure", spy)
    return seen


def _check_files(tmp_path, stem, labels, model):
    svg = (tmp_path / f"{stem}.svg").read_text()
    root = ET.fromstring(svg)  # well-formed SVG
    assert root.tag.endswith("svg")
    texts = " ".join(t for t in root.itertext())
    for lab in labels:
        assert lab.replace("\u0307", "") in texts.replace("\u0307", ""), f"label {lab!r} is not text in the SVG"
    desc = re.search(r"<dc:description>(.*?)</dc:description>", svg, re.S).group(1)
    meta = json.loads(desc.replace("&quot;", '"').replace("&amp;", "&"))
    assert meta["model"] == model and meta["gaitcycle"] and meta["params"] and meta["integrator"]["rtol"] > 0
    assert "Source:" in meta["caption"]  # the citation travels in the caption, not in a title
    pdf = (tmp_path / f"{stem}.pdf").read_bytes()
    assert pdf.startswith(b"%PDF-")
    assert b"gaitcycle" in pdf and b"Keywords" in pdf
    assert b"/Type /Image" not in pdf or stem == "basin"  # vector; the basin's cells are one raster image


def _titles_without_citation(fig_titles):
    for t in fig_titles:
        assert not re.search(r"\(\w[\w .&]* (19|20)\d\d\)|et al\.", t), t


CASES = {
    "continue": (["continue", "simplest", "--param", "slope", "--to", "0.0093", "--max-points", "4"], "simplest"),
    "orbit": (["orbit-diagram", "simplest", "--range", "slope=0.009:0.0095", "--n", "3",
               "--transient", "4", "--keep", "4"], "simplest"),
    "basin": (["basin", "simplest", "--range", "theta=0.18:0.22", "--range", "theta_dot=-0.22:-0.18", "--shape", "3,3",
               "--steps", "20", "--workers", "0", "--no-discover"], "simplest"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_cli_figure_units_svg_pdf(case, tmp_path, drawn):
    argv, model = CASES[case]
    for fmt in ("svg", "pdf"):
        extra = ["--store", str(tmp_path / f"s{fmt}.zarr")] if case == "basin" else []
        res = runner.invoke(app, argv + extra + ["--plot", str(tmp_path / case), "--format", fmt])
        assert res.exit_code == 0, res.output
    assert len(drawn) == 2
    labels = drawn[0]
    assert labels, "the figure has no axis labels"
    for lab in labels:
        assert UNIT.search(lab), f"axis label without a unit: {lab!r}"
    if model == "simplest":  # the simplest walker's time and velocities are dimensionless-time quantities
        assert any("√(l/g)" in lab for lab in labels) or case != "basin"
    _check_files(tmp_path, case, labels, model)


def test_simplest_time_axis_is_dimensionless():
    import gaitcycle as gc
    from gaitcycle.plot.gait import time_series
    from gaitcycle.plot.style import axis_label

    m = gc.models.simplest
    assert axis_label(m, "time") == "t (dimensionless)"
    assert axis_label("compass", "time") == "t [s]"
    assert axis_label("compass", "q1_dot").endswith("[rad/s]")
    assert axis_label("slip", "x_dot").endswith("[m/s]")
    g = gc.find_gait(m, params={"slope": 0.009})
    w = gc.simulate(m, g.state, {"slope": 0.009}, 1)
    fig = time_series(m, w)
    assert fig.axes[0].get_xlabel() == "t (dimensionless)"
    assert fig.axes[0].get_legend() is not None
    _titles_without_citation([fig.axes[0].get_title()])


def test_format_and_extension_must_agree(tmp_path):
    res = runner.invoke(app, ["continue", "simplest", "--param", "slope", "--to", "0.0093",
                              "--plot", str(tmp_path / "b.png"), "--format", "svg"])
    assert res.exit_code == 2 and "--format is svg" in res.output
    res = runner.invoke(app, ["continue", "simplest", "--param", "slope", "--to", "0.0093",
                              "--plot", str(tmp_path / "b.png"), "--format", "bmp"])
    assert res.exit_code == 2 and "unknown figure format" in res.output


def test_style_is_overridable(tmp_path):
    from gaitcycle.plot.style import STYLE_FILE, context, resolve_style

    assert STYLE_FILE.is_file()
    user = tmp_path / "mine.mplstyle"
    user.write_text("font.size: 17\n")
    import matplotlib as mpl

    with context(str(user)):
        assert mpl.rcParams["font.size"] == 17
        assert mpl.rcParams["axes.prop_cycle"].by_key()["color"][0].lower() == "#0072b2"  # gaitcycle's palette under it
    with pytest.raises(ValueError, match="neither a file nor a matplotlib style"):
        resolve_style("no-such-style")
    res = runner.invoke(app, ["continue", "simplest", "--param", "slope", "--to", "0.0093",
                              "--plot", str(tmp_path / "b.svg"), "--style", "no-such-style"])
    assert res.exit_code == 2 and "matplotlib style" in res.output


@pytest.mark.slow
def test_hzd_invariance_figure(tmp_path, drawn):
    """The compass gait's Fig.-5 experiment (a 3-D panel): slow (about a minute), for its reduced search."""
    for fmt in ("svg", "pdf"):
        res = runner.invoke(app, ["hzd-invariance", "compass", "--plot", str(tmp_path / "h"), "--format", fmt])
        assert res.exit_code == 0, res.output
    for lab in drawn[0]:
        assert UNIT.search(lab), f"axis label without a unit: {lab!r}"
    _check_files(tmp_path, "h", [], "compass")


def test_gait_figures_carry_units():
    """The figures of one gait (reproduce's and report's): every axis labelled with its unit."""
    import gaitcycle as gc
    from gaitcycle.plot import gait as gp

    for name in ("simplest", "compass"):
        m = gc.get_model(name)
        g = gc.find_gait(m) if name == "simplest" else None  # compass: its catalogued guess (no Newton to compile)
        p = m.make_params()
        w = gc.simulate(m, g.state if g else m.guess(next(iter(m.gaits)), p), p, 1)
        for fig in (gp.phase_portrait(m, w), gp.time_series(m, w), *([gp.multipliers_plot(g)] if g else [])):
            labels = _labels(fig)
            assert labels and all(UNIT.search(lab) for lab in labels), labels
            _titles_without_citation([ax.get_title() for ax in fig.axes] + [fig._suptitle.get_text() if fig._suptitle else ""])
        assert ("t (dimensionless)" in _labels(gp.time_series(m, w))) == (name == "simplest")


@pytest.mark.slow
def test_reproduce_writes_the_formats_asked_for(tmp_path):
    """`reproduce makarenkov --format pdf --format svg`: slow (about 40 s), for the paper's gait and walk."""
    res = runner.invoke(app, ["reproduce", "makarenkov", "--format", "pdf", "--format", "svg", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names and all(n.endswith((".pdf", ".svg")) for n in names)
    for p in tmp_path.glob("*.pdf"):
        assert p.read_bytes().startswith(b"%PDF-")
    for p in tmp_path.glob("*.svg"):
        ET.fromstring(p.read_text())


def test_animation_stays_gif_with_provenance(tmp_path):
    from PIL import Image

    out = tmp_path / "walk.gif"
    res = runner.invoke(app, ["animate", "simplest", "--steps", "1", "--fps", "5", "--out", str(out)])
    assert res.exit_code == 0, res.output
    im = Image.open(out)
    assert im.format == "GIF" and im.n_frames > 1
    meta = json.loads(im.info["comment"])
    assert meta["model"] == "simplest" and meta["params"] == {"slope": 0.009} and meta["integrator"]["rtol"] > 0
