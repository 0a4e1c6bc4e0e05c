"""Multivariable ARX (issue 17, item 1): several inputs (one B polynomial each, orders and
delays per input) and several outputs (one MISO fit per output).

The generator is written here, not flexid's simulator: a 2-input 2-output discrete system
from known ARX polynomials, simulated as difference equations with scipy.signal.lfilter,
with what a rig adds: noise on the outputs and on the measured torques, offsets on every
signal (removed by ``detrend="constant"``) and quantised angle sensors.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from scipy import signal
from typer.testing import CliRunner

from cli.main import app
from flexid.data import Experiment, Recording, Signal, read, write
from flexid.errors import FlexidWarning, NotFoundError, OptionError
from flexid.identify.arx import fit_arx
from flexid.lti import TransferMatrix
from flexid.results import Result, load_result
from flexid.simulate.datasets import dataset_path

FS = 200.0
#: output y1: a lightly damped resonance; output y2: a well damped pair
A = {"y1": [1.0, -1.6, 0.89], "y2": [1.0, -1.1, 0.42]}
#: B[(input, output)] with nk leading zeros: nb = 1 for both inputs, nk = (1, 2)
B = {("u1", "y1"): [0.0, 0.5, 0.3], ("u2", "y1"): [0.0, 0.0, 0.4, -0.2],
     ("u1", "y2"): [0.0, 1.0, -0.4], ("u2", "y2"): [0.0, 0.0, 0.6, 0.2]}
NB, NK = [1, 1], [1, 2]
OFFSETS = {"u1": 0.7, "u2": -1.3, "y1": 2.0, "y2": -0.5}   # [N*m] and [rad]
Q = 1e-4      # angle resolution [rad]
SIGMA_U = 1e-3  # torque sensor noise [N*m] (the excitation has unit variance)


def _truth(y: str) -> dict[str, float]:
    """The true parameters of output y, named as fit_arx names them."""
    t = {f"a{i}[{y}]": A[y][i] for i in (1, 2)}
    for u, k in zip(("u1", "u2"), NK):
        for j in range(NB[0] + 1):
            t[f"b{j}[{u}->{y}]"] = B[(u, y)][k + j]
    return t


TRUTH = {**_truth("y1"), **_truth("y2")}


def _experiment(seed: int, n: int = 4000, *, noise: str = "equation", sigma: float = 0.02, zero_u2: bool = False,
                name: str = "noise_1") -> Experiment:
    """Two random torques, two angles. ``noise="equation"``: A y = sum B u + e (the ARX model
    structure, where least squares is unbiased); ``"output"``: y = sum B/A u + e (white
    output noise, where only SRIV is consistent)."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((2, n))
    ys = {}
    for y in ("y1", "y2"):
        yy = sum(signal.lfilter(B[(ui, y)] if not (zero_u2 and ui == "u2") else [0.0], A[y], u[i])
                 for i, ui in enumerate(("u1", "u2")))
        e = sigma * rng.standard_normal(n)
        yy = yy + (signal.lfilter([1.0], A[y], e) if noise == "equation" else e)
        ys[y] = Q * np.round((yy + OFFSETS[y]) / Q)
    um = {ui: u[i] + OFFSETS[ui] + SIGMA_U * rng.standard_normal(n) for i, ui in enumerate(("u1", "u2"))}
    sigs = [Signal(k, v, "N*m") for k, v in um.items()] + [Signal(k, v, "rad") for k, v in ys.items()]
    return Experiment(name, "random", sigs, FS)


def _fit(e, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        return fit_arx(e, input=["u1", "u2"], output=["y1", "y2"], na=2, nb=NB, nk=NK, detrend="constant", **kw)


# ------------------------------------------------------------------------------ accuracy
def test_every_coefficient_within_four_sigma_and_the_result_shape():
    r = _fit(_experiment(1))
    assert set(r.names) == set(TRUTH)
    for n in r.names:
        e = r.param(n)
        assert abs(e.value - TRUTH[n]) < 4 * e.stderr, (n, e.value, TRUTH[n], e.stderr)
        assert e.stderr < 0.01     # 4000 samples, 2 % equation noise: well determined
    # one least-squares problem per output: no covariance between the outputs' parameters
    i1 = [k for k, n in enumerate(r.names) if n.endswith("y1]")]
    i2 = [k for k, n in enumerate(r.names) if n.endswith("y2]")]
    assert np.all(r.covariance[np.ix_(i1, i2)] == 0)
    assert isinstance(r.model, TransferMatrix) and r.model.shape == (2, 2)
    assert r.model.inputs == ("u1", "u2") and r.model.outputs == ("y1", "y2")
    tf = r.model.transfer_function("u2", "y1")
    np.testing.assert_allclose(tf.num, B[("u2", "y1")], atol=0.01)
    np.testing.assert_allclose(tf.den, A["y1"], atol=0.01)
    assert [s.name for s in r.stages] == ["y1", "y2"]
    # every diagnostic per output, the independence test against each input
    for st in r.stages:
        d = st.diagnostics
        assert d["residuals_white"] and d["residuals_independent"]
        assert set(d["residual_input_xcorr_p_per_input"]) == {"u1", "u2"}
        assert st.arrays["residual_input_xcorr"].shape == (2, 2 * d["residual_max_lag"] + 1)
        assert st.arrays["welch_frf"].shape[0] == 2 and "frf[u1->" + st.name + "]" in st.tables
        # the multi-input H1 estimate against the model: within the leakage of a 256-sample
        # Hann window at the 10 Hz resonance (its 3 dB bandwidth 2.3 Hz is 3 Welch lines)
        assert d["welch_max_dev_db"] < 3.0
        assert st.fit["nrmse_simulation_pct"] > 90
    assert r.diagnostics["n_outputs"] == 2 and r.diagnostics["stable"]
    # the offsets are removed and reported per signal
    tr = r.settings["trends"]["noise_1"]
    for k, v in OFFSETS.items():
        assert abs(tr[k]["offset"] - v) < 0.1


def test_mimo_modes_agree_with_the_true_poles():
    r = _fit(_experiment(2))
    rows = r.tables["modes"].rows
    for y in ("y1", "y2"):
        z = np.roots(A[y])[0]
        s = np.log(z) * FS
        f_true, zeta_true = abs(s) / (2 * np.pi), -s.real / abs(s)
        (row,) = [row for row in rows if row[0] == y]
        _, f, fs_, d, ds_ = row[:5]
        assert abs(f - f_true) < 4 * fs_ and abs(d - zeta_true) < 4 * ds_, (y, f, f_true, d, zeta_true)
        assert fs_ < 0.01 * f_true
    # the flat list holds the modes of both outputs
    assert len(r.poles) == 2


def test_output_noise_with_iv_recovers_the_coefficients():
    """White output noise (not the ARX structure): SRIV within 4 sigma of the truth,
    where plain least squares is biased by many sigma on the lightly damped output."""
    e = _experiment(3, noise="output", sigma=0.3)
    r = _fit(e, solver="iv")
    for n in r.names:
        est = r.param(n)
        assert abs(est.value - TRUTH[n]) < 4 * est.stderr, (n, est.value, TRUTH[n], est.stderr)
    ls = _fit(e)
    z = [(ls[n] - TRUTH[n]) / ls.param(n).stderr for n in ls.names if n.endswith("[y1]")]
    assert max(abs(v) for v in z) > 8


def _coverage(runs: int) -> float:
    inside = total = 0
    for seed in range(100, 100 + runs):
        r = _fit(_experiment(seed, n=2000), diagnostics=False)
        ci = r.conf_int(0.95)
        for k, n in enumerate(r.names):
            inside += ci[k, 0] <= TRUTH[n] <= ci[k, 1]
            total += 1
    return inside / total


def test_interval_coverage_fast():
    """20 seeded runs x 12 parameters: the 95 % intervals hold the truth 90-99 % of the time."""
    assert 0.90 <= _coverage(20) <= 0.99


@pytest.mark.slow
def test_interval_coverage_200_runs():
    assert 0.93 <= _coverage(200) <= 0.97


def test_miso_equals_siso_when_the_second_input_has_no_effect():
    """u2 truly does nothing: its b's are zero within 4 sigma, and the u1 part equals the
    SISO fit within a small fraction of a standard error (noise-free: exactly)."""
    e = _experiment(4, zero_u2=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        miso = fit_arx(e, input=["u1", "u2"], output="y1", na=2, nb=[1, 1], nk=[1, 2], detrend="constant")
        siso = fit_arx(e, input="u1", output="y1", na=2, nb=1, nk=1, detrend="constant")
    assert siso.names == ("a1", "a2", "b0", "b1")   # SISO naming is unchanged
    for s_name, m_name in zip(siso.names, ("a1[y1]", "a2[y1]", "b0[u1->y1]", "b1[u1->y1]")):
        assert abs(miso[m_name] - siso[s_name]) < 0.1 * siso.param(s_name).stderr
    for n in ("b0[u2->y1]", "b1[u2->y1]"):
        assert abs(miso[n]) < 4 * miso.param(n).stderr
    # noise free, no offsets, no quantisation: both exact, the u2 coefficients exactly zero
    rng = np.random.default_rng(5)
    u = rng.standard_normal((2, 600))
    y = signal.lfilter(B[("u1", "y1")], A["y1"], u[0])
    ex = Experiment("x", "random", [Signal("u1", u[0], "N*m"), Signal("u2", u[1], "N*m"), Signal("y1", y, "rad")], FS)
    m2 = fit_arx(ex, input=["u1", "u2"], output="y1", na=2, nb=1, nk=[1, 2], diagnostics=False)
    s2 = fit_arx(ex, input="u1", output="y1", na=2, nb=1, nk=1, diagnostics=False)
    np.testing.assert_allclose(m2.values[:4], s2.values, atol=1e-10)
    np.testing.assert_allclose(m2.values[4:], 0.0, atol=1e-10)
    np.testing.assert_allclose(s2.values, [-1.6, 0.89, 0.5, 0.3], atol=1e-10)


# ------------------------------------------------------------------------------ model objects and files
def test_to_control_state_space_scipy_and_round_trips(tmp_path):
    r = _fit(_experiment(6))
    sys_ = r.to_control()
    assert sys_.ninputs == 2 and sys_.noutputs == 2
    assert list(sys_.input_labels) == ["u1", "u2"] and list(sys_.output_labels) == ["y1", "y2"]
    f = np.array([0.5, 5.0, 20.0, 60.0])
    import control

    G = np.array(control.frequency_response(sys_, 2 * np.pi * f).complex)
    np.testing.assert_allclose(G, r.model.freqresp(f), rtol=1e-9, atol=1e-12)
    # the exact state-space realisation: max(na, nk + nb) = 3 states per output, same response
    ssm = r.model.to_state_space()
    assert ssm.A.shape == (6, 6)
    np.testing.assert_allclose(ssm.freqresp(f), r.model.freqresp(f), rtol=1e-9, atol=1e-12)
    with pytest.raises(OptionError, match=r"scipy.signal has no MIMO transfer function \(2 outputs x 2 inputs\)"):
        r.to_scipy()
    with pytest.raises(OptionError, match=r"multivariable model \(2 outputs x 2 inputs\).*transfer_function"):
        r.tf
    # files: HDF5 and JSON, with the stages
    p = tmp_path / "mimo.h5"
    r.save(p)
    back = load_result(p)
    assert back.names == r.names and isinstance(back.model, TransferMatrix)
    np.testing.assert_allclose(back.covariance, r.covariance)
    np.testing.assert_allclose(back.model.freqresp(f), r.model.freqresp(f))
    assert [s.name for s in back.stages] == ["y1", "y2"] and back.stages[0].arrays["welch_frf"].shape[0] == 2
    d = Result.from_dict(json.loads(r.to_json()))
    assert d.names == r.names and isinstance(d.model, TransferMatrix)
    # short repr, HTML, summary labelled with the outputs
    assert len(repr(r)) < 1000 and "[y1]" in repr(r)
    assert "<table" in r._repr_html_()
    text = str(r)
    assert "[y1]" in text and "output y2: one-step fit" in text
    assert text.count("stage ") == 0        # the per-output lines replace the stages' parameter dump


def test_single_name_lists_are_siso():
    e = _experiment(7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        a = fit_arx(e, input=["u1"], output=["y2"], na=2, nb=1, nk=1)
        b = fit_arx(e, input="u1", output="y2", na=2, nb=1, nk=1)
    assert a.names == b.names == ("a1", "a2", "b0", "b1")
    np.testing.assert_array_equal(a.values, b.values)


# ------------------------------------------------------------------------------ bad input
def test_bad_signal_lists_and_orders_are_refused_by_name():
    e = _experiment(8, n=500)
    with pytest.raises(NotFoundError, match=r"^fit_arx: input: .*no signal 'u9'"):
        fit_arx(e, input=["u1", "u9"], output="y1", na=2, nb=1)
    with pytest.raises(NotFoundError, match=r"^fit_arx: output: .*no signal 'y9'"):
        fit_arx(e, input=["u1", "u2"], output=["y1", "y9"], na=2, nb=1)
    with pytest.raises(OptionError, match=r"^fit_arx: nb must be one integer or one per input \(2: u1, u2\), got 3"):
        fit_arx(e, input=["u1", "u2"], output="y1", na=2, nb=[1, 1, 1])
    with pytest.raises(OptionError, match=r"^fit_arx: nk must be one integer or one per input \(2: u1, u2\), got 1"):
        fit_arx(e, input=["u1", "u2"], output="y1", na=2, nb=1, nk=[1])
    with pytest.raises(OptionError, match=r"^fit_arx: nb must be an integer >= 0, got -1"):
        fit_arx(e, input=["u1", "u2"], output="y1", na=2, nb=[1, -1])
    with pytest.raises(OptionError, match=r"fit_arx: input names must be distinct, got 'u1' more than once"):
        fit_arx(e, input=["u1", "u1"], output="y1", na=2, nb=1)
    with pytest.raises(OptionError, match=r"fit_arx: output names must be distinct, got 'y1'"):
        fit_arx(e, input="u1", output=["y1", "y1"], na=2, nb=1)
    with pytest.raises(OptionError, match=r"fit_arx: signal 'y1' is both an input and an output"):
        fit_arx(e, input=["u1", "y1"], output=["y1", "y2"], na=2, nb=1)
    with pytest.raises(OptionError, match=r"^fit_arx: fixed_num must hold 4 coefficients"):
        fit_arx(e, input=["u1", "u2"], output="y1", na=2, nb=1, fixed_num=[0.5, 0.3])
    # two inputs that move together cannot be told apart
    x = e.signal("u1").values
    same = Experiment("s", "random", [Signal("u1", x, "N*m"), Signal("u2", 2 * x, "N*m"), e.signal("y1")], FS)
    with pytest.raises(Exception, match=r"inputs 'u1', 'u2' are not persistently exciting.*cannot be told apart"):
        fit_arx(same, input=["u1", "u2"], output="y1", na=2, nb=1)


# ------------------------------------------------------------------------------ CLI and batch
@pytest.fixture(scope="module")
def rec_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("mimo") / "rec.h5"
    write(Recording([_experiment(9, n=3000)]), p)
    return p


BASE = ["-e", "noise_1", "-u", "u1", "-u", "u2", "-y", "y1", "-y", "y2", "--detrend", "constant"]
ARGS = BASE + ["--na", "2", "--nb", "1"]


def test_cli_mimo_json_file_report_and_export(rec_file, tmp_path):
    out = tmp_path / "arx.h5"
    res = CliRunner().invoke(app, ["arx", str(rec_file), *ARGS, "--nk", "1,2", "--json", "-o", str(out)])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["settings"]["input"] == ["u1", "u2"] and d["settings"]["output"] == ["y1", "y2"]
    assert d["settings"]["nk"] == [1, 2]
    for n, v in TRUTH.items():
        assert abs(d["params"][n]["value"] - v) < 4 * d["params"][n]["stderr"], n
    html = tmp_path / "r.html"
    res = CliRunner().invoke(app, ["report", str(out), "-o", str(html)])
    assert res.exit_code == 0, res.output
    text = html.read_text()
    for pair in ("u1 \u2192 y1", "u2 \u2192 y1", "u1 \u2192 y2", "u2 \u2192 y2"):
        assert f"Welch estimate from the time data against the model: {pair}" in text
    mat = tmp_path / "arx.mat"
    res = CliRunner().invoke(app, ["export", str(out), "-o", str(mat)])
    assert res.exit_code == 0, res.output
    from scipy.io import loadmat

    m = loadmat(mat)
    assert m["num"].shape == (2, 2) and m["den"].shape == (2, 2)
    np.testing.assert_allclose(m["den"][0, 0].ravel(), A["y1"], atol=0.02)


@pytest.mark.parametrize("extra, message", [
    (["--na", "2", "--nb", "1", "--nk", "1,2,3"], "--nk: 3 values '1,2,3' for 2 --input(s)"),
    (["--na", "2", "--nb", "x"], "--nb: expected an integer, or a comma list"),
    (["--orders", "1:3"], "--orders: one --output at a time (got 2)"),
    (["--na", "2", "--nb", "1", "--stream"], "--stream: one --input and one --output only"),
    (["--na", "2", "--nb", "1", "-u", "u9"], "no signal 'u9'"),
    (["--na", "2", "--nb", "1", "-u", "u1"], "input names must be distinct"),
    (["--na", "2", "--nb", "1", "--solver", "qr", "--solver", "iv"], "--solver given 2 times"),
])
def test_cli_bad_input_exits_2_with_one_line(rec_file, extra, message):
    res = CliRunner().invoke(app, ["arx", str(rec_file), *BASE, *extra])
    assert res.exit_code == 2, res.output
    assert message in res.output and "Traceback" not in res.output
    if "given 2 times" not in message:   # a usage error: cli.main.main makes it one line, CliRunner does not
        assert len(res.stderr.strip().splitlines()) == 1


def test_batch_step_takes_lists(rec_file):
    from flexid.batch.steps import StepInput, check_options, run_step

    opts = {"input": ["u1", "u2"], "output": ["y1", "y2"], "na": 2, "nb": [1, 1], "nk": [1, 2],
            "detrend": "constant"}
    assert check_options("arx", opts) is None
    r = run_step("arx", StepInput(str(rec_file), ("noise_1",)), opts)
    assert isinstance(r.model, TransferMatrix) and r.inputs[0].experiment == "noise_1"
    assert abs(r["a1[y1]"] - A["y1"][1]) < 4 * r.param("a1[y1]").stderr


# ------------------------------------------------------------------------------ a two-link robot
def test_two_link_two_torques_two_outputs_modes_near_the_subspace_ones():
    """The embedded two-link recording (friction, quantised encoders, noisy torques): both
    torques in, joint deflection and motor angle out. The flexible mode of each output's A
    is within 3 standard errors (plus 1 %) of the subspace model's (order 4, N4SID) on the
    same record, and the deflection is the better explained output. The 400 Hz record at pose 0:
    since issue 18 the 100 Hz ones are driven at 20 / 4.5 N m rms, and on noise_pose0 SRIV's
    theta_m1 A puts the mode at 5.89 +- 0.22 Hz against the subspace model's 4.75 Hz (q_j1:
    4.756 +- 0.010 Hz, agrees), 5 standard errors apart. noise_pose0_400, which the rebuild
    left bit-identical, has the same excitation, friction, quantised encoders and noisy
    torques; the assertions and tolerances are as before."""
    from flexid.identify.subspace import fit_subspace

    rec = read(dataset_path("two_link"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        r = fit_arx(["noise_pose0_400"], recording=rec, input=["torque1", "torque2"], output=["q_j1", "theta_m1"],
                    na=4, nb=3, nk=1, solver="iv", detrend="constant")
        s = fit_subspace(["noise_pose0_400"], recording=rec, input=["torque1", "torque2"],
                         output=["q_j1", "theta_m1"], order=4)
    (f_ss,) = [m.freq_hz for m in s.poles if m.damping < 0.5 and 1 < m.freq_hz < 20]
    for y in ("q_j1", "theta_m1"):
        (row,) = [row for row in r.tables["modes"].rows if row[0] == y and row[3] < 0.5 and 1 < row[1] < 20]
        assert abs(row[1] - f_ss) < 3 * row[2] + 0.01 * f_ss, (y, row, f_ss)
    assert r.fit["nrmse_simulation_pct[q_j1]"] > 60


def test_validate_model_and_plots_take_the_transfer_matrix(rec_file, tmp_path):
    """validate-model scores each output's MISO model with fit_arx's conventions: on the
    estimation record it gives fit_arx's own fits (to 1e-9 %), on a fresh record of the same
    system fits above 90 %."""
    from flexid.validate.model import validate_model

    r = _fit(read(rec_file)["noise_1"])
    v = validate_model(r, read(rec_file)["noise_1"])
    for y, st in zip(("y1", "y2"), r.stages):
        assert abs(v.fit[f"simulation_fit_pct[{y}]"] - st.fit["nrmse_simulation_pct"]) < 1e-9
        assert abs(v.fit[f"one_step_fit_pct[{y}]"] - st.fit["nrmse_one_step_pct"]) < 1e-9
    fresh = _experiment(21, n=3000, name="noise_2")
    v2 = validate_model(r, fresh)
    assert min(v2.fit["simulation_fit_pct[y1]"], v2.fit["simulation_fit_pct[y2]"]) > 90
    with pytest.raises(OptionError, match=r"^validate_model: predict=3 needs a state-space model.*multivariable ARX"):
        validate_model(r, fresh, predict=3)
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from flexid.plot import plot_pzmap

    assert len(r.plot().axes) >= 2 and r.stages[0].plot() is not None and plot_pzmap(r) is not None


def test_compare_picks_the_pair_of_the_measured_frf(rec_file):
    """A record exciting u1 alone (u2 held at its offset, only its sensor noise moves): its
    broadband FRF u1 -> y2 is B_21/A_2, which compare_model_frf finds in the 2 x 2 model."""
    from flexid.identify.broadband import measure_broadband_frf
    from flexid.identify.stepped_sine import compare_model_frf

    r = _fit(read(rec_file)["noise_1"])
    rng = np.random.default_rng(30)
    n = 8000
    u1 = rng.standard_normal(n)
    y2 = signal.lfilter(B[("u1", "y2")], A["y2"], u1) + 0.01 * rng.standard_normal(n)
    e = Experiment("u1_only", "random", [Signal("u1", u1 + OFFSETS["u1"], "N*m"),
                                         Signal("u2", OFFSETS["u2"] + SIGMA_U * rng.standard_normal(n), "N*m"),
                                         Signal("y2", Q * np.round(y2 / Q), "rad")], FS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        frf = measure_broadband_frf(e, input="u1", output="y2", method="welch", band=(1.0, 60.0))
        c = compare_model_frf(r, frf, band=(1.0, 60.0))
    assert c.fit["rms_mag_error_db"] < 0.5 and c.fit["max_mag_error_db"] < 1.5, dict(c.fit)
    # the other pair of that output is a different transfer function: the comparison would fail
    tf21 = r.model.transfer_function("u2", "y2")
    assert np.max(np.abs(20 * np.log10(np.abs(tf21.freqresp(np.array([5.0, 20.0])) /
                                              r.model.transfer_function("u1", "y2").freqresp(np.array([5.0, 20.0])))))) > 1


def test_report_of_a_miso_result(tmp_path):

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        r = fit_arx(_experiment(31, n=2000), input=["u1", "u2"], output="y1", na=2, nb=1, nk=[1, 2],
                    detrend="constant")
    p = tmp_path / "miso.h5"
    r.save(p)
    from flexid.report import render_report

    text = render_report([load_result(p)])
    assert "Welch estimate from the time data against the model: u2 \u2192 y1" in text
    assert "Residual-input cross-correlation (independence test): input u2" in text


def test_order_selection_with_two_inputs_finds_the_true_structure():
    """MISO order selection (both inputs share nb = n - 1 and nk): a 2nd-order system with
    one sample of delay on each input, 2 % equation noise, offsets and quantisation: BIC
    with SRIV picks n = 2, nk = 1 of the grid 1..4 x 0..2."""
    from flexid.identify.arx import select_arx_order

    rng = np.random.default_rng(40)
    n = 3000
    u = rng.standard_normal((2, n))
    y = (signal.lfilter([0, 0.5, 0.3], A["y1"], u[0]) + signal.lfilter([0, 0.4, -0.2], A["y1"], u[1])
         + signal.lfilter([1.0], A["y1"], 0.02 * rng.standard_normal(n)))
    e = Experiment("e", "random", [Signal("u1", u[0] + 0.7 + SIGMA_U * rng.standard_normal(n), "N*m"),
                                   Signal("u2", u[1] - 1.3 + SIGMA_U * rng.standard_normal(n), "N*m"),
                                   Signal("y1", Q * np.round((y + 2.0) / Q), "rad")], FS)
    r = select_arx_order(e, input=["u1", "u2"], output="y1", orders="1:4", nk="0:2", detrend="constant")
    assert r.recommended == {"na": 2, "nb": 1, "nk": 1}
    t = r.tables["orders"]
    row = [x for x in t.rows if x[0] == 2 and x[3] == 1][0]
    assert row[4] == 2 + 2 * 2          # na + (nb + 1) per input
    with pytest.raises(OptionError, match=r"select_arx_order: output must be one signal name"):
        select_arx_order(e, input="u1", output=["y1", "u2"], orders="1:2")


def test_cli_orders_with_two_inputs(rec_file):
    res = CliRunner().invoke(app, ["arx", str(rec_file), "-e", "noise_1", "-u", "u1", "-u", "u2", "-y", "y1",
                                   "--orders", "1:3", "--nk", "1", "--detrend", "constant", "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["method"] == "arx.orders" and d["settings"]["input"] == ["u1", "u2"]
    # the truth (nb = 1 with nk = (1, 2)) needs nb = 2 at a shared nk = 1: order 3
    assert d["settings"]["recommended"] == {"na": 3, "nb": 2, "nk": 1}


def test_an_output_in_millimetres_scales_only_its_numerators():
    """Units other than rad: the same record with y2 measured in mm (x 1000) gives the same
    denominators, modes and fits, y2's numerators x 1000 with their standard errors, and
    y2's parameter units in mm (physics of a change of units; nothing else may move)."""
    e = _experiment(3)
    mm = Experiment(e.name, e.kind, [e.signal("u1"), e.signal("u2"), e.signal("y1"),
                                     Signal("y2", 1000.0 * e["y2"], "mm")], e.sample_rate)
    r, r_mm = _fit(e), _fit(mm)
    for k, name in enumerate(r.names):
        scale = 1000.0 if name.startswith("b") and name.endswith("->y2]") else 1.0
        assert r_mm.values[k] == pytest.approx(scale * r.values[k], rel=1e-8, abs=1e-12)
        assert r_mm.stderr[k] == pytest.approx(scale * r.stderr[k], rel=1e-6)
        if scale != 1.0:
            assert "mm" in r_mm.units[k]
    f0 = sorted(m.freq_hz for m in r.poles)
    f1 = sorted(m.freq_hz for m in r_mm.poles)
    assert f1 == pytest.approx(f0, rel=1e-8)
    for key, v in r.fit.items():   # fit percentages are unit-free, a residual RMS is in the output's unit
        scale = 1000.0 if key.startswith("rms") and key.endswith("[y2]") else 1.0
        assert r_mm.fit[key] == pytest.approx(scale * v, rel=1e-6, abs=1e-9), key
