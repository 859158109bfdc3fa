"""The papers' methods on top of the engine: perturbation theory, reductions, constraints."""
