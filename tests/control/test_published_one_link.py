"""Thesis 6.4.2: the gains K1-K6 from the thesis' own identified model (eq. 6.3, 6.10, 6.11).

The published model is rebuilt from the numbers the thesis states (4.89 Hz / 0.03,
2.87 Hz / 0.008, H1(1) = -170.96 (um/m)/V, 1/N_a = 0.1577 mm/V per sample^2); the known
truth of these tests is the thesis' text.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexid.control.linear import design_state_feedback, published_one_link_model
from flexid.errors import OptionError

#: thesis 6.4.2, printed for "dominant poles at 7 Hz"
K_THESIS = np.array([0.641, -1.85, 1.46, -0.248, 1.12e4, -1.06e4])


def _pair(den, dt=0.005):
    r = np.roots(den)[0]
    s = np.log(r) / dt
    return abs(s) / (2 * math.pi), -s.real / abs(s)


def test_the_reconstructed_model_has_the_thesis_stated_characteristics():
    r = published_one_link_model()
    st = {s.name: s.model for s in r.stages}
    h1, h2 = st["H1"], st["H2"]
    f, z = _pair(h1.den)
    assert f == pytest.approx(4.89, rel=1e-9) and z == pytest.approx(0.03, rel=1e-9)
    f, z = _pair(h2.num)
    assert f == pytest.approx(2.87, rel=1e-9) and z == pytest.approx(0.008, rel=1e-9)
    h1_dc = h1.num.sum() / h1.den.sum()
    assert h1_dc == pytest.approx(-170.96, rel=1e-9)                     # eq. 6.11 (sign of eq. 6.3)
    assert 840.0 * h2.num.sum() * h1_dc == pytest.approx(0.1577, rel=1e-9)  # eq. 6.10, mm/V per sample^2
    # and it agrees with the printed eq. 6.3 within one unit of the last printed digit
    # (0.9908 against 0.990: the printed a2 is about zeta = 0.033)
    assert h1.den[1] == pytest.approx(-1.97, abs=0.005) and h1.den[2] == pytest.approx(0.990, abs=0.001)
    assert h1.num[1] == pytest.approx(-3.80, abs=0.25)


def test_printed_gains_are_those_of_dominant_poles_at_8_hz_not_7():
    m = published_one_link_model()
    k8 = design_state_feedback(m, f_dominant=8.0, measurement_filter=(2, 10.0)).array("K")
    np.testing.assert_allclose(k8, K_THESIS, rtol=0.01)                  # all six within 1 %
    k7 = design_state_feedback(m, f_dominant=7.0, measurement_filter=(2, 10.0)).array("K")
    assert abs(k7[4] / K_THESIS[4] - 1) > 0.25                           # 7 Hz: K5 about 32 % low


def test_printed_coefficients_lose_the_rigid_body_gain():
    # eq. 6.3's H2 numerator printed to 3 digits sums to -2e-6 instead of about -1.1e-6
    h2 = {s.name: s.model for s in published_one_link_model(reading="printed").stages}["H2"]
    assert h2.num.sum() == pytest.approx(-2e-6, rel=1e-6)


def test_unknown_reading_is_refused():
    with pytest.raises(OptionError, match="reading must be 'reconstructed' or 'printed', got 'typed'"):
        published_one_link_model(reading="typed")
