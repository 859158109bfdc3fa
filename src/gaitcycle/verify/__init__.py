"""Computer-assisted proofs about gaits in ball arithmetic (python-flint / Arb).

``prove(model, params=..., gait=...)`` encloses the stride map of the model's own equations
over a small box around a float gait, proves by Krawczyk's test that exactly one gait lies in
the box, and decides its stability from Gershgorin discs of its multipliers (docs/proofs.md).
"""

from .prove import RADII, VERDICTS, WIDTH_BOUND, Proof, prove
from .stability import Disc

__all__ = ["Disc", "Proof", "RADII", "VERDICTS", "WIDTH_BOUND", "prove"]
