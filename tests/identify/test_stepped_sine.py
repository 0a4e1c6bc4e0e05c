"""Stepped-sine FRF and TLS fits on simulated flexible systems with a known FRF.

The systems are simulated exactly: the response to a stepped sine is the sinusoidal
steady state plus the free response from the state at the segment start, both in
closed form from an eigendecomposition (``mode="zoh"``: the ZOH discretisation driven
by the sampled sine, whose exact FRF is the discrete one; ``mode="continuous"``: the
continuous system driven by a continuous sine, FRF ``H(j w)``).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from scipy.linalg import expm

from flexid.data import Experiment, Segments, Signal
from flexid.errors import DataFormatError, IdentificationError, OptionError
from flexid.identify.stepped_sine import FrfResult, compare_model_frf, fit_frf, fit_stepped_sine, measure_frf
from flexid.lti import TransferFunction
from flexid.results import Result


# --------------------------------------------------------------------------- systems
def two_mass(Jm=0.01, Jl=0.03, fa=10.0, zeta_a=0.01):
    """Motor torque -> motor velocity; states (w_m, w_l, theta_m - theta_l).

    Anti-resonance sqrt(k/Jl) = 10 Hz (zeta 0.01), resonance 2x = 20 Hz (zeta 0.02).
    """
    k = Jl * (2 * np.pi * fa) ** 2
    c = 2 * zeta_a * np.sqrt(k * Jl)
    A = np.array([[-c / Jm, c / Jm, -k / Jm], [c / Jl, -c / Jl, k / Jl], [1.0, -1.0, 0.0]])
    return A, np.array([1 / Jm, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])


def beam(J=0.05, modes=((4.89, 0.01, 8.0), (18.0, 0.01, 6.0))):
    """Hub torque -> hub velocity of a pinned beam: rigid mode plus two flexible modes."""
    n = 1 + 2 * len(modes)
    A = np.zeros((n, n))
    B = np.zeros(n)
    C = np.zeros(n)
    B[0], C[0] = 1 / J, 1.0
    for i, (f, z, r) in enumerate(modes):
        w, j = 2 * np.pi * f, 1 + 2 * i
        A[j, j + 1], A[j + 1, j], A[j + 1, j + 1] = 1.0, -w * w, -2 * z * w
        B[j + 1], C[j + 1] = r, 1.0
    return A, B, C


def zoh(A, B, dt):
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n]


def simulate(A, B, C, freqs, lengths, fs, amp=1.0, mode="zoh"):
    n, dt = A.shape[0], 1 / fs
    if mode == "zoh":
        Phi, Gam = zoh(A, B, dt)
        lam, V = np.linalg.eig(Phi)
    else:
        lam, V = np.linalg.eig(A)
    Vi = np.linalg.inv(V)
    N = int(np.sum(lengths))
    u, y = np.zeros(N), np.zeros(N)
    x = np.zeros(n, complex)
    s, starts, stops = 0, [], []
    for f, L, a in zip(freqs, lengths, np.broadcast_to(np.asarray(amp, float), (len(freqs),))):
        k = np.arange(L + 1)
        th = 2 * np.pi * f * dt
        if mode == "zoh":
            X = np.linalg.solve(np.exp(1j * th) * np.eye(n) - Phi, Gam)
            pw = lam[None, :] ** k[:, None]
        else:
            X = np.linalg.solve(2j * np.pi * f * np.eye(n) - A, B)
            pw = np.exp(lam[None, :] * (k[:, None] * dt))
        xss = a * np.outer(np.exp(1j * th * k), X).imag
        xx = (xss + (pw * (Vi @ (x - xss[0]))[None, :]) @ V.T).real
        y[s:s + L] = xx[:L] @ C
        u[s:s + L] = a * np.sin(th * k[:L])
        x = xx[L].astype(complex)
        starts.append(s)
        stops.append(s + L)
        s += L
    return u, y, np.array(starts), np.array(stops)


def exact_frf(A, B, C, f, fs, mode="zoh"):
    n = A.shape[0]
    if mode == "zoh":
        Phi, Gam = zoh(A, B, 1 / fs)
        return np.array([C @ np.linalg.solve(np.exp(2j * np.pi * fi / fs) * np.eye(n) - Phi, Gam) for fi in f])
    return np.array([C @ np.linalg.solve(2j * np.pi * fi * np.eye(n) - A, B) for fi in f])


def true_modes(A, B, C, fs=None):
    """(poles, zeros) as [(freq_hz, zeta)] of the continuous model or its ZOH discretisation."""
    if fs is None:
        num, den = signal.ss2tf(A, B[:, None], C[None, :], np.zeros((1, 1)))
        p, z = np.roots(den), np.roots(np.trim_zeros(np.where(np.abs(num[0]) < 1e-9 * np.abs(num[0]).max(), 0, num[0]), "f"))
    else:
        Phi, Gam = zoh(A, B, 1 / fs)
        num, den = signal.ss2tf(Phi, Gam[:, None], C[None, :], np.zeros((1, 1)))
        p, z = np.log(np.roots(den)) * fs, np.log(np.roots(np.trim_zeros(num[0], "f")).astype(complex)) * fs

    def modes(r):
        r = r[(r.imag > 1e-6) & (np.abs(r) < 0.3 * 2 * np.pi * (fs or 1e9))]
        return sorted((abs(x) / (2 * np.pi), -x.real / abs(x)) for x in r)

    return modes(p), modes(z)


def closest(modes, f):
    return min(modes, key=lambda m: abs(m.freq_hz - f))


def make_exp(u, y, starts, stops, freqs, fs, settle=None, name="ss"):
    return Experiment(name, "stepped_sine", {"u": Signal("u", u, "N*m"), "y": Signal("y", y, "rad/s")},
                      sample_rate=fs, segments=Segments(freqs, starts, stops, settle))


FS = 1000.0


def grid_two_mass():
    """A plan from the shared generator: denser near 10 Hz and 20 Hz; 3.5 s to settle."""
    from flexid.signals.excitation import stepped_sine_plan

    plan = stepped_sine_plan(2.0, 80.0, fs=FS, n_base=16, resonances=[20.0], antiresonances=[10.0],
                             dense_width=0.08, n_dense=6, periods=20, measure_time=2.0, settle_time=3.5)
    seg = plan.segments
    return np.asarray(seg.freq_hz), np.asarray(seg.stop - seg.start)


@pytest.fixture(scope="module")
def two_mass_data():
    A, B, C = two_mass()
    freqs, lengths = grid_two_mass()
    u, y, s, e = simulate(A, B, C, freqs, lengths, FS)
    return A, B, C, freqs, u, y, s, e


def noisy(y, sigma, seed):
    return y + sigma * np.random.default_rng(seed).standard_normal(y.size)


# --------------------------------------------------------------------------- FRF
def test_plan_signal_matches_simulated_input(two_mass_data):
    from flexid.signals.excitation import stepped_sine_plan, stepped_sine_signal

    plan = stepped_sine_plan(2.0, 80.0, fs=FS, n_base=16, resonances=[20.0], antiresonances=[10.0],
                             dense_width=0.08, n_dense=6, periods=20, measure_time=2.0, settle_time=3.5)
    sig = stepped_sine_signal(plan, amplitude=1.0)
    assert np.allclose(sig.u, two_mass_data[4], atol=1e-9)


def test_frf_accuracy_where_snr_above_40db(two_mass_data):
    A, B, C, freqs, u, y, s, e = two_mass_data
    r = measure_frf(make_exp(u, noisy(y, 2e-3, 1), s, e, freqs, FS), input="u", output="y")
    assert isinstance(r, FrfResult) and r.method == "frf"
    H, Ht = r.response(), exact_frf(A, B, C, r.freq_hz, FS)
    q = r.arrays["quality_db"][0]
    good = q >= 40
    assert good.sum() >= 0.6 * q.size
    mag = np.abs(np.abs(H[good]) / np.abs(Ht[good]) - 1)
    ph = np.degrees(np.abs(np.angle(H[good] / Ht[good])))
    assert mag.max() < 0.005 and ph.max() < 0.5
    # the reported std is the right size: normalised errors look like |complex N(0, 1)|
    z2 = np.abs(H - Ht) ** 2 / r.std() ** 2
    assert 0.4 < np.mean(z2) < 2.0
    t = r.tables["frf"]
    assert t.columns == ("freq_hz", "re", "im", "std", "quality", "distortion") and len(t.rows) == freqs.size
    assert np.all(r.arrays["settle_periods"] >= 0)


def test_settling_default_matters_on_lightly_damped_mode(two_mass_data):
    A, B, C, freqs, u, y, s, e = two_mass_data
    ex = make_exp(u, noisy(y, 2e-3, 2), s, e, freqs, FS)
    Ht = exact_frf(A, B, C, np.sort(freqs), FS)
    near = np.abs(np.sort(freqs) - 20.0) < 2.0
    err = {}
    for sp in (None, 0):
        r = measure_frf(ex, input="u", output="y", settle_periods=sp)
        err[sp] = np.max(np.abs(r.response()[near] / Ht[near] - 1))
    chosen = measure_frf(ex, input="u", output="y").arrays["settle_periods"][near]
    assert np.all(chosen >= 10)                  # a zeta = 0.02 mode needs many periods
    assert err[None] < 0.005
    assert err[0] > 5 * err[None]


def test_repeated_segments_are_combined(two_mass_data):
    A, B, C, *_ = two_mass_data
    freqs = np.array([5.0, 12.0, 5.0, 12.0])
    lengths = np.full(4, 6000)
    u, y, s, e = simulate(A, B, C, freqs, lengths, FS)
    r = measure_frf(make_exp(u, noisy(y, 1e-3, 3), s, e, freqs, FS), input="u", output="y")
    assert np.allclose(r.freq_hz, [5.0, 12.0])
    assert list(r.arrays["n_segments"]) == [2, 2]
    assert np.allclose(r.response(), exact_frf(A, B, C, [5.0, 12.0], FS), rtol=2e-3)


def test_several_sine_experiments_and_two_outputs():
    fs, exps = 500.0, []
    for i, f in enumerate([3.0, 7.0, 11.0]):
        t = np.arange(3000) / fs
        u = 2.0 * np.sin(2 * np.pi * f * t)
        exps.append(Experiment(f"sine{i}", "sine", {"u": Signal("u", u, "V"), "y": Signal("y", 0.5 * u + 0.3, "rad"),
                                                    "z": Signal("z", -u, "m")}, sample_rate=fs,
                               attrs={"frequency": f}))
    r = measure_frf(exps, input="u", output=["y", "z"])
    assert set(r.tables) == {"frf:y", "frf:z", "frf_points"}
    assert np.allclose(r.response("y"), 0.5) and np.allclose(r.response("z"), -1.0)
    with pytest.raises(OptionError, match="name one with output="):
        r.response()


def test_fourier_coefficient_agrees_with_signals_module():
    fourier = pytest.importorskip("flexid.signals.fourier")
    fs, f = 1000.0, 12.5  # 80 samples per period
    rng = np.random.default_rng(4)
    u = np.sin(2 * np.pi * f * np.arange(8000) / fs)
    y = 0.7 * np.sin(2 * np.pi * f * np.arange(8000) / fs + 0.4) + 0.01 * rng.standard_normal(8000)
    ex = Experiment("s", "sine", {"u": Signal("u", u, "V"), "y": Signal("y", y, "V")}, sample_rate=fs,
                    attrs={"frequency": f})
    r = measure_frf(ex, input="u", output="y", settle_periods=0, detrend="none")
    cy = fourier.fourier_coefficient(y, f, fs)
    cu = fourier.fourier_coefficient(u, f, fs)
    assert np.isclose(r.arrays["y_coef"][0, 0], cy, rtol=1e-10, atol=1e-12)
    assert np.isclose(r.arrays["u_coef"][0], cu, rtol=1e-10)


def test_nonlinearity_is_flagged():
    fs, f = 1000.0, 4.0
    t = np.arange(10000) / fs
    u = np.sin(2 * np.pi * f * t)
    y = np.clip(np.sin(2 * np.pi * f * t - 0.5), -0.6, 0.6)  # odd harmonics, like Coulomb friction
    ex = Experiment("s", "sine", {"u": Signal("u", u, "V"), "y": Signal("y", y, "V")}, sample_rate=fs,
                    attrs={"frequency": f})
    r = measure_frf(ex, input="u", output="y")
    assert r.arrays["distortion"][0, 0] > 0.1 and r.arrays["nonlinear"][0, 0] == 1
    assert any("nonlinearity" in w for w in r.warnings)


# --------------------------------------------------------------------------- fits
def test_fit_two_mass_z_resonance_and_antiresonance(two_mass_data):
    A, B, C, freqs, u, y, s, e = two_mass_data
    frf = measure_frf(make_exp(u, noisy(y, 2e-3, 5), s, e, freqs, FS), input="u", output="y")
    res = fit_frf(frf, na=3, nb=3, domain="z")
    (pr,), (zr,) = true_modes(A, B, C, FS)
    p, z = closest(res.poles, pr[0]), closest(res.zeros, zr[0])
    assert abs(p.freq_hz / pr[0] - 1) < 0.002 and abs(p.damping / pr[1] - 1) < 0.05
    assert abs(z.freq_hz / zr[0] - 1) < 0.002 and abs(z.damping / zr[1] - 1) < 0.05
    assert p.freq_hz_stderr > 0 and z.damping_stderr > 0
    assert res.method == "stepped_sine" and res.model.domain == "z" and res.model.den[0] == 1.0
    assert res.covariance.shape == (7, 7) and res.fit["chi2_per_dof"] < 2
    assert res.arrays["residual"].shape == freqs.shape
    # plain TLS (eq. 3.16) already lands close; refinement is not worse
    tls = fit_frf(frf, na=3, nb=3, domain="z", refine=False, weighting="none")
    assert abs(closest(tls.poles, 20.0).freq_hz / pr[0] - 1) < 0.01


def test_fit_two_mass_s_domain_continuous_excitation():
    A, B, C = two_mass()
    freqs, lengths = grid_two_mass()
    u, y, s, e = simulate(A, B, C, freqs, lengths, FS, mode="continuous")
    frf = measure_frf(make_exp(u, noisy(y, 2e-3, 6), s, e, freqs, FS), input="u", output="y")
    assert np.allclose(frf.response(), exact_frf(A, B, C, frf.freq_hz, FS, mode="continuous"), rtol=0.02)
    res = fit_frf(frf, na=3, nb=2, domain="s")
    (pr,), (zr,) = true_modes(A, B, C)
    assert abs(pr[0] - 20.0) < 1e-9 and abs(zr[0] - 10.0) < 1e-9
    p, z = closest(res.poles, 20.0), closest(res.zeros, 10.0)
    assert abs(p.freq_hz / pr[0] - 1) < 0.002 and abs(p.damping / pr[1] - 1) < 0.05
    assert abs(z.freq_hz / zr[0] - 1) < 0.002 and abs(z.damping / zr[1] - 1) < 0.05
    assert res.model.domain == "s" and res.model.den[0] == 1.0


def test_known_integrator_factor_in_the_s_domain():
    # torque -> motor velocity of the free two-mass system has a pole at s = 0 (rigid body):
    # with it given as a known factor s (den_factor [1, 0]) the fit estimates the rest, na = 2
    A, B, C = two_mass()
    freqs, lengths = grid_two_mass()
    u, y, s, e = simulate(A, B, C, freqs, lengths, FS, mode="continuous")
    frf = measure_frf(make_exp(u, noisy(y, 2e-3, 6), s, e, freqs, FS), input="u", output="y")
    res = fit_frf(frf, na=2, nb=2, domain="s", den_factor=[1.0, 0.0])
    (pr,), (zr,) = true_modes(A, B, C)
    assert res.model.den[-1] == 0.0 and res.model.den.size == 4       # s (s^2 + ...): the pole at s = 0 exactly
    p, z = closest(res.poles, 20.0), closest(res.zeros, 10.0)
    assert abs(p.freq_hz / pr[0] - 1) < 0.002 and abs(p.damping / pr[1] - 1) < 0.05
    assert abs(z.freq_hz / zr[0] - 1) < 0.002 and abs(z.damping / zr[1] - 1) < 0.05
    assert [m.freq_hz_stderr for m in res.poles if m.freq_hz == 0.0] == [0.0]
    assert res.covariance.shape == (5, 5)   # a1, a0 of the rest and b0..b2; the known factor is not a parameter


def test_fit_beam_two_modes():
    fs = 200.0
    A, B, C = beam()
    pt, zt = true_modes(A, B, C)
    base = np.geomspace(1.0, 40.0, 22)
    dense = np.concatenate([f * np.linspace(0.95, 1.05, 7) for f in [pt[0][0], zt[0][0], pt[1][0], zt[1][0]]])
    freqs = np.sort(np.concatenate([base, dense]))
    lengths = np.maximum((14.0 * fs + 30 * fs / freqs).astype(int), 600)  # 14 s settle+measure
    u, y, s, e = simulate(A, B, C, freqs, lengths, fs, mode="continuous")
    frf = measure_frf(make_exp(u, noisy(y, 1e-3, 7), s, e, freqs, fs), input="u", output="y")
    res = fit_frf(frf, na=5, nb=4, domain="s")
    for truth, got in ((pt, res.poles), (zt, res.zeros)):
        for f0, z0 in truth:
            m = closest(got, f0)
            assert abs(m.freq_hz / f0 - 1) < 0.002, (f0, m)
            assert abs(m.damping / z0 - 1) < 0.05, (z0, m)


def _coverage(n_runs: int) -> float:
    A, B, C = two_mass()
    freqs = np.sort(np.concatenate([np.geomspace(3, 60, 14), np.linspace(18.5, 21.5, 7), np.linspace(9, 11, 5)]))
    lengths = (3.5 * FS + 15 * FS / freqs).astype(int)
    u, y, s, e = simulate(A, B, C, freqs, lengths, FS)
    (pr,), _ = true_modes(A, B, C, FS)
    hit = 0
    for i in range(n_runs):
        frf = measure_frf(make_exp(u, noisy(y, 0.02, 100 + i), s, e, freqs, FS), input="u", output="y")
        p = closest(fit_frf(frf, na=3, nb=3, domain="z").poles, 20.0)
        hit += abs(p.freq_hz - pr[0]) <= 1.96 * p.freq_hz_stderr
    return hit / n_runs


def test_monte_carlo_coverage_of_resonance_interval_fast():
    c = _coverage(200)
    assert 0.88 <= c <= 0.995, c


@pytest.mark.slow
def test_monte_carlo_coverage_of_resonance_interval():
    c = _coverage(1000)
    assert 0.90 <= c <= 0.99, c


# --------------------------------------------------------------------------- compare, round trip
def test_save_load_fit_and_compare(tmp_path, two_mass_data):
    A, B, C, freqs, u, y, s, e = two_mass_data
    frf = measure_frf(make_exp(u, noisy(y, 2e-3, 8), s, e, freqs, FS), input="u", output="y")
    frf.save(tmp_path / "frf.h5")
    back = Result.load(tmp_path / "frf.h5")
    assert np.allclose(back.arrays["frf"], frf.arrays["frf"]) and back.arrays["frf"].dtype.kind == "c"
    res = fit_frf(back, na=3, nb=3)
    assert abs(closest(res.poles, 20.0).freq_hz - 20.0) < 0.04
    Phi, Gam = zoh(A, B, 1 / FS)
    num, den = signal.ss2tf(Phi, Gam[:, None], C[None, :], np.zeros((1, 1)))
    truth = TransferFunction(num[0], den, 1 / FS)  # polynomials in z of equal degree = ascending z^-1
    cmp = compare_model_frf(truth, back)
    assert cmp.method == "compare" and cmp.fit["fraction_inside_ci95"] > 0.8
    assert cmp.fit["max_mag_error_db"] < 0.05 and cmp.fit["max_phase_error_deg"] < 0.5
    off = TransferFunction(num[0] * 1.05, den, 1 / FS)
    bad = compare_model_frf(off, back)
    assert not bad.diagnostics["inside_confidence_band"] and abs(bad.fit["max_mag_error_db"] - 20 * np.log10(1.05)) < 0.05
    cmp2 = compare_model_frf(res, back)  # a result carrying a model
    assert cmp2.diagnostics["n_points"] > 0
    assert "compare" in cmp.to_dict()["tables"]


# --------------------------------------------------------------------------- bad input
def _one_segment(f=5.0, n=2000, fs=1000.0, amp=1.0):
    t = np.arange(n) / fs
    return amp * np.sin(2 * np.pi * f * t), 0.5 * np.sin(2 * np.pi * f * t - 0.2)


def test_bad_kind_or_missing_segments():
    u, y = _one_segment()
    rnd = Experiment("noise_1", "random", {"u": Signal("u", u, "V"), "y": Signal("y", y, "V")}, sample_rate=1000.0)
    with pytest.raises(DataFormatError, match="noise_1' is kind 'random'.*stepped_sine.*segments"):
        measure_frf(rnd, input="u", output="y")
    # a stepped sine without its segments table cannot even be built (validated on construction)
    with pytest.raises(DataFormatError, match="experiment 'ss': kind 'stepped_sine' needs a segments/ table"):
        Experiment("ss", "stepped_sine", {"u": Signal("u", u, "V"), "y": Signal("y", y, "V")}, sample_rate=1000.0)


def test_segment_shorter_than_two_periods_after_settling():
    u, y = _one_segment(f=5.0, n=2000)  # 10 periods
    ex = make_exp(u, y, np.array([0]), np.array([2000]), np.array([5.0]), 1000.0)
    with pytest.raises(IdentificationError, match=r"segment 0 \(5 Hz\).*periods left after discarding 9.*need at least 2"):
        measure_frf(ex, input="u", output="y", settle_periods=9)
    short = make_exp(u[:300], y[:300], np.array([0]), np.array([300]), np.array([5.0]), 1000.0)
    with pytest.raises(IdentificationError, match="1.5 periods; need at least 2"):
        measure_frf(short, input="u", output="y", settle_periods=0)


def test_frequency_at_or_above_nyquist():
    u, y = _one_segment()
    # refused when the experiment is built (the contract's Nyquist rule), before any pipeline sees it
    with pytest.raises(DataFormatError, match="segments: row 1 frequency 500 Hz must be below the Nyquist frequency "
                                              "500 Hz"):
        make_exp(u, y, np.array([0, 1000]), np.array([1000, 2000]), np.array([5.0, 500.0]), 1000.0)


def test_zero_input_amplitude_in_a_segment():
    u, y = _one_segment(n=4000)
    u = u.copy()
    u[2000:] = 0.0
    ex = make_exp(u, y, np.array([0, 2000]), np.array([2000, 4000]), np.array([5.0, 5.0]), 1000.0)
    with pytest.raises(IdentificationError, match="segment 1 \\(5 Hz\\): input amplitude .* is zero"):
        measure_frf(ex, input="u", output="y")


def test_fewer_points_than_unknowns_and_bad_options(two_mass_data):
    A, B, C, *_ = two_mass_data
    freqs, lengths = np.array([5.0, 12.0, 30.0]), np.full(3, 4000)
    u, y, s, e = simulate(A, B, C, freqs, lengths, FS)
    frf = measure_frf(make_exp(u, noisy(y, 1e-4, 9), s, e, freqs, FS), input="u", output="y")
    with pytest.raises(IdentificationError, match="3 frequency points give 6 real equations for 7 unknowns"):
        fit_frf(frf, na=3, nb=3)
    with pytest.raises(OptionError, match="domain must be 'z' or 's'"):
        fit_frf(frf, na=1, nb=0, domain="w")
    with pytest.raises(OptionError, match="unknown option"):
        fit_frf(frf, na=1, nb=0, order=3)
    with pytest.raises(OptionError, match="settle_periods must be an integer"):
        measure_frf(make_exp(u, y, s, e, freqs, FS), input="u", output="y", settle_periods=-1)


def test_fit_stepped_sine_chains_both(two_mass_data):
    A, B, C, freqs, u, y, s, e = two_mass_data
    res = fit_stepped_sine(make_exp(u, noisy(y, 2e-3, 10), s, e, freqs, FS), input="u", output="y", na=3, nb=3)
    assert abs(closest(res.poles, 20.0).freq_hz - 20.0) < 0.04
    assert "frf" in res.tables and "model_frf" in res.arrays
    d = res.to_dict()
    assert d["method"] == "stepped_sine" and d["poles"][0]["freq_hz_stderr"] is not None
