"""ARX on records flexid did not make: operating points (detrend), validation that agrees
with ``validate-model``, SRIV on the Silverbox, readable sampling zeros, the Welch check's
band. Generators are written here (not flexid's simulator); the public recordings are read
from ``../shared/data/real`` and the tests skip when it is absent."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy import signal as ss
from typer.testing import CliRunner

from cli.main import app
from flexid.data import Experiment, Recording, Signal, write
from flexid.errors import FlexidWarning, OptionError
from flexid.identify import fit_arx
from flexid.validate import validate_model

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"
RPM = 60.0 / (2 * np.pi)   # rad/s -> rpm


def quiet(*args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        return fit_arx(*args, **kw)


def tau_of(res, fs):
    """Time constant [s] of a first-order ARX result (a1 = -exp(-dt/tau))."""
    return -1.0 / fs / math.log(-res.values[0])


# ----------------------------------------------------------------------------- generators
def motor_at_operating_point(seed=0, fs=1000.0, tau=0.3, n=9000):
    """Velocity of a motor with viscous and Coulomb friction, J dv/dt = u - B v - Fc, running at
    an operating point (u0 = 0.05 N m) with torque steps +0.01 and -0.01 N m (both directions);
    exact zero-order-hold discretisation. Measured: the torque with noise and 12-bit-like
    quantisation, the velocity in rpm with noise and quantisation."""
    rng = np.random.default_rng(seed)
    B, Fc = 1e-3, 0.02
    J = tau * B
    u = np.full(n, 0.05)
    u[n // 3:] += 0.01
    u[2 * n // 3:] -= 0.02
    a = math.exp(-B / J / fs)
    b = (1 - a) / B
    v = np.empty(n)
    v[0] = (u[0] - Fc) / B
    for k in range(n - 1):
        v[k + 1] = a * v[k] + b * (u[k] - Fc)
    u_meas = np.round((u + 1e-4 * rng.standard_normal(n)) / 2e-5) * 2e-5
    v_meas = np.round((v * RPM + 0.05 * rng.standard_normal(n)) / 0.01) * 0.01
    return Experiment("step", "step", [Signal("torque", u_meas, "N*m"), Signal("speed", v_meas, "rpm")], fs)


def second_order_not_at_rest(seed, n=3000, fs=200.0, name="val", offsets=True):
    """A lightly damped pair driven by noise, started from a large initial state and (with
    ``offsets``) sitting on an output offset of 2 rad and an input offset of 0.3 N m; noise on
    both signals."""
    rng = np.random.default_rng(seed)
    w = 2 * np.pi * 5.0
    z = 0.05
    p = np.exp((-z * w + 1j * w * math.sqrt(1 - z * z)) / fs)
    den = np.real(np.poly([p, np.conj(p)]))
    num = np.array([0.0, 0.02, 0.01])
    u = rng.standard_normal(n)
    x = ss.lfilter(num, den, u, zi=np.array([3.0, -2.5]))[0]
    y = x + 2.0 * offsets + 0.01 * rng.standard_normal(n)
    um = u + 0.3 * offsets + 0.01 * rng.standard_normal(n)
    return Experiment(name, "random", [Signal("torque", um, "N*m"), Signal("theta", y, "rad")], fs)


# ----------------------------------------------------------------------------- 15.4 detrend
def test_detrend_recovers_the_time_constant_at_an_operating_point():
    """Before: no detrend option; the raw fit gave tau 2-3x too slow (measured here: 0.83 s for 0.3 s)."""
    e = motor_at_operating_point()
    raw = quiet(e, input="torque", output="speed", na=1, nb=0, nk=1)
    fixed = quiet(e, input="torque", output="speed", na=1, nb=0, nk=1, detrend="constant")
    assert tau_of(fixed, e.sample_rate) == pytest.approx(0.3, rel=0.03)
    assert tau_of(raw, e.sample_rate) > 1.5 * 0.3   # the bias the option removes
    tr = fixed.settings["trends"]["step"]
    assert tr["torque"]["offset"] == pytest.approx(np.mean(e.signal("torque").values), rel=1e-12)
    assert tr["speed"]["units"] == "rpm" and tr["speed"]["slope"] == 0.0
    text = str(fixed)
    assert "removed before the fit (detrend constant)" in text and "speed" in text and "rpm" in text


def test_operating_point_warns_and_does_not_advise_iv():
    e = motor_at_operating_point(seed=1)
    with pytest.warns(FlexidWarning, match="operating point: experiment 'step' signal 'torque' has mean 0.05"):
        r = fit_arx(e, input="torque", output="speed", na=1, nb=0, nk=1)
    assert not any("--solver iv" in w for w in r.warnings)
    assert not any("operating point" in w for w in quiet(e, input="torque", output="speed", na=1, nb=0, nk=1,
                                                          detrend="linear").warnings)


def test_detrend_bad_value_is_refused_everywhere(tmp_path):
    e = motor_at_operating_point(n=600)
    with pytest.raises(OptionError, match="arx: detrend must be one of none, constant, linear, got 'mean'"):
        fit_arx(e, input="torque", output="speed", na=1, nb=0, nk=1, detrend="mean")
    m = quiet(e, input="torque", output="speed", na=1, nb=0, nk=1)
    with pytest.raises(OptionError, match="validate-model: detrend must be one of none, constant, linear, got 'x'"):
        validate_model(m, e, detrend="x")
    path = tmp_path / "r.h5"
    write(Recording([e]), path)
    out = CliRunner().invoke(app, ["arx", str(path), "-e", "step", "-u", "torque", "-y", "speed", "--na", "1",
                                   "--nb", "0", "--detrend", "mean"])
    assert out.exit_code == 2 and "detrend must be one of none, constant, linear" in out.output
    assert "Traceback" not in out.output


def _hsm150(name):
    import scipy.io as sio

    path = REAL / "hsm150_motor" / name
    if not path.exists():
        pytest.skip(f"{path} absent")
    d = sio.loadmat(str(path))["data"]
    sl = slice(9000, None)   # one second at the operating point, then the step at 10 s
    return Experiment("step", "step", [Signal("torque", d[sl, 4], "N*m"), Signal("velocity", d[sl, 3], "rad/s")],
                      1000.0)


@pytest.mark.parametrize("name", ["idf_pos_0.06_1.mat", "idf_pos_0.06_2.mat"])
def test_hsm150_step_after_removing_the_operating_point(name, tmp_path):
    """Independent check: the first-order step from input torque to velocity, with the
    operating point removed, has a time constant near 0.5 s (0.5 +- 0.1 s); here the
    offset is estimated as an extra regressor by numpy's lstsq (not detrending at all), and
    flexid's detrend="constant" fit must agree with it within 5 %. Measured on
    idf_pos_0.06_1: raw 0.754 s (and 1.46 s on the whole record), detrended 0.520 s. (The
    other runs give 0.30-1.1 s: dry friction makes the drive nonlinear and the repeats drift,
    so only the two runs the issue's 0.5 s refers to are asserted.)"""
    e = _hsm150(name)
    path = tmp_path / "hsm.h5"
    write(Recording([e]), path)
    out = CliRunner().invoke(app, ["arx", str(path), "-e", "step", "-u", "torque", "-y", "velocity", "--na", "1",
                                   "--nb", "0", "--nk", "1", "--detrend", "constant", "--json"])
    assert out.exit_code == 0, out.output
    a1 = json.loads(out.output)["params"]["a1"]["value"]
    tau = -1e-3 / math.log(-a1)
    u, v = e.signal("torque").values, e.signal("velocity").values
    phi = np.column_stack([v[:-1], u[:-1], np.ones(v.size - 1)])
    a_ref = np.linalg.lstsq(phi, v[1:], rcond=None)[0][0]
    tau_ref = -1e-3 / math.log(a_ref)
    assert tau == pytest.approx(0.5, abs=0.1)
    assert tau == pytest.approx(tau_ref, rel=0.05)
    raw = quiet(e, input="torque", output="velocity", na=1, nb=0, nk=1)
    assert abs(tau_of(raw, 1000.0) - 0.5) > abs(tau - 0.5)


# ----------------------------------------------------------------------------- 15.5 one fit convention
@pytest.mark.parametrize("detrend", ["none", "constant"])
def test_validate_model_and_validate_on_give_the_same_fit(detrend, tmp_path):
    """The same model on the same record that does not start at zero (a large initial state,
    offsets on both signals): `flexid arx --validate-on val` and `flexid validate-model -e val`
    report the same one-step and simulation fit, to 1e-9 %. Before: the two scored different
    windows (validate-model from sample 0 for the simulation, from len(num) for the one-step
    prediction; arx from max(na, nk + nb))."""
    est = second_order_not_at_rest(1, name="est", offsets=detrend != "none")
    val = second_order_not_at_rest(2, name="val", offsets=detrend != "none")
    path = tmp_path / "rec.h5"
    write(Recording([est, val]), path)
    model = tmp_path / "m.h5"
    r = CliRunner().invoke(app, ["arx", str(path), "-e", "est", "-u", "torque", "-y", "theta", "--na", "2", "--nb",
                                 "1", "--validate-on", "val", "--detrend", detrend, "--json", "-o", str(model)])
    assert r.exit_code == 0, r.output
    fa = json.loads(r.output)["fit"]
    v = CliRunner().invoke(app, ["validate-model", str(model), "--data", str(path), "-e", "val", "--json"])
    assert v.exit_code == 0, v.output
    fv = json.loads(v.output)["fit"]
    assert fv["simulation_fit_pct"] == pytest.approx(fa["validation_nrmse_simulation_pct"], abs=1e-9)
    assert fv["one_step_fit_pct"] == pytest.approx(fa["validation_nrmse_one_step_pct"], abs=1e-9)
    assert fv["simulation_fit_pct"] > 50   # the initial state (and the offsets) are not charged to the model
