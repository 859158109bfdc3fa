"""Animation and HTML report: files written, and the page checked in headless Chromium."""

import json
import re
import shutil
import subprocess
import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

import gaitcycle as gc
from gaitcycle.cli.main import app
from gaitcycle.plot.frames import walk_frames

runner = CliRunner()
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]


def test_frames_follow_the_stance_foot_forward():
    m = gc.models.simplest
    p = m.make_params()
    g = gc.find_gait(m)
    walk = gc.simulate(m.system, g.state, p, 3)
    fr = walk_frames(m, walk, p, fps=10)
    feet = fr.lines["stance_leg"][:, 0, :]
    assert np.all(np.diff(feet[:, 0]) >= -1e-12)  # stance foot moves only forward
    assert feet[-1, 0] > 2 * 0.39  # three steps of length 2 sin θ ≈ 0.398
    # legs keep their length 1 in every frame
    for name in ("stance_leg", "swing_leg"):
        seg = fr.lines[name]
        np.testing.assert_allclose(np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1), 1.0, atol=1e-9)


def test_animate_writes_a_gif(tmp_path):
    out = tmp_path / "walk.gif"
    r = runner.invoke(app, ["animate", "rimless", "--steps", "2", "--fps", "8", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert out.read_bytes()[:6] in (b"GIF89a", b"GIF87a") and res["frames"] > 5
    from PIL import Image, ImageSequence

    with Image.open(out) as im:  # every frame written, at the frame rate asked for, looping
        assert im.n_frames == res["frames"] and im.info["loop"] == 0 and abs(im.info["duration"] - 125) <= 10  # 1000 ms / 8 fps, in the GIF's centiseconds
        shown = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]
    first, last = shown[0], shown[-1]
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 3  # ground, links, joints and text drawn, not a blank frame
    assert not np.array_equal(first, last)  # the walker moved


@pytest.mark.parametrize("model, x0", [("compass", None), ("simplest", [0.2, 0.3, 0.4, 0.0])])
def test_blitted_frames_are_the_full_draws_pixel_for_pixel(model, x0, tmp_path):
    """Each frame draws only the walker and its label over the still background drawn once;
    the GIF is the one that drawing every frame in full writes, byte for byte (a walk, and a fall)."""
    from gaitcycle.plot.animate import animate_gif

    m = gc.models.as_model(model)
    p = m.make_params()
    start = gc.find_gait(m).state if x0 is None else np.asarray(x0)
    walk = gc.simulate(m, start, p, 2)
    fr = walk_frames(m, walk, p, fps=8)
    fast = animate_gif(fr, str(tmp_path / "blit.gif"), title=m.name, blit=True)
    full = animate_gif(fr, str(tmp_path / "full.gif"), title=m.name, blit=False)
    data = open(fast, "rb").read()
    assert data == open(full, "rb").read()
    assert len(data) > 1000


def test_animate_draws_a_fall(tmp_path):
    out = tmp_path / "fall.gif"
    r = runner.invoke(app, ["animate", "simplest", "--x0", "0.2,0.3,0.4,0.0", "--steps", "3", "--fps", "5",
                            "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["fell"] is True and out.exists()


def test_animate_errors_are_clean(tmp_path):
    r = runner.invoke(app, ["animate", "simplest", "--steps", "0", "--out", str(tmp_path / "x.gif")])
    assert r.exit_code == 2 and r.stderr.startswith("error: ")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "report.html"
    r = runner.invoke(app, ["report", "simplest", "--steps", "2", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    return out


def test_report_is_self_contained(report):
    page = report.read_text()
    assert "<table" in page and "multipliers" in page and "<svg id='walker'" in page
    assert not re.search(r"(src|href)=['\"]https?://", page)  # nothing fetched from the network
    assert page.count("data:image/png;base64,") >= 3
    # how it was made: the package version, the model, its full parameters, the integrator
    made = json.loads(re.search(r"<script id='provenance' type='application/json'>(.*?)</script>", page, re.S).group(1))
    assert made["gaitcycle"] == gc.__version__ and made["model"] == "simplest"
    assert made["params"] == {"slope": 0.009} and made["integrator"]["type"] == "Integrator"
    assert f"<meta name='generator' content='gaitcycle {gc.__version__}'>" in page


def _dom(url, budget_ms, user_dir):
    cmd = [CHROMIUM, *FLAGS, f"--user-data-dir={user_dir}", f"--virtual-time-budget={budget_ms}", "--dump-dom", url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout


def test_report_renders_and_animates_in_chromium(report, tmp_path):
    if CHROMIUM is None:
        warnings.warn("NOTICE: chromium not installed: the browser test of the HTML report is skipped")
        pytest.skip("chromium not installed (.ci/run installs it with apt-get)")
    url = report.as_uri()
    early = _dom(url, 200, tmp_path / "u1")
    late = _dom(url, 2500, tmp_path / "u2")
    f_early = int(re.search(r'data-frame="(\d+)"', early).group(1))
    f_late = int(re.search(r'data-frame="(\d+)"', late).group(1))
    assert f_late > f_early  # the animation advances with time
    errors = re.search(r'<pre id="errors"[^>]*>(.*?)</pre>', late, re.S).group(1)
    assert errors.strip() == ""  # no script errors
    assert late.count("<table") >= 2 and "points=" in late  # tables, and the walker was drawn
    shot = tmp_path / "report.png"
    subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'u3'}", "--virtual-time-budget=1500",
                    "--window-size=1100,1400", f"--screenshot={shot}", url], capture_output=True, timeout=120)
    assert shot.exists() and shot.stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.parametrize(
    "model,x0",
    [("compass", "0.2168948,-0.3170767,-1.0842765,-0.3972773"),
     ("torso3", "0.2269,-0.2269,-0.1396,-1.1519,-1.0388,-0.5910")],
)
def test_animation_and_report_for_the_other_walkers(model, x0, tmp_path):
    """``animate`` and ``report`` for the compass gait and the heavy-torso biped from their gait states: two
    steps drawn and a page with the walker's SVG. The fast cases draw the simplest walker, the rimless wheel
    and a model file's walker without geometry; only here are these two walkers' own drawings built."""
    gif, page = tmp_path / "w.gif", tmp_path / "r.html"
    r = runner.invoke(app, ["animate", model, "--x0", x0, "--steps", "2", "--fps", "10", "--out", str(gif), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["steps_completed"] == 2 and gif.exists()
    r = runner.invoke(app, ["report", model, "--x0", x0, "--steps", "2", "--out", str(page), "--json"])
    assert r.exit_code == 0, r.output
    assert "<svg id='walker'" in page.read_text()
