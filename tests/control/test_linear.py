"""One-link state feedback (thesis 3.4-3.5, 6.4): model, gains, estimator, errors, file."""

from __future__ import annotations

import numpy as np
import pytest

from _issue7_fixtures import beam_models
from flexid.control import Controller, DesignError, design_state_feedback
from flexid.control.linear import CascadeModel, replaced_pole_targets
from flexid.lti import TransferFunction
from flexid.plants import get_plant
from flexid.results import Result


def test_cascade_model_is_h2_times_h1():
    h1, h2, s, _, _ = beam_models()
    cm = CascadeModel(h1.model, h2.model)
    f = np.array([0.5, 2.0, 2.87, 4.9, 20.0])
    np.testing.assert_allclose(cm.freqresp(f, cm.c_theta), s.model.freqresp(f), rtol=1e-9)
    np.testing.assert_allclose(cm.freqresp(f, cm.c_strain), h1.model.freqresp(f), rtol=1e-9)


def test_na_is_the_rigid_body_gain():
    _, _, s, _, _ = beam_models()
    c = design_state_feedback(s)
    # eq. 3.26: N_a of theta_m equals the series result's, and the inertia of the beam within 5 %
    assert c.settings["N_a"] == pytest.approx(s.n_a, rel=1e-9)
    assert c.settings["N_a"] == pytest.approx(get_plant("one-link-beam").params.It, rel=0.05)


def test_pole_rule_replaces_resonance_and_rigid_poles():
    _, _, s, tip, _ = beam_models()
    c = design_state_feedback(s, f_dominant=5.0, tip=tip)
    dt = c.dt
    w = 2 * np.pi * 5.0
    expected = np.sort(np.abs(np.exp(np.array([-w, -w, (-0.707 + 0.7072j) * w, (-0.707 - 0.7072j) * w]) * dt)))
    np.testing.assert_allclose(np.sort(np.abs(c.design_poles)), expected, rtol=1e-3)
    assert len(c.settings["replaced_open_loop_poles"]) == 4


def test_rule_keeps_good_poles():
    z = np.array([0.5, 0.999 * np.exp(0.15j), 0.999 * np.exp(-0.15j), 1.0, 1.0])
    desired, bad = replaced_pole_targets(z, 0.005, 5.0)
    assert bad.tolist() == [False, True, True, True, True]
    assert 0.5 in desired


def test_current_estimator_poles():
    _, _, s, _, _ = beam_models()
    c = design_state_feedback(s, f_estimator=20.0)
    n1 = c.settings["n1"]
    A1 = c.arrays["F"][:n1, :n1]
    cs = c.arrays["c_strain"][:n1]
    L = c.arrays["L"]
    ev = np.linalg.eigvals(A1 - np.outer(L, cs @ A1))
    np.testing.assert_allclose(np.sort(np.abs(ev)), np.sort(np.abs(c.arrays["estimator_poles"])), rtol=1e-6)


def test_lqr_designs_a_loop_stable_on_the_true_plant():
    from flexid.validate import closed_loop_poles

    _, _, s, tip, _ = beam_models()
    c = design_state_feedback(s, method="lqr", tip=tip)
    assert np.max(np.abs(c.design_poles)) < 1
    assert np.max(np.abs(closed_loop_poles(c, get_plant("one-link-beam"), "one-link-6.4.3"))) < 1


def test_wrong_model_kind_is_named():
    h1, h2, s, _, _ = beam_models()
    with pytest.raises(DesignError, match=r"H1 \(torque -> strain\).*single transfer function"):
        design_state_feedback(Result(method="arx", model=TransferFunction([0, 1e-3], [1, -1.9, 0.95], 0.005,
                                                                           "torque", "theta_m")))
    with pytest.raises(DesignError, match="parameter result.*decoupling"):
        design_state_feedback(Result(method="regress", names=("Im1", "Kj1"), values=[1.9, 1223.0]))
    with pytest.raises(DesignError, match="double-integrator denominator"):
        design_state_feedback(h1, h1)
    with pytest.raises(DesignError, match="input delay"):
        design_state_feedback(TransferFunction([1e-7, 1e-7], [1, -1.9, 0.95], 0.005), h2)


def test_poles_that_cannot_be_placed():
    _, _, s, _, _ = beam_models()
    with pytest.raises(DesignError, match=r"cannot be placed.*\|z\| < 1"):
        design_state_feedback(s, poles=[0.5, 0.5, 1.2, 0.3])
    with pytest.raises(DesignError, match="4 poles given|3 poles given"):
        design_state_feedback(s, poles=[0.5, 0.5, 0.3])
    with pytest.raises(DesignError, match="conjugate pairs"):
        design_state_feedback(s, poles=[0.5, 0.5, 0.3 + 0.2j, 0.3 + 0.1j])
    with pytest.raises(DesignError, match="Nyquist"):
        design_state_feedback(s, f_dominant=150.0)
    # an uncontrollable model: H1's pole cancelled by a zero of H2 is not enough; a zero gain is
    h1 = TransferFunction([0.0, 1e-7], [1, -1.9, 0.95], 0.005)
    h2 = TransferFunction([0.0, 0.0, 0.0], [1, -2, 1], 0.005)
    with pytest.raises(DesignError, match="not controllable"):
        design_state_feedback(h1, h2)


def test_controller_file_round_trip(tmp_path):
    _, _, s, tip, _ = beam_models()
    c = design_state_feedback(s, tip=tip)
    p = tmp_path / "c.h5"
    c.save(p)
    c2 = Controller.load(p)
    assert c2.method == "pole-placement" and c2.plant == "one-link-beam"
    np.testing.assert_array_equal(c2.arrays["K"], c.arrays["K"])
    assert c2.settings["N_a"] == c.settings["N_a"]
    r1, r2 = c.runtime("one-link-6.4.3"), c2.runtime("one-link-6.4.3")
    y = {"theta_m": 0.01, "strain": 1e-5}
    assert r1.step(10, y)[0] == r2.step(10, y)[0]


def test_controller_file_errors(tmp_path):
    from flexid.errors import DataFormatError, NotFoundError

    with pytest.raises(NotFoundError, match="no such file"):
        Controller.load(tmp_path / "none.h5")
    _, _, s, _, _ = beam_models()
    s.save(tmp_path / "m.h5")
    with pytest.raises(DataFormatError, match="not a flexid controller file"):
        Controller.load(tmp_path / "m.h5")


def test_prediction_estimator_is_stable_but_current_is_the_default():
    from flexid.validate import closed_loop_poles

    _, _, s, tip, _ = beam_models()
    c = design_state_feedback(s, tip=tip, estimator="prediction")
    n1 = c.settings["n1"]
    A1 = c.arrays["F"][:n1, :n1]
    ev = np.linalg.eigvals(A1 - np.outer(c.arrays["L"], c.arrays["c_strain"][:n1]))
    np.testing.assert_allclose(np.sort(np.abs(ev)), np.sort(np.abs(c.arrays["estimator_poles"])), rtol=1e-6)
    assert np.max(np.abs(closed_loop_poles(c, get_plant("one-link-beam"), "one-link-6.4.3"))) < 1
    assert design_state_feedback(s).settings["estimator"] == "current"
    with pytest.raises(Exception, match="estimator must be"):
        design_state_feedback(s, estimator="kalman")


def test_measurement_filter_goes_into_the_model():
    # 6.3.3 / eq. 6.5-6.7: the 10 Hz Butterworth on strain and angle extends the model; its
    # poles are copied to the closed loop; with it the 7 Hz design of 6.4.2 is stable on the plant
    from flexid.signals.filters import butterworth
    from flexid.validate import closed_loop_poles

    _, _, s, tip, _ = beam_models()
    c = design_state_feedback(s, tip=tip, f_dominant=7.0, measurement_filter=(2, 10.0))
    assert c.settings["n1"] == 4                                   # x1..x4 as in eq. 6.7
    fp = np.roots(butterworth(2, 10.0, 200.0).a)
    for p in fp:
        assert np.min(np.abs(c.design_poles - p)) < 1e-6
    assert np.max(np.abs(closed_loop_poles(c, get_plant("one-link-beam"), "one-link-6.4.3"))) < 1
    c0 = design_state_feedback(s, tip=tip, f_dominant=7.0)
    assert np.max(np.abs(closed_loop_poles(c0, get_plant("one-link-beam"), "one-link-6.4.3"))) > 1
