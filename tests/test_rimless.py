"""Rimless wheel: the engine against the closed form ω* = cot 2α √(4 (g/l) sin α sin γ), μ = cos² 2α."""

import numpy as np
import pytest

import gaitcycle as gc
from gaitcycle.models._rimless import fixed_point


@pytest.mark.parametrize("alpha,slope,g,l", [(0.4, 0.08, 9.81, 1.0), (0.3, 0.1, 9.81, 0.7), (0.6, 0.3, 1.0, 1.0)])
def test_closed_form_fixed_point_and_multiplier(alpha, slope, g, l):
    m = gc.models.rimless
    params = {"alpha": alpha, "slope": slope, "gravity": g, "leg_length": l}
    gait = gc.find_gait(m, params=params)
    w, mu = fixed_point(m.make_params(params))
    assert gait.state[1] == pytest.approx(float(w), rel=1e-9)
    # AD tangents are not error-controlled: ~1e-7 relative at rtol 1e-10 (test_stride tolerance study)
    assert gait.multipliers[0].real == pytest.approx(float(mu), rel=2e-6)
    assert gait.state[0] == pytest.approx(slope - alpha, abs=1e-15)
    assert gait.stable


def test_no_gait_when_the_closed_form_speed_cannot_pass_the_vertical():
    # ω* = 0.84 rad/s, but passing over the top from θ = γ − α needs 1.05 rad/s
    m = gc.models.rimless
    params = {"alpha": 0.3, "slope": 0.02, "gravity": 9.81, "leg_length": 0.7}
    with pytest.raises(gc.GaitNotFound, match="rolled back"):
        gc.find_gait(m, params=params)


def test_wheel_that_cannot_roll_over_is_a_fall():
    m = gc.models.rimless
    p = m.make_params({"alpha": 0.4, "slope": 0.08})
    s = gc.stride(m.system, np.array([0.08 - 0.4, 0.3]), p)  # too slow to pass the vertical
    assert int(s.status) == gc.StrideStatus.FELL
    assert np.all(np.isnan(np.asarray(s.x_plus)))


def test_invalid_wheel_parameters():
    m = gc.models.rimless
    with pytest.raises(ValueError, match="smaller than alpha"):
        m.make_params({"alpha": 0.1, "slope": 0.2})
    with pytest.raises(ValueError, match="alpha"):
        m.make_params({"alpha": 0.9})
