"""Friction pipelines on records made the way real drives make them (issue 15, items 1-3 and 10).

The generators below are written here, not taken from flexid's simulator: a one-axis
drive ``I th'' = T - C th' - F(th')`` with stick-slip (static ``Fs`` >= kinetic ``Fc``)
integrated by fine explicit steps, a torque measured as current times torque constant
(Gaussian noise on every sample plus an offset), and an incremental encoder (noise before
quantisation to whole counts, an arbitrary zero). Tolerances: every estimate within
3 of its own reported standard errors of the generator's truth, plus a relative bound
where the method is precise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexid.data import Experiment, Signal
from flexid.errors import IdentificationError
from flexid.identify.friction import detect_rundown, fit_breakaway, fit_friction_map, fit_rundown

COUNTS = 16384  # 4096-line encoder, x4
RES = 2 * math.pi / COUNTS
I, C = 2e-3, 1e-3


def _axis(T: np.ndarray, *, fs: float, v0: float, theta0: float, Fs_pos: float, Fs_neg: float,
          Fc_pos: float, Fc_neg: float, sub: int = 10) -> np.ndarray:
    """Angle samples [rad] of the stick-slip axis under the zero-order-held torque ``T`` [N*m]."""
    h = 1.0 / fs / sub
    th = np.empty(len(T))
    v, x = float(v0), float(theta0)
    for k, Tk in enumerate(T):
        th[k] = x
        for _ in range(sub):
            if v == 0.0:
                if not (Tk > Fs_pos or Tk < -Fs_neg):
                    continue
                fr = Fc_pos if Tk > 0 else -Fc_neg
            else:
                fr = Fc_pos if v > 0 else -Fc_neg
            vn = v + h * (Tk - C * v - fr) / I
            if v != 0.0 and vn * v <= 0:
                vn = 0.0
            x += 0.5 * (v + vn) * h
            v = vn
    return th


def _measured(rng, name, kind, T, th, *, fs, torque_noise, torque_offset, angle_noise_counts=0.3, extra=None):
    th_m = np.round((th + angle_noise_counts * RES * rng.standard_normal(len(th))) / RES) * RES
    tq_m = T + torque_offset + torque_noise * rng.standard_normal(len(T))
    sig = {"torque": Signal("torque", tq_m, "N*m", "torque", 1, None, "input"),
           "theta": Signal("theta", th_m, "rad", "angle", 1, RES, "output")}
    sig.update(extra or {})
    return Experiment(name, kind, sig, sample_rate=fs)


def rundown_record(rng, *, v0, F_pos=0.05, F_neg=0.05, T_res=0.004, fs=1000.0, t_drive=1.0, t_total=5.0,
                   torque_noise=0.01, name="rd"):
    """Driven at ``v0`` [rad/s] for ``t_drive``, then switched off: the amplifier's current offset leaves
    a real residual torque ``T_res`` (below friction), measured with noise like the drive torque."""
    n, k_off = int(t_total * fs), int(t_drive * fs)
    T_drive = C * v0 + (F_pos if v0 > 0 else -F_neg)
    T = np.where(np.arange(n) < k_off, T_drive, T_res)
    th = _axis(T, fs=fs, v0=v0, theta0=0.3, Fs_pos=F_pos, Fs_neg=F_neg, Fc_pos=F_pos, Fc_neg=F_neg)
    return _measured(rng, name, "rundown", T, th, fs=fs, torque_noise=torque_noise, torque_offset=0.0)


def breakaway_record(rng, *, Fs=0.06, Fc=0.05, offset=0.003, torque_noise=0.004, fs=1000.0, cycles=3,
                     peak=0.078, t_up=2.0, t_down=1.0, t_rest=0.5, theta0=1.234, name="ba"):
    """A lab breakaway run: rest, then per cycle 0 -> +peak -> 0, rest, 0 -> -peak -> 0, rest (true torque);
    the torque sensor reads ``offset`` more than the true torque."""
    seg = [np.zeros(int(t_rest * fs))]
    for _ in range(cycles):
        for d in (1, -1):
            seg += [np.linspace(0, d * peak, int(t_up * fs)), np.linspace(d * peak, 0, int(t_down * fs)),
                    np.zeros(int(t_rest * fs))]
    T = np.concatenate(seg)
    th = _axis(T, fs=fs, v0=0.0, theta0=theta0, Fs_pos=Fs, Fs_neg=Fs, Fc_pos=Fc, Fc_neg=Fc)
    return _measured(rng, name, "breakaway", T, th, fs=fs, torque_noise=torque_noise, torque_offset=offset)


def plateau_record(rng, *, F_pos=0.05, F_neg=0.035, offset=0.002, torque_noise=0.02, fs=1000.0, t_level=2.0,
                   levels=(0.5, -0.5, 1.0, -1.0, 2.0, -2.0, 4.0, -4.0, 8.0, -8.0), lag=0.05, name="cv"):
    """Velocity-controlled plateaus in both directions (first-order speed lag ``lag`` [s] after each
    setpoint step); the drive torque is the friction torque of the actual speed."""
    sp = np.repeat(np.asarray(levels, float), int(t_level * fs))
    a = math.exp(-1.0 / (fs * lag))
    v = np.empty_like(sp)
    x = 0.0
    for k in range(len(sp)):
        x = a * x + (1 - a) * sp[k]
        v[k] = x
    th = 0.7 + np.concatenate([[0.0], np.cumsum(v[:-1])]) / fs
    T = C * v + np.where(v > 0, F_pos, -F_neg)
    extra = {"velocity_setpoint": Signal("velocity_setpoint", sp, "rad/s", "velocity", 1, None, "input")}
    return _measured(rng, name, "constant_velocity", T, th, fs=fs, torque_noise=torque_noise,
                     torque_offset=offset, extra=extra)


# ----------------------------------------------------------------------------- run-down (item 1)
@pytest.fixture(scope="module")
def noisy_rundowns():
    rng = np.random.default_rng(1)
    return [rundown_record(rng, v0=v, name=f"r{i}") for i, v in enumerate([100.0, -70.0, 60.0])]


def test_rundown_finds_the_switch_off_in_a_noisy_torque(noisy_rundowns):
    """Failed before: 'no zero-torque segment after a driven phase' (noise after the switch-off)."""
    for e in noisy_rundowns:
        s = detect_rundown(e)
        assert abs(s.switch_time - 1.0) <= 0.002  # switched off at 1.000 s
        assert s.noise_floor == pytest.approx(0.01, rel=0.1)  # generator: 0.01 N*m
        assert abs(s.offset - 0.004) < 3 * s.offset_stderr  # residual torque 0.004 N*m
        assert s.at_rest and s.direction == (1 if e.name != "r1" else -1)


@pytest.mark.parametrize("method", ["trajectory", "ls"])
def test_rundown_with_measured_torque_within_its_uncertainty(noisy_rundowns, method):
    r = fit_rundown(noisy_rundowns, inertia=I, method=method)
    for name, true in (("Cm1", C), ("Fm1", 0.05)):
        assert abs(r[name] - true) < 3 * r.stderr[r.names.index(name)], (name, r[name], r.stderr)
    if method == "trajectory":  # the precise one: also within 1 %
        assert abs(r["Cm1"] / C - 1) < 0.01 and abs(r["Fm1"] / 0.05 - 1) < 0.01
    rows = r.tables["rundowns"].rows
    cols = r.tables["rundowns"].columns
    assert [row[cols.index("torque_off_time_s")] for row in rows] == pytest.approx([1.0] * 3, abs=0.002)
    assert all(abs(row[cols.index("torque_offset_Nm")] - 0.004) < 1e-3 for row in rows)
    assert r.diagnostics["torque_noise_floor_Nm"] == pytest.approx([0.01] * 3, rel=0.1)
    assert not r.warnings


def test_rundown_asymmetric_with_measured_torque():
    rng = np.random.default_rng(7)
    es = [rundown_record(rng, v0=v, F_pos=0.05, F_neg=0.065, name=f"a{i}") for i, v in enumerate([90.0, -90.0, -50.0])]
    r = fit_rundown(es, inertia=I, asymmetric=True)
    for name, true in (("Cm1", C), ("Fm1_pos", 0.05), ("Fm1_neg", 0.065)):
        assert abs(r[name] - true) < 3 * r.stderr[r.names.index(name)], (name, r[name], r.stderr)
        assert abs(r[name] / true - 1) < 0.02


def test_rundown_refuses_a_torque_step_below_the_noise():
    """A step of 0.4 noise floors over 500 samples each side cannot be told from the noise."""
    rng = np.random.default_rng(3)
    n = 1000
    tq = np.where(np.arange(n) < 500, 0.004, 0.0) + 0.01 * rng.standard_normal(n)
    e = Experiment("weak", "rundown", {"torque": Signal("torque", tq, "N*m", "torque", 1, None, "input"),
                                       "theta": Signal("theta", np.zeros(n), "rad", "angle", 1, RES, "output")},
                   sample_rate=1000.0)
    with pytest.raises(IdentificationError, match=r"experiment 'weak': no switch-off in signal 'torque'.*noise floor"):
        detect_rundown(e)


# ----------------------------------------------------------------------------- breakaway (item 2)
@pytest.mark.parametrize("seed,Fc", [(0, 0.05), (1, 0.06)])
def test_breakaway_multi_cycle_noisy_record(seed, Fc):
    """Failed before: the negative events were measured from the angle before the first ramp, giving
    T- = +0.005 N*m and F = 0.031 N*m (half the truth 0.06) on seed 0."""
    e = breakaway_record(np.random.default_rng(seed), Fc=Fc)
    r = fit_breakaway(e)
    truth = {"Fm1": 0.06, "T_pos": 0.063, "T_neg": -0.057, "T_offset": 0.003}
    for name, true in truth.items():
        k = r.names.index(name)
        assert abs(r.values[k] - true) < 3 * r.stderr[k], (name, r.values[k], r.stderr[k])
    assert abs(r["Fm1"] / 0.06 - 1) < 0.02
    tab = r.tables["onsets"]
    col = {c: i for i, c in enumerate(tab.columns)}
    assert [(row[col["direction"]], row[col["cycle"]]) for row in tab.rows] == \
        [("positive", 1), ("positive", 2), ("positive", 3), ("negative", 1), ("negative", 2), ("negative", 3)]
    # each event is measured from the angle where the axis rested just before its own ramp
    th = np.asarray(e["theta"])
    for row in tab.rows:
        k = row[col["onset_sample"]]
        assert abs(row[col["rest_angle_rad"]] - th[k - 300]) <= 2 * RES  # still at rest 0.3 s before onset
    assert r.diagnostics["n_events_pos"] == 3 and r.diagnostics["n_events_neg"] == 3
    assert r.diagnostics["torque_noise_floor_Nm"][0] == pytest.approx(0.004, rel=0.1)


def test_breakaway_no_motion_in_any_excursion_names_them():
    e = breakaway_record(np.random.default_rng(2), peak=0.05, cycles=1)  # peak below Fs = 0.06
    with pytest.raises(IdentificationError, match=r"no motion onset detected for positive torque in "
                                                  r"experiment 'ba': positive excursion 1"):
        fit_breakaway(e)


# ----------------------------------------------------------------------------- friction map (item 3)
def test_friction_map_asymmetric_on_noisy_plateaus():
    e = plateau_record(np.random.default_rng(4))
    r = fit_friction_map(e, asymmetric=True)
    assert r.names == ("Cm1", "Fm1_pos", "Fm1_neg")
    # the torque sensor offset moves the two levels apart by 2 offsets: Fpos + o, Fneg - o
    for name, true in (("Cm1", C), ("Fm1_pos", 0.05 + 0.002), ("Fm1_neg", 0.035 - 0.002)):
        k = r.names.index(name)
        assert abs(r.values[k] - true) < 3 * r.stderr[k], (name, r.values[k], r.stderr[k])
    sym = fit_friction_map(e)
    assert sym.fit["rms_residual_Nm"] > 5 * r.fit["rms_residual_Nm"]


def test_new_options_refuse_bad_values(noisy_rundowns):
    from flexid.errors import OptionError

    with pytest.raises(OptionError, match=r"^fit_rundown: torque_tol must be a finite torque > 0 N\*m, got -0.1"):
        fit_rundown(noisy_rundowns, inertia=I, torque_tol=-0.1)
    with pytest.raises(OptionError, match=r"^detect_rundown: stop_counts must be > 0 encoder counts, got 0"):
        detect_rundown(noisy_rundowns[0], stop_counts=0)
    e = breakaway_record(np.random.default_rng(0), cycles=1)
    with pytest.raises(OptionError, match=r"fit_breakaway: reference_torque must be a finite torque \[N\*m\], got nan"):
        fit_breakaway(e, reference_torque=float("nan"))
