"""Broadband FRF (Welch, local polynomial method, periodic averaging) against known systems.

Every record comes from a generator written here: a lightly damped mode or a two-mass
system discretised exactly (ZOH, ``scipy.signal.cont2discrete``) and run with ``lfilter``
from a random initial state, driven by seeded noise or a random-phase odd multisine,
with noise on the input and the output, offsets, and quantisation of the output. The
truth is the discrete system's own frequency response, poles and zeros.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from flexid.data import Experiment, Recording, Segments, Signal, write
from flexid.errors import DataFormatError, OptionError
from flexid.identify.broadband import frf_method_for, measure_broadband_frf
from flexid.identify.stepped_sine import fit_frf, measure_frf

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"


# --------------------------------------------------------------------------- generators
def mode_system(f0=10.0, zeta=0.02, fs=200.0):
    """One lightly damped mode, force -> position [mm], ZOH-discretised: (num, den) in z^-1."""
    w0 = 2 * np.pi * f0
    A = np.array([[0.0, 1.0], [-w0 ** 2, -2 * zeta * w0]])
    B = np.array([[0.0], [w0 ** 2]])
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, np.array([[1000.0, 0.0]]), np.zeros((1, 1))), 1 / fs,
                                             method="zoh")
    b, a = signal.ss2tf(Ad, Bd, Cd, Dd)
    return b[0], a


def two_mass_system(fs=1000.0, Jm=0.01, Jl=0.03, fa=20.0, zeta_a=0.02, b_m=0.05):
    """Motor torque [N m] -> motor velocity [deg/s] of a two-mass system with viscous motor friction.

    Returns (num, den) in z^-1 (ZOH), and the discrete poles and zeros mapped by ``s = ln(z) fs``.
    """
    k = Jl * (2 * np.pi * fa) ** 2
    c = 2 * zeta_a * np.sqrt(k * Jl)
    A = np.array([[-(c + b_m) / Jm, c / Jm, -k / Jm], [c / Jl, -c / Jl, k / Jl], [1.0, -1.0, 0.0]])
    B = np.array([[1 / Jm], [0.0], [0.0]])
    C = np.array([[180 / np.pi, 0.0, 0.0]])
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, np.zeros((1, 1))), 1 / fs, method="zoh")
    b, a = signal.ss2tf(Ad, Bd, Cd, Dd)
    b = b[0]
    return b, a


def modes_of(z_roots, fs):
    """Complex-pair roots in z -> (freq_hz, damping) by s = ln(z) fs."""
    s = np.log(z_roots[np.imag(z_roots) > 0]) * fs
    return np.abs(s) / (2 * np.pi), -np.real(s) / np.abs(s)


def freqresp(b, a, f, fs):
    return signal.freqz(b, a, worN=np.asarray(f), fs=fs)[1]


def run(b, a, u0, rng, *, y_noise, u_noise=1e-3, x0_scale=1.0, quant=None):
    """Output of the system for input u0 from a random initial state; noisy, offset, quantised signals."""
    zi = signal.lfilter_zi(b, a) * 0.0 + x0_scale * rng.standard_normal(max(len(a), len(b)) - 1)
    y0, _ = signal.lfilter(b, a, u0, zi=zi)
    y = y0 + y_noise * np.std(y0) * rng.standard_normal(u0.size) + 3.0
    if quant:
        y = np.round(y / quant) * quant
    u = u0 + u_noise * np.std(u0) * rng.standard_normal(u0.size) - 0.2
    return u, y


def experiment(u, y, fs, *, kind="random", attrs=None, name="e1"):
    return Experiment(name, kind, {"torque": Signal("torque", u, "N*m"), "pos": Signal("pos", y, "mm")},
                      sample_rate=fs, attrs=attrs or {})


# --------------------------------------------------------------------------- LPM vs Welch
F0, ZETA, FS = 10.0, 0.02, 200.0


def _mode_record(seed, n_tau=40.0):
    b, a = mode_system(F0, ZETA, FS)
    tau = 1 / (ZETA * 2 * np.pi * F0)
    N = int(round(n_tau * tau * FS))
    rng = np.random.default_rng(seed)
    u, y = run(b, a, rng.standard_normal(N), rng, y_noise=0.05, quant=1e-3)
    return b, a, N, u, y


def test_lpm_error_at_the_resonance_is_below_a_fifth_of_welch_h1():
    """Damping 0.02, record 40 time constants, noise input: LPM vs Welch H1 on the same
    frequency resolution fs/N (a single Hann segment) and on 2 and 4 times coarser grids."""
    errs = {"lpm": [], 1: [], 2: [], 4: []}
    for seed in range(8):
        b, a, N, u, y = _mode_record(seed)
        e = experiment(u, y, FS)
        r = measure_broadband_frf(e, input="torque", output="pos", method="lpm")
        k = np.argmin(np.abs(r.freq_hz - F0))
        G = freqresp(b, a, r.freq_hz[k], FS)
        errs["lpm"].append(abs(r.response()[k] - G) / abs(G))
        for div in (1, 2, 4):
            w = measure_broadband_frf(e, input="torque", output="pos", method="welch", segment_length=N // div)
            kw = np.argmin(np.abs(w.freq_hz - F0))
            Gw = freqresp(b, a, w.freq_hz[kw], FS)
            errs[div].append(abs(w.response()[kw] - Gw) / abs(Gw))
    lpm = np.mean(errs["lpm"])
    assert lpm < 0.05
    for div in (1, 2, 4):
        assert lpm <= np.mean(errs[div]) / 5, (div, lpm, np.mean(errs[div]))


def _coverage(seeds):
    hits = []
    for seed in seeds:
        b, a, N, u, y = _mode_record(seed)
        r = measure_broadband_frf(experiment(u, y, FS), input="torque", output="pos", method="lpm",
                                  band=(F0 / 2, 2 * F0))
        fr = r.frequency_response()
        hits.append(fr.covers(freqresp(b, a, fr.freq_hz, FS), 0.95))
    return float(np.mean(np.concatenate(hits)))


def test_lpm_95_percent_intervals_cover_the_truth_fast():
    c = _coverage(range(10))
    assert 0.90 <= c <= 0.99, c


@pytest.mark.slow
def test_lpm_95_percent_intervals_cover_the_truth_monte_carlo():
    c = _coverage(range(100, 200))
    assert 0.90 <= c <= 0.99, c


def test_lpm_removes_the_transient_of_a_record_that_does_not_start_at_rest():
    """Large initial state (the transient dominates the leakage): the LPM stays at the
    noise level while the unwindowed ratio Y/U (the ETFE) is off at the resonance."""
    b, a = mode_system(F0, ZETA, FS)
    rng = np.random.default_rng(7)
    N = 4000
    u, y = run(b, a, rng.standard_normal(N), rng, y_noise=0.01, x0_scale=500.0)
    r = measure_broadband_frf(experiment(u, y, FS), input="torque", output="pos", band=(5.0, 20.0))
    G = freqresp(b, a, r.freq_hz, FS)
    rel = np.abs(r.response() - G) / np.abs(G)
    etfe = np.fft.rfft(y - y.mean())[1:N // 2] / np.fft.rfft(u - u.mean())[1:N // 2]
    f_all = np.arange(1, N // 2) * FS / N
    inb = (f_all >= 5.0) & (f_all <= 20.0)
    rel_etfe = np.abs(etfe[inb] - G) / np.abs(G)
    assert np.median(rel) < 0.015
    assert np.median(rel_etfe) > 10 * np.median(rel)
    assert np.mean(r.frequency_response().covers(G)) >= 0.9
    assert "transient" in r.arrays and np.max(np.abs(r.arrays["transient"])) > 0


# --------------------------------------------------------------------------- Welch H1 / H2
def test_welch_h2_is_unbiased_with_input_noise_and_h1_is_low_by_the_input_snr():
    b, a = mode_system(F0, 0.2, FS)
    rng = np.random.default_rng(3)
    N = 200_000
    u0 = rng.standard_normal(N)
    y = signal.lfilter(b, a, u0)
    u = u0 + 0.5 * rng.standard_normal(N)          # input noise: S_uu is 1.25 times the true one
    e = experiment(u, y, FS)
    h1 = measure_broadband_frf(e, input="torque", output="pos", method="welch", segment_length=512)
    h2 = measure_broadband_frf(e, input="torque", output="pos", method="welch", segment_length=512, estimator="H2")
    sel = (h1.freq_hz > 2) & (h1.freq_hz < 30)
    G = freqresp(b, a, h1.freq_hz[sel], FS)
    assert np.median(np.abs(h1.response()[sel] / G)) == pytest.approx(1 / 1.25, rel=0.02)
    assert np.median(np.abs(h2.response()[sel] / G)) == pytest.approx(1.0, rel=0.02)
    coh = h1.arrays["coherence"][0][sel]
    assert np.median(coh) == pytest.approx(1 / 1.25, rel=0.03)


# --------------------------------------------------------------------------- periodic
def _odd_multisine(Np, fs, f_lo, f_hi, P, seed, group=3):
    """Random-phase odd multisine, one odd line in each group of 3 left out (written here)."""
    rng = np.random.default_rng(seed)
    odd = np.arange(1, Np // 2, 2)
    odd = odd[(odd * fs / Np >= f_lo) & (odd * fs / Np <= f_hi)]
    keep = np.ones(odd.size, bool)
    for s in range(0, odd.size - group + 1, group) if group > 1 else ():
        keep[s + rng.integers(group)] = False
    X = np.zeros(Np // 2 + 1, complex)
    X[odd[keep]] = np.exp(2j * np.pi * rng.random(keep.sum()))
    x = np.fft.irfft(X, Np)
    return np.tile(x / x.std(), P), odd[keep], odd[~keep]


def test_periodic_even_odd_analysis_reports_the_cubic_distortion_within_3_db():
    fs, Np, P = 1000.0, 1024, 9
    u0, exc, det = _odd_multisine(Np, fs, 2.0, 200.0, P, seed=4)
    bl, al = signal.butter(2, 40.0 / (fs / 2))
    x = signal.lfilter(bl, al, u0)
    rng = np.random.default_rng(5)
    for alpha in (0.05, 0.3):
        y0 = x + alpha * x ** 3                           # static cubic after the linear part
        Y0 = np.fft.rfft(y0[-Np:])                        # steady-state period, noise-free
        truth_db = 10 * np.log10(np.mean(np.abs(Y0[det]) ** 2) / np.mean(np.abs(Y0[exc]) ** 2))
        # per-period noise at the level of the distortion: averaging over 8 periods leaves it 9 dB below
        sigma = np.sqrt(np.mean(np.abs(Y0[det]) ** 2) / Np)
        y = y0 + sigma * rng.standard_normal(y0.size) + 0.4
        u = u0 + 0.01 * rng.standard_normal(u0.size)
        e = experiment(u, y, fs, attrs={"period_samples": Np})
        assert frf_method_for(e) == "periodic"
        with pytest.warns(Warning):
            r = measure_broadband_frf(e, input="torque", output="pos", discard_periods=1)
        odd_db = r.diagnostics["odd_distortion_db"][0]
        even_db = r.diagnostics["even_distortion_db"][0]
        assert abs(odd_db - truth_db) <= 3.0, (alpha, odd_db, truth_db)
        assert even_db < truth_db - 10.0                 # a cubic makes no even-line distortion
        assert r.settings["method"] == "periodic" and r.diagnostics["periods_used"] == P - 1
        np.testing.assert_array_equal(np.round(r.freq_hz * Np / fs).astype(int), exc)


def test_periodic_frf_of_a_linear_system_is_inside_its_intervals():
    fs, Np, P = 500.0, 512, 6
    u0, exc, _ = _odd_multisine(Np, fs, 1.0, 100.0, P, seed=8, group=1)
    b, a = mode_system(20.0, 0.05, fs)
    rng = np.random.default_rng(9)
    u, y = run(b, a, u0, rng, y_noise=0.01)
    with pytest.warns(Warning, match=r"512 samples \(16.7 %\) not used \(1 discarded period"):
        r = measure_broadband_frf(experiment(u, y, fs, attrs={"period_samples": Np}), input="torque",
                                  output="pos", discard_periods=1)
    G = freqresp(b, a, r.freq_hz, fs)
    inside = np.mean(np.abs(r.response() - G) <= r.arrays["ci95_radius"][0])
    assert 0.85 <= inside <= 1.0
    assert np.median(np.abs(r.response() - G) / np.abs(G)) < 0.02


# --------------------------------------------------------------------------- TLS/ML on an LPM FRF
def test_tls_ml_fit_on_an_lpm_frf_of_a_two_mass_system_recovers_the_modes():
    fs = 1000.0
    b, a = two_mass_system(fs)
    f_true, z_true = modes_of(np.roots(a), fs)            # resonance (poles)
    fa_true, za_true = modes_of(np.roots(b[np.flatnonzero(b)[0]:]), fs)  # anti-resonance (zeros)
    rng = np.random.default_rng(11)
    N = 60_000
    u, y = run(b, a, rng.standard_normal(N), rng, y_noise=0.01, u_noise=1e-3)   # 40 dB output SNR
    frf = measure_broadband_frf(experiment(u, y, fs), input="torque", output="pos", method="lpm", band=(2.0, 150.0))
    nk = int(np.flatnonzero(b)[0])
    fit = fit_frf(frf, na=3, nb=2, nk=nk)
    res = [m for m in fit.poles if m.damping < 1]
    anti = [m for m in fit.zeros if m.damping < 1]
    assert len(res) == 1 and len(anti) == 1
    assert res[0].freq_hz == pytest.approx(f_true[0], rel=0.002)
    assert anti[0].freq_hz == pytest.approx(fa_true[0], rel=0.002)
    assert res[0].damping == pytest.approx(z_true[0], rel=0.05)
    assert anti[0].damping == pytest.approx(za_true[0], rel=0.05)


# --------------------------------------------------------------------------- one type for every FRF
def test_measure_frf_gives_the_same_frequency_response_type_with_its_own_numbers():
    fs = 1000.0
    freqs = np.array([5.0, 10.0, 20.0])
    n = 2000
    rng = np.random.default_rng(1)
    t = np.arange(n) / fs
    u = np.concatenate([np.sin(2 * np.pi * f * t) for f in freqs])
    H = 1 / (1 + 1j * freqs / 10.0)
    y = np.concatenate([np.abs(h) * np.sin(2 * np.pi * f * t + np.angle(h)) for f, h in zip(freqs, H)])
    y = y + 0.01 * rng.standard_normal(y.size)
    seg = Segments(freqs, np.arange(3) * n, np.arange(1, 4) * n, settle_periods=0)
    e = Experiment("ss", "stepped_sine", {"torque": Signal("torque", u, "N*m"), "pos": Signal("pos", y, "mm")},
                   sample_rate=fs, segments=seg)
    r = measure_frf(e, input="torque", output="pos")
    fr = r.frequency_response()
    np.testing.assert_allclose(np.abs(fr.response - H), 0, atol=5e-3)
    np.testing.assert_array_equal(fr.ci_radius(0.95), r.arrays["ci95_radius"][0])
    assert np.all(np.isinf(fr.dof)) and fr.method == "stepped_sine"
    assert frf_method_for(e) == "stepped_sine"


# --------------------------------------------------------------------------- bad input
@pytest.fixture
def noise_exp():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(2048)
    return experiment(u, np.convolve(u, [0.5, 0.2])[:2048], 100.0)


@pytest.mark.parametrize("opts, match", [
    ({"method": "lpm", "window": "hann"}, r"window do not apply to method 'lpm' \(window is for welch\)"),
    ({"method": "welch", "degree": 3}, r"degree do not apply to method 'welch'"),
    ({"method": "fft"}, r"method must be one of welch, lpm, periodic, got 'fft'"),
    ({"method": "lpm", "half_width": 2}, r"half_width=2 with degree=2 leaves q"),
    ({"method": "welch", "segment_length": 5000}, r"segment_length=5000 is longer than the record \(2048"),
    ({"method": "welch", "window": "kaiser"}, r"window must be one of"),
    ({"level": 1.5}, r"level must be in"),
    ({"band": (10.0, 5.0)}, r"band must be \(f_low, f_high\) with f_low < f_high"),
    ({"settle_periods": 3}, r"unknown option\(s\) settle_periods"),
])
def test_bad_options_are_refused_with_one_line(noise_exp, opts, match):
    with pytest.raises(OptionError, match=match):
        measure_broadband_frf(noise_exp, input="torque", output="pos", **opts)


def test_bad_experiments_are_refused(noise_exp):
    with pytest.raises(DataFormatError, match=r"method 'periodic' needs period_samples .* experiment 'e1'"):
        measure_broadband_frf(noise_exp, input="torque", output="pos", method="periodic")
    with pytest.raises(OptionError, match=r"takes one experiment, got 2 \(e1, e1\)"):
        measure_broadband_frf([noise_exp, noise_exp], input="torque", output="pos")
    with pytest.raises(Exception, match=r"experiment 'e1' has no signal 'theta' \(has: torque, pos\)"):
        measure_broadband_frf(noise_exp, input="torque", output="theta")
    sine = Experiment("s", "sine", dict(noise_exp.signals), sample_rate=100.0, attrs={"frequency": 5.0})
    with pytest.raises(DataFormatError, match=r"experiment 's' is kind 'sine'; its FRF is measure_frf's"):
        measure_broadband_frf(sine, input="torque", output="pos")


# --------------------------------------------------------------------------- CLI
def _cli(args):
    from typer.testing import CliRunner

    from cli.main import app

    return CliRunner().invoke(app, args)


def test_cli_frf_chooses_the_method_from_the_experiment_and_refuses_misplaced_options(tmp_path, noise_exp):
    b, a = mode_system(F0, ZETA, FS)
    rng = np.random.default_rng(2)
    u, y = run(b, a, rng.standard_normal(8000), rng, y_noise=0.02)
    p = tmp_path / "rec.h5"
    write(Recording({"noise": experiment(u, y, FS, name="noise")}, source="synthetic"), p)
    out = tmp_path / "frf.h5"
    res = _cli(["frf", str(p), "-e", "noise", "--input", "torque", "--output", "pos", "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    from flexid.results import Result

    r = Result.load(out)
    assert r.settings["method"] == "lpm"
    k = np.argmin(np.abs(np.asarray(r.arrays["freq_hz"]) - F0))
    G = freqresp(b, a, r.arrays["freq_hz"][k], FS)
    assert abs(r.arrays["frf"][0][k] - G) / abs(G) < 0.05
    res = _cli(["frf", str(p), "-e", "noise", "--input", "torque", "--output", "pos", "--method", "welch",
                "--segment-length", "1024", "--window", "hamming"])
    assert res.exit_code == 0, res.output
    res = _cli(["frf", str(p), "-e", "noise", "--input", "torque", "--output", "pos", "--method", "lpm",
                "--settle-periods", "3"])
    assert res.exit_code == 2 and "settle_periods" in res.output and "Traceback" not in res.output
    res = _cli(["frf", str(p), "-e", "noise", "--input", "torque", "--output", "pos", "--method", "lpm",
                "--window", "hann"])
    assert res.exit_code == 2 and "window do not apply to method 'lpm'" in res.output


# --------------------------------------------------------------------------- real recordings
def _csv(path, **kw):
    import pandas as pd

    return pd.read_csv(path, **kw)


@pytest.mark.skipif(not (REAL / "silverbox" / "SNLS80mV.csv").exists(), reason="shared/data/real is absent")
def test_cli_frf_on_the_silverbox_finds_the_resonance_near_60_to_70_hz(tmp_path):
    d = _csv(REAL / "silverbox" / "SNLS80mV.csv", usecols=[0, 1])
    fs = 1e7 / 2 ** 14                                     # 610.3515625 Hz, not in the file
    u = d["V1"].to_numpy(float)[:40_000]                   # the "arrow": filtered noise of growing amplitude
    y = d["V2"].to_numpy(float)[:40_000]
    e = Experiment("arrow", "random", {"V1": Signal("V1", u, "V"), "V2": Signal("V2", y, "V")}, sample_rate=fs)
    p = tmp_path / "silverbox.h5"
    write(Recording({e.name: e}, source="recorded"), p)
    out = tmp_path / "frf.h5"
    res = _cli(["frf", str(p), "-e", "arrow", "--input", "V1", "--output", "V2", "--band", "10,200", "-o", str(out)])
    assert res.exit_code == 0, res.output
    from flexid.results import Result

    r = Result.load(out)
    f = np.asarray(r.arrays["freq_hz"])
    mag = np.abs(np.asarray(r.arrays["frf"])[0])
    smooth = np.convolve(mag, np.ones(15) / 15, mode="same")
    assert 60.0 <= f[np.argmax(smooth)] <= 70.0


@pytest.mark.skipif(not (REAL / "daisy_robot_arm.csv").exists(), reason="shared/data/real is absent")
def test_cli_frf_on_the_daisy_robot_arm(tmp_path):
    d = _csv(REAL / "daisy_robot_arm.csv")
    u, y = d["u"].to_numpy(float), d["y"].to_numpy(float)
    e = Experiment("arm", "random", {"u": Signal("u", u, "1"), "y": Signal("y", y, "1")}, sample_rate=1.0)
    p = tmp_path / "arm.h5"
    write(Recording({e.name: e}, source="recorded"), p)
    for method in ("lpm", "welch"):
        res = _cli(["frf", str(p), "-e", "arm", "--input", "u", "--output", "y", "--method", method, "--json"])
        assert res.exit_code == 0, res.output
    import json

    r = json.loads(res.stdout)
    assert r["settings"]["method"] == "welch" and r["diagnostics"]["n_points"] > 10


def test_cli_tf_fit_on_a_saved_lpm_frf_recovers_the_two_mass_modes(tmp_path):
    fs = 1000.0
    b, a = two_mass_system(fs)
    f_true, _ = modes_of(np.roots(a), fs)
    fa_true, _ = modes_of(np.roots(b[np.flatnonzero(b)[0]:]), fs)
    rng = np.random.default_rng(12)
    u, y = run(b, a, rng.standard_normal(40_000), rng, y_noise=0.01)
    p = tmp_path / "rig.h5"
    write(Recording({"noise": experiment(u, y, fs, name="noise")}, source="synthetic"), p)
    frf = tmp_path / "frf.h5"
    res = _cli(["frf", str(p), "-e", "noise", "--input", "torque", "--output", "pos", "--band", "2,150", "-o", str(frf)])
    assert res.exit_code == 0, res.output
    model = tmp_path / "model.h5"
    res = _cli(["tf-fit", str(frf), "--na", "3", "--nb", "2", "--nk", str(int(np.flatnonzero(b)[0])), "--json",
                "-o", str(model)])
    assert res.exit_code == 0, res.output
    import json

    j = json.loads(res.stdout)
    poles = [m for m in j["poles"] if m["damping"] < 1]
    zeros = [m for m in j["zeros"] if m["damping"] < 1]
    assert poles[0]["freq_hz"] == pytest.approx(f_true[0], rel=0.002)
    assert zeros[0]["freq_hz"] == pytest.approx(fa_true[0], rel=0.002)
    assert j["settings"]["frf_settings"]["method"] == "lpm"
    html = tmp_path / "report.html"
    res = _cli(["report", str(frf), str(model), "-o", str(html)])
    assert res.exit_code == 0, res.output
    text = html.read_text()
    assert "Output SNR per line (lpm): pos" in text and "Bode plot: torque \u2192 pos" in text
    res = _cli(["tf-fit", str(p), "--na", "3", "--nb", "2"])
    assert res.exit_code == 2 and "Traceback" not in res.output


def test_simulated_multisine_gets_the_periodic_frf_by_default(tmp_path):
    p = tmp_path / "ms.h5"
    res = _cli(["simulate", "one-link-beam", "-e", "multisine", "--duration", "30", "-o", str(p), "--seed", "3"])
    assert res.exit_code == 0, res.output
    from flexid.data import read

    e = read(p).experiment("multisine")
    assert e.kind == "multisine" and e.attrs["settle_periods"] == 1
    Np = int(e.attrs["period_samples"])
    assert e.n_samples == 21 * Np and Np * 21 == pytest.approx(30 * e.sample_rate, abs=21)   # 20 periods + 1
    assert all(k % 2 == 1 for k in e.attrs["excited_lines"])
    res = _cli(["frf", str(p), "-e", "multisine", "--input", "torque", "--output", "theta_m", "--json"])
    assert res.exit_code == 0, res.output
    import json

    j = json.loads(res.stdout)
    assert j["settings"]["method"] == "periodic" and j["diagnostics"]["periods_discarded"] == 1
    assert j["diagnostics"]["n_points"] == len(e.attrs["excited_lines"])


def test_batch_steps_broadband_frf_then_frf_fit(tmp_path):
    """The batch step runs the same library function as `flexid frf` (band given as a TOML list)."""
    from flexid.batch.steps import StepInput, check_options, run_step

    b, a = mode_system(F0, ZETA, FS)
    rng = np.random.default_rng(4)
    u, y = run(b, a, rng.standard_normal(8000), rng, y_noise=0.01)
    p = tmp_path / "rec.h5"
    write(Recording({"noise": experiment(u, y, FS, name="noise")}, source="synthetic"), p)
    opts = {"input": "torque", "output": ["pos"], "method": "lpm", "band": [2.0, 40.0]}
    assert check_options("broadband_frf", opts) is None
    bad = check_options("broadband_frf", {**opts, "windw": "hann"})
    assert bad is not None and "windw" in bad[1]
    frf = run_step("broadband_frf", StepInput(str(p), ("noise",)), opts)
    assert frf.settings["method"] == "lpm" and frf.inputs and frf.freq_hz.min() >= 2.0
    fit = run_step("frf.fit", StepInput(str(p), (), {"frf": frf}), {"na": 2, "nb": 1, "nk": 1})
    res = [m for m in fit.poles if m.damping < 1][0]
    f_true, z_true = modes_of(np.roots(a), FS)
    assert res.freq_hz == pytest.approx(f_true[0], rel=0.002) and res.damping == pytest.approx(z_true[0], rel=0.05)
