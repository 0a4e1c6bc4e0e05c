"""Linear state feedback for the flexible one-link robot (thesis 3.4-3.5, 6.4).

Model (thesis 6.3.5, eq. 6.7, without the measurement filter): from the two identified
submodels ``H1 = strain/torque = b(z^-1)/a(z^-1)`` (carries the resonance) and
``H2 = theta_m/strain = c(z^-1)/(1 - z^-1)^2`` (the anti-resonance and the rigid body),
the state is

    x(k) = [y~(k-1) ... y~(k-n1),  theta_m(k),  theta_m(k-1)]

with ``y~`` the partial state of H1 (``a(q^-1) y~ = u``, ``strain = b(q^-1) y~``,
controller canonical form, eq. 3.8) and the two measured motor angles. The first block
is estimated by a reduced-order current estimator (eq. 3.19-3.21) from the strain, the
only output that sees both the resonance and the anti-resonance (6.4.1); the last two
states are measured.

Control law (eq. 3.22, 6.8):

    u(k) = u_ff(k) - K (x^(k) - x_d(k)) + T_i(k)

* ``K`` by pole placement (python-control ``acker``: repeated poles are allowed): only the
  poles that are bad for tracking are replaced - lightly damped (``zeta < 0.5``) or slower
  than the dominant frequency, i.e. the resonance pair and the double pole at z = 1 -
  the others (delays, filter poles) are copied (3.4.2.1). Replacements: two at
  ``omega0 = 2 pi f`` with ``zeta = 1``, two with ``zeta = 0.707``, alternating. Or LQR
  (``control.dlqr``).
* acceleration feedforward ``u_ff = N_a y''_d`` with ``1/N_a`` the low-frequency gain of
  ``(1 - z^-1)^2 H3`` (eq. 3.24-3.26, 6.10);
* desired states and feedforward by stable inversion of the identified cascade (default,
  :func:`inverse_reference`): the input for which the model's tip follows ``y_d``
  exactly, the non-minimum-phase zero of the tip inverted backward in time, and the
  model's states under it; or the quasi-static desired states (eq. 6.11-6.20):
  ``strain_d = H1(1) u_ff``, ``theta_d = (y_d - a_p1 strain_d)/a_p2``,
  ``y~_d = u_ff/a(1)`` (= ``N_x strain_d``);
* optional Coulomb friction compensation ``0.9 F_m sgn(theta_m')`` outside a velocity
  dead band (eq. 5.21-5.22, 8.11) with the identified ``F_m``; the estimator is fed the
  torque without it (5.6);
* integral action ``T_i(k) = k_i T_s e(k) + T_i(k-1)`` only while the output is within
  ``delta_i`` of the final position (eq. 3.27);
* phasing out ``u_fb* = u_fb V/delta_m`` when ``V = (theta_m - theta_md)^2 < delta_m``
  once the reference has stopped (eq. 3.28-3.29). (A ``V`` on the tip error, which
  includes the beam deflection, keeps the feedback on and gives a stick-slip limit cycle
  in simulation; it is not offered.) It scales the state feedback only, not the
  integral torque: scaling both (one reading of eq. 3.28) makes the integral wind up to
  ``F_m delta_m / V`` before the motor can break away, i.e. it cancels eq. 3.27.
  ``phasing_measure="energy"`` adds the beam's vibration energy to ``V`` (3.5.2).

Simulation note: the closed-loop results depend on the integrator's stick band (see
:func:`flexid.validate.closed_loop.stick_substeps`): with one RK4 step per 5 ms sample
the hub is stopped by an up to 0.065 rad/s velocity jump, which alone rings the beam by
1-3 mm at the clamped mode.

The static tip relation ``y = a_p1 strain + a_p2 theta_m`` (eq. 6.6) comes from data too:
:func:`fit_tip_relation` fits it by least squares to a recording with a tip measurement
(thesis 6.3.4 used a static experiment).

Seed inconsistency: 6.4.3 prints ``delta_m = 2.35 rad^2`` (phasing out within 1.5 rad of
the target, i.e. over a quarter of the motion); the value cannot be in rad^2. The default
here is ``(1.5 mm / 0.84 m)^2``, the 1.5 mm reading.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from flexid.control.controller import Controller, DesignError
from flexid.control.options import (deadband_option, fraction_option, integral_option, is_pair, is_poles,
                                    phase_compensation_option, phasing_option, phasing_scope_option, ramp_option,
                                    refuse_inapplicable, settings_options)
from flexid.control.registry import register
from flexid.errors import OptionError
from flexid.identify.options import finite_positive, finite_real, option, takes_options
from flexid.lti import TransferFunction
from flexid.results import InputRef, NoDiagnostics, Result

__all__ = ["fit_tip_relation", "TipRelationResult", "published_one_link_model", "PublishedModelResult", "CascadeModel", "cascade_model", "design_state_feedback", "replaced_pole_targets",
           "StateFeedbackOptions",
           "inverse_reference",
           "LinearRuntime",
           "current_estimator_gain", "prediction_estimator_gain"]


@dataclass(frozen=True, eq=False, repr=False)
class TipRelationResult(Result):
    """The static tip relation as a result (method ``"tip_relation"``, the batch step
    ``tip_relation``): parameters ``a_p1`` [m], ``a_p2`` [m/rad] of :func:`fit_tip_relation`;
    no diagnostics (:class:`~flexid.results.NoDiagnostics`)."""

    diagnostics_type = NoDiagnostics


@dataclass(frozen=True, eq=False, repr=False)
class PublishedModelResult(Result):
    """A submodel as printed in the thesis (method ``"published"``): the stages ``H1``, ``H2``
    of :func:`published_one_link_model`, a ``model`` and ``settings["source"]``; no
    diagnostics (:class:`~flexid.results.NoDiagnostics`)."""

    diagnostics_type = NoDiagnostics


def fit_tip_relation(experiment: Any, *, strain: str = "strain", theta: str = "theta_m",
                     tip: str = "y_tip") -> tuple[float, float]:
    """Least-squares ``(a_p1, a_p2)`` of ``y_tip = a_p1 strain + a_p2 theta_m`` (eq. 6.6, 6.3.4).

    Parameters
    ----------
    experiment : Experiment
        A recording with the strain [1], motor angle [rad] and tip position [m] signals.

    Returns
    -------
    (float, float)
        ``a_p1`` [m per unit strain], ``a_p2`` [m/rad].
    """
    from flexid.errors import NotFoundError

    cols = []
    for nm in (strain, theta, tip):
        if nm not in experiment.signals:
            raise NotFoundError(f"fit_tip_relation: experiment '{experiment.name}' has no signal '{nm}' "
                                f"(has: {', '.join(experiment.signals)})")
        cols.append(np.asarray(experiment.signals[nm].values, float))
    A = np.column_stack(cols[:2])
    sol, *_ = np.linalg.lstsq(A, cols[2], rcond=None)
    return float(sol[0]), float(sol[1])


#: thesis 6.3.2-6.4.2 numbers the published one-link model is rebuilt from
_THESIS_DT = 0.005                       # s, fs = 200 Hz (6.3.2)
_THESIS_H1_PRINTED = ([0.0, -3.80], [1.0, -1.97, 0.990])                  # eq. 6.3, (um/m)/V
_THESIS_H2_PRINTED = [-1.42e-4, 2.82e-4, -1.42e-4]                         # eq. 6.3, rad/(um/m)


def _discrete_pair(f_hz: float, zeta: float, dt: float) -> np.ndarray:
    """``[1, -2 r cos(w_d dt), r^2]`` of a pole (or zero) pair at ``f_hz``, ``zeta`` (z = exp(s dt))."""
    w = 2 * math.pi * f_hz
    r = math.exp(-zeta * w * dt)
    return np.array([1.0, -2.0 * r * math.cos(w * math.sqrt(1.0 - zeta * zeta) * dt), r * r])


def published_one_link_model(*, reading: str = "reconstructed") -> Result:
    """The thesis' identified one-link model (eq. 6.3, 6.10, 6.11) in its own units.

    Input ``u`` [V], strain [um/m], motor angle [rad], ``dt = 5 ms``; the submodels
    ``H1 = strain/u = b11 z^-1 / a(z^-1)`` and ``H2 = theta_m/strain = c(z^-1)/(1 - z^-1)^2``
    of eq. 6.2-6.3, as a series result with stages ``H1``, ``H2`` (what
    :func:`design_state_feedback` takes; its gains are then in the thesis' units, V per
    state, eq. 6.8).

    Parameters
    ----------
    reading : {"reconstructed", "printed"}
        ``"printed"``: eq. 6.3's three-digit coefficients as printed. They are too coarse
        for a design: ``c(1)``, the rigid-body gain, is a difference of three numbers of
        size 1.4e-4 and comes out as -2e-6 instead of the -1.10e-6 that eq. 6.10
        (``1/N_a = 0.1577``) and eq. 6.11 imply, and ``a(z)`` gives 4.5 Hz instead of
        the quoted 4.89 Hz (see the errata in docs/methods.md).
        ``"reconstructed"`` (default): the model rebuilt from the numbers the thesis
        states to more digits: the resonance 4.89 Hz / 0.03 and the anti-resonance
        2.87 Hz / 0.008 (6.3.2) as pole and zero pairs (``z = exp(s dt)``), ``b11`` such
        that ``H1(1) = -170.96 (um/m)/V`` (eq. 6.11, sign of eq. 6.3) and ``c`` scaled so
        that ``1/N_a = a_p2 c(1) H1(1) = 0.1577 mm/V per sample^2`` (eq. 6.10, a_p2 = 840 mm).

    Returns
    -------
    ArxResult
        ``method = "arx.series"``, stages ``H1`` and ``H2``; ``settings["reading"]``.
    """
    from flexid.identify.arx import series_submodels

    dt = _THESIS_DT
    if reading == "printed":
        b, a = _THESIS_H1_PRINTED
        c = np.array(_THESIS_H2_PRINTED)
        b, a = np.array(b), np.array(a)
    elif reading == "reconstructed":
        a = _discrete_pair(4.89, 0.03, dt)
        b = np.array([0.0, -170.96 * a.sum()])
        c = _discrete_pair(2.87, 0.008, dt)
        c = c * (0.1577 / (840.0 * -170.96)) / c.sum()
    else:
        raise OptionError(f"published_one_link_model: reading must be 'reconstructed' or 'printed', got {reading!r}")
    src = f"thesis eq. 6.3 ({reading})"
    h1 = PublishedModelResult(method="published", name="H1", model=TransferFunction(b, a, dt, "u", "strain"),
                              settings={"source": src})
    h2 = PublishedModelResult(method="published", name="H2",
                              model=TransferFunction(c, [1.0, -2.0, 1.0], dt, "strain", "theta_m"), settings={"source": src})
    r = series_submodels(h1, h2, name=f"thesis_eq_6_3_{reading}")
    return r.replace(settings={**r.settings, "reading": reading, "units": {"u": "V", "strain": "um/m",
                                                                          "theta_m": "rad"}})


class CascadeModel:
    """The one-link state-space model of eq. 6.7 built from H1 and H2 (see the module docstring).

    Attributes
    ----------
    F : ndarray, shape (n, n)
    G : ndarray, shape (n,)
    c_strain : ndarray, shape (n,)
        Output row of the strain.
    c_theta : ndarray, shape (n,)
        Output row of the motor angle (``e_{n1}``).
    n1 : int
        Number of partial states (estimated block).
    h1, h2 : TransferFunction
    dt : float
    """

    def __init__(self, h1: TransferFunction, h2: TransferFunction) -> None:
        if h1.dt is None or h2.dt is None or abs(h1.dt - h2.dt) > 1e-12 * h1.dt:
            raise DesignError(f"pole-placement: H1 and H2 must be discrete with one sample time, got dt "
                              f"{h1.dt} and {h2.dt}")
        if abs(h1.den[0] - 1.0) > 1e-12:
            raise DesignError(f"pole-placement: H1 denominator must be monic (1, a1, ...), got {h1.den.tolist()}")
        b = np.asarray(h1.num, float)
        if b.size == 0 or not np.any(b):
            raise DesignError("pole-placement: H1 (torque -> strain) has a zero numerator")
        if abs(b[0]) > 1e-14 * np.max(np.abs(b)):
            raise DesignError(f"pole-placement: H1 (torque -> strain) must have an input delay nk >= 1 "
                              f"(b0 = 0), got b0 = {b[0]:g}; identify it with nk=1")
        d2 = np.asarray(h2.den, float)
        if d2.size != 3 or np.max(np.abs(d2 - [1.0, -2.0, 1.0])) > 1e-9:
            raise DesignError(f"pole-placement: H2 (strain -> theta_m) must have the double-integrator "
                              f"denominator 1, -2, 1 (identify it with fixed_den=[1,-2,1]), got {d2.tolist()}")
        a = np.asarray(h1.den, float)[1:]
        c2 = np.asarray(h2.num, float)
        na, nb, m2 = a.size, b.size - 1, c2.size
        n1 = max(na, nb + max(m2 - 2, 0), 1)
        n = n1 + 2
        F = np.zeros((n, n))
        G = np.zeros(n)
        F[0, :na] = -a
        G[0] = 1.0
        for i in range(1, n1):
            F[i, i - 1] = 1.0

        def eps_row(lag: int) -> np.ndarray:
            """Row giving strain(k - lag) from x(k), lag >= 0."""
            r = np.zeros(n)
            for i in range(1, nb + 1):
                j = i + lag - 1
                if b[i] != 0:
                    if j >= n1:
                        raise DesignError("pole-placement: internal state too short")  # pragma: no cover
                    r[j] += b[i]
            return r

        c_strain = eps_row(0)
        # theta(k+1) = 2 theta(k) - theta(k-1) + c0 eps(k+1) + sum_j c_j eps(k+1-j)
        row_next_eps = c_strain @ F
        g_next_eps = float(c_strain @ G)
        F[n1, n1] = 2.0
        F[n1, n1 + 1] = -1.0
        F[n1] += c2[0] * row_next_eps
        G[n1] = c2[0] * g_next_eps
        for j in range(1, m2):
            F[n1] += c2[j] * eps_row(j - 1)
        F[n1 + 1, n1] = 1.0
        c_theta = np.zeros(n)
        c_theta[n1] = 1.0
        self.F, self.G, self.c_strain, self.c_theta = F, G, c_strain, c_theta
        self.n1, self.h1, self.h2, self.dt = n1, h1, h2, float(h1.dt)
        self.a_sum = float(1.0 + a.sum())
        self.h1_dc = float(b.sum() / self.a_sum) if self.a_sum != 0 else float("inf")
        self.c2_sum = float(c2.sum())

    @property
    def n(self) -> int:
        return self.F.shape[0]

    def inv_na(self, a_p1: float = 0.0, a_p2: float = 1.0) -> float:
        """``1/N_a = y''/u`` [output units / (N m s^2)] of ``y = a_p2 theta + a_p1 strain`` (eq. 3.26)."""
        return a_p2 * self.c2_sum * self.h1_dc / self.dt**2

    def freqresp(self, freq_hz: np.ndarray, row: np.ndarray) -> np.ndarray:
        z = np.exp(2j * np.pi * np.asarray(freq_hz, float) * self.dt)
        return np.array([row @ np.linalg.solve(zk * np.eye(self.n) - self.F, self.G) for zk in z])


def _submodels(model: Any, h2: Any = None) -> tuple[TransferFunction, TransferFunction, list[InputRef]]:
    """H1, H2 from a series result (stages H1/H2), or from two results / transfer functions."""
    refs: list[InputRef] = []

    def tf_of(r: Any, what: str) -> TransferFunction:
        if isinstance(r, TransferFunction):
            return r
        if isinstance(r, Result):
            refs.extend(r.inputs)
            if isinstance(r.model, TransferFunction):
                return r.model
            raise DesignError(f"pole-placement: {what} result '{r.name}' (method '{r.method}') holds no transfer "
                              f"function" + (f" but parameters {', '.join(r.names[:6])}...: use --method decoupling"
                                             if r.names else ""))
        raise DesignError(f"pole-placement: {what} must be a Result or TransferFunction, got {type(r).__name__}")

    if h2 is not None:
        return tf_of(model, "H1"), tf_of(h2, "H2"), refs
    if isinstance(model, Result) and model.stages and {s.name for s in model.stages} >= {"H1", "H2"}:
        refs.extend(model.inputs)
        st = {s.name: s for s in model.stages}
        return tf_of(st["H1"], "H1"), tf_of(st["H2"], "H2"), refs
    if isinstance(model, Result) and model.model is None:
        raise DesignError(f"pole-placement: result '{model.name}' (method '{model.method}') is a parameter result "
                          f"(names {', '.join(model.names[:6])}), not a linear model; use --method decoupling "
                          f"for a flexible-joint robot, or give the ARX submodels H1 (torque -> strain) and "
                          f"H2 (strain -> theta_m)")
    what = "a single transfer function"
    if isinstance(model, Result) and isinstance(model.model, TransferFunction):
        what = f"a single transfer function {model.model.input} -> {model.model.output} (result '{model.name}')"
    raise DesignError(f"pole-placement: the one-link design needs the two submodels H1 (torque -> strain) and "
                      f"H2 (strain -> theta_m) of thesis 6.3.2 (a series result of series_submodels, or two "
                      f"model files), got {what}")


def cascade_model(model: Any, h2: Any = None) -> CascadeModel:
    """The eq. 6.7 model from a series result or from H1 and H2 (results or transfer functions)."""
    t1, t2, _ = _submodels(model, h2)
    return CascadeModel(t1, t2)


def _pattern(count: int, omega: float, zetas: Sequence[float]) -> list[complex]:
    """``count`` s-plane poles at ``omega`` [rad/s]: zeta = 1 gives a double real pole, else a pair."""
    out: list[complex] = []
    i = 0
    while len(out) < count:
        z = zetas[i % len(zetas)]
        i += 1
        if count - len(out) == 1:
            out.append(complex(-omega))
            break
        if z >= 1.0:
            out += [complex(-omega), complex(-omega)]
        else:
            wd = omega * math.sqrt(1 - z * z)
            out += [complex(-z * omega, wd), complex(-z * omega, -wd)]
    return out


def replaced_pole_targets(open_loop: np.ndarray, dt: float, f_hz: float, *,
                          zeta_bad: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Desired z-plane poles: keep the good open-loop poles, replace the bad ones (3.4.2.1).

    Returns ``(desired, replaced_mask)``; a pole is bad if its damping is below
    ``zeta_bad`` or its frequency below ``f_hz`` (this catches the poles at z = 1).
    """
    z = np.asarray(open_loop, complex)
    bad = np.zeros(z.size, bool)
    for i, zi in enumerate(z):
        if abs(zi) < 1e-9:
            continue
        s = np.log(zi) / dt
        wn = abs(s)
        zeta = -s.real / wn if wn > 0 else -1.0
        bad[i] = (wn < 2 * np.pi * f_hz) or (zeta < zeta_bad)
    new = np.exp(np.array(_pattern(int(bad.sum()), 2 * np.pi * f_hz, (1.0, 0.707))) * dt)
    desired = np.concatenate([z[~bad], new])
    return desired, bad


def _check_poles(poles: np.ndarray, n: int, who: str) -> np.ndarray:
    p = np.asarray(poles, complex).ravel()
    if p.size != n:
        raise DesignError(f"{who}: {p.size} poles given for a model of order {n}")
    if np.any(np.abs(p) >= 1.0):
        bad = p[np.abs(p) >= 1.0]
        raise DesignError(f"{who}: poles {np.round(bad, 5).tolist()} cannot be placed: a stable discrete loop needs "
                          f"|z| < 1")
    if abs(np.prod(np.poly(p)).imag) > 1e-9 or np.max(np.abs(np.poly(p).imag)) > 1e-8:
        raise DesignError(f"{who}: poles {np.round(p, 5).tolist()} cannot be placed by a real gain: complex poles "
                          f"must come in conjugate pairs")
    return p


def _acker(A: np.ndarray, B: np.ndarray, poles: np.ndarray, who: str) -> np.ndarray:
    """Single-input pole placement (Ackermann) with a controllability check naming the problem."""
    n = A.shape[0]
    Wc = np.column_stack([np.linalg.matrix_power(A, i) @ B for i in range(n)])
    # balance the states (partial states and angles differ by orders of magnitude)
    d = np.max(np.abs(Wc), axis=1)
    d[d == 0] = 1.0
    D = 1.0 / d
    A = (D[:, None] * A) / D[None, :]
    B = D * B
    Wc = D[:, None] * Wc
    sv = np.linalg.svd(Wc, compute_uv=False)
    if sv[-1] <= 1e-11 * sv[0]:
        raise DesignError(f"{who}: the poles cannot be placed: the model is not controllable from the torque "
                          f"(controllability matrix rank {int(np.sum(sv > 1e-11 * sv[0]))} < order {n}); "
                          f"check for a pole-zero cancellation in the identified model")
    coeffs = np.real(np.poly(poles))
    phi = sum(c * np.linalg.matrix_power(A, n - i) for i, c in enumerate(coeffs))
    en = np.zeros(n)
    en[-1] = 1.0
    return (en @ np.linalg.solve(Wc, phi)) * D


def current_estimator_gain(A: np.ndarray, c: np.ndarray, poles: np.ndarray, who: str = "estimator") -> np.ndarray:
    """Gain ``L`` of the current estimator (eq. 3.19-3.21): eig(A - L c A) = ``poles``."""
    cA = np.atleast_2d(c @ A)
    return _acker(A.T, cA.T.ravel(), poles, f"{who} (observability)")


def prediction_estimator_gain(A: np.ndarray, c: np.ndarray, poles: np.ndarray, who: str = "estimator") -> np.ndarray:
    """Gain ``L`` of the prediction estimator (3.4.1): eig(A - L c) = ``poles``."""
    return _acker(A.T, np.asarray(c, float).ravel(), poles, f"{who} (observability)")


def inverse_reference(F: np.ndarray, G: np.ndarray, c: np.ndarray, y_d: np.ndarray, *,
                      pre: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Input and states that make the model's output follow ``y_d`` exactly (stable inversion).

    The model ``x(k+1) = F x(k) + G u(k)``, ``y = c x`` is inverted as
    ``u = D(q)/N(q) y_d`` (``N/D`` its transfer function): the zeros of ``N`` inside the
    unit circle forward in time, those outside (the non-minimum-phase zero of the tip of a
    flexible link) backward in time, which is possible because the whole reference is
    known in advance. The states are the model driven by that input from rest ``pre``
    samples before the motion (the pre-action of the unstable zero decays within a few
    samples; the plant cannot get it before ``t = 0`` and the feedback corrects that).
    This is the desired-state calculation "based on the total dynamic model" of thesis
    4.5.5 / 7.4 for the identified linear model, instead of the quasi-static states of
    eq. 6.11-6.20.

    Parameters
    ----------
    F, G, c : ndarray
        Model (``n x n``, ``n``, ``n``); ``y`` in the units of ``y_d``.
    y_d : ndarray, shape (N,)
        Desired output per sample, at rest at both ends.
    pre : int
        Samples simulated before the first one.

    Returns
    -------
    (ndarray, ndarray)
        ``u`` shape (N,) [input units], ``x`` shape (n, N).
    """
    from scipy.signal import ss2tf

    num, den = ss2tf(F, np.asarray(G, float).reshape(-1, 1), np.asarray(c, float).reshape(1, -1),
                     np.zeros((1, 1)))
    num = np.trim_zeros(np.asarray(num[0], float), "f")
    den = np.asarray(den, float)
    if num.size == 0:
        raise DesignError("inverse_reference: the model output does not depend on the input")
    zr = np.roots(num)
    Nu = np.real(np.poly(zr[np.abs(zr) > 1.0]))
    Ns = np.real(np.poly(zr[np.abs(zr) <= 1.0])) * num[0]
    n = den.size - 1
    N = y_d.size
    post = 400 + n
    Y = np.concatenate([np.full(pre, y_d[0]), y_d, np.full(post, y_d[-1])])
    L = Y.size
    w = np.zeros(L)
    for i in range(n + 1):
        w[: L - n] += den[i] * Y[n - i: L - i]
    p = Nu.size - 1
    v = np.zeros(L)
    for k in range(L - 1 - p, -1, -1):            # anticausal part: Nu(q) v = w
        v[k] = (w[k] - Nu[:p] @ v[k + p: k: -1]) / Nu[p] if p else w[k] / Nu[0]
    q = Ns.size - 1
    u = np.zeros(L)
    for k in range(L - q):                         # causal part: Ns(q) u = v
        u[k + q] = (v[k] - (Ns[1:] @ u[k + q - 1: k - 1 if k > 0 else None: -1] if q else 0.0)) / Ns[0]
    x = np.zeros(F.shape[0])
    X = np.empty((F.shape[0], N))
    for k in range(pre + N):
        if k >= pre:
            X[:, k - pre] = x
        x = F @ x + G * u[k]
    return u[pre: pre + N].copy(), X


def _clamped_period_samples(h2: TransferFunction, dt: float) -> int:
    """Samples in one period of the slowest lightly damped zero pair of H2 (the anti-resonance).

    With the motor stuck on its friction the beam rings at this (clamped) mode; the
    ``"energy"`` phasing measure takes the peak strain over one period of it.
    """
    zr = np.roots(np.trim_zeros(np.asarray(h2.num, float), "f")) if np.any(h2.num) else np.array([])
    f = [abs(np.log(z)) / (2 * np.pi * dt) for z in zr if abs(z.imag) > 1e-9 and 0 < abs(z) < 1.0 + 1e-6]
    f_z = min(f) if f else 1.0 / (20 * dt)
    return max(1, int(math.ceil(1.0 / (f_z * dt))))


def _coulomb_level(friction: float | Result | None) -> float | None:
    """Coulomb level [N m] from a number or a friction result (its ``Fm``/``F`` parameter)."""
    if friction is None:
        return None
    if isinstance(friction, Result):
        names = [n for n in friction.names if n in ("Fm", "Fm1", "F")]
        if not names:
            raise OptionError(f"design_state_feedback: friction result '{friction.name}' has no Coulomb parameter "
                              f"Fm/Fm1/F (has: {', '.join(friction.names)})")
        return float(friction[names[0]])
    return float(friction)


def _is_friction(v: Any) -> bool:
    return isinstance(v, Result) or (finite_real(v) and v >= 0)


def _is_filter(v: Any) -> bool:
    return (isinstance(v, (tuple, list)) and len(v) == 2 and isinstance(v[0], numbers.Integral)
            and not isinstance(v[0], bool) and v[0] >= 1 and finite_positive(v[1]))


@dataclass(frozen=True)
class StateFeedbackOptions:
    """The options of :func:`design_state_feedback` (``pole-placement``, ``lqr``).

    The design's signature, the ``design`` batch steps' ``design_options`` checks and the
    runtime's read-back of a controller file (:func:`flexid.control.options.settings_options`,
    through ``SETTINGS_KEYS``: field -> settings key) derive from them; ``flexid design``
    is checked against them (``tests/meta/test_option_surface.py``).
    """

    f_dominant: float = option(5.0, "Frequency of the replacing closed-loop poles [Hz] (pole placement, 6.4.2).",
                               units="Hz", rule="a finite frequency > 0 Hz", check=finite_positive)
    poles: Sequence[complex] | None = option(None, "Closed-loop poles instead of the rule: z-plane (one-link) or "
                                                   "continuous [rad/s] (two-link), e.g. 0.9+0.1j,0.9-0.1j.",
                                             rule="a list of finite poles", check=is_poles)
    f_estimator: float = option(20.0, "Estimator bandwidth [Hz] (6.4.1), pairs with zeta = 0.707.", units="Hz",
                                rule="a finite frequency > 0 Hz", check=finite_positive)
    estimator_poles: Sequence[complex] | None = option(None, "Estimator poles instead of the rule: z-plane "
                                                             "(one-link) or continuous [rad/s] (two-link).",
                                                       rule="a list of finite poles", check=is_poles)
    estimator: str = option("current", "Reduced-order estimator: current (eq. 3.19-3.21) or prediction.",
                            choices=("current", "prediction"))
    q_weight: float | None = option(None, "LQR output weight [1/output^2] (default 1/(1 mrad)^2).",
                                    rule="a finite weight > 0", check=finite_positive)
    r_weight: float | None = option(None, "LQR torque weight [1/(N*m)^2] (default 1/(2 N*m)^2).",
                                    rule="a finite weight > 0", check=finite_positive)
    tip: tuple[float, float] | None = option(None, "Static tip relation a_p1,a_p2 (eq. 6.6) [m, m/rad]; "
                                                   "default: track the motor angle.",
                                             rule="two finite numbers a_p1, a_p2 with a_p2 != 0",
                                             check=lambda v: is_pair(v) and v[1] != 0)
    ki: float | None = option(None, "Integral gain [N*m/(output unit*s)] (default: K_static 2 pi ki_hz).",
                              rule="a finite gain >= 0", check=lambda v: finite_real(v) and v >= 0)
    ki_hz: float = option(0.5, "Integral gain as a frequency [Hz] times the loop's static stiffness.", units="Hz",
                          rule="a finite frequency >= 0 Hz", check=lambda v: finite_real(v) and v >= 0)
    delta_i: float | None = option(None, "Integral action zone around the target [output units] (default: "
                                         "2.5 mm for the tip, 3 mrad for the motor angle).",
                                   rule="a finite zone > 0", check=finite_positive)
    delta_m: float | None = option(None, "Phasing-out threshold on V [rad^2] (eq. 3.29; default (1.8 mrad)^2).",
                                   units="rad^2", rule="a finite threshold > 0 rad^2", check=finite_positive)
    phasing_scope: str = phasing_scope_option()
    integral: bool = integral_option()
    phasing: bool = phasing_option()
    phasing_measure: str = option("position", "V of eq. 3.28: position (eq. 3.29) or energy (adds the beam's "
                                              "vibration energy).", choices=("position", "energy"))
    max_torque: float = option(200.0, "Torque limit the law saturates to [N*m].", units="N*m",
                               rule="a finite torque > 0 N*m", check=finite_positive)
    measurement_filter: tuple[int, float] | None = option(
        None, "Butterworth low-pass ORDER:CUTOFF_HZ on the measured strain and motor angle, in the model "
              "(eq. 6.5: 2:10).", rule="(order >= 1, cutoff > 0 Hz)", check=_is_filter)
    friction: float | Result | None = option(None, "Motor Coulomb friction to compensate (eq. 5.22/8.11): a level "
                                                   "[N*m] or a friction result.",
                                             rule=">= 0 N m (a Coulomb level) or a friction result",
                                             check=_is_friction)
    deadband: float = deadband_option()
    fraction: float = fraction_option()
    ramp: bool = ramp_option()
    phase_compensation: bool = phase_compensation_option()
    desired_states: str = option("inverse", "Desired states: inverse (stable inversion of the identified model) "
                                            "or quasi-static (eq. 6.11-6.20).", choices=("quasi-static", "inverse"))

    #: field -> controller settings key, for the options the runtime reads back
    SETTINGS_KEYS: ClassVar[Mapping[str, str]] = MappingProxyType({
        "desired_states": "desired_states", "estimator": "estimator", "integral": "integral", "phasing": "phasing",
        "phasing_scope": "phasing_scope", "phasing_measure": "phasing_measure",
        "phase_compensation": "phase_compensation", "ramp": "ramp", "deadband": "deadband_rad_s",
        "fraction": "fraction", "max_torque": "max_torque", "ki": "ki", "delta_i": "delta_i",
        "delta_m": "delta_m", "friction": "friction_Fm"})


_ALL = tuple(f.name for f in dataclasses.fields(StateFeedbackOptions))
#: the options each method takes: the pole rule's and LQR's weights exclude each other
METHOD_OPTIONS = {"pole-placement": tuple(n for n in _ALL if n not in ("q_weight", "r_weight")),
                  "lqr": tuple(n for n in _ALL if n not in ("f_dominant", "poles"))}


def _delta_i(o: StateFeedbackOptions, tracks_tip: bool) -> float:
    """Integral zone [output units]: the option, else 2.5 mm of tip (6.4.3) or 3 mrad of motor angle."""
    if o.delta_i is not None:
        return float(o.delta_i)
    return 2.5e-3 if tracks_tip else 3e-3


def _delta_m(o: StateFeedbackOptions) -> float:
    """Phasing-out threshold [rad^2]: the option, else (1.8 mrad)^2 (1.5 mm of tip arc)."""
    return float(o.delta_m) if o.delta_m is not None else (1.8e-3) ** 2


def _ki(o: StateFeedbackOptions, k_static: float) -> float:
    """Integral gain: the option, else ``|K_static| 2 pi ki_hz``."""
    return float(o.ki) if o.ki is not None else float(abs(k_static) * 2 * np.pi * o.ki_hz)


@dataclass(frozen=True)
class _DesignModel:
    """The identified submodels as given (``t1``, ``t2``, their provenance ``refs``), the
    measurement filter (None without one) and the eq. 6.7 model with the filter in it (``cm``)."""

    t1: TransferFunction
    t2: TransferFunction
    refs: list
    filt: Any
    cm: CascadeModel


@dataclass(frozen=True)
class _Gain:
    """The state-feedback gain, the closed- and open-loop poles of the model, the replaced open-loop poles."""

    K: np.ndarray
    closed_loop: np.ndarray
    open_loop: np.ndarray
    replaced: np.ndarray | None


def _design_model(model: Any, h2: Any, o: StateFeedbackOptions, method: str) -> _DesignModel:
    """Model reduction / augmentation: H1, H2, the measurement filter appended to H1, the eq. 6.7 model."""
    t1, t2, refs = _submodels(model, h2)
    filt = None
    t1_model = t1
    if o.measurement_filter is not None:
        from flexid.signals.filters import butterworth

        if t1.dt is None:
            raise DesignError(f"{method}: H1 must be discrete")
        order, fc = o.measurement_filter
        filt = butterworth(int(order), float(fc), 1.0 / t1.dt)
        t1_model = filt.transfer_function(input=t1.output, output=t1.output).series(t1)
    cm = CascadeModel(t1_model, t2)
    for name in ("f_dominant", "f_estimator"):
        f = getattr(o, name)
        if not f < 0.5 / cm.dt:
            raise DesignError(f"{method}: {name} must be in (0, {0.5 / cm.dt:g}) Hz (Nyquist), got {f}")
    return _DesignModel(t1, t2, refs, filt, cm)


def _feedback_gain(cm: CascadeModel, o: StateFeedbackOptions, method: str, c_y: np.ndarray, a_p2: float) -> _Gain:
    """Gain computation: ``K`` by pole placement (the replacing rule or ``poles``) or LQR."""
    open_loop = np.linalg.eigvals(cm.F)
    replaced = None
    if method == "pole-placement":
        if o.poles is not None:
            desired = _check_poles(np.asarray(o.poles, complex), cm.n, method)
        else:
            desired, replaced = replaced_pole_targets(open_loop, cm.dt, o.f_dominant)
        K = _acker(cm.F, cm.G, desired, method)
    else:
        import control

        q = (1.0 / 1e-3**2) if o.q_weight is None else float(o.q_weight)
        r = (1.0 / 2.0**2) if o.r_weight is None else float(o.r_weight)
        Q = q * np.outer(c_y, c_y) / a_p2**2 + 1e-9 * np.eye(cm.n)
        try:
            Kl, _, _ = control.dlqr(cm.F, cm.G.reshape(-1, 1), Q, np.array([[r]]))
        except Exception as e:  # python-control raises plain ValueError/LinAlgError
            raise DesignError(f"lqr: no stabilising solution of the Riccati equation ({e})") from None
        K = np.asarray(Kl, float).ravel()
    cl = np.linalg.eigvals(cm.F - np.outer(cm.G, K))
    if np.max(np.abs(cl)) >= 1.0:
        raise DesignError(f"{method}: the designed loop is unstable on the model (largest |z| = "
                          f"{np.max(np.abs(cl)):.4f})")
    return _Gain(K, cl, open_loop, replaced)


def _observer(cm: CascadeModel, o: StateFeedbackOptions) -> tuple[np.ndarray, np.ndarray]:
    """Observer: the reduced-order estimator's gain ``L`` and its z-plane poles, on the first ``n1`` states."""
    A1 = cm.F[:cm.n1, :cm.n1]
    c1 = cm.c_strain[:cm.n1]
    if o.estimator_poles is not None:
        ep = _check_poles(np.asarray(o.estimator_poles, complex), cm.n1, "estimator")
    else:
        ep = np.exp(np.array(_pattern(cm.n1, 2 * np.pi * o.f_estimator, (0.707,))) * cm.dt)
    gain = current_estimator_gain if o.estimator == "current" else prediction_estimator_gain
    return gain(A1, c1, ep, "estimator"), ep


def _feedforward_gain(cm: CascadeModel, method: str, a_p1: float, a_p2: float) -> float:
    """Desired states and feedforward: ``1/N_a`` of eq. 3.26 (the runtime builds the states from it)."""
    inv_na = cm.inv_na(a_p1, a_p2)
    if not (np.isfinite(inv_na) and inv_na != 0):
        raise DesignError(f"{method}: the model has no rigid-body gain (1/N_a = {inv_na}); H2 numerator sums to "
                          f"{cm.c2_sum:g}")
    return inv_na


def _filter_settings(filt: Any) -> dict | None:
    """Filter: the measurement filter as the runtime applies it (coefficients, order, cut-off)."""
    if filt is None:
        return None
    return {"b": filt.b.tolist(), "a": filt.a.tolist(), "order": int(filt.order), "cutoff_hz": float(filt.cutoff_hz)}


@takes_options(StateFeedbackOptions)
def design_state_feedback(model: Any, h2: Any = None, *, method: str = "pole-placement",
                          source: InputRef | None = None, options: StateFeedbackOptions) -> Controller:
    """State feedback with estimator, feedforward and near-target actions (thesis 3.4-3.5, 6.4).

    Parameters
    ----------
    model : Result or TransferFunction
        A series result (``flexid.identify.arx.series_submodels``: stages ``H1``, ``H2``)
        or H1 (torque -> strain, ``nk >= 1``) when ``h2`` is given.
    h2 : Result or TransferFunction, optional
        H2 (strain -> theta_m) with the denominator ``1 -2 1``.
    method : {"pole-placement", "lqr"}
    f_dominant : float
        Frequency [Hz] of the replacing poles (thesis 6.4.2: 7 Hz on the real setup; the
        design is checked on the plant).
    poles : sequence of complex, optional
        All closed-loop z-plane poles instead of the rule.
    f_estimator : float
        Estimator bandwidth [Hz] (thesis 6.4.1: 20 Hz), pairs with zeta = 0.707.
    estimator_poles : sequence of complex, optional
        Estimator z-plane poles (``n1`` of them).
    estimator : {"current", "prediction"}
        Reduced-order current estimator (eq. 3.19-3.21, the thesis' choice: it uses the
        measurement of the same sample) or prediction estimator (one sample older).
    q_weight, r_weight : float, optional
        LQR: ``Q = q c_y^T c_y / a_p2^2`` on the tracked output, ``R = r`` (defaults:
        1/(1 mrad)^2 and 1/(2 N m)^2, Bryson's rule; with 1/(20 N m)^2 the loop is stable on
        the identified model but unstable on the plant, like pole placement above ~6 Hz).
    tip : (a_p1, a_p2), optional
        Static tip relation ``y = a_p1 strain + a_p2 theta_m`` (eq. 6.6, [m], [m/rad]); the
        reference is then the tip (task angle times ``a_p2``). Default: track the motor angle.
    ki : float, optional
        Integral gain [N m / (output unit s)]; default ``K_static 2 pi ki_hz``.
    delta_i : float, optional
        Integral action zone around the final position [output units]; default 2.5 mm
        (thesis 6.4.3) for the tip, 3 mrad for the motor angle.
    delta_m : float, optional
        Phasing-out threshold on ``V = (theta_m - theta_md)^2`` (eq. 3.29) [rad^2]; default
        (1.8 mrad)^2 (1.5 mm of tip arc).
    phasing_scope : {"all", "rigid"}
        ``"all"`` (eq. 3.28): phase out the whole state feedback; ``"rigid"``: only the
        feedback of the motor-angle states, keeping the strain-state feedback that damps
        the beam (suppresses the ringing on a stuck motor, but the motor then keeps moving).
    integral, phasing : bool
        Switch the near-target actions.
    phasing_measure : {"position", "energy"}
        ``V`` of eq. 3.28: ``"position"`` is eq. 3.29, ``V = (theta_m - theta_md)^2``
        [rad^2]; ``"energy"`` adds the energy of the beam vibration, as the peak
        potential energy over one period of the clamped mode expressed in tip arc,
        ``(a_p1/a_p2)^2 max (strain - strain_d)^2`` [rad^2] (the "total energy in the
        controlled modes" that 3.5.2 suggests). Eq. 3.29 is the default: with the
        energy measure the feedback stays on while the beam rings on a stuck motor and
        the stick-slip hunting it causes is worse in simulation (see the tests).
    friction : float or Result, optional
        Identified motor Coulomb friction ``F_m`` [N m] (or a friction result, e.g. of
        :func:`flexid.identify.friction.fit_breakaway`, with ``Fm``/``Fm1``) for the
        cancelling torque of eq. 5.22 / 8.11 on the motor velocity (backward difference
        of the measured angle). Default: no compensation.
    deadband, fraction, ramp : float, float, bool
        Compensation dead band ``th'_tr`` [rad/s], compensated part (0.9), and the
        linear ramp of eq. 8.12 inside the dead band instead of zero.
    phase_compensation : bool
        Scale the compensation torque by the phasing-out factor ``V/delta_m`` as well
        (eq. 3.28 phases out the whole control torque ``T``, of which the compensation
        is part, eq. 5.21); it is zero at rest anyway.
    desired_states : {"inverse", "quasi-static"}
        ``"quasi-static"``: the desired states and feedforward of eq. 6.11-6.20 (rigid
        acceleration feedforward, quasi-static strain). ``"inverse"`` (default): input
        and states by stable inversion of the identified model so that its tip follows
        the reference exactly (:func:`inverse_reference`; the "desired states based on
        the total dynamic model" of 4.5.5 / 7.4). The quasi-static states leave a
        dynamic tracking error of a few mm (the beam lags its quasi-static deflection
        while decelerating, 2 mm at the stop) that rings the beam once the motor sticks.
    max_torque : float
        Torque limit [N m] the law saturates to.
    measurement_filter : (order, cutoff_hz), optional
        Butterworth low-pass applied to the measured strain and motor angle (thesis 6.3.3,
        eq. 6.5: order 2 at 10 Hz against spill-over), appended to the model: the first
        block becomes ``Hf H1`` (its poles are copied to the closed loop by the pole rule)
        and the motor-angle states are the filtered angles (eq. 6.13-6.14).
    source : InputRef, optional
        Provenance of the model file.

    Returns
    -------
    Controller
        ``arrays``: ``F, G, K, L, c_strain, c_theta``; ``settings``: ``N_a``, ``n1``, gains.

    Raises
    ------
    DesignError
        Wrong model kind, uncontrollable/unobservable model, poles outside the unit circle.
    """
    o = options
    if method not in METHOD_OPTIONS:
        raise OptionError(f"design_state_feedback: method must be 'pole-placement' or 'lqr', got {method!r}")
    refuse_inapplicable(method, o, METHOD_OPTIONS[method])
    dm = _design_model(model, h2, o, method)
    t1, t2, cm = dm.t1, dm.t2, dm.cm
    a_p1, a_p2 = (0.0, 1.0) if o.tip is None else (float(o.tip[0]), float(o.tip[1]))
    c_y = a_p2 * cm.c_theta + a_p1 * cm.c_strain
    F_c = _coulomb_level(o.friction)
    g = _feedback_gain(cm, o, method, c_y, a_p2)
    K = g.K
    L, ep = _observer(cm, o)
    inv_na = _feedforward_gain(cm, method, a_p1, a_p2)
    k_static = float(K[cm.n1] + K[cm.n1 + 1]) / a_p2
    settings = {"measurement_filter": _filter_settings(dm.filt),
                "estimator": o.estimator, "N_a": 1.0 / inv_na, "N_a_units": "N*m*s^2/output", "n1": cm.n1,
                "a_p1": a_p1, "a_p2": a_p2, "f_dominant_hz": o.f_dominant, "f_estimator_hz": o.f_estimator,
                "ki": _ki(o, k_static), "delta_i": _delta_i(o, o.tip is not None), "delta_m": _delta_m(o),
                "integral": bool(o.integral), "phasing": bool(o.phasing), "phasing_scope": o.phasing_scope,
                "desired_states": o.desired_states,
                "phasing_measure": o.phasing_measure, "energy_window": _clamped_period_samples(t2, cm.dt),
                "friction_Fm": F_c, "deadband_rad_s": float(o.deadband), "fraction": float(o.fraction),
                "phase_compensation": bool(o.phase_compensation),
                "ramp": bool(o.ramp),
                "max_torque": float(o.max_torque), "k_static": k_static, "h1_dc": cm.h1_dc, "a_sum": cm.a_sum,
                "output": "tip" if o.tip is not None else "theta_m",
                "h1": {"num": t1.num.tolist(), "den": t1.den.tolist()},
                "h2": {"num": t2.num.tolist(), "den": t2.den.tolist()},
                "replaced_open_loop_poles": [] if g.replaced is None else
                [[float(p.real), float(p.imag)] for p in g.open_loop[g.replaced]]}
    if method == "lqr":
        settings.update({"q_weight": o.q_weight, "r_weight": o.r_weight})
    src = source if source is not None else (dm.refs[0] if dm.refs else None)
    return Controller(method=method, plant="one-link-beam", dt=cm.dt,
                      arrays={"F": cm.F, "G": cm.G, "K": K, "L": L, "c_strain": cm.c_strain, "c_theta": cm.c_theta,
                              "estimator_poles": ep},
                      settings=settings, source=src, design_poles=g.closed_loop)



class LinearRuntime:
    """The sampled law of a :func:`design_state_feedback` controller on a ``joint`` task.

    ``step(k, y)`` takes the measured ``theta_m`` [rad] and ``strain`` [1] at sample ``k``
    and returns the torque [N m] (shape (1,)).
    """

    signals = ("theta_m", "strain")

    def __init__(self, ctrl: Controller, task: Any, *, torque_limits: np.ndarray | None = None) -> None:
        from flexid.control.tasks import get_task

        task = get_task(task)
        if task.kind != "joint":
            raise OptionError(f"controller '{ctrl.method}': task '{task.name}' is a '{task.kind}' task; the one-link "
                              f"state feedback needs a joint-angle task such as 'one-link-6.4.3'")
        s = self.s = dict(ctrl.settings)
        # the options read back into the design's options type: a key the file lacks takes the design's default
        o = self.o = settings_options(StateFeedbackOptions, s, f"controller '{ctrl.method}'")
        self.ctrl, self.task = ctrl, task
        self.dt = ctrl.dt
        self.F, self.G = ctrl.array("F"), ctrl.array("G")
        self.K, self.L = ctrl.array("K"), ctrl.array("L")
        self.c_strain = ctrl.array("c_strain")
        self.n1 = int(s["n1"])
        self.a_p1, self.a_p2 = float(s["a_p1"]), float(s["a_p2"])
        self.ki, self.delta_i, self.delta_m = _ki(o, s["k_static"]), _delta_i(o, s["output"] == "tip"), _delta_m(o)
        self.N = task.n_samples(self.dt)
        lim = float(o.max_torque) if torque_limits is None else float(np.min(np.asarray(torque_limits)))
        self.umax = lim
        prof = task.profile()
        t = np.arange(self.N) * self.dt
        theta_task = np.asarray(prof.position(t), float).reshape(-1)
        # the torque is held over [t_k, t_k+1): feedforward from the mid-sample acceleration
        acc_task = np.asarray(prof.acceleration(t + 0.5 * self.dt), float).reshape(-1)
        self.mf = s.get("measurement_filter")
        if self.mf:
            from scipy.signal import lfilter_zi

            self._fb, self._fa = np.asarray(self.mf["b"], float), np.asarray(self.mf["a"], float)
            self._zi0 = lfilter_zi(self._fb, self._fa)
        y_d = self.a_p2 * theta_task
        uff, xd, theta_d, eps_d = self._quasi_static_states(y_d, acc_task)
        if o.desired_states == "inverse":
            uff, xd, theta_d, eps_d = self._inverse_states(y_d, theta_d, ctrl.array("c_theta"))
        self.uff, self.xd, self.theta_d, self.y_d = uff, xd, theta_d, y_d
        self.k_end = int(math.ceil(task.T / self.dt))
        self.y_final = float(y_d[-1])
        self.theta_final = float(theta_d[-1])
        self.eps_final = float(eps_d[-1])
        self.n_window = int(s["energy_window"]) if "energy_window" in s else _clamped_period_samples(
            TransferFunction(s["h2"]["num"], s["h2"]["den"], self.dt), self.dt)
        self.reset()

    def _filtered(self, v: np.ndarray) -> np.ndarray:
        """``v`` through the measurement filter, started at rest at ``v[0]`` (eq. 6.14)."""
        from scipy.signal import lfilter

        return lfilter(self._fb, self._fa, v, zi=self._zi0 * v[0])[0]

    def _quasi_static_states(self, y_d: np.ndarray, acc_task: np.ndarray):
        """Desired states of eq. 6.11-6.20: ``(u_ff, x_d, theta_d, strain_d)``."""
        s = self.s
        uff = float(s["N_a"]) * self.a_p2 * acc_task
        eps_d = float(s["h1_dc"]) * uff
        theta_d = (y_d - self.a_p1 * eps_d) / self.a_p2
        ytil = uff / float(s["a_sum"])
        xd = np.zeros((self.F.shape[0], self.N))
        for i in range(self.n1):
            xd[i, i + 1:] = ytil[: self.N - i - 1]
            xd[i, : i + 1] = ytil[0]
        theta_df = self._filtered(theta_d) if self.mf else theta_d
        xd[self.n1] = theta_df
        xd[self.n1 + 1, 1:] = theta_df[:-1]
        xd[self.n1 + 1, 0] = theta_df[0]
        return uff, xd, theta_d, eps_d

    def _inverse_states(self, y_d: np.ndarray, theta_qs: np.ndarray, c_theta: np.ndarray):
        """Desired states by stable inversion of the model (:func:`inverse_reference`), of the filtered tip
        with the measurement filter: ``(u_ff, x_d, theta_d, strain_d)``."""
        y_t = self._filtered(y_d) if self.mf else y_d
        c_y = self.a_p2 * c_theta + self.a_p1 * self.c_strain
        uff, xd = inverse_reference(self.F, self.G, c_y, y_t)
        theta_d = xd[self.n1] if not self.mf else theta_qs
        return uff, xd, theta_d, self.c_strain @ xd

    def reset(self) -> None:
        self.xt = np.zeros(self.n1)
        self.th_prev: float | None = None
        self._zth = None
        self._zeps = None
        self.Ti = 0.0
        self.u_last = 0.0
        self.th_raw_prev: float | None = None
        self._eps_hist: list[float] = []

    # state for linearisation: [x~ (n1), theta_prev, Ti]
    def equilibrium_state(self) -> np.ndarray:
        """Internal state at rest on the final position (for linearising the loop)."""
        v = [np.zeros(self.n1), [self.theta_final]]
        if self.mf:
            v += [self._zi0 * self.theta_final, self._zi0 * self.eps_final]
        return np.concatenate(v)

    def get_state(self) -> np.ndarray:
        v = [self.xt, [self.th_prev if self.th_prev is not None else 0.0]]
        if self.mf:
            v += [self._zth, self._zeps]
        return np.concatenate(v)

    def set_state(self, v: np.ndarray) -> None:
        self.xt = np.array(v[: self.n1], float)
        self.th_prev = float(v[self.n1])
        if self.mf:
            m = self._zi0.size
            self._zth = np.array(v[self.n1 + 1: self.n1 + 1 + m], float)
            self._zeps = np.array(v[self.n1 + 1 + m: self.n1 + 1 + 2 * m], float)

    def step(self, k: int, y: dict[str, float], *, linear: bool = False) -> np.ndarray:
        """Torque at sample ``k`` from the measurements ``y``; ``linear`` skips integral/phasing/saturation."""
        th_raw = float(y["theta_m"])
        eps_raw = float(y["strain"])
        th, eps = th_raw, eps_raw
        if self.mf:
            from scipy.signal import lfilter

            if self._zth is None:
                self._zth, self._zeps = self._zi0 * th_raw, self._zi0 * eps_raw
            out, self._zth = lfilter(self._fb, self._fa, [th_raw], zi=self._zth)
            th = float(out[0])
            out, self._zeps = lfilter(self._fb, self._fa, [eps_raw], zi=self._zeps)
            eps = float(out[0])
        if self.th_prev is None:
            self.th_prev = th
        kk = min(int(k), self.N - 1)
        innov = eps - self.c_strain[: self.n1] @ self.xt
        prediction = self.o.estimator == "prediction"
        xh1 = self.xt if prediction else self.xt + self.L * innov
        x = np.concatenate([xh1, [th, self.th_prev]])
        self.x_hat = x
        dx = x - self.xd[:, kk]
        u_flex = -float(self.K[: self.n1] @ dx[: self.n1])
        u_rigid = -float(self.K[self.n1:] @ dx[self.n1:])
        u_fb = u_flex + u_rigid
        o = self.o
        scale = 1.0                                         # phasing-out factor V / delta_m
        if linear:
            u = self.uff[kk] + u_fb
        else:
            y_meas = self.a_p2 * th_raw + self.a_p1 * eps_raw
            e = self.y_final - y_meas
            if o.integral and abs(e) < self.delta_i:
                self.Ti += self.ki * self.dt * e
            if o.phasing_measure == "energy":
                self._eps_hist.append(eps_raw - self.eps_final)
                if len(self._eps_hist) > self.n_window:
                    del self._eps_hist[0]
            if o.phasing and kk >= self.k_end:
                V = (th_raw - self.theta_final) ** 2
                if o.phasing_measure == "energy":
                    V += (self.a_p1 / self.a_p2) ** 2 * max(d * d for d in self._eps_hist)
                if V < self.delta_m:
                    scale = V / self.delta_m
                    if o.phasing_scope == "rigid":
                        u_fb = u_flex + u_rigid * V / self.delta_m
                    else:
                        u_fb *= V / self.delta_m
            u = float(np.clip(self.uff[kk] + u_fb + self.Ti, -self.umax, self.umax))
        Tc = 0.0
        if not linear and o.friction is not None:
            from flexid.control.friction_compensation import coulomb_compensation

            v = 0.0 if self.th_raw_prev is None else (th_raw - self.th_raw_prev) / self.dt
            Tc = float(coulomb_compensation(v, F=o.friction, deadband=o.deadband, fraction=o.fraction,
                                            ramp=bool(o.ramp)))
            if o.phase_compensation:
                Tc *= scale
        self.th_raw_prev = th_raw
        # the estimator sees the torque before compensation (the compensation cancels the
        # plant friction the model leaves out)
        self.xt = self.F[: self.n1, : self.n1] @ xh1 + self.G[: self.n1] * u
        u = float(np.clip(u + Tc, -self.umax, self.umax))
        if prediction:
            self.xt = self.xt + self.L * innov
        self.th_prev = th
        self.u_last = u
        return np.array([u])


def _register(method: str, what: str) -> None:
    def design(model: Any, h2: Any = None, **options: Any) -> Controller:
        return design_state_feedback(model, h2, method=method, **options)

    register(method, design, runtime=LinearRuntime, options=StateFeedbackOptions, takes_h2=True, description=what,
             only=METHOD_OPTIONS[method])


_register("pole-placement", "one-link beam: state feedback by pole placement and a current estimator (thesis 6.4)")
_register("lqr", "one-link beam: LQR state feedback and a current estimator")
