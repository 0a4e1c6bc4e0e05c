"""Circle fits for the SCARA arm lengths (Farah sec. 2.3) on simulated tracker points."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexid.errors import IdentificationError
from flexid.identify.geometry import CircleMeasurements, fit_circle, fit_circles, fit_plane, simulate_circle_measurements
from flexid.plants import get_plant

SIGMA = 15e-6


@pytest.fixture(scope="module")
def scara():
    return get_plant("scara-s600")


def test_lengths_within_3_sigma_over_sqrt_n(scara):
    # wide arcs: the error bound 3 sigma / sqrt(N) is reachable (radius ~ sigma/sqrt(N), centre ~ sigma sqrt(2/N))
    n = 40
    for seed in range(5):
        m = simulate_circle_measurements(scara, seed=seed, q1_range=(0, 2 * math.pi * (1 - 1 / n)), n1=n,
                                         q2_range=(-0.9 * math.pi, 0.9 * math.pi), n2=n, q2_fixed=0.3, noise_m=SIGMA)
        r = fit_circles(m, plant=scara)
        assert r.names == ("L1", "L2", "R1") and r.units == ("m", "m", "m")
        assert abs(r["L2"] - scara.params.L2) < 3 * SIGMA / math.sqrt(n)
        # L1 joins two centres, each with per-axis error sigma sqrt(2/N)
        assert abs(r["L1"] - scara.params.L1) < 3 * SIGMA * math.sqrt(2 / n + 2 / n)
        assert r.fit["validation_mean_error_m"] < 10 * SIGMA


def test_farah_arcs_errors_match_stderr(scara):
    # Farah's 20 points over 45 deg and 14 over 40 deg: sub-mm, and inside the fit's own intervals
    z = []
    for seed in range(10):
        r = fit_circles(simulate_circle_measurements(scara, seed=seed, noise_m=SIGMA))
        z.append((r.values[:2] - [scara.params.L1, scara.params.L2]) / r.stderr[:2])
        assert abs(r["L1"] - scara.params.L1) < 1e-3 and abs(r["L2"] - scara.params.L2) < 1e-3
    assert np.all(np.abs(z) < 4)
    assert 0.4 < np.std(z) < 2.0


def test_noise_free_exact(scara):
    r = fit_circles(simulate_circle_measurements(scara, noise_m=0.0))
    assert r["L1"] == pytest.approx(scara.params.L1, abs=1e-9)
    assert r["L2"] == pytest.approx(scara.params.L2, abs=1e-9)
    assert len(r.tables["validation"].rows) == 5


def test_plane_and_circle_pieces():
    t = np.linspace(0, 1, 12)
    uv = np.column_stack([2 + 0.5 * np.cos(t), -1 + 0.5 * np.sin(t)])
    c = fit_circle(uv)
    assert np.allclose(c.centre, [2, -1]) and c.radius == pytest.approx(0.5)
    pl = fit_plane(np.column_stack([uv, 0.1 * uv[:, 0] + 3]))
    assert abs(abs(pl.basis[2] @ np.array([-0.1, 0, 1]) / math.hypot(0.1, 1)) - 1) < 1e-9


def test_collinear_points():
    line = np.column_stack([np.linspace(0, 1, 10), 2 * np.linspace(0, 1, 10), np.zeros(10)])
    with pytest.raises(IdentificationError, match="collinear"):
        fit_circle(line[:, :2])
    circ = np.column_stack([np.cos(np.linspace(0, 1, 10)), np.sin(np.linspace(0, 1, 10)), np.zeros(10)])
    with pytest.raises(IdentificationError, match="collinear"):
        fit_circles(CircleMeasurements(circ, line))
