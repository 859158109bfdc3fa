"""One self-contained HTML page: model, parameters, gait, figures, an animated walker, tables.

No network access is needed to view it: figures are inline PNG (base64), the walker is
an inline SVG driven by a small script with play/pause and a step slider. Script errors
are caught into ``#errors`` and the current frame is kept in the SVG's ``data-frame``
attribute, so a headless browser can check both.
"""

from __future__ import annotations

import base64
import html
import io
import json

import numpy as np

__all__ = ["render_report", "figure_to_data_uri"]


def figure_to_data_uri(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _table(header, rows, cls="") -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>'


def _json_in_script(obj) -> str:
    """JSON safe inside a <script> element (no '</' to close it early)."""
    return json.dumps(obj, sort_keys=True).replace("</", "<\\/")


def _frames_json(frames) -> str:
    lines = {k: np.round(v, 4).tolist() for k, v in frames.lines.items()}
    return json.dumps(
        {
            "times": np.round(frames.times, 4).tolist(),
            "stride": frames.stride.astype(int).tolist(),
            "lines": lines,
            "ground": np.round(frames.ground, 4).tolist(),
            "bounds": [float(b) for b in frames.bounds],
            "fell_at": frames.fell_at,
        }
    )


_SCRIPT = r"""
(function(){
  const errs = document.getElementById('errors');
  window.addEventListener('error', e => { errs.textContent += 'error: ' + e.message + '\n'; });
  const D = JSON.parse(document.getElementById('frames').textContent);
  const svg = document.getElementById('walker');
  const [x0, x1, y0, y1] = D.bounds;
  svg.setAttribute('viewBox', `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`);
  const NS = 'http://www.w3.org/2000/svg';
  const g = document.createElementNS(NS, 'line');
  g.setAttribute('x1', D.ground[0][0]); g.setAttribute('y1', -D.ground[0][1]);
  g.setAttribute('x2', D.ground[1][0]); g.setAttribute('y2', -D.ground[1][1]);
  g.setAttribute('class', 'ground'); svg.appendChild(g);
  const shapes = {};
  for (const [name, arr] of Object.entries(D.lines)) {
    let el;
    if (arr[0].length === 1) { el = document.createElementNS(NS, 'circle'); el.setAttribute('r', name === 'hip' ? 0.035 : 0.015); }
    else { el = document.createElementNS(NS, 'polyline'); }
    el.setAttribute('class', name.startsWith('stance') || name.startsWith('spoke') ? 'stance' : (name === 'hip' ? 'hip' : 'swing'));
    svg.appendChild(el); shapes[name] = el;
  }
  const slider = document.getElementById('slider'), label = document.getElementById('flabel');
  const btn = document.getElementById('play');
  slider.max = D.times.length - 1;
  let frame = 0, playing = true;
  function draw(i) {
    frame = i; svg.setAttribute('data-frame', String(i)); slider.value = i;
    for (const [name, el] of Object.entries(shapes)) {
      const pts = D.lines[name][i];
      if (pts.length === 1) { el.setAttribute('cx', pts[0][0]); el.setAttribute('cy', -pts[0][1]); }
      else { el.setAttribute('points', pts.map(p => `${p[0]},${-p[1]}`).join(' ')); }
    }
    const falling = D.fell_at !== null && D.stride[i] === D.fell_at;
    label.textContent = `t = ${D.times[i].toFixed(2)}, step ${D.stride[i] + 1}` + (falling ? ' (falling)' : '');
  }
  btn.addEventListener('click', () => { playing = !playing; btn.textContent = playing ? 'pause' : 'play'; });
  slider.addEventListener('input', () => { playing = false; btn.textContent = 'play'; draw(+slider.value); });
  draw(0);
  setInterval(() => { if (playing) draw((frame + 1) % D.times.length); }, 40);
})();
"""

_STYLE = """
body{font-family:system-ui,sans-serif;max-width:1000px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:0.6em 0 1.4em 0;font-size:0.92em}
td,th{border:1px solid #ccc;padding:0.25em 0.6em;text-align:left}
th{background:#f2f2f2} img{max-width:100%;margin:0.4em 0}
svg#walker{width:100%;height:320px;background:#fafafa;border:1px solid #ddd}
.ground{stroke:#666;stroke-width:0.02}.stance{stroke:#1f77b4;stroke-width:0.03;fill:none}
.swing{stroke:#d62728;stroke-width:0.03;fill:none}.hip{fill:#000}
.ok{color:#176b1a}.bad{color:#b00020}
"""


def render_report(*, title, model, params, gait, frames, figures, tables=(), notes="", integrator=None) -> str:
    """``figures``: list of (caption, data URI); ``tables``: list of (heading, header, rows).

    The page records how it was made (``io.meta.provenance``: package version, model,
    parameters, integrator settings) in a ``<meta name='generator'>`` tag, a line at its
    foot and a JSON block ``<script id='provenance'>``."""
    from ..io.meta import provenance

    made = provenance(model=model, params=params, integrator=integrator)
    param_rows = [(p.name, f"{params[p.name]:.10g}", p.unit, p.doc, p.range_text) for p in model.params]
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
        f"<meta name='generator' content='gaitcycle {html.escape(made['gaitcycle'])}'>",
        f"<style>{_STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1><p>{html.escape(model.citation)}</p>",
        "<h2>Parameters</h2>",
        _table(("name", "value", "unit", "meaning", "valid range"), param_rows, "params"),
    ]
    if gait is not None:
        mu = ", ".join(f"{v.real:+.6f}{v.imag:+.6f}i" if abs(v.imag) > 0 else f"{v.real:+.6f}" for v in gait.multipliers)
        rows = [(n, f"{v:+.10f}") for n, v in zip(model.state_names, gait.state)]
        rows += [("period", f"{gait.period:.8f}")]
        if gait.domain_times is not None and len(gait.domain_names) > 1:
            rows += [(f"time in domain {n!r}" + (f", stride {i + 1}" if gait.k > 1 else ""), f"{t:.8f}")
                     for i, row in enumerate(gait.domain_times) for n, t in zip(gait.domain_names, row)]
        rows += [("multipliers", mu),
                 ("max |μ|", f"{np.max(np.abs(gait.multipliers)):.6f}"),
                 ("stability", "stable" if gait.stable else "unstable"),
                 ("Newton residual", f"{gait.residual:.2e} ({gait.iterations} steps)")]
        parts += [f"<h2>Gait (period {gait.k})</h2>", _table(("quantity", "value"), rows, "gait")]
    parts += [
        "<h2>Walking</h2>",
        "<svg id='walker' data-frame='0' xmlns='http://www.w3.org/2000/svg' preserveAspectRatio='xMidYMid meet'></svg>",
        "<div><button id='play'>pause</button> <input id='slider' type='range' min='0' value='0' style='width:60%'>",
        " <span id='flabel'></span></div>",
    ]
    if figures:
        parts.append("<h2>Figures</h2>")
        for cap, uri in figures:
            parts.append(f"<figure><img alt='{html.escape(cap)}' src='{uri}'><figcaption>{html.escape(cap)}</figcaption></figure>")
    for heading, header, rows in tables:
        parts += [f"<h2>{html.escape(heading)}</h2>", _table(header, rows, "repro")]
    if notes:
        parts.append(f"<p>{html.escape(notes)}</p>")
    parts += [
        "<pre id='errors' style='color:#b00020'></pre>",
        f"<p><small>Made with gaitcycle {html.escape(made['gaitcycle'])}, integrator "
        f"{html.escape(made['integrator']['type'])} (rtol {made['integrator'].get('rtol', '')}, "
        f"atol {made['integrator'].get('atol', '')}).</small></p>",
        f"<script id='provenance' type='application/json'>{_json_in_script(made)}</script>",
        f"<script id='frames' type='application/json'>{_frames_json(frames)}</script>",
        f"<script>{_SCRIPT}</script></body></html>",
    ]
    return "".join(parts)
