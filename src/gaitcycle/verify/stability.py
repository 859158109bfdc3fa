"""Multipliers enclosed by Gershgorin discs: proofs of stability and instability.

With V an approximate eigenvector matrix of mid DP (complex floats, exact as balls) and
M ⊃ V⁻¹ · DP(Z) · V computed in complex ball arithmetic (``acb_mat``, V⁻¹ enclosed by Arb),
every matrix A in the enclosure DP(Z) is similar to a matrix in M, so its eigenvalues lie in
the union of the discs D_i = {|λ − M_ii| ≤ Σ_{j≠i} |M_ij|} (Gershgorin), each D_i widened by the
radius of the ball M_ii. The fixed point z* lies in Z, so DP(z*) is such an A.

* **Stable**: every disc lies inside the open unit disc (|c_i| + r_i < 1), so ρ(DP(z*)) < 1.
* **Unstable**: one disc lies outside the closed unit disc (|c_i| − r_i > 1) and is disjoint
  from the others; a disc disjoint from the rest holds exactly one eigenvalue (by continuity
  from the diagonal), so DP(z*) has a multiplier of modulus > 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Disc", "gershgorin", "proves_stable", "proves_unstable"]


def _fl():
    import flint

    return flint


@dataclass(frozen=True)
class Disc:
    """A closed disc in ℂ: ``center`` (re, im floats) and ``radius`` (float, rounded up)."""

    center: tuple
    radius: float

    def to_dict(self):
        return {"center": [self.center[0], self.center[1]], "radius": self.radius}


def _up(x: float) -> float:
    return float(np.nextafter(x, np.inf))


def gershgorin(DP) -> list[Disc]:
    """The Gershgorin discs of V⁻¹ DP V for the arb_mat enclosure ``DP`` (m×m)."""
    fl = _fl()
    m = DP.nrows()
    mid = np.array([[float(DP[i, j].mid()) for j in range(m)] for i in range(m)])
    _, vecs = np.linalg.eig(mid)
    if not np.all(np.isfinite(vecs)) or abs(np.linalg.det(vecs)) < 1e-12:
        vecs = np.eye(m, dtype=complex)
    V = fl.acb_mat([[fl.acb(float(v.real), float(v.imag)) for v in row] for row in vecs])
    A = fl.acb_mat([[fl.acb(DP[i, j]) for j in range(m)] for i in range(m)])
    M = V.inv() * A * V
    discs = []
    for i in range(m):
        c = M[i, i]
        cr, ci = float(c.real.mid()), float(c.imag.mid())
        # |M_ii − center| ≤ |Re rad| + |Im rad|, rounded up; plus the off-diagonal row sum
        r = fl.arb(0)
        r += abs(c - fl.acb(cr, ci)).upper()
        for j in range(m):
            if j != i:
                r += abs(M[i, j]).upper()
        discs.append(Disc((cr, ci), _up(float(r.upper()))))
    return discs


def _abs_center(d: Disc):
    fl = _fl()
    return abs(fl.acb(d.center[0], d.center[1]))


def proves_stable(discs: list[Disc]) -> bool:
    """Every disc inside the open unit disc."""
    fl = _fl()
    return all(_abs_center(d) + fl.arb(d.radius) < 1 for d in discs)


def proves_unstable(discs: list[Disc]) -> bool:
    """One disc outside the closed unit disc, disjoint from every other disc."""
    fl = _fl()
    for i, d in enumerate(discs):
        if not (_abs_center(d) - fl.arb(d.radius) > 1):
            continue
        if all(abs(fl.acb(d.center[0], d.center[1]) - fl.acb(e.center[0], e.center[1])) > fl.arb(d.radius) + fl.arb(e.radius)
               for j, e in enumerate(discs) if j != i):
            return True
    return False
