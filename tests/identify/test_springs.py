"""Spring constants: static, quasi-static, stepped-sine (eq. 9.8-9.10 and generic), modal (Farah eq. 4), compare."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from flexid.errors import IdentificationError, NotFoundError, OptionError
from flexid.identify.springs import (SpringFrequency, compare_springs, farah_table_1, fit_modal_springs,
                                     fit_quasi_static_springs, fit_spring_frequencies, fit_static_springs,
                                     frequency_from_result, kuka_load_torques, predict_frequencies,
                                     table_9_4_measurements)
from flexid.lti import Mode
from flexid.plants import get_plant
from flexid.plants.kuka_ir161 import TABLE_9_5
from flexid.results import Result
from flexid.simulate import simulate_experiment

KJ2, KJ3 = 1.722e6, 0.626e6


@pytest.fixture(scope="module")
def kuka():
    return get_plant("kuka-ir161")


@pytest.fixture(scope="module")
def quasi(kuka):
    # 15 s records (was 20 s): Kj2 within 0.06 %, Kj3 within 0.43 % (20 s: 0.03 %, 0.35 %)
    return [simulate_experiment(kuka, "quasi_static", seed=1, excited=["torque2"], name="qs2", duration=15.0),
            simulate_experiment(kuka, "quasi_static", seed=2, excited=["torque3"], name="qs3", duration=15.0)]


def _known(kuka):
    return {f: getattr(kuka.params, f) for f in ("r2", "r3", "Im2", "Im3", "Cm2", "Cm3", "Fm2", "Fm3")}


def test_static_springs(kuka):
    e = simulate_experiment(kuka, "static", seed=1)
    r = fit_static_springs(e)
    assert r.method == "spring.static" and r.names == ("Kj2", "Kj3") and r.units == ("N*m/rad",) * 2
    # the gravity stiffness adds ~0.1 % to Kj2 (the thesis neglects it)
    assert abs(r["Kj2"] / KJ2 - 1) < 0.003 and abs(r["Kj3"] / KJ3 - 1) < 0.001
    assert len(r.tables["load_cases"].rows) == 8


def test_static_from_load_mass(kuka):
    e = simulate_experiment(kuka, "static", seed=1)
    poses = np.column_stack([e["pose1"], e["pose2"]])
    T = kuka_load_torques(96.7, poses, l3=1.0)
    assert T.shape == (5, 2) and np.allclose(T[:, 1], 9.81 * 96.7 * np.cos(poses.sum(1)))
    # gravity torques with the thesis sign K = -T/dq on synthetic deflections
    dq = -T / np.array([KJ2, KJ3])
    from flexid.data import Experiment, Signal

    st = Experiment("st", "static", {"q_j2": Signal("q_j2", dq[:, 0] + 1e-3, "rad", "deflection", 2),
                                     "q_j3": Signal("q_j3", dq[:, 1] - 2e-3, "rad", "deflection", 3)})
    T[0] = 0.0
    st = Experiment("st", "static", {"q_j2": Signal("q_j2", np.r_[0, dq[1:, 0]] + 1e-3, "rad", "deflection", 2),
                                     "q_j3": Signal("q_j3", np.r_[0, dq[1:, 1]] - 2e-3, "rad", "deflection", 3)})
    r = fit_static_springs(st, torques=T, torque_sign=-1)
    assert np.allclose(r.values, [KJ2, KJ3], rtol=1e-9)
    with pytest.raises(IdentificationError, match="check torque_sign"):
        fit_static_springs(st, torques=T, torque_sign=1)


def test_quasi_static_within_1pct(kuka, quasi):
    r = fit_quasi_static_springs(quasi, known=_known(kuka))
    assert r.method == "spring.quasi_static" and r.names == ("Kj2", "Kj3")
    assert abs(r["Kj2"] / KJ2 - 1) < 0.01 and abs(r["Kj3"] / KJ3 - 1) < 0.01
    assert np.all(r.stderr > 0)


def test_quasi_static_missing_known(kuka, quasi):
    with pytest.raises(OptionError, match="known values missing: Fm2"):
        fit_quasi_static_springs(quasi, known={k: v for k, v in _known(kuka).items() if k != "Fm2"})


def test_generic_and_analytical_paths_agree(kuka):
    meas = table_9_4_measurements()
    fa = predict_frequencies(kuka, meas, source="analytical")
    fg = predict_frequencies(kuka, meas, source="generic")
    # the generic path keeps the gravity/compensation stiffness that eq. 9.8-9.10 neglect
    assert np.allclose(fa, fg, rtol=1e-3)
    assert fa[2] == pytest.approx(math.sqrt(KJ3 / 212.5) / (2 * math.pi))


@pytest.mark.parametrize("source", ["generic", "analytical"])
def test_stepped_sine_springs_within_1pct(kuka, source):
    meas = table_9_4_measurements()
    rng = np.random.default_rng(3)
    f_true = predict_frequencies(kuka, meas, source="generic")
    noisy = [SpringFrequency(float(f * (1 + 0.002 * rng.standard_normal())), 0.002 * f, m.kind, m.input, m.output,
                             m.clamped, m.index, m.formula, m.label) for f, m in zip(f_true, meas)]
    start = get_plant("kuka-ir161", Kj2=1.3e6, Kj3=0.5e6)
    r = fit_spring_frequencies(start, noisy, source=source)
    assert r.method == "spring.stepped_sine" and r.names == ("Kj2", "Kj3")
    assert abs(r["Kj2"] / KJ2 - 1) < 0.01 and abs(r["Kj3"] / KJ3 - 1) < 0.01
    assert len(r.tables["frequencies"].rows) == 6


def test_stepped_sine_from_result(kuka):
    # frequencies as a stepped-sine fit reports them (poles/zeros with stderr)
    wl = math.sqrt(KJ3 / 212.5) / (2 * math.pi)
    res = Result(method="stepped_sine", zeros=(Mode(wl, 0.01, 0j, 0.01, None), Mode(0.05, 1.0, 0j)),
                 poles=(Mode(2.0, 0.02, 0j, 0.01, None),))
    m = frequency_from_result(res, kind="antiresonance", input="torque2", output="theta_l2", clamped=("theta_m3",),
                              formula="wl")
    assert m.freq_hz == pytest.approx(wl) and m.stderr_hz == 0.01
    r = fit_spring_frequencies(get_plant("kuka-ir161", Kj3=0.5e6), [m], params=["Kj3"])
    assert r["Kj3"] == pytest.approx(KJ3, rel=1e-3)


def test_table_9_4_does_not_fit(kuka):
    r = fit_spring_frequencies(kuka, table_9_4_measurements(), source="analytical")
    assert r.fit["chi2_p_value"] < 0.01
    assert any("does not reproduce" in w for w in r.warnings)
    # Table 9.5's stepped-sine column gives 6.18 / 9.51 / 8.64 / 6.18 / 7.93 / 7.93 Hz against Table 9.4
    f = predict_frequencies(kuka, table_9_4_measurements(), source="analytical")
    assert np.allclose(f, [6.178, 9.514, 8.638, 6.178, 7.928, 7.928], atol=2e-3)


def test_too_few_frequencies(kuka):
    with pytest.raises(IdentificationError, match="1 measured frequencies for 2 unknowns"):
        fit_spring_frequencies(kuka, table_9_4_measurements()[:1])


def test_negative_eigen_solution(kuka):
    # a joint so soft that gravity wins: the linearisation is unstable
    soft = get_plant("kuka-ir161", Kj3=100.0)
    m = [SpringFrequency(5.0, 0.1, "resonance", clamped=("theta_m2", "theta_m3"))]
    with pytest.raises(IdentificationError, match="eigen-solution is negative"):
        predict_frequencies(soft, m, pose=[1.0, 0.5])  # link 3 pointing up: gravity stiffness < 0


def test_modal_truth_within_ci():
    s = get_plant("scara-s600")
    rng = np.random.default_rng(7)
    f = {q: tuple(s.modal_frequencies([0.0, math.radians(q)]) + 0.05 * rng.standard_normal(2)) for q in (0.0, 45.0, 90.0)}
    r = fit_modal_springs(f, mass_matrix=s.link_mass_matrix, stderr_hz=0.05, zeta=(0.0951, 0.0218))
    ci = r.conf_int(0.99)
    for i, k in enumerate((124743.0, 12062.0)):
        assert ci[i, 0] < k < ci[i, 1], (r.names[i], r.values[i], ci[i])
    assert r.names == ("k1", "k2", "c1", "c2") and r.units[2] == "N*m*s/rad"
    assert r.fit["chi2_p_value"] > 0.001
    assert len(r.tables["poses"].rows) == 6


def test_modal_seed_tables_honest():
    s = get_plant("scara-s600")
    freqs, zeta = farah_table_1()
    r = fit_modal_springs(freqs, mass_matrix=s.link_mass_matrix, zeta=zeta, reference_k=(124743.0, 12062.0))
    rows = {(row[0], row[1]): row for row in r.tables["poses"].rows}
    assert abs(rows[(90.0, 1)][7]) > 10  # mode 1 at 90 deg: the 2-DOF model misses 32 Hz by > 10 %
    assert r.warnings and "does not reproduce every pose" in r.warnings[0]
    ref = {(row[0], row[1]): row for row in r.tables["reference_k"].rows}
    assert ref[(90.0, 1)][3] == pytest.approx(22.83, abs=0.01)  # Table 2's K: 22.8 Hz against 31.98 Hz
    # damping rule: mass-normalised modes, back-transform, keep the diagonal (Table 2 K, Table 1 zeta at 0 deg)
    d = r.tables["damping"]
    c_ref = [row[-1] for row in d.rows]
    assert c_ref[0] == pytest.approx(57.484, rel=0.01) and c_ref[1] == pytest.approx(12.983, rel=0.01)
    per_joint = [row[3] for row in d.rows]
    assert per_joint[1] < 6  # the per-joint reading is far from the published c2


def test_modal_complex_solution():
    s = get_plant("scara-s600")
    # frequency pair no positive diagonal K can produce (the two modes almost equal)
    with pytest.raises(IdentificationError, match="complex or negative"):
        fit_modal_springs({0.0: (50.0, 50.0001)}, mass_matrix=s.link_mass_matrix)


def test_compare_springs():
    a = Result(method="spring.quasi_static", names=("Kj2", "Kj3"), values=[1.35e6, 0.612e6],
               units=("N*m/rad",) * 2, stderr=[0.02e6, 0.01e6])
    b = Result(method="spring.noise", names=("Kj2", "Kj3"), values=[1.328e6, 0.582e6],
               units=("N*m/rad",) * 2, stderr=[0.02e6, 0.01e6])
    c = Result(method="spring.static", names=("Kj2", "Kj3"), values=[2.90e6, 1.56e6],
               units=("N*m/rad",) * 2, stderr=[0.05e6, 0.05e6])
    r = compare_springs([a, b], reference={"thesis static": TABLE_9_5["static"]})
    assert r.method == "spring.compare" and "consistent" in r.diagnostics["verdict"]["Kj2"]
    assert r.tables["comparison"].columns[-1] == "verdict"
    r3 = compare_springs([a, b, c])
    assert r3.diagnostics["verdict"]["Kj2"].startswith("inconsistent") and "static" in r3.diagnostics["verdict"]["Kj2"]
    assert r3.warnings


def test_stepped_sine_pipeline_to_spring_constant():
    """Stepped-sine FRF + fit (flexid.identify.stepped_sine) -> poles/zeros -> Kj1 by the generic path."""
    from scipy import signal

    from flexid.data import Experiment, Segments, Signal
    from flexid.identify import fit_stepped_sine
    from flexid.signals import stepped_sine_plan, stepped_sine_signal

    p = get_plant("two-link-flexible-joint")
    cl = ("theta_l2",)  # link 2 held: a two-mass system seen from motor 1
    lin = p.linearize(None, clamped=cl, outputs=["theta_m1"])
    res = predict_frequencies(p, [SpringFrequency(1.0, None, "resonance", clamped=cl)])
    anti = predict_frequencies(p, [SpringFrequency(1.0, None, "antiresonance", "torque1", "theta_m1", cl)])
    fs = 200.0
    plan = stepped_sine_plan(1.0, 15.0, fs=fs, resonances=res, antiresonances=anti, periods=10, settle_periods=20)
    sig = stepped_sine_signal(plan, amplitude=5.0, fs=fs)
    sysd = signal.cont2discrete((lin.A, lin.B[:, [0]], lin.C, lin.D[:, [0]]), 1 / fs, method="zoh")
    _, y, _ = signal.dlsim(sysd[:4] + (1 / fs,), sig.u)
    y = y.ravel() + 1e-7 * np.random.default_rng(0).standard_normal(len(sig.u))
    e = Experiment("ss", "stepped_sine", {"torque1": Signal("torque1", sig.u, "N*m"),
                                          "theta_m1": Signal("theta_m1", y, "rad")}, sample_rate=fs,
                   segments=Segments(sig.segments.freq_hz, sig.segments.start, sig.segments.stop, None))
    r = fit_stepped_sine(e, input="torque1", output="theta_m1", na=4, nb=2, domain="s")
    meas = [frequency_from_result(r, kind="resonance", clamped=cl),
            frequency_from_result(r, kind="antiresonance", input="torque1", output="theta_m1", clamped=cl)]
    k = fit_spring_frequencies(get_plant("two-link-flexible-joint", Kj1=900.0), meas, params=["Kj1"])
    assert abs(k["Kj1"] / 1223.0 - 1) < 0.01
    lo, hi = k.conf_int(0.999)[0]
    assert lo < 1223.0 < hi


def test_noise_springs_through_regression_stage(kuka):
    """The noise path runs a stage of flexid.identify.regression (motor eq. 9.4-9.5, friction and inertia known)."""
    from flexid.data import Recording
    from flexid.identify.springs import fit_noise_springs

    p = kuka.params
    exps = [simulate_experiment(kuka, "random", seed=1, excited=["torque2"], name="n2", duration=15.0),
            simulate_experiment(kuka, "random", seed=2, excited=["torque3"], name="n3", duration=15.0)]
    rec = Recording(exps, "synthetic", kuka.name, None, kuka.nominal(), {})
    fixed = {k: getattr(p, k) for k in ("Im2", "Im3", "Cm2", "Cm3", "Fm2", "Fm3")}
    r = fit_noise_springs(rec, experiments=["n2", "n3"], springs=("Kj2", "Kj3"), fixed=fixed)
    assert r.method == "spring.noise" and r.names == ("Kj2", "Kj3") and r.units == ("N*m/rad",) * 2
    assert abs(r["Kj2"] / KJ2 - 1) < 0.01 and abs(r["Kj3"] / KJ3 - 1) < 0.01
    assert r.stages[0].method == "regress.stage"
    cmp = compare_springs([r, Result(method="spring.stepped_sine", names=("Kj2", "Kj3"), values=[KJ2, KJ3],
                                     units=("N*m/rad",) * 2, stderr=[0.01e6, 0.005e6])])
    assert cmp.diagnostics["verdict"]["Kj3"].startswith("consistent")


@functools.lru_cache(maxsize=None)  # the default-parameter set serves two tests (experiments are immutable)
def _modal_tests(**params):
    import math as _m

    plant = get_plant("scara-s600", Jm1=1e6, Jm2=1e6, **params)  # motors held
    return [simulate_experiment(plant, "free", pose=[_m.pi / 2, q2], deflection=[0.002, -0.002], duration=1.0,
                                name=f"m{i}", seed=i) for i, q2 in enumerate([0.0, _m.pi / 4, _m.pi / 2])]


def test_modal_springs_from_simulated_modal_tests():
    """Free responses at three poses -> modes (AR of the free response) -> K through Farah eq. 4.

    Undamped joints: the record's modes are the undamped eigenfrequencies of eq. 4 and K comes
    back to 0.1 %. With the plant's (non-proportional) joint dampers the damped natural
    frequencies differ slightly from the undamped ones that eq. 4 assumes: K stays within
    1 % but outside its noise-only interval, and the chi-square flags that model error.
    """
    from flexid.identify.springs import fit_modal_springs_from_data, modes_from_free_response

    p = get_plant("scara-s600")
    es = _modal_tests(c1=0.0, c2=0.0)
    m = modes_from_free_response(es[0], output=["q1", "q2"])
    f_true = p.modal_frequencies([math.pi / 2, 0.0])
    assert m["f1"] == pytest.approx(f_true[0], rel=1e-4) and m["f2"] == pytest.approx(f_true[1], rel=1e-4)
    r = fit_modal_springs_from_data(es, output=["q1", "q2"], mass_matrix=p.link_mass_matrix)
    assert r["k1"] == pytest.approx(p.params.k1, rel=1e-3) and r["k2"] == pytest.approx(p.params.k2, rel=1e-3)
    assert "modes" in r.tables
    rd = fit_modal_springs_from_data(_modal_tests(), output=["q1", "q2"], mass_matrix=p.link_mass_matrix)
    assert rd["k1"] == pytest.approx(p.params.k1, rel=0.01) and rd["k2"] == pytest.approx(p.params.k2, rel=0.01)
    assert rd.fit["chi2"] / rd.fit["dof"] > 10  # the undamped eq. 4 does not fit damped modes exactly


def test_modal_from_free_response_errors():
    from flexid.identify.springs import modes_from_free_response

    e = _modal_tests()[0]
    with pytest.raises(IdentificationError, match="found .* lightly damped mode"):
        modes_from_free_response(e, output=["q1", "q2"], n_modes=3)
    with pytest.raises(NotFoundError, match="has no signal 'nope'"):
        modes_from_free_response(e, output="nope")
    with pytest.raises(OptionError, match=r"^modes_from_free_response: give output, the signal\(s\) of the free "
                                          r"response$"):
        modes_from_free_response(e)
