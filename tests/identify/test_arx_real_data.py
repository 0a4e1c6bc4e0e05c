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
    with pytest.raises(OptionError, match="^fit_arx: detrend must be one of none, constant, linear, got 'mean'"):
        fit_arx(e, input="torque", output="speed", na=1, nb=0, nk=1, detrend="mean")
    m = quiet(e, input="torque", output="speed", na=1, nb=0, nk=1)
    with pytest.raises(OptionError, match="validate_model: detrend must be one of none, constant, linear, got 'x'"):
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
    # SRIV is worse on this step (raw: 1.98 s on the whole record; detrended: 0.81 s), so no
    # warning may advise it: at an operating point the advice is detrend, on a step input caution
    det = quiet(e, input="torque", output="velocity", na=1, nb=0, nk=1, detrend="constant")
    assert not any("--solver iv" in w for w in raw.warnings + det.warnings)
    assert any("detrend='constant'" in w for w in raw.warnings)
    assert any("compare the solvers on validation data" in w for w in det.warnings)


# ----------------------------------------------------------------------------- 15.5 one fit convention
@pytest.mark.parametrize("detrend, prefilter", [("none", None), ("constant", None), ("constant", "2:20")])
def test_validate_model_and_validate_on_give_the_same_fit(detrend, prefilter, tmp_path):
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
                                 "1", "--validate-on", "val", "--detrend", detrend, "--json", "-o", str(model)]
                       + (["--prefilter", prefilter] if prefilter else []))
    assert r.exit_code == 0, r.output
    fa = json.loads(r.output)["fit"]
    v = CliRunner().invoke(app, ["validate-model", str(model), "--data", str(path), "-e", "val", "--json"])
    assert v.exit_code == 0, v.output
    fv = json.loads(v.output)["fit"]
    assert fv["simulation_fit_pct"] == pytest.approx(fa["validation_nrmse_simulation_pct"], abs=1e-9)
    assert fv["one_step_fit_pct"] == pytest.approx(fa["validation_nrmse_one_step_pct"], abs=1e-9)
    assert fv["simulation_fit_pct"] > 50   # the initial state (and the offsets) are not charged to the model


# ----------------------------------------------------------------------------- 15.8 SRIV
FS2 = 200.0


def _pair(f, z, fs=FS2):
    w = 2 * np.pi * f
    p = np.exp((-z * w + 1j * w * math.sqrt(1 - z * z)) / fs)
    return np.real(np.poly([p, np.conj(p)]))


def overparameterised_record(seed, n=4000):
    """A 5 Hz pair (damping 0.05) driven by noise in mV, coloured output noise: fitted at
    orders 4 and 6 the model has spurious pole-zero pairs, where SRIV's coefficients wander."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    x = ss.lfilter([0, 0.02, 0.01], _pair(5.0, 0.05), u)
    y = x + 0.03 * np.std(x) * ss.lfilter([1], [1, -0.9], rng.standard_normal(n))
    return Experiment("e", "random", [Signal("u", 1e3 * u + 0.5 * rng.standard_normal(n), "mV"),
                                      Signal("y", y, "rad")], FS2)


@pytest.mark.parametrize("seed, order", [(1, 4), (2, 6), (3, 6)])
def test_sriv_converges_on_the_model_and_shares_the_ls_rank(seed, order):
    """Before: 50 iterations without convergence and rank 8 of 9 / 11 of 13 where LS reported
    full rank. After: SRIV stops on the model (its simulated output or its output error),
    reports the regressor's rank as LS does, and its 5 Hz mode is within 1 % of the truth."""
    e = overparameterised_record(seed)
    iv = quiet(e, input="u", output="y", na=order, nb=order, nk=1, solver="iv")
    ls = quiet(e, input="u", output="y", na=order, nb=order, nk=1)
    tls = quiet(e, input="u", output="y", na=order, nb=order, nk=1, solver="tls")
    p = 2 * order + 1
    assert iv.diagnostics["rank"] == ls.diagnostics["rank"] == tls.diagnostics["rank"] == p
    assert iv.diagnostics["iv_converged"] and iv.diagnostics["iv_iterations"] < 50
    assert iv.fit["nrmse_simulation_pct"] >= ls.fit["nrmse_simulation_pct"]
    m = min(iv.poles, key=lambda m: abs(m.freq_hz - 5.0))
    assert m.freq_hz == pytest.approx(5.0, rel=0.01)


def test_sriv_falls_back_to_ls_with_a_warning(monkeypatch):
    """When no SRIV iterate beats the LS start, the result is the LS estimate, said so."""
    import flexid.identify.arx as arx_mod

    e = overparameterised_record(4, n=1500)
    real = arx_mod._output_error
    calls = []

    def only_ls_is_finite(segs, spec, x):   # every SRIV iterate made worse than the LS start
        calls.append(1)
        return real(segs, spec, x) if len(calls) == 1 else float("inf")

    monkeypatch.setattr(arx_mod, "_output_error", only_ls_is_finite)
    with pytest.warns(FlexidWarning, match="SRIV failed .*plain least-squares estimate"):
        iv = fit_arx(e, input="u", output="y", na=2, nb=1, nk=1, solver="iv")
    ls = quiet(e, input="u", output="y", na=2, nb=1, nk=1)
    np.testing.assert_allclose(iv.values, ls.values, rtol=1e-12)
    assert iv.diagnostics["iv_fallback"] is True


def _silverbox():
    import pandas as pd

    path = REAL / "silverbox" / "SNLS80mV.csv"
    if not path.exists():
        pytest.skip(f"{path} absent")
    d = pd.read_csv(path).values[:, :2].astype(float)
    return d[:, 0], d[:, 1], 610.3515625


def test_silverbox_sriv_order_8_rank_and_convergence():
    """Silverbox multisine part (samples 40 700-55 700), na = nb = 8: before, SRIV ran 50
    iterations without converging and reported rank 15 of 17 here (16 on the whole multisine
    part; LS 17); the Welch check reported
    22-35 dB deviations from lines above the excited band (to Nyquist, 305 Hz)."""
    u, y, fs = _silverbox()
    e = Experiment("est", "random", [Signal("u", u[40700:55700], "V"), Signal("y", y[40700:55700], "V")], fs)
    iv = quiet(e, input="u", output="y", na=8, nb=8, nk=1, solver="iv", max_lag=10)
    ls = quiet(e, input="u", output="y", na=8, nb=8, nk=1, max_lag=10)
    assert iv.diagnostics["rank"] == ls.diagnostics["rank"] == 17
    assert iv.diagnostics["iv_iterations"] < 50 and (iv.diagnostics["iv_converged"] or iv.diagnostics["iv_fallback"])
    assert iv.fit["nrmse_simulation_pct"] >= ls.fit["nrmse_simulation_pct"] - 1e-9
    # the Welch check: only where the input is excited (its power within 20 dB of the peak)
    f, puu = ss.welch(u[40700:55700], fs=fs, nperseg=2048)
    top = f[puu >= puu[1:].max() * 0.01].max()
    lo, hi = ls.diagnostics["welch_band_hz"]
    assert hi <= top + fs / 2048 and hi < 0.75 * fs / 2
    assert ls.diagnostics["welch_max_dev_db"] < 10.0


@pytest.mark.slow
@pytest.mark.parametrize("order", [3, 4, 5, 6, 7, 8])
def test_silverbox_sriv_every_order_converges_or_falls_back(order):
    """The issue's sweep on the whole multisine part: no order ends on the iteration limit."""
    u, y, fs = _silverbox()
    e = Experiment("est", "random", [Signal("u", u[40700:], "V"), Signal("y", y[40700:], "V")], fs)
    iv = quiet(e, input="u", output="y", na=order, nb=order, nk=1, solver="iv")
    ls = quiet(e, input="u", output="y", na=order, nb=order, nk=1)
    assert iv.diagnostics["rank"] == ls.diagnostics["rank"] == 2 * order + 1
    assert iv.diagnostics["iv_converged"] or iv.diagnostics["iv_fallback"]
    assert iv.fit["nrmse_simulation_pct"] >= ls.fit["nrmse_simulation_pct"] - 1e-9


# ----------------------------------------------------------------------------- 15.9 output
def zoh_mass_spring(seed, n=6000, fs=FS2):
    """A 5 Hz mass-spring-damper (damping 0.05) sampled with a zero-order hold: the exact
    discrete model has the sampling zero on the negative real axis. The input is white noise
    low-passed at 20 Hz plus a weak (-50 dB) white floor, so above about 30 Hz the input
    carries no usable power; noise on both signals."""
    rng = np.random.default_rng(seed)
    w = 2 * np.pi * 5.0
    sysd = ss.cont2discrete(([w * w], [1, 2 * 0.05 * w, w * w]), 1 / fs, method="zoh")
    num, den = np.ravel(sysd[0]), np.ravel(sysd[1])
    b, a = ss.butter(6, 20.0, fs=fs)
    u = ss.lfilter(b, a, rng.standard_normal(n)) + 10 ** (-50 / 20) * rng.standard_normal(n)
    y = ss.lfilter(num, den, u) + 1e-4 * rng.standard_normal(n)
    um = u + 1e-5 * rng.standard_normal(n)
    return Experiment("zoh", "random", [Signal("torque", um, "N*m"), Signal("theta", y, "rad")], fs), num, den


def test_sampling_zero_is_printed_as_a_real_zero():
    """Before: ``zeros: 100.xx Hz damping 0.00xx`` (a mode at Nyquist); after: the real zero at
    z = -b1/b0 of the ZOH model (here -0.9836, computed by scipy), named a sampling zero."""
    e, num, den = zoh_mass_spring(0)
    r = quiet(e, input="torque", output="theta", na=2, nb=1, nk=1)
    z_true = float(np.roots(np.trim_zeros(num, "f"))[0].real)
    text = str(r)
    zero_lines = text.split("zeros:")[1].split("\n")[1:2]
    assert "real zero at z = " in zero_lines[0] and "sampling zero" in zero_lines[0]
    z_printed = float(zero_lines[0].split("z = ")[1].split()[0])
    assert z_printed == pytest.approx(z_true, abs=5e-3)
    assert "Hz  damping" not in zero_lines[0]
    # the pole pair stays a mode
    assert "5.0" in text.split("poles:")[1].split("\n")[1]


def test_welch_check_is_made_only_in_the_excited_band():
    """The model check ignores lines where the input has no power even when the coherence is
    high there. Independent bound: the last frequency where scipy's Welch input power is
    within 20 dB of its peak (27.7 Hz). Before: the band ran to 36 Hz, where the input is 40 dB
    below its peak."""
    e, num, den = zoh_mass_spring(1)
    r = quiet(e, input="torque", output="theta", na=2, nb=1, nk=1)
    f, puu = ss.welch(e.signal("torque").values, fs=e.sample_rate, nperseg=512)
    top = f[puu >= puu[1:].max() * 0.01].max()
    lo, hi = r.diagnostics["welch_band_hz"]
    assert hi <= top + e.sample_rate / 512 and hi < 40.0
    assert r.diagnostics["welch_lines_used"] > 10
    assert r.diagnostics["welch_max_dev_db"] < 1.0   # the exact model structure: no real deviation


# ----------------------------------------------------------------------------- 16.4 order selection
def fourth_order_record(seed, n=1000, fs=50.0, name="e"):
    """Two modes (3 Hz, damping 0.05; 8 Hz, 0.1) sampled with a zero-order hold, one extra
    sample of transport delay: the true structure is na = 4, nb = 3, nk = 2. White input,
    white output noise at 40 dB SNR."""
    rng = np.random.default_rng(seed)
    w1, w2 = 2 * np.pi * 3, 2 * np.pi * 8
    sysd = ss.cont2discrete(([w1 * w1 * w2 * w2], np.polymul([1, 2 * 0.05 * w1, w1 * w1],
                                                              [1, 2 * 0.1 * w2, w2 * w2])), 1 / fs, method="zoh")
    num = np.concatenate([[0.0], np.ravel(sysd[0])])
    den = np.ravel(sysd[1])
    u = rng.standard_normal(n)
    x = ss.lfilter(num, den, u)
    y = x + 0.01 * np.std(x) * rng.standard_normal(n)
    return Experiment(name, "random", [Signal("u", u + 1e-3 * rng.standard_normal(n), "N*m"),
                                       Signal("y", y, "rad")], fs)


def test_order_selection_finds_the_true_order_and_delay(tmp_path):
    from flexid.identify import select_arx_order

    e = fourth_order_record(0)
    r = select_arx_order(e, input="u", output="y", orders="1:6", nk="0:3")
    assert r.recommended == {"na": 4, "nb": 3, "nk": 2}
    t = r.tables["orders"]
    assert len(t.rows) == 24 and t.columns[:4] == ("n", "na", "nb", "nk")
    # the criteria from the table's own loss, by the textbook formulas
    row = next(x for x in t.rows if x[1] == 4 and x[3] == 2)
    n_rows = 1000 - max(4, 2 + 3)
    assert row[6] == pytest.approx(n_rows * math.log(row[5]) + 2 * 8, rel=1e-12)
    assert row[7] == pytest.approx(n_rows * math.log(row[5]) + 8 * math.log(n_rows), rel=1e-12)
    assert "least BIC" in r.settings["reason"] and "recommended: na=4, nb=3, nk=2" in str(r)
    # the CLI, with validation data
    path = tmp_path / "r.h5"
    write(Recording([e, fourth_order_record(1, name="val")]), path)
    out = CliRunner().invoke(app, ["arx", str(path), "-e", "e", "-u", "u", "-y", "y", "--orders", "2:5", "--nk", "1:2",
                                   "--validate-on", "val", "--json"])
    assert out.exit_code == 0, out.output
    d = json.loads(out.output)
    assert d["settings"]["recommended"] == {"na": 4, "nb": 3, "nk": 2}
    assert "validation simulation fit" in d["settings"]["reason"]


def test_order_selection_bad_input(tmp_path):
    from flexid.identify import select_arx_order

    e = fourth_order_record(0, n=300)
    with pytest.raises(OptionError, match="orders must be an integer or a range LO:HI, got '1-8'"):
        select_arx_order(e, input="u", output="y", orders="1-8")
    with pytest.raises(OptionError, match="orders must hold integers >= 1"):
        select_arx_order(e, input="u", output="y", orders="0:3")
    path = tmp_path / "r.h5"
    write(Recording([e]), path)
    out = CliRunner().invoke(app, ["arx", str(path), "-e", "e", "-u", "u", "-y", "y", "--na", "2", "--nb", "1",
                                   "--nk", "0:3"])
    assert out.exit_code == 2 and "--nk: expected an integer number of samples, got '0:3'" in out.output
    out = CliRunner().invoke(app, ["arx", str(path), "-e", "e", "-u", "u", "-y", "y", "--orders", "1:3", "--na", "2"])
    assert out.exit_code == 2 and "give either --orders or --na/--nb" in out.output
    from flexid.batch.steps import check_options

    assert check_options("arx.orders", {"input": "u", "output": "y", "orders": "1:8", "nk": "0:3"}) is None
    assert check_options("arx", {"input": "u", "output": "y", "na": 1, "nb": 0, "detrend": "constant"}) is None


@pytest.mark.slow
def test_order_selection_finds_the_true_order_in_90_percent_of_100_runs():
    from flexid.identify import select_arx_order

    hits = sum(select_arx_order(fourth_order_record(1000 + s), input="u", output="y", orders="1:6",
                                nk="0:3").recommended == {"na": 4, "nb": 3, "nk": 2} for s in range(100))
    print(f"\norder selection: {hits} of 100 runs found na=4, nb=3, nk=2")
    assert hits >= 90
