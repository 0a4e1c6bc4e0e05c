"""Root-to-mode uncertainty (``flexid.lti.modes_with_stderr``) against Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from flexid.lti import modes_with_stderr, roots_to_modes

DT = 0.01
F0, Z0 = 4.89, 0.03      # the beam's resonance (thesis 6.3)


def _poly_z():
    s = -Z0 * 2 * np.pi * F0 + 1j * 2 * np.pi * F0 * np.sqrt(1 - Z0**2)
    r = np.exp(s * DT)
    return np.real(np.poly([r, np.conj(r)]))   # z^2 + a1 z + a2


def test_modes_without_covariance_are_roots_to_modes():
    p = _poly_z()
    modes, roots = modes_with_stderr(p, dt=DT)
    ref = roots_to_modes(np.roots(p), DT)
    assert [m.freq_hz for m in modes] == pytest.approx([m.freq_hz for m in ref], rel=1e-12)
    assert modes[0].freq_hz == pytest.approx(F0, rel=1e-9) and modes[0].damping == pytest.approx(Z0, rel=1e-9)
    assert modes[0].freq_hz_stderr is None and len(roots) == 2


def test_known_coefficients_have_zero_error():
    modes, _ = modes_with_stderr(_poly_z(), np.zeros((3, 3)), dt=DT)
    assert modes[0].freq_hz_stderr == 0.0 and modes[0].damping_stderr == 0.0


@pytest.mark.parametrize("domain", ["z", "s"])
def test_delta_method_matches_monte_carlo(domain):
    """Coefficients perturbed with a known covariance: the first-order errors hold within 5 %."""
    rng = np.random.default_rng(11)
    if domain == "z":
        p, kw = _poly_z(), {"dt": DT}
        sd = np.array([0.0, 2e-5, 2e-5])           # monic: the leading coefficient is known
    else:
        w = 2 * np.pi * F0
        scale = w
        p, kw = np.array([1.0, 2 * Z0, 1.0]), {"scale": scale}   # s'^2 + 2 zeta s' + 1, s' = s / w
        sd = np.array([0.0, 1e-3, 1e-3])
    cov = np.diag(sd**2)
    modes, _ = modes_with_stderr(p, cov, **kw)
    draws = p + rng.standard_normal((4000, 3)) * sd
    fz = []
    for d in draws:
        m = [x for x in roots_to_modes(np.roots(d) * (1.0 if domain == "z" else kw["scale"]),
                                       DT if domain == "z" else None) if x.freq_hz > 1.0][0]
        fz.append((m.freq_hz, m.damping))
    fz = np.array(fz)
    assert modes[0].freq_hz_stderr == pytest.approx(fz[:, 0].std(), rel=0.05)
    assert modes[0].damping_stderr == pytest.approx(fz[:, 1].std(), rel=0.05)
