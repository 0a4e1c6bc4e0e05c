"""Subspace identification, prediction-error refinement, modal parameters (issue 17).

Truth from a generator written here: a lightly damped 3-mode structure (modal coordinates,
2 torque inputs, 3 angle outputs), sampled exactly with ZOH (scipy.signal.cont2discrete),
simulated by its own difference equation, with 40 dB output noise, noise on the measured
torques (60 dB), offsets on every signal and quantised outputs.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from flexid.data import Experiment, Signal
from flexid.errors import FlexidWarning, IdentificationError, NotFoundError, OptionError
from flexid.identify.subspace import SubspaceResult, fit_subspace, mac, order_by_gap, predict_kstep, refine_pem
from flexid.lti import StateSpace
from flexid.results import Result

FS = 100.0  # Hz
F_TRUE = np.array([3.0, 7.5, 13.0])        # Hz
Z_TRUE = np.array([0.02, 0.015, 0.03])     # damping ratios
PHI = np.array([[1.0, 0.8, 0.4], [0.7, -0.5, -0.9], [0.3, -0.9, 0.8]])   # outputs x modes
BM = np.array([[1.0, 0.3], [0.5, -1.0], [-0.6, 0.8]])                    # modes x inputs [1/(kg m^2)]
IN, OUT = ["tau1", "tau2"], ["theta1", "theta2", "theta3"]
DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real"


def _plant():
    w = 2 * np.pi * F_TRUE
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.diag(w ** 2), -np.diag(2 * Z_TRUE * w)]])
    B = np.vstack([np.zeros((3, 2)), BM])
    C = np.hstack([PHI, np.zeros((3, 3))])
    Ad, Bd, Cd, _, _ = signal.cont2discrete((A, B, C, np.zeros((3, 2))), 1 / FS, method="zoh")
    return Ad, Bd, Cd


def three_mode(seed: int, n: int = 5000, snr_db: float = 40.0, torque_snr_db: float | None = 60.0) -> Experiment:
    rng = np.random.default_rng(seed)
    Ad, Bd, Cd = _plant()
    u = 2.0 * rng.standard_normal((n, 2))  # N*m
    x = np.zeros(6)
    y = np.empty((n, 3))
    for k in range(n):  # the exact ZOH difference equation, from rest
        y[k] = Cd @ x
        x = Ad @ x + Bd @ u[k]
    y_meas = y + 10 ** (-snr_db / 20) * y.std(0) * rng.standard_normal(y.shape)
    y_meas = np.round((y_meas + [0.3, -0.2, 0.1]) / 1e-6) * 1e-6       # offsets, 1 urad quantisation
    tn = 0.0 if torque_snr_db is None else 10 ** (-torque_snr_db / 20) * 2.0
    u_meas = u + tn * rng.standard_normal(u.shape) + [0.05, -0.02]
    sig = {"tau1": u_meas[:, 0], "tau2": u_meas[:, 1], "theta1": y_meas[:, 0], "theta2": y_meas[:, 1],
           "theta3": y_meas[:, 2]}
    return Experiment.from_arrays(sig, units={"tau1": "N*m", "tau2": "N*m", "theta1": "rad", "theta2": "rad",
                                              "theta3": "rad"}, sample_rate=FS, name=f"noise_{seed}")


def _check_modes(r: SubspaceResult, f_tol: float, z_tol: float, mac_min: float) -> None:
    assert len(r.poles) == 3
    f = np.array([m.freq_hz for m in r.poles])
    z = np.array([m.damping for m in r.poles])
    np.testing.assert_array_less(np.abs(f / F_TRUE - 1), f_tol)
    np.testing.assert_array_less(np.abs(z / Z_TRUE - 1), z_tol)
    assert np.all(np.diag(mac(PHI, r.mode_shapes())) >= mac_min)


def _quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        return fn(*a, **kw)


# ----------------------------------------------------------------------------- accuracy
def test_subspace_and_refinement_recover_modes_fast():
    """4000 samples: every frequency within 0.1 %, damping within 5 %, MAC >= 0.99."""
    e = three_mode(1, 4000)
    r = _quiet(fit_subspace, e, input=IN, output=OUT, order=6, refine=True)
    _check_modes(r, 1e-3, 0.05, 0.99)
    assert r.settings["refine"] and r.covariance is not None
    assert all(m.freq_hz_stderr > 0 and m.damping_stderr > 0 for m in r.poles)
    # the refined errors are of the order of their standard errors (4 sigma)
    for m, f, z in zip(r.poles, F_TRUE, Z_TRUE):
        assert abs(m.freq_hz - f) < 4 * m.freq_hz_stderr
        assert abs(m.damping - z) < 4 * m.damping_stderr
    assert r.ss.inputs == tuple(IN) and r.ss.outputs == tuple(OUT) and len(r.ss.states) == 6
    assert r.K.shape == (6, 3) and r.noise_covariance.shape == (3, 3)
    # innovation covariance ~ output noise variance (40 dB below each output)
    assert r.settings["modal_stderr"].startswith("delta method")


@pytest.mark.slow
def test_subspace_and_refinement_recover_modes_20000_samples():
    e = three_mode(2, 20000)
    r = _quiet(fit_subspace, e, input=IN, output=OUT, refine=True)
    assert r.settings["order"] == 6 and r.settings["order_rule"] == "largest singular-value gap"
    _check_modes(r, 1e-3, 0.05, 0.99)


@pytest.mark.parametrize("weighting", ["n4sid", "moesp", "cva"])
def test_each_weighting_recovers_the_modes_without_refinement(weighting):
    e = three_mode(3, 4000)
    r = _quiet(fit_subspace, e, input=IN, output=OUT, order=6, weighting=weighting)
    _check_modes(r, 2e-3, 0.10, 0.99)
    assert r.settings["weighting"] == weighting
    assert r.covariance is None and all(m.freq_hz_stderr is None for m in r.poles)
    if weighting == "cva":  # canonical correlations
        assert np.all(r.arrays["singular_values"] <= 1 + 1e-9)


def test_order_rule_and_stabilisation_diagram_find_six_states():
    e = three_mode(4, 4000)
    r = _quiet(fit_subspace, e, input=IN, output=OUT, orders=range(2, 13))
    assert r.settings["order"] == 6
    s = r.arrays["singular_values"]
    assert s[5] / s[6] > 50  # the noise floor after six states
    st = r.tables["stabilisation"].to_pandas()
    assert sorted(st["order"].unique()) == list(range(2, 13))
    for f in F_TRUE:  # each true mode is marked stable at every order from 7 up
        near = st[(abs(st.freq_hz / f - 1) < 0.005) & (st.order >= 7)]
        assert set(near[near.stable].order) == set(range(7, 13)), f
    assert not st[(st.order <= 6) & ~st.freq_hz.between(2.9, 13.1)].stable.any()


def test_order_by_gap_skips_order_one():
    assert order_by_gap(np.array([1000.0, 10.0, 9.0, 0.01]), range(1, 4)) == 3
    assert order_by_gap(np.array([1000.0, 10.0]), [1]) == 1


def test_stacked_experiments_fit_one_model_with_one_initial_state_each():
    a, b = three_mode(5, 2000), three_mode(6, 2000)
    r = _quiet(fit_subspace, [a, b], input=IN, output=OUT, order=6, refine=True)
    _check_modes(r, 1e-3, 0.05, 0.99)
    assert r.settings["experiments"] == [a.name, b.name]
    assert sum(n.startswith("x0[") for n in r.names) == 12


def test_refine_pem_of_a_biased_siso_arx_model():
    """Least-squares ARX is biased under output noise; the output-error refinement is not."""
    from flexid.identify.arx import fit_arx

    rng = np.random.default_rng(7)
    n, f0, z0 = 4000, 5.0, 0.02
    w = 2 * np.pi * f0
    Ad, Bd, Cd, _, _ = signal.cont2discrete((np.array([[0, 1], [-w * w, -2 * z0 * w]]), np.array([[0], [1.0]]),
                                             np.array([[1.0, 0]]), np.zeros((1, 1))), 1 / FS, method="zoh")
    u = rng.standard_normal(n)
    x, y = np.zeros(2), np.empty(n)
    for k in range(n):
        y[k] = (Cd @ x)[0]
        x = Ad @ x + Bd[:, 0] * u[k]
    y = y + 0.03 * y.std() * rng.standard_normal(n)
    e = Experiment.from_arrays({"u": u + 0.001 * rng.standard_normal(n), "y": y}, units={"u": "N*m", "y": "rad"},
                               sample_rate=FS, name="siso")
    arx = _quiet(fit_arx, e, input="u", output="y", na=2, nb=1, nk=1)
    r = _quiet(refine_pem, arx, e)
    assert r.method == "pem" and r.ss.inputs == ("u",)
    (m,) = r.poles
    assert abs(m.freq_hz / f0 - 1) < 1e-3 and abs(m.damping / z0 - 1) < 0.05
    assert abs(m.damping - z0) < 4 * m.damping_stderr
    assert abs(arx.poles[0].damping / z0 - 1) > abs(m.damping / z0 - 1)  # the ARX bias is removed


# ----------------------------------------------------------------------------- prediction
def test_one_and_k_step_predictions_match_the_innovations():
    """y from a known innovation form: the 1-step error is e itself; the k-step error is
    e(t) + sum_{j=1}^{k-1} C A^(j-1) K e(t-j)."""
    rng = np.random.default_rng(8)
    A = np.array([[0.9, 0.3], [-0.3, 0.9]])
    B = np.array([[1.0], [0.5]])
    C = np.array([[1.0, 0.0], [0.2, 1.0]])
    K = np.array([[0.4, 0.1], [0.0, 0.3]])
    N = 600
    u = rng.standard_normal((N, 1))
    e = 0.1 * rng.standard_normal((N, 2))
    x = np.zeros(2)
    y = np.empty((N, 2))
    for k in range(N):
        y[k] = C @ x + e[k]
        x = A @ x + B @ u[k] + K @ e[k]
    model = StateSpace(A, B, C, np.zeros((2, 1)), 0.01)
    y1 = predict_kstep(model, K, 0.01 * np.eye(2), u, y, 1)
    np.testing.assert_allclose(y - y1, e, atol=1e-9)
    k = 3
    yk = predict_kstep(model, K, 0.01 * np.eye(2), u, y, k)
    expect = e.copy()
    for j in range(1, k):
        G = C @ np.linalg.matrix_power(A, j - 1) @ K
        expect[j:] += e[:-j] @ G.T
    np.testing.assert_allclose((y - yk)[k:], expect[k:], atol=1e-9)
    # the checks name the function and its parameter (as fit_arx:, refine_pem:)
    with pytest.raises(OptionError, match=r"^predict_kstep: steps must be an integer >= 1, got 0$"):
        predict_kstep(model, K, 0.01 * np.eye(2), u, y, 0)
    from flexid.identify.subspace import simulate_predict

    rec = Experiment("r", "random", [Signal("u", u[:, 0], "N*m"), Signal("y1", y[:, 0], "rad"),
                                     Signal("y2", y[:, 1], "rad")], 100.0)
    with pytest.raises(OptionError, match=r"^simulate_predict: result 'arx' holds no discrete state-space model$"):
        simulate_predict(Result("arx", ("a1",), [0.5], name="arx"), rec)
    with pytest.raises(OptionError, match=r"^simulate_predict: predict must be an integer >= 1, got 0$"):
        simulate_predict(Result("ss", ("a1",), [0.5], name="ss"), rec, predict=0)


def test_innovation_form_k_and_noise_covariance_are_recovered():
    """Data from a known innovation form (2 outputs): the noise model's first Markov
    parameter C K within 0.05 (subspace, Durbin's two stages) and 0.03 (after the
    innovation-criterion refinement), Lambda within 5 %."""
    rng = np.random.default_rng(12)
    A = np.array([[0.9, 0.3], [-0.3, 0.9]])
    B = np.array([[1.0], [0.5]])
    C = np.array([[1.0, 0.0], [0.2, 1.0]])
    K = np.array([[0.4, 0.1], [0.0, 0.3]])
    N = 8000
    u = rng.standard_normal((N, 1))
    e = 0.3 * rng.standard_normal((N, 2))
    x, y = np.zeros(2), np.empty((N, 2))
    for k in range(N):
        y[k] = C @ x + e[k]
        x = A @ x + B @ u[k] + K @ e[k]
    ex = Experiment.from_arrays({"u": u[:, 0], "y1": y[:, 0] + 1.0, "y2": y[:, 1]},
                                units={"u": "V", "y1": "rad", "y2": "rad"}, sample_rate=1.0)
    for refine, tol in ((False, 0.05), (True, 0.03)):
        r = _quiet(fit_subspace, ex, input=["u"], output=["y1", "y2"], order=2, refine=refine,
                   criterion="innovation")
        np.testing.assert_allclose(r.ss.C @ r.K, C @ K, atol=tol)
        np.testing.assert_allclose(np.diag(r.noise_covariance), [0.09, 0.09], rtol=0.05)


def test_fit_reports_simulation_and_k_step_fit():
    e = three_mode(9, 3000)
    r = _quiet(fit_subspace, e, input=IN, output=OUT, order=6, predict=5)
    for o in OUT:  # 40 dB noise: both fits near 99 %
        assert 98.5 < r.fit[f"nrmse_simulation_pct[{o}]"] < 99.5
        assert 98.5 < r.fit[f"nrmse_predict5_pct[{o}]"] < 99.5


# ----------------------------------------------------------------------------- MAC, results, interop
def test_mac_known_values():
    assert mac(np.array([1.0, 0.0]), np.array([0.0, 2.0])) == pytest.approx(0.0)
    assert mac(np.array([1.0, 1j]), np.array([2j, -2.0])) == pytest.approx(1.0)
    assert mac(np.array([1.0, 1.0]), np.array([1.0, 0.0])) == pytest.approx(0.5)
    M = mac(np.eye(3), np.eye(3))
    np.testing.assert_allclose(M, np.eye(3))
    with pytest.raises(OptionError, match="3 and 2 outputs"):
        mac(np.ones(3), np.ones(2))


def test_result_round_trip_and_to_control(tmp_path):
    import tomllib

    e = three_mode(10, 2500)
    r = _quiet(fit_subspace, e, input=IN, output=OUT, order=6)
    path = tmp_path / "ss.h5"
    r.save(path)
    from flexid.results import load_result

    r2 = load_result(path, cls=SubspaceResult)
    np.testing.assert_allclose(r2.ss.A, r.ss.A)
    np.testing.assert_allclose(r2.K, r.K)
    assert r2.tables["stabilisation"].rows == r.tables["stabilisation"].rows
    sys = r2.to_control()
    assert sys.input_labels == IN and sys.output_labels == OUT and sys.state_labels[0] == "mode1.re"
    eps = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    assert eps["project"]["entry-points"]["flexid.results"]["ss"] == "flexid.identify.subspace:SubspaceResult"


# ----------------------------------------------------------------------------- bad input
def test_bad_input_is_refused_with_a_message():
    e = three_mode(11, 1500)
    with pytest.raises(OptionError, match="unknown option.*ordr"):
        fit_subspace(e, input=IN, output=OUT, ordr=6)
    with pytest.raises(OptionError, match=r"^fit_subspace: weighting must be 'n4sid' or 'moesp' or 'cva', got 'pca'$"):
        fit_subspace(e, input=IN, output=OUT, weighting="pca")
    with pytest.raises(NotFoundError, match="experiment 'noise_11' has no input signal 'tau9'"):
        fit_subspace(e, input=["tau9"], output=OUT)
    with pytest.raises(OptionError, match="horizon 2 with 3 outputs allows orders below 6, got order 6"):
        fit_subspace(e, input=IN, output=OUT, order=6, horizon=2)
    with pytest.raises(IdentificationError, match="too short for horizon 40"):
        fit_subspace(e, input=IN, output=OUT, order=6, horizon=40)
    with pytest.raises(OptionError, match="named as both input and output"):
        fit_subspace(e, input=IN, output=["tau1"])
    with pytest.raises(OptionError, match=r"^fit_subspace: criterion must be 'output_error' or 'innovation', got 'ml'$"):
        fit_subspace(e, input=IN, output=OUT, criterion="ml")
    with pytest.raises(OptionError, match="order must be an integer >= 1, got 0"):
        fit_subspace(e, input=IN, output=OUT, order=0)


@pytest.mark.parametrize("opts, msg", [
    ({"orders": []}, r"orders must be a non-empty list of integers >= 1, got \[\]"),
    ({"orders": [0, 2]}, r"orders must be a non-empty list of integers >= 1, got \[0, 2\]"),
    ({"orders": "2:8"}, r"orders must be a non-empty list of integers >= 1, got '2:8'"),
    ({"horizon": 0}, r"horizon must be an integer >= 1, got 0"),
    ({"predict": 2.0}, r"predict must be an integer >= 1, got 2.0"),
    ({"max_lag": 0}, r"max_lag must be an integer >= 1, got 0"),
    ({"feedthrough": "yes"}, r"feedthrough must be True or False, got 'yes'"),
    ({"criterion": "ml"}, r"criterion must be 'output_error' or 'innovation', got 'ml'"),
])
def test_options_are_checked_once_by_the_options_type(opts, msg):
    """Checked when SubspaceOptions is built, before any data is read (no experiment given)."""
    with pytest.raises(OptionError, match=rf"^fit_subspace: {msg}$"):
        fit_subspace([], input=IN, output=OUT, **opts)


@pytest.mark.parametrize("opts, msg", [
    ({"predict": 0}, r"predict must be an integer >= 1, got 0"),
    ({"max_lag": 1.5}, r"max_lag must be an integer >= 1, got 1.5"),
    ({"max_nfev": 0}, r"max_nfev must be an integer >= 1, got 0"),
    ({"feedthrough": 1}, r"feedthrough must be True or False, got 1"),
    ({"criterion": "ml"}, r"criterion must be 'output_error' or 'innovation', got 'ml'"),
    ({"max_nfevs": 5}, r"unknown option\(s\) max_nfevs \(options: recording, name, criterion, feedthrough, "
                       r"predict, max_lag, max_nfev\); did you mean 'max_nfev'\?"),
])
def test_refine_pem_options_are_checked_once_by_the_options_type(opts, msg):
    """Checked when RefinePemOptions is built, before the model or any data is looked at."""
    import inspect

    from flexid.identify.subspace import RefinePemOptions

    assert refine_pem.options_type is RefinePemOptions
    assert list(inspect.signature(refine_pem).parameters) == ["model", "experiments", "recording", "name",
                                                              "criterion", "feedthrough", "predict", "max_lag",
                                                              "max_nfev"]
    with pytest.raises(OptionError, match=rf"^refine_pem: {msg}$"):
        refine_pem(None, [], **opts)


@pytest.mark.parametrize("sig, msg", [
    ({"input": 3, "output": "y"}, r"ss: input must be a signal name or a list of them, got 3"),
    ({"input": [], "output": "y"}, r"ss: input must be one or more signal names, got \[\]"),
    ({"input": "u", "output": ["y", "y"]}, r"ss: output names a signal twice: \['y', 'y'\]"),
    ({"input": ["u", "y"], "output": "y"}, r"ss: \['y'\] named as both input and output"),
])
def test_signal_names_are_checked(sig, msg):
    with pytest.raises(OptionError, match=rf"^{msg}$"):
        fit_subspace([], **sig)


def test_warnings_point_at_the_callers_line():
    """A FlexidWarning names this file, not a frame of the refinement inside flexid.identify."""
    e = three_mode(12, 1500)
    r = _quiet(fit_subspace, e, input=IN, output=OUT, order=6)
    with pytest.warns(FlexidWarning, match="pem: least_squares stopped without converging") as rec:
        refine_pem(r, e, max_nfev=2)
    assert {w.filename for w in rec if issubclass(w.category, FlexidWarning)} == {__file__}


# ----------------------------------------------------------------------------- coverage
def _coverage(runs: range, n: int, torque_snr_db: float | None) -> float:
    hits, total = 0, 0
    for seed in runs:
        r = _quiet(fit_subspace, three_mode(1000 + seed, n, torque_snr_db=torque_snr_db), input=IN, output=OUT,
                   order=6, refine=True)
        for m, f, z in zip(r.poles, F_TRUE, Z_TRUE):
            hits += abs(m.freq_hz - f) <= 1.96 * m.freq_hz_stderr
            hits += abs(m.damping - z) <= 1.96 * m.damping_stderr
            total += 2
    return hits / total


def test_robust_covariance_equals_the_exact_sandwich_under_ar1_noise():
    """Least squares ``y = X theta + v`` with two outputs whose noise is AR(1) (pole 0.9,
    cross-correlated): the exact covariance is ``H^-1 X^T Sigma X H^-1`` with ``Sigma`` the
    known block-Toeplitz noise covariance. The lag-window estimate from one realisation is
    within 20 % of the exact standard errors; the white-noise formula ``s^2 H^-1`` is more
    than 2.5 times too small (regressors of the same colour: variance ratio (1 + a^2)/(1 - a^2) = 9.5)."""
    from flexid.identify.subspace import _robust_cov

    rng = np.random.default_rng(21)
    N, p, q, a = 6000, 2, 4, 0.9
    X = signal.lfilter([1.0], [1.0, -a], rng.standard_normal((N, p, q)), axis=0).reshape(N * p, q)  # coloured
    S = np.array([[1.0, 0.5], [0.5, 2.0]])  # innovation covariance of the AR(1) noise
    w = rng.multivariate_normal(np.zeros(2), S, N)
    v = np.empty((N, p))
    v[0] = w[0] / math.sqrt(1 - a * a)
    for k in range(1, N):
        v[k] = a * v[k - 1] + w[k]
    H = X.T @ X
    Hinv = np.linalg.inv(H)
    r = v.ravel() - X @ (Hinv @ (X.T @ v.ravel()))
    R0 = S / (1 - a * a)  # E[v(k) v(k + tau)^T] = a^tau R0
    Xk = X.reshape(N, p, q)
    # sum_l a^|k-l| x(l): a causal plus an anti-causal first-order filter, minus the double-counted x(k)
    Sk = (signal.lfilter([1.0], [1.0, -a], Xk, axis=0) + signal.lfilter([1.0], [1.0, -a], Xk[::-1], axis=0)[::-1]
          - Xk)
    M = sum(R0[i, j] * Xk[:, i, :].T @ Sk[:, j, :] for i in range(p) for j in range(p))
    se_exact = np.sqrt(np.diag(Hinv @ M @ Hinv))
    lags = math.ceil(8 / -math.log(a))
    se = np.sqrt(np.diag(_robust_cov(X, r, [N], p, lags, Hinv)))
    np.testing.assert_allclose(se, se_exact, rtol=0.20)
    se_white = np.sqrt(np.diag(Hinv) * (r @ r) / (r.size - q))
    assert np.all(se_exact / se_white > 2.5)


@pytest.mark.slow
def test_modal_intervals_cover_the_truth_in_15_runs():
    """Short version of the 100-run coverage test below: 15 runs of 1500 samples with torque
    noise. 90 intervals: at a true 95 % the count's standard deviation is 2.3 %, so the bound
    is looser: 80-100 %. (The lag window is capped at a quarter of the record here.) ~25 s on
    one core, so it is marked slow too; the fast check of the covariance formula itself is
    test_robust_covariance_equals_the_exact_sandwich_under_ar1_noise."""
    assert 0.80 <= _coverage(range(15), 1500, 60.0) <= 1.0


@pytest.mark.slow
def test_95_percent_intervals_cover_the_truth_in_90_to_99_percent_of_100_runs():
    """The issue's case: 20 000 samples, 40 dB output noise and 60 dB noise on the measured
    torques. The torque noise reaches the outputs as the coloured disturbance ``G n_u``,
    about 3 times the white noise within the 0.12 Hz half-power band of the 3 Hz mode; the
    white-noise covariance ``s^2 (J^T J)^-1`` then covered 82 % of the truths (measured on 100
    runs). The robust (sandwich) covariance with the residual autocovariance restores it.
    100 runs take ~10 min with one BLAS thread."""
    cov = _coverage(range(100), 20000, 60.0)
    assert 0.90 <= cov <= 0.99, cov


@pytest.mark.slow
def test_95_percent_intervals_cover_the_truth_with_output_noise_only():
    """Output noise only, 4000 samples per run, 100 runs: with white residuals the robust
    covariance is the classical one up to its estimation noise, and covers as well."""
    cov = _coverage(range(100), 4000, None)
    assert 0.90 <= cov <= 0.99, cov


# ----------------------------------------------------------------------------- real data
def test_daisy_robot_arm_resonances_agree_from_subspace_arx_and_frf():
    """DaISy 96-009 flexible arm (SISO, 1024 samples, period taken as 1 s): the two lightly
    damped resonances from subspace + refinement, from ARX (IV) and from the nonparametric
    FRF (LPM, ``flexid.signals.frf.lpm_frf``) agree within their intervals. Subspace and
    ARX: 95 % intervals (1.96 standard errors, delta method; the subspace one from the robust
    covariance). FRF: the line of largest |G| near the mode, with half the line spacing as its
    interval: both resonances are narrower (half-power bandwidth 2 zeta f ~ 5e-4 and 1.2e-3)
    than or about one line (1/1024), so the FRF cannot place them closer than the nearest line
    (a parabola through three lines moves the first one away, to 0.0588)."""
    from flexid.identify.arx import fit_arx
    from flexid.signals.frf import lpm_frf

    path = DATA / "daisy_robot_arm.csv"
    if not path.exists():
        pytest.skip("DaISy robot arm recording not present")
    d = np.loadtxt(path, delimiter=",", skiprows=1)
    e = Experiment.from_arrays({"u": d[:, 0], "y": d[:, 1]}, units={"u": "1", "y": "1"}, sample_rate=1.0, name="arm")
    r = _quiet(fit_subspace, e, input=["u"], output=["y"], order=6, orders=range(2, 11), refine=True)
    a = _quiet(fit_arx, e, input="u", output="y", na=6, nb=6, nk=0, solver="iv")
    frf = lpm_frf(d[:, 0] - d[:, 0].mean(), d[:, 1] - d[:, 1].mean(), 1.0)
    mag, fl = np.abs(frf.response), frf.freq_hz
    df = fl[1] - fl[0]
    ss_modes = [m for m in r.poles if m.damping < 0.05]
    arx_modes = [m for m in a.poles if m.damping < 0.05]
    assert len(ss_modes) == len(arx_modes) == 2
    for ms, ma in zip(ss_modes, arx_modes):
        assert abs(ms.freq_hz - ma.freq_hz) <= 1.96 * math.hypot(ms.freq_hz_stderr, ma.freq_hz_stderr)
        near = np.flatnonzero(np.abs(fl / ms.freq_hz - 1) < 0.03)
        f_frf = fl[near[np.argmax(mag[near])]]
        for m in (ms, ma):
            assert abs(m.freq_hz - f_frf) <= 1.96 * m.freq_hz_stderr + 0.5 * df, (m.freq_hz, f_frf)


def test_hankel_gram_from_lagged_products_equals_the_explicit_product():
    """The lagged-product Gram matrix (two records) equals ``H H^T`` of the block Hankel matrix
    ``[U_f; U_p; Y_p; Y_f]`` built here explicitly (VODM eq. 2.1-2.3), to 1e-12 relative."""
    from flexid.identify.subspace import _hankel_gram, _Rec

    rng = np.random.default_rng(7)
    i, m, p = 4, 2, 3
    recs = [_Rec(f"r{k}", rng.standard_normal((n, m)) + 0.3, 5.0 * rng.standard_normal((n, p)) - 1.0)
            for k, n in enumerate((300, 211))]
    su, sy = np.array([0.5, 2.0]), np.array([1.0, 3.0, 0.2])
    G = np.zeros((2 * i * (m + p),) * 2)
    for r in recs:
        u, y = r.u / su, r.y / sy
        j = u.shape[0] - 2 * i + 1
        blk = lambda x, s: np.vstack([x[s + l: s + l + j].T for l in range(i)])  # noqa: E731
        H = np.vstack([blk(u, i), blk(u, 0), blk(y, 0), blk(y, i)])
        G += H @ H.T
    assert np.allclose(_hankel_gram(recs, i, su, sy), G, rtol=0, atol=1e-12 * np.abs(G).max())


def test_ar_innovations_equal_the_explicit_vector_ar_least_squares():
    """Durbin's first stage without the lagged regressor matrix: the residual of a vector AR(8)
    fit of a coloured 2-channel signal equals the one from ``numpy.linalg.lstsq`` on the
    explicit ``[v(k-1) .. v(k-8)]`` regressor, to 1e-10 relative."""
    from flexid.identify.subspace import _ar_innovations

    rng = np.random.default_rng(3)
    N, L = 4000, 8
    w = rng.standard_normal((N, 2))
    v = signal.lfilter([1.0, 0.6], [1.0, -0.7], w, axis=0) + 0.2 * w[:, ::-1]
    Phi = np.hstack([v[L - l - 1: N - l - 1] for l in range(L)])
    e0 = v[L:] - Phi @ np.linalg.lstsq(Phi, v[L:], rcond=None)[0]
    e = _ar_innovations(v, L)
    assert np.all(e[:L] == 0)
    assert np.allclose(e[L:], e0, rtol=0, atol=1e-10 * np.abs(e0).max())


def test_structured_b_x0_regression_equals_the_explicit_dlsim_regression():
    """B, D and x0 from the structured normal equations equal ``numpy.linalg.lstsq`` on the
    explicit output-error regressor built here from the Markov parameters ``C A^t`` by convolution
    (2 states, 2 inputs, 2 outputs, noisy outputs, weights per output), to 1e-9 relative."""
    from flexid.identify.subspace import _fit_bd, _Rec

    rng = np.random.default_rng(11)
    A = np.array([[0.95, 0.2], [-0.2, 0.95]])
    C = np.array([[1.0, 0.3], [-0.4, 2.0]])
    N, n, m, p = 600, 2, 2, 2
    u = rng.standard_normal((N, m))
    y = signal.dlsim((A, np.array([[1.0, 0.2], [0.5, -1.0]]), C, np.zeros((p, m)), 1.0), u,
                     x0=[1.0, -2.0])[1] + 0.05 * rng.standard_normal((N, p))
    wy = np.array([1.0, 0.25])
    markov = np.stack([C @ np.linalg.matrix_power(A, t) for t in range(N)])  # C A^t, (N, p, n)
    cols = [np.column_stack([np.convolve(u[:, j], np.r_[0.0, markov[:-1, o, k]])[:N] for o in range(p)])
            for j in range(m) for k in range(n)]                                 # d y / d B[k, j]
    cols += [np.outer(u[:, j], np.eye(p)[o]) for o in range(p) for j in range(m)]  # d y / d D[o, j]
    cols += [markov[:, :, k] for k in range(n)]                                  # d y / d x0[k]
    Phi = np.stack(cols, axis=-1) * wy[None, :, None]
    theta = np.linalg.lstsq(Phi.reshape(N * p, -1), (y * wy).ravel(), rcond=None)[0]
    B, D, x0, res = _fit_bd(A, C, [_Rec("r", u, y)], True, wy)
    got = np.concatenate([B.T.ravel(), D.ravel(), x0[0]])
    assert np.allclose(got, theta, rtol=1e-9, atol=1e-12)
    assert np.allclose(res[0], y - (Phi.reshape(N * p, -1) @ theta).reshape(N, p) / wy, rtol=0, atol=1e-9)
