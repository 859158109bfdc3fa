import os

os.environ.setdefault("GAITCYCLE_CACHE", os.path.join(os.path.dirname(__file__), "..", ".cache", "jax"))

import gaitcycle  # noqa: E402,F401  (float64 before any test builds arrays)
