"""Two-link generalized nonlinear decoupling vs rigid decoupling (thesis 8.4-8.5), on the 0.858 m line.

Parameters: the staged regression (issue 5) of the embedded two-link dataset, which is
simulated - never the plant's truth. Plant: the simulated robot with Table 8.1's values,
Coulomb friction, encoder and LVDT quantisation.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from _issue7_fixtures import two_link_regression
from flexid.control import DesignError, design_decoupling, params_from_result
from flexid.control.decoupling import FlexibleJointModel, desired_states
from flexid.control.tasks import two_link_line_task
from flexid.errors import OptionError
from flexid.plants import get_plant
from flexid.results import Result
from flexid.validate import comparison_table, simulate_closed_loop


@functools.lru_cache(maxsize=None)
def _pair():
    res = two_link_regression()
    out = {}
    for rigid in (False, True):
        c = design_decoupling(res, rigid=rigid)
        out[c.method] = (c, simulate_closed_loop(c, "two-link-flexible-joint", "two-link-line"))
    return out


def test_model_matches_eq_8_7():
    p = get_plant("two-link-flexible-joint").params
    m = FlexibleJointModel(p)
    th2 = 0.7
    a11, a12 = p.A1 + 2 * p.Ac * np.cos(th2), p.A2 + p.Ac * np.cos(th2)
    M87 = np.array([[p.Im1 + a11, a12, a11], [a12, p.A2, a12], [a11, a12, a11]])
    np.testing.assert_allclose(m.M(np.array([0.1, th2, 0.0])), M87, rtol=1e-12)
    q, qd = np.array([0.1, th2, 0.01]), np.array([0.5, -0.3, 0.2])
    s = p.Ac * np.sin(th2)
    tl1 = qd[0] + qd[2]
    F87 = [p.Cm1 * qd[0] - 2 * s * tl1 * qd[1] - s * qd[1] ** 2,
           p.Cm2 * qd[1] + s * tl1 ** 2,
           -2 * s * tl1 * qd[1] - s * qd[1] ** 2 + p.Kj1 * q[2]]
    np.testing.assert_allclose(m.F(q, qd), F87, rtol=1e-12)


def test_feedforward_drives_the_exact_model_along_the_desired_states():
    # open loop, exact frictionless model: the feedforward (8.10) alone keeps the arm on the
    # desired states (5.4.2), so eq. 8.10 and the desired deflection are consistent
    from flexid.simulate.integrate import integrate

    p = dataclasses.replace(get_plant("two-link-flexible-joint").params, Fm1=0.0, Fm2=0.0)
    names = [f.name for f in dataclasses.fields(p)]
    res = Result(method="regress", names=tuple(names), values=[getattr(p, n) for n in names])
    c = design_decoupling(res, friction=False)
    task = two_link_line_task(settle=0.2)
    rt = c.runtime(task)
    plant = get_plant("two-link-flexible-joint", Fm1=0.0, Fm2=0.0)
    x0 = rt.ds["x"][:, 0]
    q0 = np.array([x0[0], x0[0] + x0[2], x0[1]])
    tr = integrate(plant, fs=1 / c.dt, n_samples=rt.N, u=rt.Tff, q0=q0)
    xd = rt.ds["x"]
    ql1 = xd[0] + xd[2]
    assert np.max(np.abs(tr.q[1] - ql1)) < 2e-3
    assert np.max(np.abs(tr.q[2] - xd[1])) < 2e-3


def test_generalized_decoupling_beats_rigid_decoupling():
    out = _pair()
    g = out["decoupling"][1].fit
    r = out["rigid-decoupling"][1].fit
    assert r["max_error_m"] / g["max_error_m"] >= 10          # thesis: factor 10
    assert g["max_error_m"] < 10e-3
    assert g["steady_state_error_m"] < 2e-3
    assert r["steady_state_error_m"] / g["steady_state_error_m"] >= 10   # thesis: 35 (1 mm vs 35 mm)
    assert g["steady_state_error_m"] < 0.5e-3                  # fig. 3.3: 0.2 mm with integral + phasing
    assert g["first_within_tolerance_s"] is not None and g["first_within_tolerance_s"] < 1.5   # thesis: 1.3 s
    assert g["settling_time_s"] is not None and g["settling_time_s"] < 1.5                     # ... and stays
    assert r["first_within_tolerance_s"] is None                          # rigid never reaches 2 mm


@pytest.mark.parametrize("opts", [dict(ki_hz=0.8), dict(deadband=0.005), dict(deadband=0.02),
                                  dict(delta_m=(1.5e-3) ** 2), dict(delta_i=8e-3)])
def test_the_steady_state_factor_is_robust_to_the_near_target_options(opts):
    # motor 2 (1.37 N m of friction on a light link) stops by stick-slip; the factor must not
    # hinge on one lucky stop (measured over these: 0.13-0.38 mm, factors 24-68)
    r = _pair()["rigid-decoupling"][1].fit
    c = design_decoupling(two_link_regression(), **opts)
    g = simulate_closed_loop(c, "two-link-flexible-joint", "two-link-line", poles=False).fit
    assert r["steady_state_error_m"] / g["steady_state_error_m"] >= 10


def test_integral_windup_past_the_target_makes_motor_2_hunt():
    # without the reset at the target (anti-windup) the integral torque that broke a motor
    # away drives it on past the target (kinetic = breakaway friction): a slow limit cycle
    c = design_decoupling(two_link_regression(), integral_reset=False)
    g = simulate_closed_loop(c, "two-link-flexible-joint", "two-link-line", poles=False).fit
    assert g["steady_state_error_m"] > 2 * _pair()["decoupling"][1].fit["steady_state_error_m"]


def test_every_loop_is_stable_on_the_true_plant():
    for c, r in _pair().values():
        assert np.max(np.abs(c.design_poles)) < 1
        assert r.fit["max_closed_loop_pole_modulus"] < 1
        assert r.fit["saturated_fraction"] == 0.0


def test_comparison_table():
    out = _pair()
    t = comparison_table([out["decoupling"][1], out["rigid-decoupling"][1]])
    assert t.columns[0] == "metric" and len(t.columns) == 3
    assert "max_normal_error_m" in [row[0] for row in t.rows]


def test_params_from_result_fills_only_what_it_is_told():
    res = two_link_regression()
    p, filled = params_from_result(res)
    assert filled == ["l1", "l2"]
    assert p.Kj1 == pytest.approx(res["Kj1"])
    part = Result(method="regress", names=("Im1", "Cm1", "Fm1"), values=[1.9, 1.4, 5.3])
    with pytest.raises(DesignError, match=r"no parameter\(s\) Cm2, Fm2, Kj1, A2, A1, Ac"):
        params_from_result(part)
    p2, filled2 = params_from_result(part, fill_defaults=("Cm2", "Fm2", "Kj1", "A2", "A1", "Ac", "l1", "l2"))
    assert "Kj1" in filled2 and p2.Im1 == 1.9
    c = design_decoupling(part, fill_defaults=("Cm2", "Fm2", "Kj1", "A2", "A1", "Ac", "l1", "l2"))
    assert c.settings["filled_from_defaults"] == filled2
    assert any("plant defaults" in w for w in c.warnings)


def test_wrong_model_kind_is_named():
    from flexid.lti import TransferFunction

    arx = Result(method="arx", model=TransferFunction([0, 1e-3], [1, -1.9, 0.95], 0.01))
    with pytest.raises(DesignError, match="holds a transfer function.*pole-placement"):
        design_decoupling(arx)


def test_task_outside_the_workspace():
    res = two_link_regression()
    with pytest.raises(OptionError, match="outside the workspace"):
        design_decoupling(res, task=two_link_line_task(p0=(1.2, 0.0), p1=(0.5, 0.5)))
    with pytest.raises(OptionError, match="outside the workspace"):
        design_decoupling(res, task=two_link_line_task(p0=(0.3, 0.0), p1=(-0.3, 0.0)))


def test_task_past_the_torque_limits():
    res = two_link_regression()
    with pytest.raises(DesignError, match=r"needs .* N m on torque\d .* past the limit"):
        design_decoupling(res, task=two_link_line_task(T=0.3))
    with pytest.raises(DesignError, match="past the limit"):
        design_decoupling(res, rigid=True, task=two_link_line_task(T=0.3))


def test_poles_that_cannot_be_placed():
    res = two_link_regression()
    with pytest.raises(DesignError, match="cannot be placed"):
        design_decoupling(res, poles=[-1.0, -2.0, 3.0, -4.0, -5.0, -6.0])
    with pytest.raises(DesignError, match="cannot be placed"):
        design_decoupling(res, poles=[-1.0, -2.0])
    with pytest.raises(DesignError, match="cannot be placed"):
        design_decoupling(res, rigid=True, poles=[1.0, -2.0])


def test_desired_states_rest_at_the_ends():
    p = get_plant("two-link-flexible-joint").params
    ds = desired_states(FlexibleJointModel(p), two_link_line_task(settle=0.5), 0.01, 151)
    x = ds["x"]
    np.testing.assert_allclose(x[2, [0, -1]], 0.0, atol=1e-6)       # no deflection at rest
    np.testing.assert_allclose(x[3:, -1], 0.0, atol=1e-6)
    assert np.max(np.abs(x[2])) > 1e-3                                  # deflection during the motion


def test_nonlinear_current_estimator_tracks_the_true_state():
    # 8.4.1: constant gain, nonlinear time update; velocities are not measured
    c, r = _pair()["decoupling"]
    q, qd, xh = r.arrays["q"], r.arrays["qd"], r.arrays["x_hat"]
    true = np.vstack([q[0], q[2], q[1] - q[0], qd[0], qd[2], qd[1] - qd[0]])
    err = xh - true
    assert np.max(np.abs(err[:3])) < 2e-4                       # positions: a few encoder / LVDT counts
    for i in (3, 4):                                            # motor velocities
        assert np.sqrt(np.mean(err[i] ** 2)) < 0.03 * np.max(np.abs(true[i]))
    assert np.sqrt(np.mean(err[5] ** 2)) < 0.15 * np.max(np.abs(true[5]))


def test_gain_table_over_poses():
    # 4.5.4: gains tabled along the path; the last entry is the final-pose gain of 8.4.2
    res = two_link_regression()
    c = design_decoupling(res, gain_table=5)
    tab = c.arrays["K_table"]
    assert tab.shape == (5, 2, 6)
    np.testing.assert_allclose(tab[-1], c.arrays["K"], rtol=1e-6, atol=1e-9)
    assert np.max(np.abs(tab[0] - tab[-1])) > 1e-3 * np.max(np.abs(tab[-1]))   # the gains do change
    r = simulate_closed_loop(c, "two-link-flexible-joint", "two-link-line", poles=False)
    assert r.fit["max_error_m"] < 10e-3
    with pytest.raises(OptionError, match="gain_table must be"):
        design_decoupling(res, gain_table=1)
