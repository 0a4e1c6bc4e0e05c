"""The SCARA template's dynamic stage with the ``"consistent"`` estimator (issue 18, "Short
records"), on 10 s records of a rigid Adept Cobra S600 generated here (Farah eq. 2, Table 2
values, no motor-side inertia, horizontal: no gravity):

    tau1 = (ZZ1 + ZZ2 + 2 MXL c2) q1'' + (ZZ2 + MXL c2) q2'' - MXL s2 (2 q1' q2' + q2'^2) + Fv1 q1' + Fs1 sgn q1'
    tau2 = (ZZ2 + MXL c2) q1'' + ZZ2 q2'' + MXL s2 q1'^2 + Fv2 q2' + Fs2 sgn q2'

The motion is a random sum of sines on each joint (both directions), the elbow about
``q2 = -pi/2`` where ``cos q2`` is small, so a short record leaves MXL poorly determined
(the embedded 10 s record gives MXL 0.36 +- 0.15 against 0.453; here the spread of MXL
over seeds is about 0.2). Motor and link encoders quantised (2^16 counts/rev) with noise,
torques with 2 N m noise (Farah 2.4.2 quotes a torque error of 1.7 N m std) and 1 mN m
quantisation.
The friction is given at its true value (the template's friction stages are tested
elsewhere).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from flexid.data import Experiment, Recording
from flexid.identify.regression import Selection, run_stage
from flexid.identify.regression.templates import template
from test_mass_matrix_lmi import sines  # the same motion generator (tests/identify on sys.path)

# Farah Table 2 and sec. 2.3
M1, M2, LC1, LC2, I1, I2, L1 = 12.0, 6.21, 0.12, 0.225, 0.082, 0.212, 0.324489
TRUE = {"ZZ1": M1 * LC1**2 + I1 + M2 * L1**2, "ZZ2": M2 * LC2**2 + I2, "MXL": M2 * L1 * LC2}
FRICTION = {"Fs1": 2.73, "Fv1": 23.12, "Fs2": 3.61, "Fv2": 8.915}
RES = 2 * np.pi / 2**16
BASE = ("ZZ1", "ZZ2", "MXL")


def _record(seed: int, seconds: float = 10.0, fs: float = 1000.0, noise: float = 2.0) -> Recording:
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fs)) / fs
    q, v, a = sines(rng, t, ((0.3, 0.0), (0.03, -np.pi / 2)), (0.3, 2.0), 4, low=0.4)
    c, s = np.cos(q[1]), np.sin(q[1])
    zz1, zz2, mxl = TRUE["ZZ1"], TRUE["ZZ2"], TRUE["MXL"]
    tau1 = ((zz1 + zz2 + 2 * mxl * c) * a[0] + (zz2 + mxl * c) * a[1] - mxl * s * (2 * v[0] * v[1] + v[1] ** 2)
            + FRICTION["Fv1"] * v[0] + FRICTION["Fs1"] * np.sign(v[0]))
    tau2 = ((zz2 + mxl * c) * a[0] + zz2 * a[1] + mxl * s * v[0] ** 2
            + FRICTION["Fv2"] * v[1] + FRICTION["Fs2"] * np.sign(v[1]))

    def enc(x):
        return np.round((x + rng.normal(0, RES, t.size)) / RES) * RES

    def trq(x):
        return np.round((x + rng.normal(0, noise, t.size)) / 1e-3) * 1e-3

    meas = {"q1": enc(q[0]), "q2": enc(q[1]), "theta_m1": enc(q[0]), "theta_m2": enc(q[1]),
            "torque1": trq(tau1), "torque2": trq(tau2)}
    units = {k: ("N*m" if k.startswith("torque") else "rad") for k in meas}
    e = Experiment.from_arrays(meas, units=units, sample_rate=fs, name="short")
    return Recording([e], setup="scara-s600")


def _inertia_stage():
    """The template's dynamic stage (the embedded dataset only supplies its configuration)."""
    st = template("scara").stages[-1]
    assert st.name == "inertia" and st.estimator == "consistent"
    return dataclasses.replace(st, experiments=Selection(names=("short",)), repeat=False)


def _run(seed: int, cfg):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = run_stage(cfg, _record(seed), model="scara-s600", known={k: (v, 0.0) for k, v in FRICTION.items()})
    u = np.array([r.physical["unconstrained"][n] for n in BASE])
    c = np.array([r.value(n) for n in BASE])
    return r, u, c


def _mass(q2: float, theta) -> np.ndarray:
    zz1, zz2, mxl = theta
    c = np.cos(q2)
    return np.array([[zz1 + zz2 + 2 * mxl * c, zz2 + mxl * c], [zz2 + mxl * c, zz2]])


def _consistent(theta) -> float:
    """Smallest eigenvalue of [[ZZ1, MXL], [MXL, ZZ2]] (M(q2) >= 0 for all q2 exactly when >= 0)."""
    return float(np.linalg.eigvalsh(np.array([[theta[0], theta[2]], [theta[2], theta[1]]]))[0])


def test_scara_dynamic_stage_short_record_is_consistent():
    """Seed 33: the unconstrained estimate has MXL beyond sqrt(ZZ1 ZZ2) (M(q2) indefinite near
    q2 = 0); the constrained estimate is physically consistent, on the boundary, nearer the truth."""
    cfg = _inertia_stage()
    r, u, c = _run(33, cfg)
    truth = np.array([TRUE[n] for n in BASE])
    ph = r.physical
    assert ph["poses"] == 5 and ph["constraint"].startswith("M(q) >= 0")
    # the reported smallest eigenvalue is M(q2)'s over the grid; M's smallest eigenvalue is concave
    # in c2 = cos q2, so its minimum over all q2 is at q2 = 0 or pi, both on the grid
    dense = min(np.linalg.eigvalsh(_mass(x, u))[0] for x in np.linspace(-np.pi, np.pi, 721))
    assert ph["min_eig_unconstrained"] == pytest.approx(dense, rel=1e-9)
    assert _consistent(u) < 0
    assert ph["min_eig_unconstrained"] < 0 and not ph["consistent_unconstrained"]
    assert _consistent(c) >= -1e-6 and "mass_matrix" in ph["active"]
    assert np.sum((c - truth) ** 2) < np.sum((u - truth) ** 2)
    # the stderr of MXL is large on this short record (the poorly excited coupling)
    assert r.stderr[BASE.index("MXL")] > 0.05


@pytest.mark.slow
def test_scara_short_records_constrained_mse_is_lower():
    """100 seeded 10 s records (about 30 s of CPU): mean squared error on (ZZ1, ZZ2, MXL),
    constrained against unconstrained (measured: 0.0577 against 0.0784 kg^2 m^4, 15 of the
    100 unconstrained estimates physically inconsistent, none worse; docs/methods.md)."""
    cfg = _inertia_stage()
    truth = np.array([TRUE[n] for n in BASE])
    eu, ec, bad = [], [], 0
    for seed in range(100):
        r, u, c = _run(seed, cfg)
        eu.append(np.sum((u - truth) ** 2))
        ec.append(np.sum((c - truth) ** 2))
        bad += not r.physical["consistent_unconstrained"]
        assert _consistent(c) >= -1e-6, seed
    assert 8 <= bad <= 25
    assert np.mean(ec) < 0.85 * np.mean(eu)
