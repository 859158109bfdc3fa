"""Figures and numbers of docs/slip.md: the SLIP runner's gait, apex map, branch in alpha0, basin.

    python scripts/slip_figures.py            # writes docs/figures/slip_*.png and docs/figures/slip_results.json

Everything is computed through gaitcycle's public API on the built-in model ``slip``:
``find_gait`` (the period-1 gait), ``families.continuation`` in the angle of attack
alpha0 (fold and period doubling located), ``families.basin.compute_basin`` over the
apex height at a row of alpha0 values (the basin API grids section coordinates only, so
the parameter axis is a loop), and ``simulate`` for the phase portraits.
"""

from __future__ import annotations

import json
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

import gaitcycle as gc
from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, continuation, switch_branch
from gaitcycle.families.basin import BasinGrid, compute_basin

OUT = pathlib.Path(__file__).resolve().parent.parent / "docs" / "figures"
model = gc.models.slip
DOMAIN_NAMES = model.system.domain_names


def gait_numbers(g) -> dict:
    return {"apex_state": [float(v) for v in np.asarray(g.state)], "step_time": float(g.period),
            "multiplier": float(np.real(g.multipliers[0])),
            "trivial_multipliers": [abs(complex(v)) for v in np.asarray(g.trivial_multipliers)],
            "domain_times": [float(v) for v in np.asarray(g.domain_times).ravel()]
            if getattr(g, "domain_times", None) is not None else None}


def apex_map_curve(p, ys):
    """P(y) on a grid of apex heights (NaN where the runner falls), one stride each, batched."""
    xs = jax.vmap(lambda y: model.section.lift(jnp.atleast_1d(y), p))(jnp.asarray(ys))
    st = gc.stride_batch(model.system, xs, p)
    y1 = np.asarray(st.x_plus)[:, 1]
    return np.where(np.asarray(st.status) == 0, y1, np.nan)


def main():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    OUT.mkdir(parents=True, exist_ok=True)
    results = {}
    p = model.make_params()

    # ---- the gait
    g = gc.find_gait(model, gait="period1")
    results["gait"] = gait_numbers(g)
    print("gait", results["gait"])

    # ---- phase portraits, one panel per domain
    walk = gc.simulate(model.system, np.asarray(g.state), p, 1, samples_per_phase=200)
    dom = np.asarray(walk.domain)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for j, ax in enumerate(axes):
        sel = dom == j
        xj = np.asarray(walk.x)[sel]
        d = model.system.domains[j]
        if j == 1:
            ax.plot(xj[:, 0], xj[:, 2])
            ax.set_xlabel("r (m)"), ax.set_ylabel("r_dot (m/s)")
        else:
            ax.plot(xj[:, 1], xj[:, 3])
            ax.set_xlabel("y (m)"), ax.set_ylabel("y_dot (m/s)")
        ax.set_title(f"{d.name} (ends at {d.event})")
    fig.suptitle("SLIP period-1 gait, alpha0 = 68 deg: phase portraits per domain")
    fig.tight_layout()
    fig.savefig(OUT / "slip_phase.png", dpi=120)
    plt.close(fig)

    # ---- apex return map at three angles
    fig, ax = plt.subplots(figsize=(5.2, 4.6))
    ys = np.linspace(0.9, 1.35, 181)
    for a in (66.0, 67.0, 68.0, 69.5):
        pa = p.replace(alpha0=math.radians(a))
        ax.plot(ys, apex_map_curve(pa, ys), label=f"alpha0 = {a:g} deg")
    ax.plot(ys, ys, "k--", lw=0.8, label="y_{i+1} = y_i")
    ax.set_xlabel("apex height y_i (m)"), ax.set_ylabel("next apex height y_{i+1} (m)")
    ax.legend(fontsize=8), ax.set_title("apex return map at E = m (g h0 + v0^2/2)")
    fig.tight_layout()
    fig.savefig(OUT / "slip_apex_map.png", dpi=120)
    plt.close(fig)

    # ---- continuation in alpha0, both ways from 68 deg
    prob = GaitProblem(model, "alpha0", params={"alpha0": math.radians(68.0)})
    branches = []
    for sign in (+1, -1):  # up to the loss of the gait near 70.8 deg; down through the fold onto the upper branch
        opts = ContinuationOptions(p_min=math.radians(65.0), p_max=math.radians(72.0), ds=sign * 2e-3, ds_max=5e-3,
                                   max_points=300)
        branches.append(continuation(prob, PseudoArclength(), opts))
    specials = []
    for b in branches:
        for s in b.special_points:
            specials.append({"kind": s.kind, "alpha0_deg": math.degrees(s.param),
                             "bracket_deg": [math.degrees(v) for v in s.bracket],
                             "apex_height": float(np.asarray(s.section_state)[0]),
                             "multiplier": float(np.real(np.asarray(s.multipliers)[0]))})
    results["special_points"] = specials
    print("special points", specials)

    # ---- the period-2 branch born at the doubling: which way does it go (super- or subcritical)?
    up = branches[0]
    pd = next(s for s in up.special_points if s.kind == "period-doubling")
    b2 = switch_branch(prob, up, pd, PseudoArclength(),
                       ContinuationOptions(p_min=math.radians(66.0), p_max=math.radians(70.0), ds=1e-3, ds_max=2e-3,
                                           max_points=80))
    results["period2"] = {"alpha0_deg": np.degrees(b2.param).tolist(), "apex_heights": b2.orbit[:, :, 1].tolist(),
                          "multiplier": np.real(b2.multipliers[:, 0]).tolist(), "stable": np.asarray(b2.stable).tolist(),
                          "special_points": [(s.kind, math.degrees(s.param)) for s in b2.special_points],
                          "stop_reason": b2.stop_reason}
    print("period 2:", results["period2"]["special_points"], "stable anywhere:", bool(np.any(b2.stable)))

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.2))
    for b in branches:
        a = np.degrees(b.param)
        y = b.section_state[:, 0]
        mu = np.real(b.multipliers[:, 0])
        st = np.asarray(b.stable)
        ax0.plot(a, np.where(st, y, np.nan), "b-", lw=2)
        ax0.plot(a, np.where(~st, y, np.nan), "r--", lw=1)
        ax1.plot(a, mu, "k-")
    a2 = np.degrees(b2.param)
    for i in range(2):
        ax0.plot(a2, b2.orbit[:, i, 1], "m:", lw=1.5, label="period 2 (unstable)" if i == 0 else None)
    ax0.legend(fontsize=8, loc="upper left")
    for s in specials:
        ax0.plot(s["alpha0_deg"], s["apex_height"], "ko")
        ax0.annotate(s["kind"], (s["alpha0_deg"], s["apex_height"]), fontsize=8)
        ax1.plot(s["alpha0_deg"], s["multiplier"], "ko")
    ax1.axhline(1, color="grey", lw=0.5), ax1.axhline(-1, color="grey", lw=0.5)
    ax0.set_xlabel("alpha0 (deg)"), ax0.set_ylabel("apex height y* (m)")
    ax0.set_title("period-1 branch (solid: stable)")
    ax1.set_xlabel("alpha0 (deg)"), ax1.set_ylabel("multiplier (slope of the apex map)")
    ax1.set_ylim(-3, 3), ax1.set_title("the nontrivial multiplier")
    fig.tight_layout()
    fig.savefig(OUT / "slip_branch.png", dpi=120)
    plt.close(fig)

    # ---- basins: apex height x alpha0, and apex height x speed v0 (a 1-D basin over the apex height at each value)
    cmap = matplotlib.colors.ListedColormap(["#bbbbbb", "#ffcc66", "#cc3333", "#3366cc"])
    ys = np.linspace(0.88, 1.4, 105)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, name, values, unit, key in ((axes[0], "alpha0", np.linspace(65.0, 71.0, 25), "deg", "basin"),
                                        (axes[1], "v0", np.linspace(3.0, 8.0, 21), "m/s", "basin_speed")):
        labels = np.full((values.size, ys.size), -2, dtype=int)
        for i, v in enumerate(values):
            grid = BasinGrid(("y",), (ys[0],), (ys[-1],), (ys.size,))
            value = math.radians(v) if unit == "deg" else float(v)
            try:
                bas = compute_basin(model, grid, params={name: value}, steps=200, tol=1e-5, workers=0, chunk=ys.size)
                labels[i] = np.asarray(bas.labels).ravel()
            except gc.GaitcycleError as e:  # no gait found to label against at this value
                print(f"{name} = {v:g} {unit}: {e}")
                labels[i] = -3
        results[key] = {name: values.tolist(), "unit": unit, "apex_height": ys.tolist(), "labels": labels.tolist()}
        show = np.select([labels >= 0, labels == -1, labels == -2], [3, 2, 1], 0)
        ax.pcolormesh(values, ys, show.T, cmap=cmap, vmin=0, vmax=3, shading="nearest")
        ax.set_xlabel(f"{name} ({unit})"), ax.set_ylabel("initial apex height (m)")
    axes[0].set_title("basin at v0 = 5 m/s: blue runs onto the gait, red falls")
    axes[1].set_title("basin at alpha0 = 68 deg (energy m (g h0 + v0^2/2))")
    fig.tight_layout()
    fig.savefig(OUT / "slip_basin.png", dpi=120)
    plt.close(fig)

    (OUT / "slip_results.json").write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
