"""Joint spring constants: static, quasi-static, stepped-sine and modal data; cross-method table.

* :func:`fit_static_springs` (thesis 9.4.2): ``K = -T/dq`` per joint from load cases with
  the motors clamped; the torque from the load mass, the pose and the geometry
  (:func:`kuka_load_torques`) or given directly (``load_torque<c>`` signals).
* :func:`fit_quasi_static_springs` (thesis 9.4.2): ``dq_j = -(r/K)(dT - Im th_m'' - dT_f)``
  by least squares over the record, relative to the initial point (an intercept), all
  terms through the same zero-phase low-pass so the motor acceleration is not noise.
* :func:`fit_spring_frequencies` (thesis 9.4.2, Table 9.4): spring constants whose
  resonance / anti-resonance frequencies match measured ones, by nonlinear least
  squares; predictions either from the KUKA formulas eq. 9.8-9.10 (``source="analytical"``)
  or generically from the eigenvalues and transmission zeros of
  ``plant.linearize(pose, clamped=...)`` (``source="generic"``).
* :func:`fit_modal_springs` (Farah eq. 4, 2.4.3): diagonal ``K`` fitted to natural
  frequencies at several poses through ``(K - w^2 A(q)) Q = 0``; damping from modal
  damping ratios; the residual at every pose.
* :func:`compare_springs`: the cross-method table like Table 9.5, with intervals and a
  consistency verdict.

Spring constants are named as in the seeds: ``Kj2``, ``Kj3`` (KUKA, thesis) and ``k1``,
``k2`` (SCARA, Farah), in N*m/rad.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from flexid.data import Experiment
from flexid.errors import IdentificationError, NotFoundError, OptionError, refuse_unknown_options
from flexid.identify.options import finite_positive, option, takes_options
from flexid.identify.regression.stages import RegressionStageResult
from flexid.results import Diagnostics, NoDiagnostics, Result, Table, diagnostic, provenance

__all__ = ["fit_static_springs", "kuka_load_torques", "fit_quasi_static_springs", "SpringFrequency",
           "table_9_4_measurements", "frequency_from_result", "predict_frequencies", "fit_spring_frequencies",
           "fit_modal_springs", "farah_table_1", "compare_springs", "fit_noise_springs",
           "modes_from_free_response", "fit_modal_springs_from_data", "SpringResult",
           "SpringFrequencyDiagnostics", "SpringFrequencyResult", "SpringCompareDiagnostics",
           "SpringCompareResult", "SpringNoiseDiagnostics", "SpringNoiseResult"]

_K_UNITS = "N*m/rad"


# ====================================================================== result classes
@dataclass(frozen=True, eq=False, repr=False)
class SpringResult(Result):
    """Result of the spring fits without diagnostics (:class:`~flexid.results.NoDiagnostics`):
    :func:`fit_static_springs` (``"spring.static"``), :func:`fit_quasi_static_springs`
    (``"spring.quasi_static"``), :func:`fit_modal_springs` and :func:`fit_modal_springs_from_data`
    (``"spring.modal"``), :func:`modes_from_free_response` (``"spring.modes"``)."""

    diagnostics_type = NoDiagnostics


@dataclass(frozen=True, repr=False)
class SpringFrequencyDiagnostics(Diagnostics):
    """The diagnostics of :func:`fit_spring_frequencies` (method ``"spring.stepped_sine"``)."""

    condition_number: float = diagnostic("Condition number of the Jacobian of the weighted frequency "
                                         "residuals in the log spring constants, at the solution [1].")


@dataclass(frozen=True, eq=False, repr=False)
class SpringFrequencyResult(Result):
    """Result of :func:`fit_spring_frequencies` (method ``"spring.stepped_sine"``);
    diagnostics a :class:`SpringFrequencyDiagnostics`."""

    diagnostics_type = SpringFrequencyDiagnostics


@dataclass(frozen=True, repr=False)
class SpringCompareDiagnostics(Diagnostics):
    """The diagnostics of :func:`compare_springs` (method ``"spring.compare"``)."""

    verdict: dict = diagnostic("Per spring constant, the verdict of the chi-square test of the methods' "
                               "estimates at the level (consistent / inconsistent with p, or why untested).")


@dataclass(frozen=True, eq=False, repr=False)
class SpringCompareResult(Result):
    """Result of :func:`compare_springs` (method ``"spring.compare"``); diagnostics a
    :class:`SpringCompareDiagnostics`."""

    diagnostics_type = SpringCompareDiagnostics


@dataclass(frozen=True, repr=False)
class SpringNoiseDiagnostics(Diagnostics):
    """The diagnostics of :func:`fit_noise_springs` (method ``"spring.noise"``): the regression
    stage's."""

    condition_number: float = diagnostic("Condition number of the stage's regressor of the unknowns, "
                                         "sigma_max / sigma_min [1].")
    n_samples: int = diagnostic("Rows of the stage's stacked regressor [count].")


@dataclass(frozen=True, eq=False, repr=False)
class SpringNoiseResult(Result):
    """Result of :func:`fit_noise_springs` (method ``"spring.noise"``): the requested spring
    constants of one regression stage (``stages``: that stage, a
    :class:`~flexid.identify.regression.stages.RegressionStageResult`); diagnostics a
    :class:`SpringNoiseDiagnostics`."""

    diagnostics_type = SpringNoiseDiagnostics
    stage_class = RegressionStageResult


def _axis_of(name: str) -> int | None:
    digits = "".join(ch for ch in name if ch.isdigit())
    return int(digits[-1]) if digits else None


# ====================================================================== static
def kuka_load_torques(mass: float, poses: np.ndarray, *, l2: float = 0.9728, l3: float, g: float = 9.81) -> np.ndarray:
    """Torques of a load mass at the end point, thesis 9.4.2 (T_p2, T_p3) [N*m].

    ``T_p2 = g m l3 cos(th_l2 + th_l3) + g m l2 cos(th_l2)``, ``T_p3 = g m l3 cos(th_l2 + th_l3)``.
    The thesis prints ``cos(th_l3)`` in the second term of ``T_p2``; the lever arm of
    link 2 is ``l2 cos(th_l2)`` (the two agree in the thesis' own tests, where link 3 is
    horizontal, ``th_l3 = -th_l2``).

    Parameters
    ----------
    mass : float
        Load mass [kg] (thesis: 96.7).
    poses : ndarray, shape (N, 2)
        ``[th_l2, th_l3]`` per load case [rad].
    l2, l3 : float
        Joint-2-to-joint-3 distance and joint-3-to-load distance [m].

    Returns
    -------
    ndarray, shape (N, 2)
        Gravity torques of the load (negative: downwards); ``K = -T/dq``.
    """
    P = np.atleast_2d(np.asarray(poses, float))
    if P.shape[1] != 2:
        raise OptionError(f"kuka_load_torques: poses must be rows [th_l2, th_l3], got shape {P.shape}")
    c23 = np.cos(P[:, 0] + P[:, 1])
    t3 = g * mass * l3 * c23
    t2 = t3 + g * mass * l2 * np.cos(P[:, 0])
    return np.column_stack([t2, t3])


def fit_static_springs(experiment: Experiment, *, torques: np.ndarray | None = None, torque_sign: float = 1.0,
                       deflections: Sequence[str] | None = None, reference: int | None = None,
                       **kwargs: Any) -> Result:
    """Spring constants from static load cases, ``K = -T/dq`` (thesis 9.4.2).

    Parameters
    ----------
    experiment : Experiment
        ``kind = "static"``: one row per load case, deflection signals (``q_j<axis>``, or
        every signal of quantity ``"deflection"``) and, unless ``torques`` is given,
        ``load_torque<c>`` signals (external torque applied on the joint, positive in
        the joint's direction, so ``K = +dT/dq``).
    torques : ndarray, shape (N, n_joints), optional
        Load torques per case instead of the signals, e.g. :func:`kuka_load_torques`
        (gravity torques: pass ``torque_sign=-1`` for the thesis' ``K = -T/dq``).
    torque_sign : float
        +1: ``K = dT/dq`` (applied torque); -1: ``K = -dT/dq`` (the load's gravity torque).
    reference : int, optional
        Row of the unloaded case (default: the row with the smallest load, else the first).

    Returns
    -------
    Result
        ``method = "spring.static"``, params ``Kj<axis>`` [N*m/rad]; K per joint is the
        least-squares slope through the unloaded case over all load cases, stderr from
        its residual (None with a single loaded case).
    """
    refuse_unknown_options("fit_static_springs", kwargs, fit_static_springs)
    e = experiment
    defl = list(deflections) if deflections is not None else \
        [s.name for s in e.signals.values() if s.quantity == "deflection"]
    if not defl:
        raise IdentificationError(f"fit_static_springs: experiment '{e.name}' has no deflection signals "
                                  f"(has: {', '.join(e.signals)}); name them with deflections=")
    Q = np.column_stack([np.asarray(e[d], float) for d in defl])
    if torques is None:
        tn = [f"load_torque{c + 1}" for c in range(len(defl))]
        miss = [t for t in tn if t not in e]
        if miss:
            raise IdentificationError(f"fit_static_springs: experiment '{e.name}' has no {', '.join(miss)} "
                                      f"(has: {', '.join(e.signals)}); pass torques=")
        T = np.column_stack([np.asarray(e[t], float) for t in tn])
    else:
        T = np.atleast_2d(np.asarray(torques, float))
        if T.shape != Q.shape:
            raise OptionError(f"fit_static_springs: torques shape {T.shape} does not match {Q.shape[0]} load cases x "
                              f"{Q.shape[1]} deflections ({', '.join(defl)})")
    n = Q.shape[0]
    if n < 2:
        raise IdentificationError(f"fit_static_springs: {n} load case(s); need an unloaded and a loaded case")
    ref = int(np.argmin(np.sum(np.abs(T), axis=1))) if reference is None else int(reference)
    if not 0 <= ref < n:
        raise OptionError(f"fit_static_springs: reference row must be in [0, {n}), got {reference}")
    dQ = np.delete(Q - Q[ref], ref, axis=0)
    dT = np.delete(T - T[ref], ref, axis=0) * float(torque_sign)
    names, vals, ses, rows = [], [], [], []
    for c, d in enumerate(defl):
        x, y = dQ[:, c], dT[:, c]
        sxx = float(x @ x)
        if sxx == 0:
            raise IdentificationError(f"fit_static_springs: deflection '{d}' does not change between load cases")
        K = float(x @ y) / sxx
        r = y - K * x
        se = math.sqrt(float(r @ r) / (len(x) - 1) / sxx) if len(x) > 1 else None
        if not K > 0:
            raise IdentificationError(f"fit_static_springs: K for '{d}' is {K:.4g} N*m/rad (<= 0); check torque_sign "
                                      f"(+1 applied torque, -1 gravity torque of the load)")
        ax = e.signal(d).axis or _axis_of(d)
        names.append(f"Kj{ax}" if ax is not None else f"K_{d}")
        vals.append(K)
        ses.append(np.nan if se is None else se)
        for k in range(len(x)):
            rows.append((d, k, float(x[k]), float(y[k]), float(y[k] / x[k]) if x[k] else None))
    return SpringResult(method="spring.static", names=tuple(names), values=vals, units=(_K_UNITS,) * len(names),
                  stderr=ses, settings={"experiment": e.name, "reference_row": ref, "torque_sign": torque_sign,
                                        "deflections": defl}, inputs=provenance(e),
                  tables={"load_cases": Table(("deflection", "case", "dq_rad", "dT_Nm", "K_Nm_per_rad"), rows)})


# ====================================================================== quasi-static
@dataclass(frozen=True)
class QuasiStaticSpringOptions:
    """The options of :func:`fit_quasi_static_springs`: its signature and the
    ``spring.quasi_static`` batch step derive from them, ``flexid spring quasi-static`` is
    checked against them (``friction`` is on by default: the CLI spells ``--no-friction``)."""

    axes: tuple[int, ...] | None = option(None, "Axis to fit (repeat; default: every axis with torque<i>, "
                                                "theta_m<i> and q_j<i>).",
                                          rule="axis numbers >= 1",
                                          check=lambda v: all(isinstance(i, int) and not isinstance(i, bool)
                                                              and i >= 1 for i in v))
    cutoff_hz: float = option(5.0, "Zero-phase low-pass on every term [Hz].", units="Hz",
                              rule="a finite frequency > 0 Hz", check=finite_positive)
    friction: bool = option(True, "Include the known motor friction (the thesis formula leaves it out).",
                            negated="Leave the motor friction out (thesis formula).")
    min_speed: float | None = option(None, "Motor speed [rad/s] below which samples are dropped with friction "
                                           "(default: 2 % of the peak speed).",
                                     units="rad/s", rule="a finite speed > 0 rad/s", check=finite_positive)
    all_axes: bool = option(False, "Also use the axes an experiment did not excite (its 'excited' attribute).")


@takes_options(QuasiStaticSpringOptions)
def fit_quasi_static_springs(experiments: Experiment | Sequence[Experiment], *, known: Mapping[str, float],
                             options: QuasiStaticSpringOptions) -> Result:
    """Spring constants from the motor equation, ``dq_j = -(r/K)(dT - Im th_m'' - dT_f)`` (thesis 9.4.2).

    For axis ``i`` the signals ``torque<i>``, ``theta_m<i>`` and ``q_j<i>`` are used.
    Every term goes through the same zero-phase Butterworth low-pass (``cutoff_hz``) so
    that the motor acceleration (central differences) is not dominated by encoder
    noise; the relation is exact at every frequency, so the filter does not bias it.
    Variations from the initial point are taken by an intercept in the regression
    (encoder offsets cancel).

    Parameters
    ----------
    known : mapping
        ``r<i>`` (gear ratio), ``Im<i>`` [kg*m^2] and, with ``friction``, ``Cm<i>``
        [N*m*s/rad], ``Fm<i>`` [N*m], e.g. from the plant parameters or earlier results.
    axes : sequence of int, optional
        Default: every axis with the three signals in the experiments.
    cutoff_hz : float
        Low-pass corner [Hz] (2nd-order Butterworth, zero phase).
    friction : bool
        Include the known motor friction (the thesis formula leaves it out). Samples
        with ``|th_m'| < min_speed`` (default 2 % of the peak speed) are dropped, since
        the Coulomb torque at rest is unknown (stiction).
    min_speed : float, optional
        [rad/s]; see ``friction``.
    all_axes : bool
        Also use the axes an experiment did not excite (its ``excited`` attribute); off
        by default: there the torque varies little and stiction biases K by several %.

    Returns
    -------
    Result
        ``method = "spring.quasi_static"``, params ``Kj<i>`` [N*m/rad].
    """
    axes, cutoff_hz, friction, min_speed, all_axes = (options.axes, options.cutoff_hz, options.friction,
                                                      options.min_speed, options.all_axes)
    from flexid.signals import butterworth, central_difference

    exps = [experiments] if isinstance(experiments, Experiment) else list(experiments)
    if not exps:
        raise OptionError("fit_quasi_static_springs: no experiment given")
    if axes is None:
        axes = sorted({i for e in exps for i in range(1, 10)
                       if all(f"{s}{i}" in e for s in ("torque", "theta_m", "q_j"))})
    if not axes:
        raise IdentificationError("fit_quasi_static_springs: no axis with signals torque<i>, theta_m<i> and q_j<i>")
    need = [f"{p}{i}" for i in axes for p in (("r", "Im", "Cm", "Fm") if friction else ("r", "Im"))]
    miss = [n for n in need if n not in known]
    if miss:
        raise OptionError(f"fit_quasi_static_springs: known values missing: {', '.join(miss)} (given: "
                          f"{', '.join(known)})")
    names, vals, ses, rows = [], [], [], []
    for i in axes:
        X, Y = [], []
        for e in exps:
            sig = [f"torque{i}", f"theta_m{i}", f"q_j{i}"]
            if not all(s in e for s in sig):
                continue
            if e.excited and sig[0] not in e.excited and not all_axes:
                continue  # the thesis uses each excitation for its own axis only
            fs = e.sample_rate
            filt = butterworth(2, cutoff_hz, fs)
            T = filt.apply(np.asarray(e[sig[0]], float), zero_phase=True)
            th = np.asarray(e[sig[1]], float)
            qj = filt.apply(np.asarray(e[sig[2]], float), zero_phase=True)
            thf = filt.apply(th, zero_phase=True)
            v = central_difference(thf, fs, order=1)
            a = central_difference(thf, fs, order=2)
            Teff = T - known[f"Im{i}"] * a
            keep = np.ones(len(T), bool)
            if friction:
                vmin = min_speed if min_speed is not None else 0.02 * float(np.max(np.abs(v)))
                keep = np.abs(v) >= vmin
                Teff = Teff - known[f"Cm{i}"] * v - known[f"Fm{i}"] * np.sign(v)
            edge = max(3, int(fs / cutoff_hz))
            keep[:edge] = False
            keep[-edge:] = False
            # dq_j = -(r/K) dTeff  <=>  dTeff = -(K/r) dq_j: regress Teff on [-q_j/r, 1]
            X.append(np.column_stack([-qj[keep] / known[f"r{i}"], np.ones(int(keep.sum()))]))
            Y.append(Teff[keep])
        if not X:
            continue
        # one intercept per experiment
        nexp = len(X)
        cols = []
        for k, x in enumerate(X):
            blk = np.zeros((len(x), 1 + nexp))
            blk[:, 0] = x[:, 0]
            blk[:, 1 + k] = 1.0
            cols.append(blk)
        A = np.vstack(cols)
        y = np.concatenate(Y)
        if A.shape[0] <= A.shape[1]:
            raise IdentificationError(f"fit_quasi_static_springs: axis {i}: {A.shape[0]} usable samples")
        th_, *_ = np.linalg.lstsq(A, y, rcond=None)
        r = y - A @ th_
        s2 = float(r @ r) / (len(y) - A.shape[1])
        cov = s2 * np.linalg.inv(A.T @ A)
        K = float(th_[0])
        if not K > 0:
            raise IdentificationError(f"fit_quasi_static_springs: axis {i}: K = {K:.4g} N*m/rad (<= 0)")
        names.append(f"Kj{i}")
        vals.append(K)
        ses.append(math.sqrt(cov[0, 0]))
        rows.append((f"Kj{i}", int(len(y)), math.sqrt(s2)))
    if not names:
        raise IdentificationError("fit_quasi_static_springs: no experiment has the signals of the requested axes")
    return SpringResult(method="spring.quasi_static", names=tuple(names), values=vals, units=(_K_UNITS,) * len(names),
                  stderr=ses, settings={"cutoff_hz": cutoff_hz, "friction": friction, "known": dict(known),
                                        "all_axes": all_axes,
                                        "experiments": [e.name for e in exps]}, inputs=provenance(exps),
                  tables={"fit": Table(("parameter", "n_samples", "rms_residual_Nm"), rows)})


# ====================================================================== frequencies
@dataclass(frozen=True)
class SpringFrequency:
    """One measured resonance or anti-resonance.

    Attributes
    ----------
    freq_hz : float
        Measured frequency [Hz].
    stderr_hz : float or None
        Its standard error [Hz] (None: equal weights, scale from the residual).
    kind : {"resonance", "antiresonance"}
    input, output : str or None
        Transfer function (plant input and coordinate) for anti-resonances; the
        resonances of a linear model do not depend on them.
    clamped : tuple of str
        Coordinates held by brakes during the experiment.
    index : int
        0 = first (lowest) flexible mode / zero above ``min_hz``.
    formula : str or None
        Key of the plant's :meth:`~flexid.plants.Plant.resonance_formulas` for
        ``source="analytical"`` (KUKA eq. 9.8-9.10: ``"wz"``, ``"wp3"``, ``"wp2"`` or ``"wl"``).
    label : str
    """

    freq_hz: float
    stderr_hz: float | None = None
    kind: str = "resonance"
    input: str | None = None
    output: str | None = None
    clamped: tuple[str, ...] = ()
    index: int = 0
    formula: str | None = None
    label: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "clamped", tuple(self.clamped))
        if self.kind not in ("resonance", "antiresonance"):
            raise OptionError(f"SpringFrequency: kind must be 'resonance' or 'antiresonance', got {self.kind!r}")
        if not (self.freq_hz > 0 and math.isfinite(self.freq_hz)):
            raise OptionError(f"SpringFrequency: freq_hz must be > 0, got {self.freq_hz}")
        if self.stderr_hz is not None and not self.stderr_hz > 0:
            raise OptionError(f"SpringFrequency: stderr_hz must be > 0, got {self.stderr_hz}")
        if self.kind == "antiresonance" and self.formula is None and (self.input is None or self.output is None):
            raise OptionError(f"SpringFrequency '{self.label}': an anti-resonance needs input and output")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "SpringFrequency":
        fields = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(d) - fields)
        if bad:
            raise OptionError(f"SpringFrequency: unknown key(s) {bad} (has: {', '.join(sorted(fields))})")
        return cls(**{k: (tuple(v) if k == "clamped" else v) for k, v in d.items()})

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def table_9_4_measurements(stderr_hz: float = 0.1) -> list[SpringFrequency]:
    """Thesis Table 9.4 (28 deg / -28 deg) as measurements, with the experiment's clamps.

    The printed frequencies carry one decimal; ``stderr_hz`` (default 0.1 Hz) is an
    assumed reading uncertainty. The motor-2 resonance (6.5 Hz) is printed *below* its
    anti-resonance (6.7 Hz), which no parameter set of eq. 9.2-9.5 allows.
    """
    s = stderr_hz
    return [
        SpringFrequency(6.7, s, "antiresonance", "torque2", "theta_m2", ("theta_m3",), 0, "wz",
                        "T2 -> theta_m2 anti-resonance (omega_z)"),
        SpringFrequency(6.5, s, "resonance", None, None, ("theta_m3",), 0, "wp2", "T2 -> q_j2 resonance"),
        SpringFrequency(8.4, s, "antiresonance", "torque2", "theta_l2", ("theta_m3",), 0, "wl",
                        "theta_l3 / theta_l2 anti-resonance (omega_t = omega_l)"),
        SpringFrequency(6.6, s, "antiresonance", "torque3", "theta_m3", ("theta_m2",), 0, "wz",
                        "T3 -> theta_m3 anti-resonance (omega_z)"),
        SpringFrequency(8.0, s, "resonance", None, None, ("theta_m2",), 0, "wp3", "T3 -> theta_m3 resonance (omega_p)"),
        SpringFrequency(7.9, s, "resonance", None, None, ("theta_m2",), 0, "wp3", "T3 -> q_j3 resonance (omega_p)"),
    ]


def frequency_from_result(result: Result, *, kind: str = "resonance", index: int = 0, min_hz: float = 0.5,
                          **fields: Any) -> SpringFrequency:
    """A measurement from a stepped-sine result's poles (``kind="resonance"``) or zeros.

    ``index`` counts the complex modes above ``min_hz`` from the lowest; ``fields``
    (``input``, ``output``, ``clamped``, ``formula``, ``label``) describe the experiment.
    The standard error is the mode's propagated ``freq_hz_stderr``.
    """
    modes = result.poles if kind == "resonance" else result.zeros
    cand = sorted((m for m in modes if m.freq_hz > min_hz and m.damping < 1.0), key=lambda m: m.freq_hz)
    if len(cand) <= index:
        raise IdentificationError(f"frequency_from_result: result '{result.name}' has {len(cand)} complex "
                                  f"{'poles' if kind == 'resonance' else 'zeros'} above {min_hz} Hz; "
                                  f"index {index} asked")
    m = cand[index]
    return SpringFrequency(float(m.freq_hz), m.freq_hz_stderr, kind, index=0,
                           label=fields.pop("label", f"{result.name} {kind} {index}"), **fields)


def _real_sqrt_hz(lam: np.ndarray, who: str, allow_zero: float) -> np.ndarray:
    lam = np.asarray(lam)
    scale = max(float(np.max(np.abs(lam))), 1e-300)
    if np.any(np.abs(lam.imag) > 1e-7 * scale):
        bad = lam[np.abs(lam.imag) > 1e-7 * scale]
        raise IdentificationError(f"{who}: eigen-solution is complex ({bad[:2].tolist()} rad^2/s^2); the "
                                  f"stiffness/mass model is not symmetric positive (check the parameters)")
    lr = lam.real
    if np.any(lr < -allow_zero * scale):
        raise IdentificationError(f"{who}: eigen-solution is negative ({lr[lr < 0][:2].tolist()} rad^2/s^2): "
                                  f"the linearised model is unstable at this pose with these spring constants")
    return np.sqrt(np.clip(lr, 0, None)) / (2 * math.pi)


def _generic_predict(plant, m: SpringFrequency, pose, min_hz: float) -> float:
    lin = plant.linearize(pose, clamped=m.clamped)
    nf = lin.A.shape[0] // 2
    MK = -lin.A[nf:, :nf]
    who = f"predict_frequencies: {m.label or m.kind}"
    if m.kind == "resonance":
        f = np.sort(_real_sqrt_hz(np.linalg.eigvals(MK), who, 1e-9))
    else:
        import scipy.linalg

        names = list(lin.states[:nf])
        if m.output not in names:
            raise NotFoundError(f"{who}: output '{m.output}' is not a free coordinate (free: {', '.join(names)})")
        j = plant.inputs.index(m.input) if m.input in plant.inputs else None
        if j is None:
            raise NotFoundError(f"{who}: plant '{plant.name}' has no input '{m.input}' (has: {', '.join(plant.inputs)})")
        b = lin.B[nf:, j]
        c = np.zeros(nf)
        c[names.index(m.output)] = 1.0
        # zeros of the undamped mechanical system: [[M^-1K, M^-1 b], [c, 0]] v = lam [[I, 0], [0, 0]] v
        Aa = np.block([[MK, b[:, None]], [c[None, :], np.zeros((1, 1))]])
        Ee = np.zeros((nf + 1, nf + 1))
        Ee[:nf, :nf] = np.eye(nf)
        lam = scipy.linalg.eigvals(Aa, Ee)
        lam = lam[np.isfinite(lam)]
        f = np.sort(_real_sqrt_hz(lam, who, 1e-9))
    f = f[f > min_hz]
    if len(f) <= m.index:
        raise IdentificationError(f"{who}: the model has {len(f)} {m.kind}s above {min_hz} Hz; index {m.index} asked")
    return float(f[m.index])


def _analytical_predict(plant, m: SpringFrequency, pose) -> float:
    fn = plant.resonance_formulas()
    if m.formula not in fn:
        raise OptionError(f"predict_frequencies: measurement '{m.label}' needs formula in {sorted(fn)} for "
                          "source='analytical', "
                          f"got {m.formula!r}")
    try:
        return float(fn[m.formula](pose))
    except ValueError:
        raise IdentificationError(f"predict_frequencies: the analytical formula '{m.formula}' ({plant.reference}) "
                                  "gives a complex "
                                  f"or negative omega^2 for '{m.label}' with {plant.params}") from None


def predict_frequencies(plant, measurements: Sequence[SpringFrequency], *, pose: Sequence[float] | None = None,
                        source: str = "generic", min_hz: float = 0.5) -> np.ndarray:
    """Model frequencies [Hz] matching each measurement (see :func:`fit_spring_frequencies`)."""
    if source not in ("generic", "analytical"):
        raise OptionError(f"predict_frequencies: source must be 'generic' or 'analytical', got {source!r}")
    if source == "analytical":
        if not plant.resonance_formulas():
            from flexid.plants import Plant, plant_entries

            have = [e.name for e in plant_entries() if e.cls.resonance_formulas is not Plant.resonance_formulas]
            raise OptionError("predict_frequencies: source='analytical' needs a plant with analytical resonance "
                              "formulas "
                              f"(has: {', '.join(have) or 'none'}), not '{plant.name}'; use source='generic'")
        return np.array([_analytical_predict(plant, m, pose) for m in measurements])
    return np.array([_generic_predict(plant, m, pose, min_hz) for m in measurements])


def fit_spring_frequencies(plant, measurements: Sequence[SpringFrequency], *, params: Sequence[str] = ("Kj2", "Kj3"),
                           pose: Sequence[float] | None = None, source: str = "generic", min_hz: float = 0.5,
                           start: Mapping[str, float] | None = None, **kwargs: Any) -> Result:
    """Spring constants whose resonances/anti-resonances match the measured ones (NLS).

    Minimises ``sum(((f_model(K) - f_meas) / stderr)^2)`` over ``params`` (fields of the
    plant's parameter dataclass), with ``K = exp(x)`` so they stay positive. The
    covariance is ``(J^T W J)^-1`` (with measured stderrs; scaled by the residual variance
    when none are given) and is propagated to every predicted frequency.

    Parameters
    ----------
    plant : Plant
        Every other parameter is taken as known (the rigid-body values).
    measurements : sequence of SpringFrequency
        E.g. :func:`table_9_4_measurements`, or :func:`frequency_from_result` on
        stepped-sine results.
    source : {"generic", "analytical"}
        ``"generic"``: eigenvalues / transmission zeros of ``plant.linearize(pose,
        clamped=m.clamped)``; ``"analytical"``: eq. 9.8-9.10 (KUKA).

    Raises
    ------
    IdentificationError
        Fewer measurements than unknowns; an eigen-solution that is complex or negative.
    """
    refuse_unknown_options("fit_spring_frequencies", kwargs, fit_spring_frequencies)
    from scipy.optimize import least_squares

    meas = [m if isinstance(m, SpringFrequency) else SpringFrequency.from_dict(m) for m in measurements]
    params = list(params)
    if len(meas) < len(params):
        raise IdentificationError(f"fit_spring_frequencies: {len(meas)} measured frequencies for {len(params)} "
                                  "unknowns "
                                  f"({', '.join(params)}); need at least as many frequencies as spring constants")
    fields = {f.name for f in dataclasses.fields(plant.params)}
    bad = [p for p in params if p not in fields]
    if bad:
        raise OptionError(f"fit_spring_frequencies: plant '{plant.name}' has no parameter(s) {bad}")
    f_meas = np.array([m.freq_hz for m in meas])
    have_se = all(m.stderr_hz is not None for m in meas)
    w = np.array([1.0 / m.stderr_hz for m in meas]) if have_se else np.ones(len(meas)) / np.maximum(f_meas, 1e-9)
    x0 = np.log([float((start or {}).get(p, getattr(plant.params, p))) for p in params])
    pose_v = None if pose is None else list(pose)

    def make(x):
        return type(plant)(dataclasses.replace(plant.params, **{p: float(np.exp(v)) for p, v in zip(params, x)}))

    def resid(x):
        return (predict_frequencies(make(x), meas, pose=pose_v, source=source, min_hz=min_hz) - f_meas) * w

    sol = least_squares(resid, x0, method="lm", xtol=1e-12, ftol=1e-12, diff_step=1e-6)
    x = sol.x
    K = np.exp(x)
    J = sol.jac
    dof = len(meas) - len(params)
    chi2 = float(sol.fun @ sol.fun)
    try:
        covx = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        raise IdentificationError(f"fit_spring_frequencies: the frequencies do not determine {', '.join(params)} "
                                  f"(singular Jacobian)") from None
    warnings = []
    if not have_se:
        covx = covx * (chi2 / dof if dof > 0 else np.nan)
        if dof == 0:
            warnings.append("as many frequencies as unknowns and no measurement stderr: no uncertainty available")
    cov = covx * np.outer(K, K)
    final = make(x)
    f_fit = predict_frequencies(final, meas, pose=pose_v, source=source, min_hz=min_hz)
    # propagate to the predicted frequencies
    Jf = J / w[:, None]
    f_se = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", Jf, covx, Jf), 0, None))
    rows = [(m.label or f"{m.kind} {k}", m.kind, m.freq_hz, m.stderr_hz, float(ff), float(fse), float(ff - m.freq_hz),
             float((ff - m.freq_hz) / m.stderr_hz) if m.stderr_hz else None)
            for k, (m, ff, fse) in enumerate(zip(meas, f_fit, f_se))]
    fit = {"chi2": chi2, "dof": dof, "rms_residual_hz": float(np.sqrt(np.mean((f_fit - f_meas) ** 2)))}
    if have_se and dof > 0:
        from scipy.stats import chi2 as chi2d

        p = float(chi2d.sf(chi2, dof))
        fit["chi2_p_value"] = p
        if p < 0.01:
            worst = rows[int(np.argmax(np.abs(f_fit - f_meas) * w))]
            warnings.append(f"the model does not reproduce the measured frequencies within their errors "
                            f"(chi2 = {chi2:.3g} for {dof} dof, p = {p:.2g}); worst: {worst[0]} "
                            f"{worst[2]:.4g} Hz measured, {worst[4]:.4g} Hz fitted")
    if not sol.success:
        warnings.append(f"NLS did not converge: {sol.message}")
    cols = ("measurement", "kind", "measured_hz", "measured_stderr_hz", "fitted_hz", "fitted_stderr_hz",
            "residual_hz", "residual_sigma")
    return SpringFrequencyResult(method="spring.stepped_sine", names=tuple(params), values=K, units=(_K_UNITS,) * len(params),
                  covariance=cov, settings={"source": source, "pose": pose_v, "plant": plant.name,
                                            "measurements": [m.to_dict() for m in meas], "min_hz": min_hz},
                  fit=fit, diagnostics=SpringFrequencyDiagnostics(condition_number=float(np.linalg.cond(J))), warnings=tuple(warnings),
                  tables={"frequencies": Table(cols, rows)})


# ====================================================================== modal (Farah)
#: Farah Table 1 as ``(q2 [deg], (f1, f2) [Hz])``; damping ratios at q2 = 0: (0.0951, 0.0218).
def farah_table_1() -> tuple[dict[float, tuple[float, float]], tuple[float, float]]:
    """Farah Table 1: ``({q2_deg: (f1_hz, f2_hz)}, (zeta1, zeta2) at q2 = 0)``."""
    from flexid.plants.scara_s600 import TABLE_1

    return {q: f for q, (f, _) in TABLE_1.items()}, TABLE_1[0.0][1]


def _exact_diagonal_k(A: np.ndarray, f: np.ndarray) -> list[np.ndarray]:
    """The (up to two) positive diagonal ``K`` of a 2x2 ``A`` with natural frequencies ``f`` exactly.

    ``l1 l2 = k1 k2 / det A`` and ``l1 + l2 = (k1 A22 + k2 A11) / det A`` (``l = w^2``): a
    quadratic in ``k1``; a negative discriminant (complex) or a non-positive root gives none.
    """
    if A.shape != (2, 2) or f.size != 2:
        return []
    lam = (2 * math.pi * f) ** 2
    d = float(np.linalg.det(A))
    P, S = float(lam[0] * lam[1]) * d, float(lam.sum()) * d
    # k1 A22 + (P / k1) A11 = S  ->  A22 k1^2 - S k1 + P A11 = 0
    disc = S * S - 4 * A[1, 1] * P * A[0, 0]
    if disc < 0:
        return []
    out = []
    for sgn in (1, -1):
        k1 = (S + sgn * math.sqrt(disc)) / (2 * A[1, 1])
        if k1 > 0 and P / k1 > 0:
            out.append(np.array([k1, P / k1]))
    return out


def _modal_freqs(k: np.ndarray, A: np.ndarray, who: str) -> np.ndarray:
    lam = np.linalg.eigvals(np.linalg.solve(A, np.diag(k)))
    return np.sort(_real_sqrt_hz(lam, who, 0.0))


def fit_modal_springs(frequencies: Mapping[float, Sequence[float]], *, mass_matrix: Callable[[float], np.ndarray],
                      stderr_hz: float | Mapping[float, Sequence[float]] | None = None,
                      zeta: Sequence[float] | None = None, zeta_pose: float = 0.0,
                      start: Sequence[float] | None = None, names: Sequence[str] = ("k1", "k2"),
                      reference_k: Sequence[float] | None = None, **kwargs: Any) -> Result:
    """Diagonal joint stiffness from natural frequencies at several poses, Farah eq. 4.

    Solves ``det(K - w^2 A(q)) = 0`` for ``K = diag(k)`` by nonlinear least squares on
    the frequencies of every pose. Damping (Farah 2.4.3, ``C = 2 zeta sqrt(K A)``) is
    computed at ``zeta_pose`` as: mass-normalised modes ``Phi`` (``Phi^T A Phi = I``),
    modal damping ``diag(2 zeta_i w_i)``, back-transformed ``Phi^-T diag(.) Phi^-1``,
    diagonal kept (``c1``, ``c2``); the per-joint reading ``2 zeta_i sqrt(k_i A_ii)`` is
    listed for comparison.

    Parameters
    ----------
    frequencies : mapping of float to sequence of float
        ``{q2 [deg]: (f1, f2) [Hz]}`` (ascending per pose).
    mass_matrix : callable
        ``A(q2 [rad])``, shape (n, n) [kg*m^2] (e.g. ``ScaraS600.link_mass_matrix``).
    stderr_hz : float or mapping, optional
        Measurement errors (one value for all, or per pose); None: from the residual.
    zeta : sequence of float, optional
        Modal damping ratios at ``zeta_pose`` [deg] for the damping coefficients.
    reference_k : sequence of float, optional
        A published stiffness (e.g. Farah Table 2, ``(124743, 12062)``): table
        ``reference_k`` gives its frequencies at every pose, and the damping table its
        damping coefficients (with Table 2 and Table 1's ratios: 57.88 / 13.00 against
        the published c1 = 57.484, c2 = 12.983).

    Returns
    -------
    Result
        ``method = "spring.modal"``, params ``k1``, ``k2`` [N*m/rad] (and ``c1``, ``c2``
        [N*m*s/rad] with ``zeta``); table ``poses`` with measured / fitted frequencies
        and residual per pose; table ``damping`` with both readings.
    """
    refuse_unknown_options("fit_modal_springs", kwargs, fit_modal_springs)
    from scipy.optimize import least_squares

    poses = sorted(float(q) for q in frequencies)
    if not poses:
        raise OptionError("fit_modal_springs: no pose given")
    A_of = {q: np.asarray(mass_matrix(math.radians(q)), float) for q in poses}
    n = A_of[poses[0]].shape[0]
    if len(names) != n:
        raise OptionError(f"fit_modal_springs: {len(names)} names for a {n}x{n} mass matrix")
    f_meas = np.concatenate([np.asarray(frequencies[q] if q in frequencies else frequencies[int(q)], float)
                             for q in poses])
    if len(f_meas) != n * len(poses):
        raise OptionError(f"fit_modal_springs: every pose needs {n} frequencies")
    if len(f_meas) < n:
        raise IdentificationError(f"fit_modal_springs: {len(f_meas)} frequencies for {n} unknowns")
    if stderr_hz is None:
        se = None
    elif isinstance(stderr_hz, Mapping):
        se = np.concatenate([np.asarray(stderr_hz[q], float) for q in poses])
    else:
        se = np.full(len(f_meas), float(stderr_hz))
    w = 1.0 / se if se is not None else 1.0 / f_meas
    def pred(x):
        return np.concatenate([_modal_freqs(np.exp(x), A_of[q], f"spring modal (q2 = {q:g} deg)") for q in poses])

    starts = [np.asarray(start, float)] if start is not None else \
        [k0 for q in poses for k0 in _exact_diagonal_k(A_of[q], np.asarray(frequencies[q], float))]
    if not starts:
        raise IdentificationError(f"fit_modal_springs: the eigen-solution for a diagonal K is complex or negative at "
                                  f"every pose ({', '.join(f'{q:g}' for q in poses)} deg): no positive diagonal "
                                  f"K gives the measured frequency pairs with these mass matrices")
    sol = None
    for k0 in starts:
        s_ = least_squares(lambda x: (pred(x) - f_meas) * w, np.log(k0), method="lm", xtol=1e-13, ftol=1e-13)
        if sol is None or s_.cost < sol.cost:
            sol = s_
    k = np.exp(sol.x)
    J = sol.jac
    dof = len(f_meas) - n
    chi2 = float(sol.fun @ sol.fun)
    covx = np.linalg.inv(J.T @ J)
    warnings = []
    if se is None:
        covx = covx * (chi2 / dof if dof > 0 else np.nan)
    cov = covx * np.outer(k, k)
    f_fit = pred(sol.x)
    f_se = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", J / w[:, None], covx, J / w[:, None]), 0, None))
    rows = []
    for pi, q in enumerate(poses):
        for mi in range(n):
            i = pi * n + mi
            rows.append((q, mi + 1, float(f_meas[i]), None if se is None else float(se[i]), float(f_fit[i]),
                         float(f_se[i]), float(f_fit[i] - f_meas[i]), float(100 * (f_fit[i] / f_meas[i] - 1))))
    fit = {"chi2": chi2, "dof": dof, "rms_residual_hz": float(np.sqrt(np.mean((f_fit - f_meas) ** 2))),
           "max_abs_residual_pct": float(np.max(np.abs(f_fit / f_meas - 1)) * 100)}
    if se is not None and dof > 0:
        from scipy.stats import chi2 as chi2d

        fit["chi2_p_value"] = float(chi2d.sf(chi2, dof))
    worst = max(rows, key=lambda r: abs(r[7]))
    if abs(worst[7]) > 5:
        warnings.append(f"the {n}-DOF model does not reproduce every pose: mode {worst[1]} at q2 = {worst[0]:g} deg "
                        f"is {worst[4]:.4g} Hz fitted against {worst[2]:.4g} Hz measured ({worst[7]:+.1f} %)")
    names_all, vals, units = list(names), list(k), [_K_UNITS] * n
    tables = {"poses": Table(("q2_deg", "mode", "measured_hz", "measured_stderr_hz", "fitted_hz", "fitted_stderr_hz",
                              "residual_hz", "residual_pct"), rows)}
    cov_all = cov
    if zeta is not None:
        z = np.asarray(zeta, float)
        if z.shape != (n,):
            raise OptionError(f"fit_modal_springs: zeta needs {n} damping ratios, got {z.tolist()}")
        Az = np.asarray(mass_matrix(math.radians(zeta_pose)), float)

        def damping(kk):
            from flexid.plants.scara_s600 import modal_damping

            return np.diag(modal_damping(np.diag(kk), Az, z)).copy()

        c = damping(k)
        # delta method through k
        Jc = np.zeros((n, n))
        for j in range(n):
            h = 1e-6 * k[j]
            kp = k.copy()
            kp[j] += h
            km = k.copy()
            km[j] -= h
            Jc[:, j] = (damping(kp) - damping(km)) / (2 * h)
        ccov = Jc @ cov @ Jc.T
        cross = cov @ Jc.T
        cov_all = np.block([[cov, cross], [cross.T, ccov]])
        names_all += [f"c{i + 1}" for i in range(n)]
        vals += list(c)
        units += ["N*m*s/rad"] * n
        per_joint = 2 * z * np.sqrt(k * np.diag(Az))
        tables["damping"] = Table(("joint", "zeta", "c_modal_diagonal_Nms_rad", "c_per_joint_Nms_rad"),
                                  [(i + 1, float(z[i]), float(c[i]), float(per_joint[i])) for i in range(n)])
    if reference_k is not None:
        kr = np.asarray(reference_k, float)
        if kr.shape != (n,):
            raise OptionError(f"fit_modal_springs: reference_k needs {n} values, got {kr.tolist()}")
        fr = pred(np.log(kr))
        rrows = [(poses[i // n], i % n + 1, float(f_meas[i]), float(fr[i]), float(100 * (fr[i] / f_meas[i] - 1)))
                 for i in range(len(f_meas))]
        tables["reference_k"] = Table(("q2_deg", "mode", "measured_hz", "reference_k_hz", "residual_pct"), rrows)
        if zeta is not None:
            cr = damping(kr)
            tables["damping"] = Table(tables["damping"].columns + ("c_modal_diagonal_reference_k_Nms_rad",),
                                      [r_ + (float(cr[i]),) for i, r_ in enumerate(tables["damping"].rows)])
    return SpringResult(method="spring.modal", names=tuple(names_all), values=vals, units=tuple(units), covariance=cov_all,
                  settings={"poses_deg": poses, "zeta": None if zeta is None else list(zeta), "zeta_pose_deg": zeta_pose,
                            "damping_rule": "C = diag(Phi^-T diag(2 zeta w) Phi^-1), Phi^T A Phi = I (Farah 2.4.3)"},
                  fit=fit, warnings=tuple(warnings), tables=tables)


# ====================================================================== compare
def compare_springs(results: Sequence[Result], *, level: float = 0.95, labels: Sequence[str] | None = None,
                    reference: Mapping[str, Mapping[str, float]] | None = None, **kwargs: Any) -> Result:
    """Cross-method table of spring constants (like thesis Table 9.5) with a consistency verdict.

    For every spring constant present in at least one result: each method's value and
    ``level`` interval, the inverse-variance weighted mean, and the chi-square test of
    all estimates with a standard error being equal (p < 1 - level: "inconsistent", with
    the method farthest from the mean named). ``reference`` adds columns without
    uncertainty (e.g. :data:`flexid.plants.kuka_ir161.TABLE_9_5`), not used in the test.

    Returns
    -------
    Result
        ``method = "spring.compare"``, params the weighted means; tables ``comparison``
        (one row per constant) and ``estimates`` (one row per method and constant).
    """
    refuse_unknown_options("compare_springs", kwargs, compare_springs)
    from scipy.stats import chi2 as chi2d, norm

    if not results:
        raise OptionError("compare_springs: no result given")
    labels = list(labels) if labels is not None else [r.method.replace("spring.", "") for r in results]
    if len(labels) != len(results):
        raise OptionError(f"compare_springs: {len(labels)} labels for {len(results)} results")
    if len(set(labels)) != len(labels):
        labels = [f"{lab}#{i + 1}" for i, lab in enumerate(labels)]
    z = float(norm.ppf(0.5 + level / 2))
    keys: list[str] = []
    for r in results:
        for n, u in zip(r.names, r.units):
            if u == _K_UNITS and n not in keys:
                keys.append(n)
    if not keys:
        raise IdentificationError("compare_springs: no result holds a spring constant (units N*m/rad)")
    ref = dict(reference or {})
    cols = ["parameter", "units"]
    for lab in labels:
        cols += [f"{lab}", f"{lab}_ci_low", f"{lab}_ci_high"]
    cols += [f"{c} (reference)" for c in ref] + ["weighted_mean", "weighted_mean_stderr", "chi2", "dof",
                                                 "p_value", "verdict"]
    rows, est_rows, means, mses, warnings = [], [], [], [], []
    verdicts = {}
    for key in keys:
        row: list[Any] = [key, _K_UNITS]
        vals, ses, labs = [], [], []
        for lab, r in zip(labels, results):
            if key in r.names:
                e = r.param(key)
                se = e.stderr if e.stderr is not None and math.isfinite(e.stderr) and e.stderr > 0 else None
                row += [e.value, None if se is None else e.value - z * se, None if se is None else e.value + z * se]
                est_rows.append((key, lab, e.value, se))
                if se is not None:
                    vals.append(e.value)
                    ses.append(se)
                    labs.append(lab)
            else:
                row += [None, None, None]
        row += [ref[c].get(key) for c in ref]
        if vals:
            v = np.array(vals)
            s = np.array(ses)
            wgt = 1 / s**2
            m = float(np.sum(wgt * v) / np.sum(wgt))
            ms = float(1 / math.sqrt(np.sum(wgt)))
            chi2 = float(np.sum(((v - m) / s) ** 2))
            dof = len(v) - 1
            p = float(chi2d.sf(chi2, dof)) if dof > 0 else None
            if dof == 0:
                verdict = "single estimate with an uncertainty: nothing to compare"
            elif p >= 1 - level:
                verdict = f"consistent (p = {p:.3g})"
            else:
                far = labs[int(np.argmax(np.abs(v - m) / s))]
                verdict = f"inconsistent (p = {p:.2g}); farthest from the mean: {far}"
                warnings.append(f"{key}: estimates disagree beyond their {100 * level:g} % intervals; "
                                f"farthest: {far}")
            row += [m, ms, chi2, dof, p, verdict]
        else:
            m, ms = float("nan"), float("nan")
            row += [None, None, None, 0, None, "no estimate with an uncertainty"]
            verdict = row[-1]
        verdicts[key] = verdict
        means.append(m)
        mses.append(ms)
        rows.append(tuple(row))
    return SpringCompareResult(method="spring.compare", names=tuple(keys), values=means, units=(_K_UNITS,) * len(keys),
                  stderr=mses, settings={"level": level, "labels": labels, "reference_columns": list(ref)},
                  diagnostics=SpringCompareDiagnostics(verdict=verdicts), warnings=tuple(warnings), inputs=provenance(list(results)),
                  tables={"comparison": Table(tuple(cols), rows),
                          "estimates": Table(("parameter", "method", "value", "stderr"), est_rows)})


# ====================================================================== noise (regression stage)
def fit_noise_springs(recording, *, experiments: Sequence[str], springs: Sequence[str],
                      model: str | None = None, equations: Sequence[str] | None = None,
                      known: Mapping[str, tuple[float, float]] | None = None,
                      fixed: Mapping[str, float] | None = None, processing: Any = None,
                      estimator: str = "ols", **kwargs: Any) -> Result:
    """Spring constants from band-limited noise records through ONE stage of the regression pipeline.

    This does not reimplement the regression: it builds a
    :class:`flexid.identify.regression.StageConfig` and runs
    :func:`flexid.identify.regression.run_stage` (prefilter, derivatives, stiction
    handling, estimator, covariance with the known parameters propagated), then keeps
    the spring constants. Thesis 9.4.2: "considering the yet identified parameters
    (inertial, gravitational and friction coefficients) as known parameters improves the
    identification results" - pass them as ``known`` (value, stderr) or ``fixed``.

    Parameters
    ----------
    recording : Recording
    experiments : sequence of str
        Noise experiments (thesis: each motor excited separately).
    springs : sequence of str
        The unknowns (``("Kj1",)``, ``("Kj2", "Kj3")``); other unknowns of the equations
        must be in ``known``/``fixed``.
    model : str, optional
        Regressor model name; default the recording's setup, or the plant's declared
        ``spring_model`` (:class:`flexid.plants.PlantEntry`): for ``kuka-ir161`` the motor
        equations 9.4-9.5, ``kuka-ir161-motor-springs``.
    equations : sequence of str, optional
        Default: every equation of the model that has a column of one of ``springs``.

    Returns
    -------
    Result
        ``method = "spring.noise"``, params the spring constants with the stage's
        covariance; ``stages`` holds the full regression stage result.
    """
    refuse_unknown_options("fit_noise_springs", kwargs, fit_noise_springs)
    from flexid.identify.regression import Processing, Selection, StageConfig, get_model, run_stage

    name = model or recording.setup
    if name is None:
        raise OptionError("fit_noise_springs: the recording names no setup; pass model=")
    from flexid.plants import plant_names, plant_entry

    spring_model = plant_entry(name).spring_model if name in plant_names() else None
    m = get_model(spring_model or name)
    springs = tuple(springs)
    eqs = tuple(equations) if equations is not None else tuple(e.name for e in m.equations
                                                               if any(k in e.params for k in springs))
    if not eqs:
        raise IdentificationError(f"fit_noise_springs: model '{m.name}' has no equation with {', '.join(springs)}")
    known = dict(known or {})
    fixed = dict(fixed or {})
    cfg = StageConfig("noise_springs", eqs, springs, Selection(names=tuple(experiments)), known=tuple(known),
                      fixed=fixed, estimator=estimator,
                      processing=processing if processing is not None else Processing())
    st = run_stage(cfg, recording, model=m, known=known)
    idx = [list(st.names).index(k) for k in springs]
    cov = np.asarray(st.covariance)[np.ix_(idx, idx)]
    stage = st.to_result()
    return SpringNoiseResult(method="spring.noise", names=springs, values=[st.values[i] for i in idx],
                  units=tuple(st.units[i] for i in idx), covariance=cov,
                  settings={"model": m.name, "equations": list(eqs), "experiments": list(experiments),
                            "known": {k: list(v) for k, v in known.items()}, "fixed": fixed, "estimator": estimator},
                  diagnostics=SpringNoiseDiagnostics(condition_number=st.condition_number, n_samples=st.n_samples),
                  warnings=tuple(st.warnings), stages=(stage,), inputs=stage.inputs)


# ====================================================================== modal data from records
def modes_from_free_response(experiment: Experiment, *, output: str | Sequence[str] | None = None, n_modes: int = 2,
                             skip: int = 5, **kwargs: Any) -> Result:
    """Natural frequencies and damping of a free vibration record (modal test, Farah 2.4.3).

    The outputs (e.g. the link angles after an impact, motors held) share one
    autoregressive model ``y(k) = -a1 y(k-1) - ... - a_2n y(k-2n)`` (the homogeneous part
    of the ARX model, thesis eq. 3.11), fitted by least squares on every output after the
    mean is removed; its roots are the modes. Standard errors of the frequencies and
    dampings come from the coefficient covariance by the delta method.

    Parameters
    ----------
    experiment : Experiment
        Kind ``free`` (or any record of a free response), with ``sample_rate``.
    output : str or sequence of str
        Name(s) of the signal(s) of the free response (required; keyword ``None``
        only so that a misspelled name is reported as such).
    n_modes : int
        Number of lightly damped modes (AR order ``2 n_modes``).
    skip : int
        Samples dropped at the start (the release).

    Returns
    -------
    Result
        ``method = "spring.modes"``, params ``f1, zeta1, f2, zeta2, ...`` ([Hz], [1]) in
        ascending frequency, with stderr; ``settings["pose"]`` from the experiment.

    Raises
    ------
    IdentificationError
        Too few samples, or fewer lightly damped complex modes than ``n_modes``.
    OptionError
        No ``output``, or an unknown option (the earlier ``outputs`` is refused naming ``output``).
    """
    from flexid.lti import roots_to_modes

    refuse_unknown_options("modes_from_free_response", kwargs, modes_from_free_response)
    if output is None:
        raise OptionError("modes_from_free_response: give output, the signal(s) of the free response")
    outputs = [output] if isinstance(output, str) else list(output)
    if not n_modes >= 1:
        raise OptionError(f"modes_from_free_response: n_modes must be >= 1, got {n_modes}")
    fs = experiment.sample_rate
    if not fs:
        raise IdentificationError(f"modes_from_free_response: experiment '{experiment.name}' has no sample_rate")
    na = 2 * int(n_modes)
    rows, rhs = [], []
    for nm in outputs:
        y = np.asarray(experiment.signal(nm).values, float)[skip:]
        y = y - y.mean()
        if y.size < 10 * na:
            raise IdentificationError(f"modes_from_free_response: experiment '{experiment.name}' signal '{nm}' has "
                                      f"{y.size} samples "
                                      f"after the release; need at least {10 * na}")
        rows.append(np.column_stack([-y[na - i - 1: y.size - i - 1] for i in range(na)]))
        rhs.append(y[na:])
    A = np.vstack(rows)
    b = np.concatenate(rhs)
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    a, *_ = np.linalg.lstsq(A / scale, b, rcond=None)
    a = a / scale
    r = b - A @ a
    dof = max(b.size - na, 1)
    cov = float(r @ r) / dof * np.linalg.pinv(A.T @ A)

    def modes_of(coef: np.ndarray) -> list:
        ms = [m for m in roots_to_modes(np.roots(np.concatenate([[1.0], coef])), 1.0 / fs) if m.damping < 0.5]
        return sorted(ms, key=lambda m: m.freq_hz)

    ms = modes_of(a)
    if len(ms) < n_modes:
        raise IdentificationError(f"modes_from_free_response: experiment '{experiment.name}': found {len(ms)} "
                                  "lightly damped mode(s) in "
                                  f"{', '.join(outputs)}, expected {n_modes}; the release does not excite them all")
    ms = ms[:n_modes]
    vals = np.array([x for m in ms for x in (m.freq_hz, m.damping)])
    J = np.zeros((vals.size, na))
    for j in range(na):
        h = 1e-7 * max(abs(a[j]), 1e-3)
        ap = a.copy()
        ap[j] += h
        mp = modes_of(ap)[:n_modes]
        if len(mp) < n_modes:
            continue
        J[:, j] = (np.array([x for m in mp for x in (m.freq_hz, m.damping)]) - vals) / h
    cv = J @ cov @ J.T
    names = tuple(x for i in range(n_modes) for x in (f"f{i + 1}", f"zeta{i + 1}"))
    units = tuple(x for _ in range(n_modes) for x in ("Hz", "1"))
    return SpringResult(method="spring.modes", names=names, values=vals, units=units, covariance=cv,
                  settings={"experiment": experiment.name, "outputs": list(outputs), "n_modes": int(n_modes),
                            "pose": list(experiment.pose) if experiment.pose is not None else None},
                  inputs=provenance(experiment), fit={"rms_residual": float(np.sqrt(np.mean(r * r)))})


def fit_modal_springs_from_data(experiments: Sequence[Experiment], *,
                                output: str | Sequence[str] | None = None,
                                mass_matrix: Callable[[float], np.ndarray], zeta_pose: float | None = None,
                                n_modes: int = 2, reference_k: Sequence[float] | None = None,
                                **kwargs: Any) -> Result:
    """Farah eq. 4 on measured modal data: modes of free responses at several poses, then K and C.

    Each experiment's pose gives the elbow angle ``q2`` (its second entry, [rad]); the
    modes come from :func:`modes_from_free_response`, their standard errors are the
    frequency errors of :func:`fit_modal_springs`, and the damping ratios measured at
    ``zeta_pose`` [deg] (default: the first pose) give the damping coefficients.

    Parameters
    ----------
    experiments : sequence of Experiment
        Free responses (modal tests), one per pose; attribute ``pose`` ``(q1, q2)`` [rad].
    output : str or sequence of str
        Name(s) of the signal(s) of the free response (as :func:`modes_from_free_response`).
    mass_matrix : callable
        ``M(q2)`` [kg*m^2], shape (2, 2), of the links.
    zeta_pose : float, optional
        Pose ``q2`` [deg] whose damping ratios give the damping (default: the first pose).
    n_modes : int
        Number of modes per pose.
    reference_k : sequence of float, optional
        Published stiffness [N*m/rad] to compare.

    Returns
    -------
    Result
        As :func:`fit_modal_springs`, with table ``"modes"`` (one row per experiment) and
        ``settings["experiments"]``, ``settings["outputs"]``.

    Raises
    ------
    OptionError
        No experiment or no ``output``, ``zeta_pose`` not a measured pose, or an unknown option (the earlier
        ``outputs`` is refused naming ``output``).
    IdentificationError
        An experiment without pose, two at the same pose, or as :func:`modes_from_free_response`.
    """
    refuse_unknown_options("fit_modal_springs_from_data", kwargs, fit_modal_springs_from_data)
    if output is None:
        raise OptionError("fit_modal_springs_from_data: give output, the signal(s) of the free response")
    outputs = [output] if isinstance(output, str) else list(output)
    if len(experiments) < 1:
        raise OptionError("fit_modal_springs_from_data: no experiment given")
    freqs: dict[float, list[float]] = {}
    se: dict[float, list[float]] = {}
    zetas: dict[float, list[float]] = {}
    rows = []
    for e in experiments:
        if e.pose is None or len(e.pose) < 2:
            raise IdentificationError(f"fit_modal_springs_from_data: experiment '{e.name}' has no pose (q1, q2) "
                                      "attribute")
        q2 = round(math.degrees(e.pose[1]), 6)
        if q2 in freqs:
            raise IdentificationError(f"fit_modal_springs_from_data: two experiments at q2 = {q2} deg; give one per "
                                      "pose")
        m = modes_from_free_response(e, output=outputs, n_modes=n_modes)
        freqs[q2] = [m[f"f{i + 1}"] for i in range(n_modes)]
        se[q2] = [max(m.param(f"f{i + 1}").stderr or 0.0, 1e-6 * m[f"f{i + 1}"]) for i in range(n_modes)]
        zetas[q2] = [m[f"zeta{i + 1}"] for i in range(n_modes)]
        rows.append((e.name, q2, *freqs[q2], *zetas[q2]))
    zp = sorted(freqs)[0] if zeta_pose is None else float(zeta_pose)
    if zp not in zetas:
        raise OptionError(f"fit_modal_springs_from_data: zeta_pose {zp} deg is not a measured pose ({sorted(zetas)})")
    res = fit_modal_springs(freqs, mass_matrix=mass_matrix, stderr_hz=se, zeta=zetas[zp], zeta_pose=zp,
                            reference_k=reference_k)
    cols = ("experiment", "q2_deg", *(f"f{i + 1}_hz" for i in range(n_modes)), *(f"zeta{i + 1}" for i in range(n_modes)))
    tables = dict(res.tables)
    tables["modes"] = Table(cols, rows)
    return res.replace(tables=tables, settings={**res.settings, "experiments": [e.name for e in experiments],
                                                "outputs": list(outputs)}, inputs=provenance(list(experiments)))
