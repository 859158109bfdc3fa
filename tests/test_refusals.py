"""Every solver output is checked against its own definition before it is returned."""

import numpy as np

from gaitcycle.cycles.gait import _defect

OK = dict(z=np.array([0.2, -0.2, 0.01]), times=np.array([3.88]), nontrivial=np.array([0.5 + 0.1j, 0.5 - 0.1j]),
          trivial=np.array([0.0]), residual=1e-12)


def test_a_gait_passes_its_own_checks():
    assert _defect(**OK) == ""


def test_zero_negative_or_nonfinite_step_times_are_refused():
    for t in ([0.0], [-1.0], [np.nan], [np.inf], [3.0, 0.0]):
        assert "step times" in _defect(**{**OK, "times": np.array(t)})


def test_nonfinite_state_residual_or_multipliers_are_refused():
    assert "not finite" in _defect(**{**OK, "z": np.array([np.nan, 0.0, 0.0])})
    assert "residual" in _defect(**{**OK, "residual": np.inf})
    assert "multipliers" in _defect(**{**OK, "nontrivial": np.array([np.nan + 0j, 0j])})
    assert "multipliers" in _defect(**{**OK, "trivial": np.array([np.inf + 0j])})
