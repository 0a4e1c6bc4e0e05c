"""Typed results (issue 14, deliverable 2): every registered Result class declares the type of
its diagnostics, its pipeline builds that type, and the type survives to_dict/from_dict and
save/load with the same stored keys; a key the type does not declare is refused.

The registered classes are those of ``[project.entry-points."flexid.results"]`` in
pyproject.toml (read from the file, so that a class added there is walked before the package
is reinstalled) and the stage classes they name (``stage_class``). The round trips pass the
class explicitly for the same reason.

The inputs are generated here: a first-order discrete plant (``y(k) = 0.8 y(k-1) + 0.4 u(k-1)``,
DC gain 2 deg/(N*m)) with noise and offsets on the measured torque and angle and the angle
quantised, and a motor (J a + B v + Fc sign(v) = torque) turning both ways with a noisy
torque and a quantised, noisy angle.
"""

from __future__ import annotations

import functools
import importlib
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from flexid.data import Experiment, Recording
from flexid.errors import DataFormatError, ValidationError
from flexid.results import ABSENT, Diagnostics, Result, load_result

ROOT = Path(__file__).resolve().parents[2]

#: classes whose diagnostics are still an untyped mapping (issue 14, deliverable 2: none left);
#: the test fails when one of them declares a type and is still listed here
NOT_YET_TYPED: set[str] = set()


def _registered() -> dict[str, type[Result]]:
    eps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]["flexid.results"]
    out: dict[str, type[Result]] = {}
    for method, ref in eps.items():
        mod, _, name = ref.partition(":")
        cls = getattr(importlib.import_module(mod), name)
        out[method] = cls
        if cls.stage_class is not None:
            out[f"{method} (stage)"] = cls.stage_class
    return out


REGISTERED = _registered()


@pytest.mark.parametrize("method", sorted(REGISTERED))
def test_each_registered_class_declares_its_diagnostics_type(method):
    cls = REGISTERED[method]
    assert issubclass(cls, Result)
    if cls.__name__ in NOT_YET_TYPED:
        assert cls.diagnostics_type is None, f"{cls.__name__} is typed now: remove it from NOT_YET_TYPED"
        return
    assert cls.diagnostics_type is not None, f"{cls.__name__} declares no diagnostics type"
    for typ in _types(cls):
        assert isinstance(typ, type) and issubclass(typ, Diagnostics), f"{cls.__name__}: {typ!r} is not a Diagnostics"
        for key, help_ in typ.keys_doc().items():
            assert help_.strip(), f"{typ.__name__}: key '{key}' has no help"


def test_not_yet_typed_names_only_registered_classes():
    assert NOT_YET_TYPED <= {c.__name__ for c in REGISTERED.values()}


# ----------------------------------------------------------------------------- generated inputs
FS = 100.0
DC_GAIN = 0.4 / (1 - 0.8)  # deg/(N*m)


def _first_order(seed: int, name: str, *, centred: bool = False) -> Experiment:
    """The generated record; ``centred``: the measured means removed (fit_subspace has no detrend)."""
    rng = np.random.default_rng(seed)
    n = 1500
    u = np.repeat(rng.choice([-1.0, 1.0], n // 10), 10)  # a random binary torque, both directions [N*m]
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.8 * y[k - 1] + 0.4 * u[k - 1]
    u_m = u + 0.05 + 0.01 * rng.standard_normal(n)  # offset and noise on the measured torque
    y_m = np.round((y + 3.0 + 0.005 * rng.standard_normal(n)) / 0.01) * 0.01  # offset, noise, 0.01 deg steps
    if centred:
        u_m, y_m = u_m - u_m.mean(), y_m - y_m.mean()
    return Experiment.from_arrays({"torque": u_m, "angle": y_m}, units={"torque": "N*m", "angle": "deg"},
                                  sample_rate=FS, name=name)


@functools.lru_cache(maxsize=None)
def _arx():
    from flexid.identify.arx import fit_arx

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_arx(_first_order(1, "e1"), input="torque", output="angle", na=1, nb=0, nk=1, detrend="constant")


def _orders():
    from flexid.identify.arx import select_arx_order

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return select_arx_order(_first_order(1, "e1"), input="torque", output="angle", orders="1:3", nk="1:2",
                                detrend="constant")


def _series():
    from flexid.identify.arx import series_submodels

    r = _arx()
    return series_submodels(r, r)


def _validate_model():
    from flexid.validate.model import validate_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return validate_model(_arx(), _first_order(2, "e2"), max_lag=10)


@functools.lru_cache(maxsize=None)
def _ss():
    from flexid.identify.subspace import fit_subspace

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_subspace(_first_order(3, "e3", centred=True), input="torque", output="angle", order=1)


def _pem():
    from flexid.identify.subspace import refine_pem

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return refine_pem(_ss(), _first_order(3, "e3", centred=True))


FREQS = (1.0, 2.5, 8.0, 20.0)  # Hz


def _h_true(f_hz):
    z1 = np.exp(-2j * np.pi * np.asarray(f_hz) / FS)  # z^-1 on the unit circle
    return 0.4 * z1 / (1 - 0.8 * z1)


def _stepped_sine() -> Experiment:
    """Four 4 s segments of a sine each, through the first-order plant; noise and offsets on both
    measured signals, the angle quantised."""
    from flexid.data import Segments, Signal

    rng = np.random.default_rng(7)
    n_seg = int(4 * FS)
    t = np.arange(n_seg) / FS
    u = np.concatenate([np.sin(2 * np.pi * f * t) for f in FREQS])
    y = np.zeros(u.size)
    for k in range(1, u.size):
        y[k] = 0.8 * y[k - 1] + 0.4 * u[k - 1]
    u_m = u + 0.02 + 0.002 * rng.standard_normal(u.size)
    y_m = np.round((y - 1.0 + 0.002 * rng.standard_normal(u.size)) / 0.001) * 0.001
    starts = np.arange(len(FREQS)) * n_seg
    return Experiment("sweep", "stepped_sine", {"torque": Signal("torque", u_m, "N*m"),
                                                "angle": Signal("angle", y_m, "deg")},
                      sample_rate=FS, segments=Segments(np.array(FREQS), starts, starts + n_seg, None))


@functools.lru_cache(maxsize=None)
def _frf():
    from flexid.identify.stepped_sine import measure_frf

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return measure_frf(_stepped_sine(), input="torque", output="angle")


def _frf_fit():
    from flexid.identify.stepped_sine import fit_frf

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_frf(_frf(), na=1, nb=0, nk=1)


def _broadband():
    from flexid.identify.broadband import measure_broadband_frf

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return measure_broadband_frf(_first_order(4, "e4"), input="torque", output="angle", method="welch")


MOTOR = {"J": 0.05, "B": 0.2, "Fc": 0.3}  # kg*m^2, N*m*s/rad, N*m
MOTOR_FS = 200.0


def _motor_recording() -> Recording:
    rng = np.random.default_rng(5)
    t = np.arange(int(8 * MOTOR_FS)) / MOTOR_FS
    w = 2 * np.pi * np.array([0.3, 0.7, 1.3])
    amp = np.array([1.0, 0.5, 0.2])
    th = (amp * np.sin(np.outer(t, w))).sum(1)
    v = (amp * w * np.cos(np.outer(t, w))).sum(1)
    a = -(amp * w**2 * np.sin(np.outer(t, w))).sum(1)
    tau = MOTOR["J"] * a + MOTOR["B"] * v + MOTOR["Fc"] * np.sign(v) + 0.005 * rng.standard_normal(t.size)
    res = 2 * np.pi / 4096
    th_m = np.round((th + 1e-4 * rng.standard_normal(t.size)) / res) * res
    e = Experiment.from_arrays({"theta": th_m, "torque": tau}, units={"theta": "rad", "torque": "N*m"},
                               sample_rate=MOTOR_FS, name="r")
    return Recording([e], setup="meta-typed-motor")


_MOTOR_PLAN: list = []  # the plan _regress runs (its model registered there)


@functools.lru_cache(maxsize=None)
def _regress():
    from flexid.identify.regression import (Equation, Param, Processing, RegressionPlan, RegressorModel, Selection,
                                            StageConfig, register_model, run_job)

    def motor(s):
        return {"J": s.a("theta"), "B": s.v("theta"), "Fc": s.sgn("theta")}, s.u("torque")

    register_model(RegressorModel(
        name="meta-typed-motor", params=(Param("J", "kg*m^2"), Param("B", "N*m*s/rad"), Param("Fc", "N*m")),
        equations=(Equation("motor", ("J", "B", "Fc"), ("theta", "torque"), motor),)))
    plan = RegressionPlan("meta-typed-motor", (StageConfig("motor", ("motor",), ("J", "B", "Fc"),
                                                           Selection(names=("r",)),
                                                           processing=Processing(derivative="central")),))
    _MOTOR_PLAN[:] = [plan]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_job(plan, _motor_recording())


# ----------------------------------------------------------------------------- friction
FR = {"I": 2e-3, "C": 1e-3, "F": 0.05}  # kg*m^2, N*m*s/rad, N*m
FR_FS = 500.0
FR_RES = 2 * np.pi / 16384  # encoder step [rad]


def _coulomb_axis(T: np.ndarray, v0: float, sub: int = 4) -> np.ndarray:
    """Angle [rad] of ``I th'' = T - C th' - F sgn(th')`` under the zero-order-held torque ``T``; it
    sticks when the speed crosses zero and the torque is below F."""
    h = 1.0 / FR_FS / sub
    th = np.empty(len(T))
    v, x = float(v0), 0.3
    for k, Tk in enumerate(T):
        th[k] = x
        for _ in range(sub):
            if v == 0.0 and abs(Tk) <= FR["F"]:
                continue
            fr = FR["F"] * (np.sign(v) if v != 0.0 else np.sign(Tk))
            vn = v + h * (Tk - FR["C"] * v - fr) / FR["I"]
            if v != 0.0 and vn * v <= 0:
                vn = 0.0
            x += 0.5 * (v + vn) * h
            v = vn
    return th


def _friction_experiment(rng, name: str, kind: str, T: np.ndarray, th: np.ndarray, offset: float, extra=None):
    """Torque measured with noise and an offset, the angle quantised to encoder counts after noise."""
    from flexid.data import Signal

    th_m = np.round((th + 0.3 * FR_RES * rng.standard_normal(len(th))) / FR_RES) * FR_RES
    sig = {"torque": Signal("torque", T + offset + 0.004 * rng.standard_normal(len(T)), "N*m", "torque", 1, None,
                            "input"),
           "theta": Signal("theta", th_m, "rad", "angle", 1, FR_RES, "output"), **(extra or {})}
    return Experiment(name, kind, sig, sample_rate=FR_FS)


def _rundown_experiments() -> list:
    """Driven at +-20 rad/s for 0.4 s, then switched off (a residual 2 mN*m): both directions."""
    rng = np.random.default_rng(11)
    es = []
    for i, v0 in enumerate((20.0, -20.0)):
        n, k_off = int(1.6 * FR_FS), int(0.4 * FR_FS)
        T = np.where(np.arange(n) < k_off, FR["C"] * v0 + FR["F"] * np.sign(v0), 0.002)
        es.append(_friction_experiment(rng, f"rd{i}", "rundown", T, _coulomb_axis(T, v0), 0.0))
    return es


@functools.lru_cache(maxsize=None)
def _rundown():
    from flexid.identify.friction import fit_rundown

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_rundown(_rundown_experiments(), inertia=FR["I"])


def _breakaway_experiment() -> Experiment:
    """Slow torque ramps to +-1.5 F and back, the sensor reading 3 mN*m high."""
    rng = np.random.default_rng(12)
    seg = [np.zeros(int(0.2 * FR_FS))]
    for d in (1, -1):
        seg += [np.linspace(0, d * 1.5 * FR["F"], int(1.0 * FR_FS)), np.linspace(d * 1.5 * FR["F"], 0, int(0.5 * FR_FS)),
                np.zeros(int(0.2 * FR_FS))]
    T = np.concatenate(seg)
    return _friction_experiment(rng, "ba", "breakaway", T, _coulomb_axis(T, 0.0), 0.003)


@functools.lru_cache(maxsize=None)
def _breakaway():
    from flexid.identify.friction import fit_breakaway

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_breakaway(_breakaway_experiment(), threshold_counts=2)


def _friction_map_experiment() -> Experiment:
    """Velocity plateaus in both directions (0.5 to 4 rad/s), the torque the friction of the speed."""
    from flexid.data import Signal

    rng = np.random.default_rng(13)
    sp = np.repeat([0.5, -0.5, 1.0, -1.0, 2.0, -2.0, 4.0, -4.0], int(1.0 * FR_FS))
    th = 0.7 + np.concatenate([[0.0], np.cumsum(sp[:-1])]) / FR_FS
    T = FR["C"] * sp + FR["F"] * np.sign(sp)
    extra = {"velocity_setpoint": Signal("velocity_setpoint", sp, "rad/s", "velocity", 1, None, "input")}
    return _friction_experiment(rng, "cv", "constant_velocity", T, th, 0.002, extra)


@functools.lru_cache(maxsize=None)
def _friction_map():
    from flexid.identify.friction import fit_friction_map

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_friction_map(_friction_map_experiment())


def test_friction_typed_values_match_the_generator():
    rd, ba, fm = _rundown(), _breakaway(), _friction_map()
    assert rd.diagnostics.n_rundowns == 2 and rd.diagnostics.torque_off_time_s == pytest.approx([0.4, 0.4], abs=0.01)
    assert rd.diagnostics.torque_offset_Nm == pytest.approx([0.002] * 2, abs=1e-3)
    assert rd["Cm1"] == pytest.approx(FR["C"], rel=0.05) and rd["Fm1"] == pytest.approx(FR["F"], rel=0.02)
    assert ba.diagnostics.n_events_pos == 1 and ba.diagnostics.n_events_neg == 1
    assert ba.diagnostics.torque_noise_floor_Nm[0] == pytest.approx(0.004, rel=0.2)  # the generator's noise
    assert ba["Fm1"] == pytest.approx(FR["F"], rel=0.05) and ba["T_offset"] == pytest.approx(0.003, abs=0.002)
    assert fm.diagnostics.n_plateaus == 8 and fm["Fm1"] == pytest.approx(FR["F"], rel=0.02)


# ----------------------------------------------------------------------------- springs
SPRING_K = (2.0e4, 5.0e3)  # N*m/rad


def _static_springs():
    """Six load cases on joint 2, both directions; noise on the applied torque and on the deflection."""
    from flexid.data import Signal
    from flexid.identify.springs import fit_static_springs

    rng = np.random.default_rng(21)
    T = np.array([0.0, 50.0, 100.0, 150.0, -50.0, -100.0])  # N*m
    q = T / SPRING_K[0] + 2e-6 * rng.standard_normal(T.size)  # rad
    e = Experiment("st", "static", {"q_j2": Signal("q_j2", q, "rad", "deflection", 2, None, "output"),
                                    "load_torque1": Signal("load_torque1", T + 0.2 * rng.standard_normal(T.size),
                                                           "N*m", "torque", 2, None, "input")}, sample_rate=1.0)
    return fit_static_springs(e)


def _mass(q2: float) -> np.ndarray:
    """A two-link arm's link inertia at elbow angle ``q2`` [kg*m^2]."""
    c = np.cos(q2)
    return np.array([[3.0 + 1.0 * c, 0.4 + 0.5 * c], [0.4 + 0.5 * c, 0.4]])


def _modal_springs():
    """Natural frequencies of det(K - w^2 A(q2)) = 0 at three poses, 0.02 Hz noise."""
    from flexid.identify.springs import fit_modal_springs

    rng = np.random.default_rng(22)
    freqs = {}
    for q2 in (0.0, 45.0, 90.0):
        w2 = np.sort(np.linalg.eigvals(np.linalg.solve(_mass(np.radians(q2)), np.diag(SPRING_K))).real)
        freqs[q2] = tuple(np.sqrt(w2) / (2 * np.pi) + 0.02 * rng.standard_normal(2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_modal_springs(freqs, mass_matrix=_mass, stderr_hz=0.02)


MODES = ((4.0, 0.02), (11.0, 0.01))  # (Hz, damping ratio)


def _modes():
    """A two-mode free response on two outputs (noise, offsets, a 26-bit encoder's 1e-7 rad steps), 200 Hz."""
    from flexid.data import Signal
    from flexid.identify.springs import modes_from_free_response

    rng = np.random.default_rng(23)
    t = np.arange(int(3 * 200.0)) / 200.0
    m = [np.exp(-z * 2 * np.pi * f * t) * np.cos(2 * np.pi * f * np.sqrt(1 - z * z) * t) for f, z in MODES]
    sig = {}
    for name, (a, b), off in (("q1", (2e-2, 1e-2), 0.1), ("q2", (1e-2, -2e-2), -0.2)):
        y = a * m[0] + b * m[1] + off + 1e-7 * rng.standard_normal(t.size)
        sig[name] = Signal(name, np.round(y / 1e-7) * 1e-7, "rad", "angle", int(name[1]), 1e-7, "output")
    return modes_from_free_response(Experiment("free", "free", sig, sample_rate=200.0), output=["q1", "q2"])


def _spring_compare():
    """Two estimates of Kj2 (static and modal) 1.5 of their combined standard errors apart."""
    from flexid.identify.springs import compare_springs

    a = Result(method="spring.static", names=("Kj2",), values=[2.0e4], units=("N*m/rad",), stderr=[200.0])
    b = Result(method="spring.modal", names=("Kj2",), values=[2.0e4 + 1.5 * 250.0], units=("N*m/rad",), stderr=[150.0])
    return compare_springs([a, b], labels=["static", "modal"])


def test_spring_typed_values_match_the_generator():
    from flexid.results import NoDiagnostics

    st, mo, md, cm = _static_springs(), _modal_springs(), _modes(), _spring_compare()
    assert type(st.diagnostics) is NoDiagnostics and st["Kj2"] == pytest.approx(SPRING_K[0], rel=0.01)
    np.testing.assert_allclose([mo["k1"], mo["k2"]], SPRING_K, rtol=0.02)
    np.testing.assert_allclose([md["f1"], md["f2"]], [f for f, _ in MODES], rtol=1e-3)
    np.testing.assert_allclose([md["zeta1"], md["zeta2"]], [z for _, z in MODES], atol=1e-3)
    w = np.array([1 / 200.0**2, 1 / 150.0**2])
    assert cm["Kj2"] == pytest.approx(float(w @ [2.0e4, 2.0e4 + 375.0] / w.sum()), rel=1e-9)
    assert cm.diagnostics.verdict["Kj2"].startswith("consistent")  # chi2 = 2.25, 1 dof: p = 0.13


def _compare():
    from flexid.identify.stepped_sine import compare_model_frf

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return compare_model_frf(_arx(), _frf(), output="angle")


def _regress_validation():
    from flexid.identify.regression import validate_parameters

    _regress()  # registers the model, sets the plan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return validate_parameters(_MOTOR_PLAN[0], _motor_recording(), MOTOR, "r")


ARM = (0.35, 0.25)  # L1, L2 [m]


def _circles():
    """Tracker points of the two circle experiments of a planar two-link arm (q1 swept with q2 =
    0.5 rad, then q2 swept with q1 = 0.3 rad), in a tracker frame shifted and tilted from the
    arm's, with 15 um noise per coordinate."""
    from flexid.identify.geometry import CircleMeasurements, fit_circles

    rng = np.random.default_rng(31)
    L1, L2 = ARM
    a = np.radians(10.0)
    R = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])

    def tracker(q1, q2):
        x = L1 * np.cos(q1) + L2 * np.cos(q1 + q2)
        y = L1 * np.sin(q1) + L2 * np.sin(q1 + q2)
        p = np.column_stack([x, y, np.zeros_like(x)]) @ R.T + [1.0, -0.5, 0.2]
        return p + 15e-6 * rng.standard_normal(p.shape)

    q = np.linspace(-0.8, 0.8, 20)
    return fit_circles(CircleMeasurements(tracker(q, np.full_like(q, 0.5)), tracker(np.full_like(q, 0.3), q)))


def test_geometry_and_validation_typed():
    c = _circles()
    assert dict(c.diagnostics) == {} and [c["L1"], c["L2"]] == pytest.approx(ARM, abs=1e-4)
    v = _regress_validation()
    assert v.fit["validation_error_pct"] < 5.0  # the generator's torque noise is ~1 % of its rms


TIP = (1.2e-4, 0.84)  # a_p1 [m per um/m], a_p2 [m/rad]


def _tip_relation():
    """A beam swung both ways: strain [um/m] and motor angle [rad] measured with noise (the angle
    quantised to a 4096-count encoder), the tip [m] = a_p1 strain + a_p2 theta_m with 50 um noise
    (no offsets: eq. 6.6 has no constant term)."""
    from flexid.batch.steps import tip_relation_step

    rng = np.random.default_rng(41)
    t = np.arange(2000) / 200.0
    th = 0.4 * np.sin(2 * np.pi * 0.3 * t) + 0.1 * np.sin(2 * np.pi * 1.1 * t)  # rad
    sg = 300.0 * np.sin(2 * np.pi * 1.7 * t + 0.5)  # um/m
    y = TIP[0] * sg + TIP[1] * th + 50e-6 * rng.standard_normal(t.size)
    res = 2 * np.pi / 4096
    e = Experiment.from_arrays({"strain": sg + 0.5 * rng.standard_normal(t.size),
                                "theta_m": np.round((th + 1e-4 * rng.standard_normal(t.size)) / res) * res,
                                "y_tip": y}, units={"strain": "um/m", "theta_m": "rad", "y_tip": "m"},
                               sample_rate=200.0, name="tip")
    return tip_relation_step([e])


def _published():
    from flexid.control.linear import published_one_link_model

    return published_one_link_model()


def _design():
    """A pole-placement design on the thesis' one-link model, the tip relation given."""
    from flexid.batch.steps import design_step

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_step(model=_published(), method="pole-placement", tip={"a_p1": 123.4, "a_p2": 0.84})


def _validate_compare():
    """Two closed-loop results whose errors are 8 and 1.25 times the reference's."""
    from flexid.batch.steps import validate_compare_step
    from flexid.validate.closed_loop import ValidationResult

    a = ValidationResult(method="validate.closed_loop", fit={"steady_state_error_m": 1e-3, "max_error_m": 4e-3})
    b = ValidationResult(method="validate.closed_loop", fit={"steady_state_error_m": 8e-3, "max_error_m": 5e-3})
    return validate_compare_step([a, b], labels=["ref", "other"], reference="ref")


def test_design_family_typed_values_match_the_inputs():
    from flexid.results import NoDiagnostics

    tip, pub, des, cmp_ = _tip_relation(), _published(), _design(), _validate_compare()
    assert [tip["a_p1"], tip["a_p2"]] == pytest.approx(TIP, rel=0.01)
    assert pub.stages[0].model.dcgain() == pytest.approx(-170.96, rel=1e-9)  # eq. 6.11, the stage's construction
    assert des.names == ("K1", "K2", "K3", "K4") and 0 < des.fit["max_design_pole_modulus"] < 1
    assert des.settings["controller"]["settings"]["a_p1"] == 123.4
    assert cmp_["other/ref:steady_state_error_m"] == pytest.approx(8.0, rel=1e-12)
    assert cmp_["other/ref:max_error_m"] == pytest.approx(1.25, rel=1e-12)
    for r in (tip, pub.stages[0], des, cmp_):
        assert type(r.diagnostics) is NoDiagnostics and dict(r.diagnostics) == {}


#: case -> (the registered method, its pipeline on a generated input, the result to check in it)
MAKERS = {
    "arx": ("arx", _arx, lambda r: r),
    "arx.series": ("arx.series", _series, lambda r: r),
    "arx.orders": ("arx.orders", _orders, lambda r: r),
    "validate.model": ("validate.model", _validate_model, lambda r: r),
    "ss": ("ss", _ss, lambda r: r),
    "pem": ("pem", _pem, lambda r: r),
    "regress": ("regress", _regress, lambda r: r),
    "regress (stage)": ("regress (stage)", _regress, lambda r: r.stages[0]),
    "frf (stepped sine)": ("frf", _frf, lambda r: r),
    "frf (broadband)": ("frf", _broadband, lambda r: r),
    "stepped_sine": ("stepped_sine", _frf_fit, lambda r: r),
    "friction.rundown": ("friction.rundown", _rundown, lambda r: r),
    "friction.breakaway": ("friction.breakaway", _breakaway, lambda r: r),
    "friction.map": ("friction.map", _friction_map, lambda r: r),
    "spring.static": ("spring.static", _static_springs, lambda r: r),
    "spring.modal": ("spring.modal", _modal_springs, lambda r: r),
    "spring.modes": ("spring.modes", _modes, lambda r: r),
    "spring.compare": ("spring.compare", _spring_compare, lambda r: r),
    "compare": ("compare", _compare, lambda r: r),
    "geometry.circles": ("geometry.circles", _circles, lambda r: r),
    "regress.validation": ("regress.validation", _regress_validation, lambda r: r),
    "tip_relation": ("tip_relation", _tip_relation, lambda r: r),
    "published": ("published", _published, lambda r: r.stages[0]),
    "design": ("design", _design, lambda r: r),
    "validate.compare": ("validate.compare", _validate_compare, lambda r: r),
}
#: typed classes whose pipeline is too slow for the fast suite or needs a plant or a registered
#: regressor model (a designed controller and a closed-loop simulation; the spring fits from
#: a plant's predicted frequencies, from quasi-static records and from a noise regression stage,
#: run in tests/identify/test_springs.py; the SCARA Table 4 and Table 5 runs, closed-loop
#: simulations of seconds each, in tests/control/test_scara.py): their construction and
#: round trip are checked on an empty result
NO_FAST_PIPELINE = {"validate.closed_loop", "spring.stepped_sine", "spring.quasi_static", "spring.noise",
                    "spring.noise (stage)", "validate.dominant_pole_limit", "scara.compare", "scara.sensitivity"}


def test_every_typed_class_has_a_pipeline_case():
    typed = {m for m, c in REGISTERED.items() if c.__name__ not in NOT_YET_TYPED}
    assert typed == {m for m, _, _ in MAKERS.values()} | NO_FAST_PIPELINE


def _stored(r: Result) -> dict:
    d = r.to_dict()
    d.pop("created")
    for s in d.get("stages", ()):
        s.pop("created")
    return d


def _types(cls) -> tuple:
    t = cls.diagnostics_type
    return t if isinstance(t, tuple) else (t,)


@pytest.mark.parametrize("case", sorted(MAKERS))
def test_pipeline_result_is_typed_and_round_trips(case, tmp_path):
    method, make, pick = MAKERS[case]
    cls = REGISTERED[method]
    r = pick(make())
    assert type(r) is cls and type(r.diagnostics) in _types(cls)
    via_dict = cls.from_dict(r.to_dict())
    r.save(tmp_path / "r.h5")
    via_file = load_result(tmp_path / "r.h5", cls=cls)
    for back in (via_dict, via_file):
        assert type(back.diagnostics) is type(r.diagnostics)
        assert back.diagnostics == r.diagnostics
        assert list(back.diagnostics) == list(r.diagnostics)  # the same stored keys, in the same order
        assert _stored(back) == _stored(r)
        assert all(type(a) is type(b) for a, b in zip(back.stages, r.stages))


def test_arx_typed_values_match_the_generator():
    r = _arx()
    d = r.diagnostics
    assert r.dcgain == pytest.approx(DC_GAIN, rel=0.02)  # 2 deg/(N*m)
    assert r.gains.dc_gain == r.dcgain and r.n_a is None  # no double integrator
    assert d.residual_test_level == 0.99 and d.n_rows == 1499 and d.n_parameters_free == 2
    assert d["n_rows"] == d.n_rows and "iv_iterations" not in d and d.iv_iterations is ABSENT
    assert _series().dcgain == pytest.approx(DC_GAIN**2, rel=0.04)
    assert _orders().recommended["nk"] == 1  # the generator's delay (nk = 2 loses two orders of magnitude)
    back = Result.from_dict(r.to_dict())
    assert back.dcgain == r.dcgain and back.gains == r.gains


def test_regress_stage_diagnostics_name_the_rate_and_derivative():
    res = _regress()
    st = res.stages[0]
    assert st.diagnostics.sample_rates_hz == [MOTOR_FS]
    assert st.diagnostics.derivative == "central"
    assert st.how() == "200 Hz, derivative central"
    assert st.diagnostics.rows_removed["samples"] == int(8 * MOTOR_FS)
    assert res.diagnostics.n_stages == 1 and list(res.diagnostics.stage_lines) == ["motor"]
    assert "stage motor" in res.diagnostics  # stored as before: one key per stage
    np.testing.assert_allclose([res["J"], res["B"], res["Fc"]], list(MOTOR.values()), rtol=0.03)


def test_subspace_typed_values_match_the_generator():
    for r in (_ss(), _pem()):
        d = r.diagnostics
        assert d.stable and list(d.per_output) == ["angle"]
        assert d.per_output["angle"].residual_test_level == 0.99 and "stable" in d and "residual_whiteness_p[angle]" in d
        assert r.poles[0].root.real == pytest.approx(0.8, abs=0.01)  # the generator's pole
    assert _pem().diagnostics.n_parameters == len(_pem().names) and _ss().diagnostics.pem_cost is ABSENT


def test_frf_typed_values_match_the_generator():
    from flexid.identify.stepped_sine import BroadbandFrfDiagnostics, SteppedSineFrfDiagnostics

    frf = _frf()
    assert type(frf.diagnostics) is SteppedSineFrfDiagnostics
    assert frf.diagnostics.n_points == len(FREQS) and frf.diagnostics.n_segments == len(FREQS)
    np.testing.assert_allclose(frf.response(), _h_true(FREQS), rtol=0.01)
    bb = _broadband()
    assert type(bb.diagnostics) is BroadbandFrfDiagnostics and bb.diagnostics.n_samples == 1500
    assert bb.diagnostics.resolution_hz == pytest.approx(FS / bb.settings["segment_length"])
    fit = _frf_fit()
    assert fit.diagnostics.domain == "z" and fit.diagnostics.n_points == len(FREQS)
    assert fit.poles[0].root.real == pytest.approx(0.8, abs=0.01)


def test_validate_model_diagnostics_per_output_keys():
    from flexid.validate.model import ModelValidationDiagnostics
    from flexid.results import ResidualDiagnostics

    base = ResidualDiagnostics(residual_whiteness_p=0.5, residuals_white=True)
    d = ModelValidationDiagnostics(per_output={"y1": base, "y2": base})
    assert dict(d) == {"residual_whiteness_p[y1]": 0.5, "residuals_white[y1]": True,
                       "residual_whiteness_p[y2]": 0.5, "residuals_white[y2]": True}
    assert ModelValidationDiagnostics.from_mapping(dict(d), who="t") == d


@pytest.mark.parametrize("method", sorted(m for m, c in REGISTERED.items() if c.__name__ not in NOT_YET_TYPED))
def test_unknown_diagnostics_key_is_refused(method, tmp_path):
    cls = REGISTERED[method]
    with pytest.raises(ValidationError, match=rf"result '{method.split()[0]}' \({cls.__name__}\): unknown "
                                              r"diagnostics 'no_such_key' \(valid for "):
        cls(method=method.split()[0], diagnostics={"no_such_key": 1.0})
    good = cls(method=method.split()[0])
    assert type(good.diagnostics) is _types(cls)[0] and dict(good.diagnostics) == {}
    d = good.to_dict()
    assert cls.from_dict(d).diagnostics == good.diagnostics
    d["diagnostics"] = {"no_such_key": 1.0}
    with pytest.raises(DataFormatError, match=r"from a file: result .*unknown diagnostics 'no_such_key'"):
        cls.from_dict(d, where="from a file")


def test_absent_is_one_falsy_object_across_pickling():
    import pickle

    assert pickle.loads(pickle.dumps(ABSENT)) is ABSENT and not ABSENT and repr(ABSENT) == "ABSENT"


def test_result_class_reads_the_source_tree_when_the_installed_metadata_lacks_a_method(monkeypatch):
    """A class registered in pyproject.toml is found before the package is reinstalled."""
    import importlib.metadata as md

    from flexid.identify.friction import RundownResult
    from flexid.results import result_class
    from flexid.validate.closed_loop import ValidationResult

    monkeypatch.setattr(md, "entry_points", lambda **kw: [])
    assert result_class("friction.rundown") is RundownResult and result_class("no.such.method") is Result
    assert result_class("validate.closed_loop") is ValidationResult  # also the SCARA closed-loop check's class


def test_no_pipeline_builds_a_plain_result():
    """Every result flexid's pipelines build is of a registered class (a plain ``Result(...)``
    holds an untyped mapping); only flexid/results.py itself constructs the base class."""
    import ast
    import re

    bad = []
    for path in sorted((ROOT / "flexid").rglob("*.py")):
        if path.name == "results.py" and path.parent.name == "flexid":
            continue
        text = path.read_text(encoding="utf-8")
        if not re.search(r"(?<![\w.])Result\(", text):
            continue
        for n in ast.walk(ast.parse(text)):
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "Result":
                bad.append(f"{path.relative_to(ROOT)}:{n.lineno}")
    assert not bad, f"plain Result(...) built at {', '.join(bad)}: give the method a registered class"
