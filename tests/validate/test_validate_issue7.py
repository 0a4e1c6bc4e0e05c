"""flexid.validate: measurement model, model validation on data, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from flexid.data import read
from flexid.errors import NotFoundError, OptionError
from flexid.identify.arx import fit_arx
from flexid.lti import TransferFunction
from flexid.plants import get_plant
from flexid.results import Result
from flexid.simulate.datasets import dataset_path
from flexid.validate import measure_outputs, validate_model


def test_measurements_are_quantised_at_the_sensor_resolution():
    p = get_plant("two-link-flexible-joint")
    q = np.array([0.1234567, 0.1236, -0.5])
    y = measure_outputs(p, q, np.zeros(3), ("theta_m1", "q_j1"))
    r1 = p.encoder1_resolution
    assert y["theta_m1"] == pytest.approx(round(q[0] / r1) * r1)
    assert abs(y["q_j1"] / p.lvdt_resolution - round(y["q_j1"] / p.lvdt_resolution)) < 1e-9
    with pytest.raises(OptionError, match="no output 'strain'"):
        measure_outputs(p, q, np.zeros(3), ("strain",))


def test_model_validation_on_recorded_data():
    rec = read(dataset_path("one_link_beam"))
    h1 = fit_arx(rec.experiments["noise_1"], input="torque", output="strain", na=2, nb=0, nk=1,
                 prefilter=(2, 10.0), diagnostics=False)
    v = validate_model(h1, rec.experiments["noise_2"], recording=rec)
    assert v.method == "validate.model"
    assert v.fit["one_step_fit_pct"] > 95
    assert 50 < v.fit["simulation_fit_pct"] <= 100
    assert v.arrays["y_sim"].shape == v.arrays["y"].shape
    assert "residual_autocorr_max" in v.diagnostics
    # a good model of noise-free simulated data: near-perfect simulation fit
    rng = np.random.default_rng(0)
    from flexid.data import Experiment, Signal
    from scipy import signal as ss

    u = rng.standard_normal(2000)
    y = ss.lfilter([0, 0.5], [1, -0.9], u)
    e = Experiment("e", "random", [Signal("u", u, "N*m"), Signal("y", y, "rad")], 100.0)
    v2 = validate_model(TransferFunction([0, 0.5], [1, -0.9], 0.01, "u", "y"), e)
    assert v2.fit["simulation_fit_pct"] > 99.9


def test_model_validation_bad_input():
    rec = read(dataset_path("one_link_beam"))
    e = rec.experiments["noise_1"]
    with pytest.raises(OptionError, match="no discrete transfer function"):
        validate_model(Result(method="regress", names=("Kj1",), values=[1.0]), e)
    with pytest.raises(NotFoundError, match="no signal 'tau'"):
        validate_model(TransferFunction([0, 1.0], [1, -0.5], 0.005, "tau", "strain"), e)
    with pytest.raises(OptionError, match="sampled at 200 Hz, the model at 100 Hz"):
        validate_model(TransferFunction([0, 1.0], [1, -0.5], 0.01, "torque", "strain"), e)


def test_controller_plant_mismatch():
    from flexid.control import design_decoupling
    from flexid.validate import simulate_closed_loop

    p = get_plant("two-link-flexible-joint").params
    import dataclasses

    names = [f.name for f in dataclasses.fields(p)]
    c = design_decoupling(Result(method="regress", names=tuple(names), values=[getattr(p, n) for n in names]))
    with pytest.raises(OptionError, match="is for plant 'two-link-flexible-joint', got plant 'one-link-beam'"):
        simulate_closed_loop(c, "one-link-beam", "two-link-line")


def test_stick_substeps_bound_the_karnopp_stick_band():
    # the integrator locks a coordinate below v_tol = 2 F diag(M^-1) h; on the beam
    # diag(M^-1)[theta_m] = (1 + dPsi1^2)/I_t (module doc of the plant), so at 200 Hz the
    # band is 2 * 6 * 1.09 / 200 = 0.065 rad/s with one step per sample
    import math

    from flexid.validate.closed_loop import stick_substeps

    p = get_plant("one-link-beam")
    P = p.params
    band_1 = 2 * P.Fm * (1 + P.dPsi1 ** 2) / P.It / 200.0
    assert 0.05 < band_1 < 0.08
    n = stick_substeps(p, 200.0)
    assert n == math.ceil(band_1 / 5e-3)
    assert band_1 / n <= 5e-3 < band_1 / (n - 1)
    assert stick_substeps(p, 200.0, stick_velocity=1e-3) == math.ceil(band_1 / 1e-3)
    free = get_plant("one-link-beam", Fm=0.0)
    from flexid.simulate.integrate import choose_substeps

    assert stick_substeps(free, 200.0) == choose_substeps(free, 200.0)
    with pytest.raises(OptionError, match="stick_velocity"):
        stick_substeps(p, 200.0, stick_velocity=0.0)
