"""The ``"consistent"`` stage estimator (issue 18 item 3): weighted least squares with the
model's mass matrix ``M(q) >= 0`` on a grid of poses (an LMI per pose, cvxpy) and friction
``>= 0``, on base parameters.

The data come from a generator written here: a rigid planar 2-DOF arm (horizontal, no
gravity) carrying a concentrated payload, so the base parameters sit close to the boundary
``ZZ1 ZZ2 = MXL^2`` of physical consistency (a point mass on a massless link is on it),

    M(q2) = [[ZZ1 + ZZ2 + 2 MXL c2, ZZ2 + MXL c2], [ZZ2 + MXL c2, ZZ2]],
    tau = M(q2) q'' + MXL sin q2 [-(2 q1' q2' + q2'^2), q1'^2] + Fv q',

driven along sums of sines (both directions), inverse dynamics evaluated analytically,
positions quantised by a 2^14-count encoder plus noise, noise and an offset-free
quantisation on the torques.
"""

from __future__ import annotations

import numpy as np
import pytest

from flexid.data import Experiment, Recording
from flexid.errors import ConfigError
from flexid.identify.regression import (Equation, Param, Processing, RegressorModel, Selection, StageConfig,
                                        register_model, run_stage)
from flexid.identify.regression.physical import mass_matrix_lmis
from flexid.regressors import MassMatrix

# payload 2 kg at Lc2 = 0.3 m beyond joint 2, L1 = 0.4 m, light links (I1 = 0.01, I2 = 0.002 kg m^2)
M2, L1, LC2, I1, I2 = 2.0, 0.4, 0.3, 0.01, 0.002
TRUE = {"ZZ1": M2 * L1**2 + I1, "ZZ2": M2 * LC2**2 + I2, "MXL": M2 * L1 * LC2, "Fv1": 0.5, "Fv2": 0.2}
NAMES = ("ZZ1", "ZZ2", "MXL", "Fv1", "Fv2")
RES = 2 * np.pi / 2**14


def _j1(s):
    c, sn = s.cos("q2"), s.sin("q2")
    a1, a2, v1, v2 = s.a("q1"), s.a("q2"), s.v("q1"), s.v("q2")
    return {"ZZ1": a1, "ZZ2": a1 + a2, "MXL": 2 * c * a1 + c * a2 - sn * (2 * v1 * v2 + v2 * v2),
            "Fv1": v1}, s.u("torque1")


def _j2(s):
    c, sn = s.cos("q2"), s.sin("q2")
    a1, a2, v1 = s.a("q1"), s.a("q2"), s.v("q1")
    return {"ZZ2": a1 + a2, "MXL": c * a1 + sn * v1 * v1, "Fv2": s.v("q2")}, s.u("torque2")


MODEL = register_model(RegressorModel(
    name="test-planar-arm-lmi",
    params=(Param("ZZ1", "kg*m^2"), Param("ZZ2", "kg*m^2"), Param("MXL", "kg*m^2", None),
            Param("Fv1", "N*m*s/rad"), Param("Fv2", "N*m*s/rad")),
    equations=(Equation("j1", ("ZZ1", "ZZ2", "MXL", "Fv1"), ("q1", "q2", "torque1"), _j1),
               Equation("j2", ("ZZ2", "MXL", "Fv2"), ("q1", "q2", "torque2"), _j2)),
    mass_matrix=MassMatrix(("j1", "j2"), ({"q1": 1.0}, {"q2": 1.0}), pose=("q2",))))


def _mass(q2: float, p=TRUE) -> np.ndarray:
    c = np.cos(q2)
    return np.array([[p["ZZ1"] + p["ZZ2"] + 2 * p["MXL"] * c, p["ZZ2"] + p["MXL"] * c],
                     [p["ZZ2"] + p["MXL"] * c, p["ZZ2"]]])


def sines(rng, t, joints, band, n, low=0.3):
    """Each joint ``(amplitude, centre)``: ``centre + sum of n sines`` with random frequencies in
    ``band`` [Hz], phases and amplitudes (``low`` to 1 of ``amplitude / n``); returns q, q', q'' lists."""
    q, v, a = [], [], []
    for amp, centre in joints:
        w = 2 * np.pi * rng.uniform(*band, n)
        ph = rng.uniform(0, 2 * np.pi, n)
        am = amp * rng.uniform(low, 1.0, n) / n
        q.append(centre + (am * np.sin(np.outer(t, w) + ph)).sum(1))
        v.append((am * w * np.cos(np.outer(t, w) + ph)).sum(1))
        a.append((-am * w**2 * np.sin(np.outer(t, w) + ph)).sum(1))
    return q, v, a


def _record(seed: int, seconds: float = 2.0, fs: float = 200.0, noise: float = 0.3) -> Recording:
    """A short record: q2 moves little about 0.6 rad (MXL and ZZ1 barely separable)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fs)) / fs
    q, v, a = sines(rng, t, ((1.0, 0.0), (0.15, 0.6)), (0.2, 1.5), 3)
    c, sn = np.cos(q[1]), np.sin(q[1])
    p = TRUE
    tau1 = ((p["ZZ1"] + p["ZZ2"] + 2 * p["MXL"] * c) * a[0] + (p["ZZ2"] + p["MXL"] * c) * a[1]
            - p["MXL"] * sn * (2 * v[0] * v[1] + v[1] ** 2) + p["Fv1"] * v[0])
    tau2 = (p["ZZ2"] + p["MXL"] * c) * a[0] + p["ZZ2"] * a[1] + p["MXL"] * sn * v[0] ** 2 + p["Fv2"] * v[1]
    meas = {"q1": np.round((q[0] + rng.normal(0, RES, t.size)) / RES) * RES,
            "q2": np.round((q[1] + rng.normal(0, RES, t.size)) / RES) * RES,
            "torque1": np.round((tau1 + rng.normal(0, noise, t.size)) / 1e-3) * 1e-3,
            "torque2": np.round((tau2 + rng.normal(0, noise, t.size)) / 1e-3) * 1e-3}
    e = Experiment.from_arrays(meas, units={"q1": "rad", "q2": "rad", "torque1": "N*m", "torque2": "N*m"},
                               sample_rate=fs, name="r")
    return Recording([e], setup=None)


def _stage(estimator: str) -> StageConfig:
    return StageConfig("dyn", ("j1", "j2"), NAMES, Selection(names=("r",)), estimator=estimator,
                       processing=Processing(derivative="central", prefilter_cutoff_hz=10.0, zoh_inputs=False))


def _err(values) -> float:
    return float(sum((values[j] - TRUE[n]) ** 2 for j, n in enumerate(NAMES[:3])))


def test_mass_matrix_basis_is_the_analytic_mass_matrix():
    """The basis computed from the regressor (q'' unit vectors, q' = 0) is the generator's M(q)."""
    theta = np.array([TRUE[n] for n in NAMES])
    for q2 in (-2.0, 0.0, 0.6, np.pi):
        B = MODEL.mass_matrix_basis({"q2": q2}, NAMES)
        assert np.einsum("j,jab->ab", theta, B) == pytest.approx(_mass(q2), abs=1e-12)
    lmi = mass_matrix_lmis(MODEL, NAMES)
    assert len(lmi.poses) == 5  # 9 grid points over [-pi, pi], cos symmetric: 5 distinct matrices
    ev = min(np.linalg.eigvalsh(_mass(x))[0] for x in np.linspace(-np.pi, np.pi, 721))
    assert lmi.min_eig(theta)[0] == pytest.approx(ev, rel=1e-9)


def test_scara_s600_basis_matches_the_plants_mass_matrix():
    """The SCARA regressor model's declared mass matrix against the plant's own (Farah eq. 2)."""
    from flexid.plants import get_plant
    from flexid.regressors import get_model

    plant = get_plant("scara-s600")
    p = plant.params
    m = get_model("scara-s600")
    theta = {"ZZ1": p.m1 * p.Lc1**2 + p.I1 + p.m2 * p.L1**2, "ZZ2": p.m2 * p.Lc2**2 + p.I2,
             "MXL": p.m2 * p.L1 * p.Lc2, "Jm1": 0.0, "Jm2": 0.0}
    names = tuple(theta)
    for q2 in (-1.0, 0.0, 0.7, 2.5):
        B = m.mass_matrix_basis({"q2": q2}, names)
        Mq = np.einsum("j,jab->ab", np.array(list(theta.values())), B)
        assert Mq == pytest.approx(plant.link_mass_matrix(q2), rel=1e-12)


def test_consistent_estimator_on_a_short_noisy_record():
    """Seed 4: the unconstrained estimate has M(q) indefinite; the constrained one is consistent
    (smallest eigenvalue >= 0 within the solver's tolerance) and closer to the truth."""
    rec = _record(4)
    r = run_stage(_stage("consistent"), rec, model=MODEL)
    ph = r.physical
    u = np.array([ph["unconstrained"][n] for n in NAMES])
    assert ph["min_eig_unconstrained"] < 0 and not ph["consistent_unconstrained"]
    assert ph["min_eig"] >= -1e-7
    assert "mass_matrix" in ph["active"]
    assert _err(r.values) < 0.5 * _err(u)
    # the unconstrained estimate is the "wls" one
    w = run_stage(_stage("wls"), rec, model=MODEL)
    assert u == pytest.approx(w.values, rel=1e-9)
    assert any("not physically consistent" in x for x in r.warnings)
    assert r.to_result().diagnostics["physical"]["poses"] == 5


def test_consistent_without_a_mass_matrix_is_box_only():
    """A model that declares no mass matrix: only the bounds, solved by lsq_linear (the
    "constrained" estimator's path), reported as such."""
    plain = RegressorModel(name="test-planar-arm-nomm", params=MODEL.params, equations=MODEL.equations)
    r = run_stage(_stage("consistent"), _record(4), model=plain)
    assert r.physical["constraint"].startswith("bounds only")
    assert all(r.values[j] >= 0 for j in (0, 1, 3, 4))


def test_mass_matrix_declaration_errors():
    with pytest.raises(ConfigError, match="mass_matrix names equation"):
        RegressorModel(name="x", params=MODEL.params, equations=MODEL.equations,
                       mass_matrix=MassMatrix(("j1", "j3"), ({"q1": 1.0}, {"q2": 1.0}), pose=("q2",)))
    with pytest.raises(ConfigError, match="2 equations, 1 coordinates"):
        MassMatrix(("j1", "j2"), ({"q1": 1.0},), pose=("q2",))
    with pytest.raises(ConfigError, match="declares no mass_matrix"):
        RegressorModel(name="x", params=MODEL.params, equations=MODEL.equations).mass_matrix_basis({}, NAMES)


def test_kuka_basis_is_the_plants_mass_matrix_with_rigid_joints():
    """KUKA (link coordinates, rows r2 * 9.6, r3 * 9.7) against the plant's 4x4 M(q) with the
    rigid-joint constraint th_m = r th_l: T^T M T, T = [[r2, 0], [0, r3], [1, 0], [0, 1]]."""
    from flexid.plants import get_plant
    from flexid.regressors import get_model

    plant = get_plant("kuka-ir161")
    p = plant.params
    m = get_model("kuka-ir161")
    names = ("A2", "Ac", "Iz3", "Im2", "Im3")
    theta = np.array([getattr(p, n) for n in names])
    T = np.array([[p.r2, 0.0], [0.0, p.r3], [1.0, 0.0], [0.0, 1.0]])
    for l3 in (-1.2, 0.0, 0.4, 2.0):
        Mq = np.einsum("j,jab->ab", theta, m.mass_matrix_basis({"theta_l3": l3}, names,
                                                              constants={"r2": p.r2, "r3": p.r3}))
        assert Mq == pytest.approx(T.T @ plant.mass_matrix(np.array([0.0, 0.0, 0.3, l3])) @ T, rel=1e-12)


def test_consistent_from_a_plan_file_and_bad_bounds():
    from flexid.errors import OptionError
    from flexid.identify.regression import parse_job
    from flexid.identify.regression.physical import solve_mass_matrix

    job = parse_job({"job": {"model": "test-planar-arm-lmi"},
                     "stage": [{"name": "dyn", "unknowns": list(NAMES), "experiments": {"names": ["r"]},
                                "estimator": "consistent"}]})
    assert job.stages[0].estimator == "consistent"
    lmi = mass_matrix_lmis(MODEL, NAMES)
    A, b = np.eye(6, 5), np.ones(6)
    with pytest.raises(OptionError, match=r"bounds on unknown parameter\(s\) \['Fs9'\]"):
        solve_mass_matrix(A, b, lmi, lower={"Fs9": 0.0})
    with pytest.raises(OptionError, match="bounds of 'Fv1' are empty"):
        solve_mass_matrix(A, b, lmi, lower={"Fv1": 1.0}, upper={"Fv1": 0.0})


def test_two_link_basis_is_the_plants_link_mass_matrix():
    from flexid.plants import get_plant
    from flexid.regressors import get_model

    plant = get_plant("two-link-flexible-joint")
    p = plant.params
    names = ("A1", "A2", "Ac")
    theta = np.array([getattr(p, n) for n in names])
    for l2 in (-2.0, 0.0, 1.1):
        B = get_model("two-link-flexible-joint").mass_matrix_basis({"theta_l2": l2}, names)
        assert np.einsum("j,jab->ab", theta, B) == pytest.approx(
            plant.mass_matrix(np.array([0.0, 0.0, l2]))[1:, 1:], rel=1e-12)
