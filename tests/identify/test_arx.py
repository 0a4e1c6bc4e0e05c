"""ARX identification against simulated truth, bad input, and the public recordings."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy import signal as ss

from flexid.data import ColumnMap, Experiment, Recording, Signal, import_text
from flexid.errors import ValidationError, FlexidWarning, IdentificationError, NotFoundError, OptionError
from flexid.identify import ArxResult, build_arx_regressor, detect_saturation, fit_arx, series_submodels
from flexid.lti import TransferFunction
from flexid.signals.filters import butterworth

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"
FS = 200.0


def pair(f_hz: float, zeta: float, fs: float = FS) -> np.ndarray:
    """Denominator [1, a1, a2] of a discrete pole pair at f_hz with damping zeta."""
    w = 2 * np.pi * f_hz
    s = -zeta * w + 1j * w * np.sqrt(1 - zeta**2)
    p = np.exp(s / fs)
    return np.real(np.poly([p, np.conj(p)]))


A2 = pair(5.0, 0.03)            # 40x above the mode
B2 = np.array([0.0, 0.01, 0.005])  # nk = 1, nb = 1
A4 = np.convolve(pair(4.0, 0.02), pair(9.0, 0.04))
B4 = np.array([0.0, 1e-3, 2e-3, -1e-3, 0.5e-3])


def experiment(u, y, name="e", fs=FS, uname="u", yname="y") -> Experiment:
    return Experiment(name, "random", [Signal(uname, u, "N*m"), Signal(yname, y, "rad")], fs)


def simulate(b, a, n, seed, snr_db=None, fs=FS, name="e"):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = ss.lfilter(b, a, u)
    if snr_db is not None:
        y = y + rng.standard_normal(n) * np.std(y) * 10 ** (-snr_db / 20)
    return experiment(u, y, name, fs)


def quiet(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        return fit_arx(**kw)


# ----------------------------------------------------------------------------- regressor
def test_regressor_rows_and_columns():
    y = np.arange(10.0)
    u = 100 + np.arange(10.0)
    phi, t = build_arx_regressor(y, u, na=2, nb=1, nk=2)
    k0 = 3
    assert phi.shape == (10 - k0, 4)
    np.testing.assert_array_equal(t, y[k0:])
    k = 5
    np.testing.assert_array_equal(phi[k - k0], [-y[k - 1], -y[k - 2], u[k - 2], u[k - 3]])


def test_regressor_bad_input():
    with pytest.raises(OptionError, match="nk must be an integer >= 0, got -1"):
        build_arx_regressor(np.ones(5), np.ones(5), na=1, nb=0, nk=-1)
    with pytest.raises(IdentificationError, match="3 samples are too few for na=3"):
        build_arx_regressor(np.ones(3), np.ones(3), na=3, nb=0, nk=1)
    with pytest.raises(OptionError, match="equal lengths"):
        build_arx_regressor(np.ones(5), np.ones(4), na=1, nb=0, nk=1)


# ----------------------------------------------------------------------------- accuracy
@pytest.mark.parametrize("solver", ["qr", "tls", "iv"])
def test_noise_free_recovery_2nd_order(solver):
    e = simulate(B2, A2, 2000, 1)
    r = fit_arx(e, input="u", output="y", na=2, nb=1, nk=1, solver=solver)
    truth = np.r_[A2[1:], B2[1:]]
    np.testing.assert_allclose(r.values, truth, rtol=1e-8, atol=1e-12)
    assert isinstance(r, ArxResult) and r.method == "arx"
    assert r.poles[0].freq_hz == pytest.approx(5.0, rel=1e-8)
    assert r.poles[0].damping == pytest.approx(0.03, rel=1e-7)
    assert r.fit["nrmse_simulation_pct"] > 99.999
    assert not r.warnings


def test_noise_free_recovery_4th_order_ill_conditioned():
    e = simulate(B4, A4, 20000, 2)
    r = fit_arx(e, input="u", output="y", na=4, nb=3, nk=1)
    assert r.diagnostics["condition_number"] > 1e3
    np.testing.assert_allclose(r.values, np.r_[A4[1:], B4[1:]], rtol=1e-8, atol=1e-13)
    phi, t = build_arx_regressor(e["y"], e["u"], na=4, nb=3, nk=1)
    ref = np.linalg.lstsq(phi, t, rcond=None)[0]
    assert np.linalg.norm(r.values - ref) / np.linalg.norm(ref) < 1e-8
    f = sorted(m.freq_hz for m in r.poles)
    np.testing.assert_allclose(f, [4.0, 9.0], rtol=1e-8)


def test_noise_free_with_prefilter_and_conversions():
    e = simulate(B2, A2, 3000, 3)
    r = fit_arx(e, input="u", output="y", na=2, nb=1, nk=1, prefilter=(2, 10.0))
    np.testing.assert_allclose(r.values, np.r_[A2[1:], B2[1:]], rtol=1e-8)
    assert r.settings["prefilter"] == {"order": 2, "cutoff_hz": 10.0}
    sp = r.to_scipy()
    assert sp.dt == pytest.approx(1 / FS)
    ct = r.to_control()
    assert ct.dt == pytest.approx(1 / FS)
    sys_ss = r.ss()
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(sys_ss.A)), np.sort_complex(np.roots(A2)), rtol=1e-9)
    np.testing.assert_allclose(sys_ss.A[0], -A2[1:])  # controller canonical form, eq. 3.8
    assert r.dcgain == pytest.approx(B2.sum() / A2.sum(), rel=1e-8)
    assert r.n_a is None  # no double integrator
    assert r.diagnostics["welch_max_dev_db"] < 1.0


def test_output_noise_40db_iv_vs_ls():
    e = simulate(B2, A2, 6000, 4, snr_db=40)
    ls = quiet(experiments=e, input="u", output="y", na=2, nb=1, nk=1, solver="qr")
    iv = fit_arx(e, input="u", output="y", na=2, nb=1, nk=1, solver="iv")
    f_iv, z_iv = iv.poles[0].freq_hz, iv.poles[0].damping
    f_ls, z_ls = ls.poles[0].freq_hz, ls.poles[0].damping
    assert abs(f_iv / 5.0 - 1) < 0.005
    assert abs(z_iv / 0.03 - 1) < 0.10
    # plain LS is biased: the damping is far off and the fit says so
    assert abs(z_ls / 0.03 - 1) > 0.3
    assert any("try --solver iv" in w for w in ls.warnings)
    assert not any("try --solver iv" in w for w in iv.warnings)
    assert iv.diagnostics["iv_converged"] is True
    print(f"\n40 dB SNR: LS f err {100 * (f_ls / 5 - 1):+.3f} %, zeta err {100 * (z_ls / 0.03 - 1):+.1f} %; "
          f"IV f err {100 * (f_iv / 5 - 1):+.4f} %, zeta err {100 * (z_iv / 0.03 - 1):+.2f} %")


def test_monte_carlo_iv_coverage():
    truth = np.r_[A2[1:], B2[1:]]
    runs = 150
    hits = np.zeros(6)
    for seed in range(runs):
        e = simulate(B2, A2, 800, 1000 + seed, snr_db=20)
        r = quiet(experiments=e, input="u", output="y", na=2, nb=1, nk=1, solver="iv", diagnostics=False)
        ci = r.conf_int(0.95)
        hits[:4] += (ci[:, 0] <= truth) & (truth <= ci[:, 1])
        m = r.poles[0]
        hits[4] += abs(m.freq_hz - 5.0) <= 1.96 * m.freq_hz_stderr
        hits[5] += abs(m.damping - 0.03) <= 1.96 * m.damping_stderr
    cov = hits / runs
    print("\nIV 95% coverage (a1 a2 b0 b1 f zeta):", np.round(cov, 3).tolist())
    assert np.all(cov >= 0.90) and np.all(cov <= 0.99), cov


def test_stacked_experiments_exclude_boundary_rows():
    e1 = simulate(B2, A2, 700, 5, snr_db=30, name="a")
    e2 = simulate(B2, A2, 900, 6, snr_db=30, name="b")
    r = quiet(experiments=[e1, e2], input="u", output="y", na=2, nb=1, nk=1)
    p1, t1 = build_arx_regressor(e1["y"], e1["u"], na=2, nb=1, nk=1)
    p2, t2 = build_arx_regressor(e2["y"], e2["u"], na=2, nb=1, nk=1)
    ref = np.linalg.lstsq(np.vstack([p1, p2]), np.r_[t1, t2], rcond=None)[0]
    np.testing.assert_allclose(r.values, ref, rtol=1e-9)
    assert r.diagnostics["n_rows"] == p1.shape[0] + p2.shape[0]
    cat = experiment(np.r_[e1["u"], e2["u"]], np.r_[e1["y"], e2["y"]], "cat")
    rc = quiet(experiments=cat, input="u", output="y", na=2, nb=1, nk=1)
    assert np.max(np.abs(rc.values - r.values)) > 1e-6
    assert rc.diagnostics["n_rows"] == r.diagnostics["n_rows"] + 2


def test_fixed_denominator_double_integrator():
    # H2 of thesis eq. 6.3: strain -> motor angle with the known denominator 1 -2 1
    b = np.array([-1.4e-4, 2.7e-4, -1.4e-4])
    rng = np.random.default_rng(7)
    eps = ss.lfilter([1.0], [1, -1.9, 0.95], rng.standard_normal(3000))
    theta = ss.lfilter(b, [1, -2, 1], eps)
    e = Experiment("h2", "random", [Signal("eps", eps, "1"), Signal("theta", theta, "rad")], FS)
    r = fit_arx(e, input="eps", output="theta", na=2, nb=2, nk=0, fixed_den=[1, -2, 1])
    np.testing.assert_allclose(r.values, [-2, 1, *b], rtol=1e-8)
    assert r.stderr[0] == 0 and r.stderr[1] == 0
    assert r.settings["fixed"] == ["a1", "a2"]
    assert r.n_a == pytest.approx(1 / FS**2 / b.sum(), rel=1e-8)
    assert r.dcgain is None
    # zeros of H2 give the anti-resonance
    z = np.roots(b)
    f_anti = abs(np.log(z[0])) * FS / (2 * np.pi)
    assert r.zeros[0].freq_hz == pytest.approx(f_anti, rel=1e-8)
    # partially known: only a2 fixed
    r2 = fit_arx(e, input="eps", output="theta", na=2, nb=2, nk=0, fixed_den=[1, np.nan, 1])
    np.testing.assert_allclose(r2.values, [-2, 1, *b], rtol=1e-7)
    assert r2.stderr[1] == 0


def test_series_submodels_thesis_63():
    h1 = TransferFunction([0, -3.80], [1, -1.97, 0.990], 1 / FS, "u", "eps")
    h2 = TransferFunction([-1.42e-4, 2.82e-4, -1.42e-4], [1, -2, 1], 1 / FS, "eps", "theta")
    s = series_submodels(h1, h2)
    # eq. 6.4 (the printed 5.92 is 5.93: see the seeds' errata)
    np.testing.assert_allclose(s.model.num, [0, 5.396e-4, -1.0716e-3, 5.396e-4], rtol=1e-3)
    np.testing.assert_allclose(s.model.den, [1, -3.97, 5.93, -3.95, 0.990], rtol=1e-3)
    sf = series_submodels(h1, h2, prefilter=(2, 10.0))
    np.testing.assert_allclose(np.polydiv(sf.model.den[::-1], s.model.den[::-1])[0][::-1], [1, -1.561, 0.641],
                               atol=1e-3)  # eq. 6.5 with 6.41 read as 0.641
    assert sf.settings["includes_prefilter"] is True


def test_series_submodels_from_fits_each_mode_once():
    rng = np.random.default_rng(8)
    u = rng.standard_normal(4000)
    a1 = pair(4.89, 0.03)
    eps = ss.lfilter([0, -3.8e-2], a1, u)
    z = np.exp(2j * np.pi * 2.87 / FS)
    b2 = -1.4e-4 * np.real(np.poly([z, np.conj(z)]))
    theta = ss.lfilter(b2, [1, -2, 1], eps)
    e = Experiment("n", "random", [Signal("u", u, "V"), Signal("eps", eps, "1"), Signal("theta", theta, "rad")], FS)
    r1 = fit_arx(e, input="u", output="eps", na=2, nb=0, nk=1)
    r2 = fit_arx(e, input="eps", output="theta", na=2, nb=2, nk=0, fixed_den=[1, -2, 1])
    s = series_submodels(r1, r2, prefilter=(2, 10.0))
    assert s.method == "arx.series"
    assert [st.name for st in s.stages] == ["H1", "H2"]
    res = [m for m in s.poles if m.damping < 1 and m.freq_hz > 1]
    assert any(abs(m.freq_hz - 4.89) < 1e-6 and m.freq_hz_stderr is not None for m in res)
    assert any(abs(m.freq_hz - 2.87) < 1e-6 for m in s.zeros)
    direct = ss.lfilter(np.convolve(r2.model.num, r1.model.num), np.convolve(r2.model.den, r1.model.den), u[:500])
    np.testing.assert_allclose(direct, theta[:500], rtol=1e-6, atol=1e-9)
    assert s.n_a == pytest.approx(r2.n_a * (a1.sum() / -3.8e-2) / 1.0, rel=1e-6)


def test_result_json_and_roundtrip(tmp_path):
    e = simulate(B2, A2, 1500, 9, snr_db=40)
    rec = Recording({"e": e})
    r = fit_arx(["e"], recording=rec, input="u", output="y", na=2, nb=1, nk=1, solver="iv")
    d = r.to_dict()
    assert d["method"] == "arx"
    assert list(d["params"]) == ["a1", "a2", "b0", "b1"]
    assert d["params"]["b0"]["units"] == "rad/(N*m)"
    assert d["model"]["domain"] == "z" and d["model"]["dt"] == pytest.approx(0.005)
    assert len(d["model"]["num"]) == 3 and len(d["model"]["den"]) == 3
    assert {"freq_hz", "damping", "freq_hz_stderr", "damping_stderr"} <= set(d["poles"][0])
    assert {"nrmse_simulation_pct", "nrmse_one_step_pct", "rms_residual"} <= set(d["fit"])
    assert {"condition_number", "rank", "residual_whiteness_p", "welch_max_dev_db"} <= set(d["diagnostics"])
    assert d["tables"]["frf"]["columns"] == ["freq_hz", "re", "im", "std", "quality", "distortion"]
    assert d["inputs"][0]["experiment"] == "e"
    import json

    json.dumps(d, allow_nan=False)
    r.save(tmp_path / "m.h5")
    back = ArxResult.load(tmp_path / "m.h5")
    np.testing.assert_allclose(back.values, r.values)
    np.testing.assert_allclose(back.model.den, r.model.den)
    assert back.poles[0].freq_hz_stderr == pytest.approx(r.poles[0].freq_hz_stderr)
    assert back.dcgain == pytest.approx(r.dcgain)


def test_validation_fit_labelled():
    e1 = simulate(B2, A2, 1500, 10, snr_db=40, name="est")
    e2 = simulate(B2, A2, 1500, 11, snr_db=40, name="val")
    r = fit_arx(e1, input="u", output="y", na=2, nb=1, nk=1, solver="iv", validate_on=e2)
    assert r.fit["validation_nrmse_simulation_pct"] > 95
    assert r.fit["validation_nrmse_one_step_pct"] > 95
    rows = {row[0]: row[1] for row in r.tables["fit"].rows}
    assert rows == {"est": "estimation", "val": "validation"}


# ----------------------------------------------------------------------------- warnings
def test_warning_saturated_input():
    rng = np.random.default_rng(12)
    u = np.clip(2.0 * rng.standard_normal(3000), -1.5, 1.5)
    e = experiment(u, ss.lfilter(B2, A2, u))
    with pytest.warns(FlexidWarning, match="clipped or saturated signal: experiment 'e' signal 'u'"):
        fit_arx(e, input="u", output="y", na=2, nb=1, nk=1)


def test_saturation_detector_ignores_quantised_sine():
    t = np.arange(4000) / 500.0
    assert detect_saturation(np.round(50 * np.sin(2 * np.pi * 2 * t))) is None
    assert detect_saturation(np.sin(2 * np.pi * 2 * t)) is None
    assert "flat top at +1" in detect_saturation(np.clip(1.3 * np.sin(2 * np.pi * 2 * t), -1, 1))


def test_warning_order_too_high():
    e = simulate(B2, A2, 2000, 13)
    with pytest.warns(FlexidWarning, match="order too high"):
        fit_arx(e, input="u", output="y", na=4, nb=3, nk=1)


def test_warning_poorly_excited_band():
    rng = np.random.default_rng(14)
    u = butterworth(4, 1.0, FS).apply(rng.standard_normal(6000))
    y = ss.lfilter(B2, A2, u) + 1e-6 * rng.standard_normal(6000)
    with pytest.warns(FlexidWarning, match="poorly excited band"):
        fit_arx(experiment(u, y), input="u", output="y", na=2, nb=1, nk=1, solver="iv")


# ----------------------------------------------------------------------------- bad input
def test_bad_input_errors():
    e = simulate(B2, A2, 500, 15)
    rec = Recording({"e": e})
    with pytest.raises(NotFoundError, match=r"no experiment 'x' \(has: e\)"):
        fit_arx(["x"], recording=rec, input="u", output="y", na=2, nb=1, nk=1)
    with pytest.raises(NotFoundError, match=r"experiment 'e' has no signal 'q' \(has: u, y\)"):
        fit_arx(e, input="q", output="y", na=2, nb=1, nk=1)
    with pytest.raises(IdentificationError, match="too few for na=20"):
        fit_arx(e.slice(0, 30), input="u", output="y", na=20, nb=5, nk=1)
    with pytest.raises(OptionError, match="nk must be an integer >= 0, got -1"):
        fit_arx(e, input="u", output="y", na=2, nb=1, nk=-1)
    with pytest.raises(OptionError, match="Nyquist"):
        fit_arx(e, input="u", output="y", na=2, nb=1, nk=1, prefilter=(2, 150.0))
    with pytest.raises(OptionError, match="solver must be one of qr, tls, iv, got 'svd'"):
        fit_arx(e, input="u", output="y", na=2, nb=1, nk=1, solver="svd")
    with pytest.raises(OptionError, match="fixed_den must hold 3 coefficients"):
        fit_arx(e, input="u", output="y", na=2, nb=1, nk=1, fixed_den=[1, -2])
    with pytest.raises(OptionError, match="must start with 1"):
        fit_arx(e, input="u", output="y", na=2, nb=1, nk=1, fixed_den=[2, -2, 1])


def test_nan_cannot_reach_the_fit():
    # Signal() validates on construction (issue 14): a record with a NaN never reaches fit_arx
    u = np.random.default_rng(16).standard_normal(300)
    y = ss.lfilter(B2, A2, u)
    y[100] = np.nan
    with pytest.raises(ValidationError, match=r"signal 'y': values must be finite, got nan at sample 100 "
                                              r"\(1 non-finite samples\)"):
        experiment(u, y)


def test_constant_and_not_persistently_exciting_input():
    u = np.full(400, 2.0)
    with pytest.raises(IdentificationError, match="input 'u' of experiment 'e' is constant"):
        fit_arx(experiment(u, np.arange(400.0)), input="u", output="y", na=2, nb=1, nk=1)
    t = np.arange(2000) / FS
    u = np.sin(2 * np.pi * 3 * t)
    y = ss.lfilter(B2, A2, u)
    with pytest.raises(IdentificationError, match="not persistently exciting of order 4"):
        fit_arx(experiment(u, y), input="u", output="y", na=2, nb=3, nk=1)


def test_sample_rates_must_match():
    e1 = simulate(B2, A2, 300, 17, name="a")
    e2 = simulate(B2, A2, 300, 18, name="b", fs=100.0)
    with pytest.raises(OptionError, match="share one sample rate"):
        fit_arx([e1, e2], input="u", output="y", na=2, nb=1, nk=1)


# ----------------------------------------------------------------------------- real data
def test_real_daisy_robot_arm_frf():
    path = REAL / "daisy_robot_arm.csv"
    if not path.exists():
        pytest.skip(f"{path} absent")
    rec = import_text([path], columns=[ColumnMap("u", "u", "N*m"), ColumnMap("y", "y", "m/s^2")], sample_rate=1.0)
    e = next(iter(rec))
    r = quiet(experiments=e, input="u", output="y", na=6, nb=6, nk=0, solver="qr")
    dev = r.diagnostics["welch_max_dev_db"]
    print(f"\nDaISy robot arm ARX(6,6,0): one-step {r.fit['nrmse_one_step_pct']:.1f} %, simulation "
          f"{r.fit['nrmse_simulation_pct']:.1f} %, max |model - Welch| {dev:.2f} dB in "
          f"{r.diagnostics['welch_band_hz']} (normalised frequency), modes "
          f"{[round(m.freq_hz, 4) for m in r.poles if m.damping < 1]}")
    assert dev is not None and dev < 6.0
    assert r.fit["nrmse_simulation_pct"] > 50


def _ruler(names):
    d = REAL / "slfr_ruler_robot"
    paths = [d / n for n in names]
    if not all(p.exists() for p in paths):
        pytest.skip(f"{d} absent")
    return import_text(paths, columns=[ColumnMap("u", "u", "counts"), ColumnMap("v", "v", "counts"),
                                       ColumnMap("theta", "theta", "counts")], time_column="t")


def test_real_ruler_robot_swept_validation():
    rec = _ruler(["swept1-0-10hz.txt", "swept2-0-10hz.txt"])
    est, val = list(rec)
    r = quiet(experiments=est, input="u", output="theta", na=4, nb=3, nk=1, solver="iv", validate_on=val)
    print(f"\nruler robot u->theta ARX(4,3,1) SRIV: estimation simulation {r.fit['nrmse_simulation_pct']:.1f} %, "
          f"validation simulation {r.fit['validation_nrmse_simulation_pct']:.1f} %, one-step "
          f"{r.fit['validation_nrmse_one_step_pct']:.1f} %; poles {[(round(m.freq_hz, 2), round(m.damping, 3)) for m in r.poles]}")
    assert r.fit["validation_nrmse_simulation_pct"] > 50
    with pytest.warns(FlexidWarning, match="signal 'v' has a flat top at \\+200"):
        fit_arx(est, input="v", output="theta", na=4, nb=3, nk=1)


@pytest.mark.parametrize("na, nb, nk", [(4, 4, 1), (2, 1, 0), (3, 2, 3), (0, 3, 1), (4, 0, 1)])
def test_toeplitz_gram_equals_entrywise_products(na, nb, nk):
    """The shared-lag Gram (one long dot per lag difference + end corrections) equals direct products."""
    import flexid.identify.arx as A

    rng = np.random.default_rng(5)
    u = rng.standard_normal(3000)
    y = np.convolve(u, [0.3, 0.2, -0.1], mode="same") + 0.1 * rng.standard_normal(3000)
    spec = A._Spec(na, nb, nk, None, None)
    k0 = max(na, nk + nb)
    seg = A._Seg("x", u, y, k0, u, y)
    g = A._gram([seg], spec)
    ref = A._gram_direct([seg], spec)
    np.testing.assert_allclose(g, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_welch_check_in_blocks_equals_one_scipy_call():
    """The Welch check is computed over blocks of segments (memory independent of the
    record's length, issue 22) and gives scipy's one-call averages. Since issue 14 it runs on
    the one FRF kernel, flexid.signals.frf.welch_spectra_from (its one-sided densities)."""
    from scipy import signal as ss_

    from flexid.signals.frf import welch_spectra_from

    rng = np.random.default_rng(3)
    u = rng.standard_normal(200_003)
    u2 = 0.5 * u + rng.standard_normal(u.size)          # a second, correlated input (the MISO check)
    y = ss_.lfilter([0, 0.5], [1, -0.9], u) + 0.1 * rng.standard_normal(u.size)
    x = np.stack([u, u2, y])
    sp = welch_spectra_from(lambda a, b: x[:, a:b], u.size, 1000.0, segment_length=512,
                            chunk_samples=50 * 256 + 256)   # reads of 50 segments
    d = sp.density()
    f, puu, pyy, puy = sp.freq_hz, d[:, 0, 0].real, d[:, 2, 2].real, d[:, 0, 2]
    f2, a2 = ss_.welch(u, fs=1000.0, nperseg=512)
    _, b2 = ss_.welch(y, fs=1000.0, nperseg=512)
    _, c2 = ss_.csd(u, y, fs=1000.0, nperseg=512)
    _, c12 = ss_.csd(u, u2, fs=1000.0, nperseg=512)
    np.testing.assert_allclose(f, f2)
    for got, ref in ((puu, a2), (pyy, b2), (puy, c2), (d[:, 0, 1], c12), (d[:, 1, 0], np.conj(c12))):
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(ref)))


def test_welch_table_quality_is_the_output_snr_in_db_like_every_frf_table():
    """Issue 14: the ``quality`` column of an FRF table means one thing for every producer,
    the output SNR in dB. Generator: white torque (var 1) through G(z) = z^-1 / (1 - 0.8 z^-1),
    white output noise of variance s2; the true SNR at f is |G(f)|^2 / s2 (both spectra white)."""
    rng = np.random.default_rng(7)
    n, fs, s2 = 40000, 100.0, 0.5
    u = rng.standard_normal(n)
    y = ss.lfilter([0.0, 1.0], [1.0, -0.8], u) + np.sqrt(s2) * rng.standard_normal(n)
    e = Experiment("e", "random", {"u": Signal("u", u, "N*m", "torque", 1, None, "input"),
                                  "y": Signal("y", y, "rad", "angle", 1, None, "output")}, fs)
    r = fit_arx(e, input="u", output="y", na=1, nb=0, nk=1, solver="iv")
    t = r.tables["frf"]
    assert t.columns[4] == "quality"
    f = np.array([row[0] for row in t.rows])
    q = np.array([row[4] for row in t.rows])
    z = np.exp(2j * np.pi * f / fs)
    true_db = 10 * np.log10(np.abs(1 / (z - 0.8)) ** 2 / s2)
    inner = (f > 1) & (f < 45)   # away from DC and Nyquist, where Welch's Hann bins are one-sided
    err = (q - true_db)[inner]
    # one bin's coherence from ~ 19 averages scatters by several dB; over 100-bin bands the
    # mean error is that of a 1900-average estimate
    bands = err[: err.size // 100 * 100].reshape(-1, 100).mean(axis=1)
    assert abs(np.median(err)) < 0.5
    assert np.all(np.abs(bands) < 1.0), bands
    # the old column, coherence in [0, 1], would sit 3-15 dB away from the SNR here


@pytest.mark.parametrize("opts, msg", [
    ({"solver": "svd"}, r"^fit_arx: solver must be one of qr, tls, iv, got 'svd'$"),
    ({"prefilter": (2.5, 10.0)},
     r"^fit_arx: prefilter must be None, a Prefilter or \(order >= 1, cutoff_hz > 0\), got \(2.5, 10.0\)$"),
    ({"prefilter": "2:10"}, r"^fit_arx: prefilter must be None, a Prefilter or \(order >= 1, cutoff_hz > 0\), "
                            r"got '2:10'$"),
    ({"fixed_den": [1, float("inf"), 1]}, r"^fit_arx: fixed_den must be finite numbers \(NaN = estimate\), "
                                          r"got \[1, inf, 1\]$"),
    ({"fixed_num": "0.5"}, r"^fit_arx: fixed_num must be finite numbers \(NaN = estimate\), got '0.5'$"),
    ({"iv_max_iter": 0}, r"^fit_arx: iv_max_iter must be an integer >= 1, got 0$"),
    ({"iv_tol": 0.0}, r"^fit_arx: iv_tol must be a finite tolerance > 0, got 0.0$"),
    ({"max_lag": 2.5}, r"^fit_arx: max_lag must be an integer >= 1, got 2.5$"),
    ({"coherence_min": 1.5}, r"^fit_arx: coherence_min must be in \[0, 1\], got 1.5$"),
    ({"detrend": "mean"}, r"^fit_arx: detrend must be one of none, constant, linear, got 'mean'$"),
    ({"solver": None}, r"^fit_arx: solver must be one of qr, tls, iv, got None$"),
    ({"max_lag": None}, r"^fit_arx: max_lag must be an integer >= 1, got None$"),
    ({"diagnostics": 1}, r"^fit_arx: diagnostics must be True or False, got 1$"),
    ({"solvr": "iv"}, r"^fit_arx: unknown option\(s\) solvr \(options: input, output, na, nb, nk, validate_on, "),
])
def test_arx_options_are_checked_once_when_built(opts, msg):
    """Issue 14: the values are checked by ArxOptions' rules (one line: option, rule, value),
    before any data is read (here there is none)."""
    with pytest.raises(OptionError, match=msg):
        fit_arx([], input="u", output="y", na=1, nb=0, **opts)


def test_arx_settings_hold_every_option_under_its_own_name():
    """settings come from the options object: each ArxOptions field by its name, the derived
    values named in settings["derived"]. Generator: G(z) = 0.4 z^-1 / (1 - 0.7 z^-1) from a
    torque [N*m] with an offset to an angle [rad] with an offset, noise on both (the torque's
    noise enters the plant), quantised angle; the fit recovers a1 = -0.7, b0 = 0.4."""
    import dataclasses

    from flexid.identify.arx import ArxOptions

    rng = np.random.default_rng(11)
    n, fs = 3000, 250.0
    u = rng.standard_normal(n)
    um = u + 0.01 * rng.standard_normal(n)
    y = ss.lfilter([0, 0.4], [1, -0.7], um) + 0.005 * rng.standard_normal(n)
    e = Experiment("e", "random", [Signal("torque", um + 0.3, "N*m"),
                                   Signal("theta", np.round((y + 1.2) / 1e-4) * 1e-4, "rad")], fs)
    # solver and detrend first: ArxBaseOptions, shared with the streamed fit
    given = dict(solver="iv", detrend="constant", prefilter=(2, 100.0), fixed_den=None,
                 fixed_num=[float("nan"), float("nan")], diagnostics=True, iv_max_iter=40, iv_tol=1e-8, max_lag=15,
                 coherence_min=0.8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        r = fit_arx(e, input="torque", output="theta", na=1, nb=1, nk=1, **given)
    s = r.settings
    assert [f.name for f in dataclasses.fields(ArxOptions)] == list(given)
    assert {k: s[k] for k in given} == {**given, "prefilter": {"order": 2, "cutoff_hz": 100.0},
                                         "fixed_num": [None, None]}
    assert s["derived"] == ["fixed", "sample_rate_hz", "trends"] and s["sample_rate_hz"] == fs
    assert s["trends"]["e"]["theta"]["units"] == "rad"
    np.testing.assert_allclose(r.values[:2], [-0.7, 0.4], atol=0.02)
