"""Generalized nonlinear decoupling for the two-link robot with a flexible joint (thesis ch. 4, 8.4-8.5).

The model of eq. 8.7 in the coordinates ``q = [theta_m1, theta_l2, q_j1]`` (actuated
``q0 = [theta_m1, theta_l2]``, flexible ``qf = [q_j1]``, ``theta_l1 = theta_m1 + q_j1``):

    M(theta_l2) q'' + F(x) = [T1, T2, 0]^T,     W = M^-1 = [[W11, W12], [W12^T, W22]]

is built from the identified parameters (``Im1, Cm1, Kj1, A1, A2, Ac, Cm2`` and the
Coulomb levels ``Fm1, Fm2``) through the plant's own equations of motion
(:class:`flexid.plants.TwoLinkFlexibleJoint` instantiated with the *identified* values, so
the law never sees the simulated plant's truth). Control law (eq. 4.12-4.15, 8.8-8.10):

    T = T_ff + W11^-1(theta_l2d) T_fb,       T_fb = -K (x^ - x_d)
    T_ff = F0(x_d) + W11^-1 W12 Ff(x_d) + W11^-1 q0''_d

* ``K`` (2 x 6) by pole placement on the model linearised at the final position
  (eq. 4.16-4.20), zero-order-hold discretised; default continuous poles of 8.4.2
  ``-2 pi [1.91, 2.33, 2.75 (1 +- i), 3.18 (1 +- i)]`` rad/s;
* the feedforward uses the desired motion at the middle of each sample interval (the
  torque is held over it; at the sample instant it would lag by half a sample);
* desired states (5.4.2, 8.4.2): link angles, velocities, accelerations by inverse
  kinematics of the Cartesian line (order-9 profile), ``q_j1d`` from the link equation
  (8.3) with the desired motion, ``theta_m1d = theta_l1d - q_j1d``, derivatives by
  central differences on a 10x finer grid;
* state estimation (8.4.1): nonlinear current estimator - measurement update with a
  constant gain ``L`` (pole placement at ``-2 pi [10, 10, 10 (1 +- i), 15 (1 +- i)]`` on the
  linearised, discretised model at the final position), time update by integrating the
  nonlinear model over one sample (one RK4 step here; the thesis used a first-order rule)
  with the law's torque *before* friction compensation (the compensation cancels the
  plant friction the model leaves out);
* Coulomb compensation at 90 % with a velocity dead band (eq. 8.11), through
  :func:`flexid.control.friction_compensation.coulomb_compensation`, on the estimated
  motor velocities;
* integral action near the target and phasing out of the feedback once the reference
  has stopped (8.4.3, eq. 3.27-3.29), on the motor positions; the phasing factor scales
  the Coulomb compensation too, and an axis' integral is reset when its error changes
  sign (anti-windup; see :func:`design_decoupling`).

Baseline (8.5.1, eq. 8.13): rigid nonlinear decoupling - the rigid model
``M11 theta'' + F_r = T`` with ``theta_m1`` taken for ``theta_l1``, computed torque
``T = F_r(theta_d) + M11(theta_l2d) (theta''_d - Kp e - Kd e')`` at 1.5 Hz (critically
damped), velocities from a double-integrator current estimator per axis (poles at
15 Hz); no friction compensation, integral action or phasing out (the thesis' baseline).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import warnings
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from flexid.control.controller import Controller, DesignError
from flexid.control.options import (deadband_option, fraction_option, integral_option, is_poles,
                                    phase_compensation_option, phasing_option, phasing_scope_option, ramp_option,
                                    refuse_inapplicable, settings_options)
from flexid.control.registry import register
from flexid.control.tasks import Task, check_workspace, get_task, link_reference
from flexid.errors import OptionError
from flexid.identify.options import finite_positive, finite_real, option, takes_options
from flexid.results import InputRef, Result

__all__ = ["TWO_LINK_PARAMS", "FlexibleJointModel", "params_from_result", "design_decoupling",
           "DecouplingOptions", "DecouplingRuntime", "desired_states", "DEFAULT_POLES_HZ", "DEFAULT_ESTIMATOR_POLES_HZ"]

#: dynamic parameters a regression result must provide (thesis Table 8.1)
TWO_LINK_PARAMS = ("Im1", "Cm1", "Fm1", "Kj1", "A1", "A2", "Ac", "Cm2", "Fm2")
#: 8.4.2 controller poles, as (frequency [Hz], damping); pairs where damping < 1
DEFAULT_POLES_HZ = ((1.91, 1.0), (2.33, 1.0), (2.75 * math.sqrt(2), 1 / math.sqrt(2)),
                    (3.18 * math.sqrt(2), 1 / math.sqrt(2)))
#: 8.4.1 estimator poles
DEFAULT_ESTIMATOR_POLES_HZ = ((10.0, 1.0), (10.0, 1.0), (10.0 * math.sqrt(2), 1 / math.sqrt(2)),
                              (15.0 * math.sqrt(2), 1 / math.sqrt(2)))
_P = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])  # q_old = P q_new


def _s_poles(spec: Sequence[tuple[float, float]]) -> np.ndarray:
    out: list[complex] = []
    for f, z in spec:
        w = 2 * np.pi * f
        if z >= 1.0:
            out.append(complex(-w))
        else:
            wd = w * math.sqrt(1 - z * z)
            out += [complex(-z * w, wd), complex(-z * w, -wd)]
    return np.array(out)


def params_from_result(result: Result, plant: str = "two-link-flexible-joint", *,
                       fill_defaults: Sequence[str] = ("l1", "l2")) -> tuple[Any, list[str]]:
    """Plant parameter set from a result whose ``names`` cover the dynamic parameters.

    Parameters missing from the result are taken from the plant defaults only if named
    in ``fill_defaults`` (the geometry ``l1, l2`` by default: a dynamic regression does
    not estimate it); the names filled are returned so they can be recorded.
    """
    from flexid.plants.base import get_plant

    if not isinstance(result, Result):
        raise DesignError(f"decoupling: needs a parameter result, got {type(result).__name__}")
    cls = type(get_plant(plant))
    fields = [f.name for f in dataclasses.fields(cls.params_type)]
    have = set(result.names)
    if not have & set(TWO_LINK_PARAMS):
        kind = "a transfer function" if result.model is not None else f"parameters {', '.join(result.names) or 'none'}"
        raise DesignError(f"decoupling: result '{result.name}' (method '{result.method}') holds {kind}, not the "
                          f"plant parameters {', '.join(TWO_LINK_PARAMS)} of a regression result; use --method "
                          f"pole-placement for an ARX model of the one-link beam")
    values: dict[str, float] = {}
    filled: list[str] = []
    missing: list[str] = []
    defaults = cls.params_type()
    for f in fields:
        if f in have:
            values[f] = float(result[f])
        elif f in fill_defaults:
            values[f] = float(getattr(defaults, f))
            filled.append(f)
        else:
            missing.append(f)
    if missing:
        raise DesignError(f"decoupling: result '{result.name}' has no parameter(s) {', '.join(missing)} "
                          f"(has: {', '.join(result.names)}); pass fill_defaults={missing} to take the plant "
                          f"defaults for them")
    try:
        cls(cls.params_type(**values))
    except OptionError as e:
        raise DesignError(f"decoupling: result '{result.name}' gives an invalid model: {e}") from None
    return cls.params_type(**values), filled


class FlexibleJointModel:
    """The identified model in the coordinates of eq. 8.7 (``[theta_m1, theta_l2, q_j1]``)."""

    def __init__(self, params: Any) -> None:
        from flexid.plants.two_link import TwoLinkFlexibleJoint

        self.params = params
        self.robot = TwoLinkFlexibleJoint(params)

    def M(self, q: np.ndarray) -> np.ndarray:
        return _P.T @ self.robot.mass_matrix(_P @ q) @ _P

    def W(self, q: np.ndarray) -> np.ndarray:
        return np.linalg.inv(self.M(q))

    def F(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Smooth forces (no Coulomb friction), shape (3,)."""
        return _P.T @ self.robot.smooth_forces(_P @ q, _P @ qd)

    def f(self, x: np.ndarray, T: np.ndarray) -> np.ndarray:
        """State derivative ``[q', W ([T, 0] - F)]``."""
        q, qd = x[:3], x[3:]
        rhs = np.array([T[0], T[1], 0.0]) - self.F(q, qd)
        return np.concatenate([qd, np.linalg.solve(self.M(q), rhs)])

    def rk4(self, x: np.ndarray, T: np.ndarray, dt: float) -> np.ndarray:
        k1 = self.f(x, T)
        k2 = self.f(x + 0.5 * dt * k1, T)
        k3 = self.f(x + 0.5 * dt * k2, T)
        k4 = self.f(x + dt * k3, T)
        return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def linearize(self, q: np.ndarray, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B_fb, B_T)`` at rest at ``q``: eq. 4.20 input ``T_fb`` and the torque input."""
        z = np.zeros(3)
        Kq = np.zeros((3, 3))
        Cq = np.zeros((3, 3))
        for j in range(3):
            d = np.zeros(3)
            d[j] = eps
            Kq[:, j] = (self.F(q + d, z) - self.F(q - d, z)) / (2 * eps)
            Cq[:, j] = (self.F(q, d) - self.F(q, -d)) / (2 * eps)
        W = self.W(q)
        A = np.block([[np.zeros((3, 3)), np.eye(3)], [-W @ Kq, -W @ Cq]])
        W11, W12 = W[:2, :2], W[:2, 2:]
        Bfb = np.vstack([np.zeros((3, 2)), np.eye(2), W12.T @ np.linalg.inv(W11)])
        BT = np.vstack([np.zeros((3, 2)), W[:, :2]])
        return A, Bfb, BT


def _zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.linalg import expm

    n, m = B.shape
    E = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return E[:n, :n], E[:n, n:]


def _final_pose(task: Task, l1: float, l2: float) -> np.ndarray:
    from flexid.control.tasks import _ik

    t1, t2 = _ik(task, l1, l2, np.array([task.end[0]]), np.array([task.end[1]]))
    return np.array([float(t1[0]), float(t2[0])])


def desired_states(model: FlexibleJointModel, task: Task, dt: float, n_samples: int, *,
                   t0: float = 0.0) -> dict[str, np.ndarray]:
    """Desired states of the flexible model along a line task (5.4.2, 8.4.2).

    Returns ``{"x": (6, N), "qdd0": (2, N), "theta": (5, 2, N) link derivatives, "tip": (2, N)}``.
    """
    p = model.params
    sub = 10
    ref = link_reference(task, p.l1, p.l2, dt / sub, (n_samples - 1) * sub + 1, t0=t0)
    th, thd, thdd = ref.theta[0], ref.theta[1], ref.theta[2]
    n = th.shape[1]
    qj = np.empty(n)
    for i in range(n):
        qo = np.array([th[0, i], th[0, i], th[1, i]])
        qdo = np.array([thd[0, i], thd[0, i], thd[1, i]])
        qddo = np.array([thdd[0, i], thdd[0, i], thdd[1, i]])
        M = model.robot.mass_matrix(qo)
        h = model.robot.smooth_forces(qo, qdo)  # spring term is 0 with q_j1 = 0
        qj[i] = -(M[1] @ qddo + h[1]) / p.Kj1
    h_f = dt / sub
    qjd = np.gradient(qj, h_f, edge_order=2)
    qjdd = np.gradient(qjd, h_f, edge_order=2)
    sl = slice(0, n, sub)
    thm = th[0, sl] - qj[sl]
    x = np.vstack([thm, th[1, sl], qj[sl], thd[0, sl] - qjd[sl], thd[1, sl], qjd[sl]])
    qdd0 = np.vstack([thdd[0, sl] - qjdd[sl], thdd[1, sl]])
    return {"x": x, "qdd0": qdd0, "theta": ref.theta[:, :, sl], "tip": ref.tip[:, sl]}


def _feedforward(model: FlexibleJointModel, x: np.ndarray, qdd0: np.ndarray) -> np.ndarray:
    N = x.shape[1]
    T = np.empty((2, N))
    for k in range(N):
        q, qd = x[:3, k], x[3:, k]
        W = model.W(q)
        W11i = np.linalg.inv(W[:2, :2])
        F = model.F(q, qd)
        T[:, k] = F[:2] + W11i @ W[:2, 2:] @ F[2:] + W11i @ qdd0[:, k]
    return T


def _rigid_terms(p: Any, th: np.ndarray, thd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(M_r, F_r)`` of eq. 8.13 at one configuration."""
    c, s = math.cos(th[1]), p.Ac * math.sin(th[1])
    a11, a12 = p.A1 + 2 * p.Ac * c, p.A2 + p.Ac * c
    M = np.array([[p.Im1 + a11, a12], [a12, p.A2]])
    F = np.array([p.Cm1 * thd[0] - s * (2 * thd[0] * thd[1] + thd[1] ** 2), p.Cm2 * thd[1] + s * thd[0] ** 2])
    return M, F


def _check_torques(T: np.ndarray, limits: np.ndarray, task: Task, dt: float, who: str) -> None:
    for j in range(T.shape[0]):
        peak = float(np.max(np.abs(T[j])))
        if peak > limits[j]:
            k = int(np.argmax(np.abs(T[j])))
            raise DesignError(f"{who}: task '{task.name}' needs {peak:.1f} N m on torque{j + 1} at t = {k * dt:.3f} s "
                              f"(feedforward of the identified model), past the limit {limits[j]:g} N m; "
                              f"slow the motion down (T = {task.T:g} s)")


@dataclass(frozen=True)
class DecouplingOptions:
    """The options of :func:`design_decoupling` (``decoupling``, ``rigid-decoupling``). Made and read back
    like :class:`flexid.control.linear.StateFeedbackOptions` (see :mod:`flexid.control.options`)."""

    task: Task | str = option("two-link-line", "Line task the decoupling gains are designed for (two-link).",
                              rule="a task name or Task", check=lambda v: isinstance(v, (str, Task)))
    plant: str = option("two-link-flexible-joint", "Plant the decoupling law is written for.",
                        rule="a plant name", check=lambda v: isinstance(v, str))
    poles: Sequence[complex] | None = option(None, "Closed-loop poles instead of the rule: z-plane (one-link) or "
                                                   "continuous [rad/s] (two-link), e.g. 0.9+0.1j,0.9-0.1j.",
                                             rule="a list of finite poles", check=is_poles)
    estimator_poles: Sequence[complex] | None = option(None, "Estimator poles instead of the rule: z-plane "
                                                             "(one-link) or continuous [rad/s] (two-link).",
                                                       rule="a list of finite poles", check=is_poles)
    dt: float | None = option(None, "Control sample time [s] (default: the plant's, 100 Hz).", units="s",
                              rule="a finite time > 0 s", check=finite_positive)
    f_rigid: float = option(1.5, "Bandwidth of the rigid decoupling baseline [Hz] (8.5.1).", units="Hz",
                            rule="> 0 Hz", check=finite_positive)
    friction: bool = option(True, "Coulomb compensation of the identified F_m1, F_m2 (eq. 8.11).",
                            negated="No Coulomb compensation of the identified friction (two-link).")
    deadband: float = deadband_option()
    fraction: float = fraction_option()
    ramp: bool = ramp_option()
    integral: bool = integral_option()
    ki_hz: float = option(1.0, "Integral gain as a frequency [Hz] times the loop's static stiffness.", units="Hz",
                          rule="a finite frequency >= 0 Hz", check=lambda v: finite_real(v) and v >= 0)
    delta_i: float = option(5e-3, "Integral action zone around the target [rad] (two-link: 5 mrad).", units="rad",
                            rule="a finite zone > 0 rad", check=finite_positive)
    phasing: bool = phasing_option()
    delta_m: float = option((2e-3) ** 2, "Phasing-out threshold on V [rad^2] (two-link: (2 mrad)^2).",
                            units="rad^2", rule="a finite threshold > 0 rad^2", check=finite_positive)
    phasing_on: str = option("motor", "Phasing-out V on the motor angles (eq. 3.29) or the link angles.",
                             choices=("link", "motor"))
    phasing_scope: str = phasing_scope_option()
    phase_compensation: bool = phase_compensation_option()
    integral_reset: bool = option(True, "Anti-windup: drop an axis' integral torque when its error changes sign.",
                                  negated="No anti-windup reset of the integral torque.")
    gain_table: int = option(0, "0: constant gains; n >= 2: gains placed at n poses along the path (4.5.4).",
                             rule="0 (constant gains) or >= 2 poses",
                             check=lambda v: isinstance(v, numbers.Integral) and not isinstance(v, bool)
                             and (v == 0 or v >= 2))
    fill_defaults: Sequence[str] = option(("l1", "l2"), "Parameters to take from the plant defaults, e.g. l1,l2.",
                                          rule="a list of parameter names",
                                          check=lambda v: isinstance(v, (list, tuple))
                                          and all(isinstance(x, str) for x in v))

    #: field -> controller settings key, for the options the runtime reads back
    SETTINGS_KEYS: ClassVar[Mapping[str, str]] = MappingProxyType({
        "integral": "integral", "integral_reset": "integral_reset", "phasing": "phasing",
        "phasing_on": "phasing_on", "phasing_scope": "phasing_scope", "phase_compensation": "phase_compensation",
        "friction": "friction", "ramp": "ramp", "deadband": "deadband_rad_s", "fraction": "fraction",
        "delta_i": "delta_i_rad", "delta_m": "delta_m_rad2"})


#: the options of the rigid baseline (8.5.1: no friction compensation, integral action or phasing out)
RIGID_OPTIONS = ("task", "plant", "poles", "estimator_poles", "dt", "f_rigid", "fill_defaults")
#: the options of the generalized decoupling (all but the baseline's bandwidth)
FLEXIBLE_OPTIONS = tuple(f.name for f in dataclasses.fields(DecouplingOptions) if f.name != "f_rigid")


@dataclass(frozen=True)
class _Setup:
    """What the design steps share: the task, the identified model at its sample time, the desired motion."""

    who: str
    task: Task
    params: Any
    filled: list
    model: "FlexibleJointModel"
    dt: float
    N: int
    ds: dict
    pose: np.ndarray
    limits: np.ndarray

    @property
    def q_final(self) -> np.ndarray:
        return np.array([self.pose[0], self.pose[1], 0.0])


def _setup(result: Result, o: DecouplingOptions, who: str) -> _Setup:
    """Model and task: the identified plant model, the sample time, the desired states of the task."""
    from flexid.plants.base import get_plant

    task = get_task(o.task)
    if task.plant != o.plant or task.kind != "line":
        raise DesignError(f"{who}: task '{task.name}' is not a Cartesian task of plant '{o.plant}'")
    params, filled = params_from_result(result, o.plant, fill_defaults=o.fill_defaults)
    model = FlexibleJointModel(params)
    pl = get_plant(o.plant)
    dt = 1.0 / pl.default_sample_rate() if o.dt is None else float(o.dt)
    check_workspace(task, params.l1, params.l2)
    N = task.n_samples(dt)
    return _Setup(who, task, params, filled, model, dt, N, desired_states(model, task, dt, N),
                  _final_pose(task, params.l1, params.l2), np.array([pl.max_torque1, pl.max_torque2], float))


@dataclass(frozen=True)
class _Law:
    """What a design step gives the controller: its arrays, settings and design poles."""

    arrays: dict
    settings: dict
    poles: np.ndarray


def _rigid_design(st: _Setup, o: DecouplingOptions) -> _Law:
    """The rigid baseline (eq. 8.13): feedforward check, PD gains, per-axis estimator."""
    from flexid.control.linear import current_estimator_gain

    who, dt = st.who, st.dt
    T = np.empty((2, st.N))
    th = st.ds["theta"]
    for k in range(st.N):
        M, F = _rigid_terms(st.params, th[0, :, k], th[1, :, k])
        T[:, k] = F + M @ th[2, :, k]
    _check_torques(T, st.limits, st.task, dt, who)
    if o.poles is not None:
        sp = np.asarray(o.poles, complex)
        if sp.size != 2 or np.any(sp.real >= 0):
            raise DesignError(f"{who}: poles {sp.tolist()} cannot be placed: give 2 stable continuous poles "
                              f"[rad/s] per axis")
        kp, kd = float(np.real(sp[0] * sp[1])), float(np.real(-(sp[0] + sp[1])))
    else:
        w = 2 * np.pi * o.f_rigid
        kp, kd = w * w, 2 * w
    if not (kp > 0 and kd > 0):
        raise DesignError(f"{who}: poles {np.asarray(o.poles, complex).tolist()} give no positive PD gains")
    Ad = np.array([[1.0, dt], [0.0, 1.0]])
    ep = np.exp(_s_poles(((15.0, 1.0), (15.0, 1.0))) * dt) if o.estimator_poles is None else \
        np.exp(np.asarray(o.estimator_poles, complex) * dt)
    Le = current_estimator_gain(Ad, np.array([1.0, 0.0]), ep, f"{who} estimator")
    arrays = {"Kp": np.array([kp, kp]), "Kd": np.array([kd, kd]), "Le": Le}
    settings = {"f_rigid_hz": o.f_rigid, "integral": False, "phasing": False, "friction": False}
    # closed loop on the rigid model: per axis s^2 + kd s + kp
    s_cl = np.roots([1.0, kd, kp])
    return _Law(arrays, settings, np.exp(np.concatenate([s_cl, s_cl]) * dt))


def _continuous_poles(given: Sequence[complex] | None, default: Sequence[tuple[float, float]], who: str,
                      what: str) -> np.ndarray:
    """Six stable continuous poles [rad/s]: ``given``, else the ``default`` (frequency, damping) pattern."""
    sp = _s_poles(default) if given is None else np.asarray(given, complex)
    if sp.size != 6 or np.any(sp.real >= 0):
        raise DesignError(f"{who}: {what} {np.round(sp, 3).tolist()} cannot be placed: give 6 stable continuous "
                          f"poles [rad/s] (real part < 0)")
    return sp


def _place(Ad: np.ndarray, Bd: np.ndarray, sp: np.ndarray, dt: float, who: str) -> tuple[np.ndarray, np.ndarray]:
    """Gain computation: ``K`` placing the z-plane images of ``sp`` on ``(Ad, Bd)``, accuracy checked; ``(K, poles)``."""
    from scipy.signal import place_poles

    zp = np.exp(sp * dt)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # YT convergence; accuracy is checked below
            K = place_poles(Ad, Bd, zp).gain_matrix
    except ValueError as e:
        raise DesignError(f"{who}: poles {np.round(sp, 3).tolist()} cannot be placed: {e}") from None
    ev = np.linalg.eigvals(Ad - Bd @ K)
    if max(float(np.min(np.abs(ev - z))) for z in zp) > 1e-4:
        raise DesignError(f"{who}: poles {np.round(sp, 3).tolist()} cannot be placed (the placement is "
                          f"inaccurate: the linearised model is not controllable enough from the torques)")
    return K, ev


def _gain_table(st: _Setup, sp: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """Gains placed at ``n`` poses along the desired path (4.5.4), interpolated in time by the runtime."""
    kt = np.linspace(0, int(math.ceil(st.task.T / st.dt)), int(n)).round().astype(int)
    table = []
    for k in kt:
        qk = np.array([st.ds["theta"][0, 0, k], st.ds["theta"][0, 1, k], 0.0])
        Ak, Bk, _ = st.model.linearize(qk)
        table.append(_place(*_zoh(Ak, Bk, st.dt), sp, st.dt, st.who)[0])
    return {"K_table": np.array(table), "K_table_k": kt.astype(float)}


def _observer(A: np.ndarray, BT: np.ndarray, se: np.ndarray, dt: float, who: str) -> np.ndarray:
    """Observer: the current estimator's constant gain ``L`` on the linearised, discretised model (8.4.1)."""
    from scipy.signal import place_poles

    Phi, _ = _zoh(A, BT, dt)
    C = np.hstack([np.eye(3), np.zeros((3, 3))])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return place_poles(Phi.T, (C @ Phi).T, np.exp(se * dt)).gain_matrix.T
    except ValueError as e:
        raise DesignError(f"{who}: estimator poles cannot be placed: {e}") from None


def _flexible_design(st: _Setup, o: DecouplingOptions) -> _Law:
    """Generalized nonlinear decoupling (8.4): torque check, gains (and gain table), observer, integral gains."""
    _check_torques(_feedforward(st.model, st.ds["x"], st.ds["qdd0"]), st.limits, st.task, st.dt, st.who)
    A, Bfb, BT = st.model.linearize(st.q_final)
    Ad, Bd = _zoh(A, Bfb, st.dt)
    sp = _continuous_poles(o.poles, DEFAULT_POLES_HZ, st.who, "poles")
    K, dpoles = _place(Ad, Bd, sp, st.dt, st.who)
    arrays: dict[str, np.ndarray] = _gain_table(st, sp, o.gain_table) if o.gain_table else {}
    se = _continuous_poles(o.estimator_poles, DEFAULT_ESTIMATOR_POLES_HZ, st.who, "estimator poles")
    L = _observer(A, BT, se, st.dt, st.who)
    W = st.model.W(st.q_final)
    kstat = np.abs(np.diag(np.linalg.inv(W[:2, :2]) @ K[:, :2]))
    arrays.update({"K": K, "L": L, "Ad": Ad, "Bd": Bd, "ki": kstat * 2 * np.pi * o.ki_hz})
    settings = {"poles_rad_s": [[float(p.real), float(p.imag)] for p in sp],
                "estimator_poles_rad_s": [[float(p.real), float(p.imag)] for p in se],
                "integral": bool(o.integral), "ki_hz": o.ki_hz, "delta_i_rad": float(o.delta_i),
                "phasing": bool(o.phasing), "delta_m_rad2": float(o.delta_m), "phasing_on": o.phasing_on,
                "phasing_scope": o.phasing_scope, "phase_compensation": bool(o.phase_compensation),
                "integral_reset": bool(o.integral_reset)}
    return _Law(arrays, settings, dpoles)


@takes_options(DecouplingOptions)
def design_decoupling(result: Result, *, rigid: bool = False, source: InputRef | None = None,
                      options: DecouplingOptions) -> Controller:
    """Generalized nonlinear decoupling (or the rigid baseline) from a parameter result.

    Parameters
    ----------
    result : Result
        Any result whose ``names`` cover :data:`TWO_LINK_PARAMS` (a regression result).
    task : Task or str
        The motion; the gains come from the linearisation at its final position.
    rigid : bool
        The rigid nonlinear decoupling baseline (8.5.1) instead.
    poles : sequence of complex, optional
        Continuous closed-loop poles [rad/s] (6 for the flexible law, 4 for the rigid one).
    estimator_poles : sequence of complex, optional
        Continuous estimator poles [rad/s] (6; rigid: 2 per axis, shared).
    dt : float, optional
        Control sample time [s]; default the plant's (100 Hz, 8.3).
    f_rigid : float
        Rigid baseline bandwidth [Hz] (8.5.1: 1.5 Hz).
    friction, deadband, fraction, ramp : bool, float, float, bool
        Coulomb compensation (eq. 8.11): dead band [rad/s] and compensated fraction;
        ``ramp=True`` uses the linear ramp of eq. 8.12 inside the dead band.
    integral, ki_hz, delta_i : bool, float, float
        Integral action near the target: gain as a frequency [Hz] times the static
        stiffness of the loop, zone [rad].
    phasing, delta_m, phasing_on : bool, float, str
        Phasing out when ``V < delta_m`` [rad^2]; ``V`` sums the squared errors of the
        motor angles (``"motor"``, eq. 3.29) or of the link angles (``"link"``:
        ``theta_l1 = theta_m1 + q_j1`` and ``theta_l2``).
    phase_compensation : bool
        Scale the Coulomb compensation by the phasing-out factor ``V/delta_m`` too
        (eq. 3.28 phases out the control torque, of which the compensation is part,
        eq. 5.21). Without it, a motor that the integral torque breaks away near the
        target gets the full ``0.9 F`` on top the moment it leaves the dead band, jumps
        past the target and the light motor 2 hunts.
    integral_reset : bool
        Anti-windup of eq. 3.27: an axis' integral torque is dropped when its error
        changes sign (the motor has crossed its target). With Coulomb friction the
        kinetic friction equals the breakaway torque the integral had to build, so the
        integral would otherwise drive the motor on past the target at constant speed
        (a slow stick-slip limit cycle of several mm).
    gain_table : int
        0: constant gains from the final position (8.4.2). ``n >= 2``: a table of gains
        placed on the model linearised (at rest) at ``n`` poses along the desired path,
        interpolated in time (4.5.4).
    fill_defaults : sequence of str
        Parameters the result may lack, taken from the plant defaults (recorded).

    Raises
    ------
    DesignError
        Wrong result kind, missing parameters, poles that cannot be placed, a task past
        the torque limits; OptionError for a task outside the workspace.
    """
    o = options
    who = "rigid-decoupling" if rigid else "decoupling"
    refuse_inapplicable(who, o, RIGID_OPTIONS if rigid else FLEXIBLE_OPTIONS)
    st = _setup(result, o, who)
    settings: dict[str, Any] = {"task": st.task.to_dict(), "filled_from_defaults": list(st.filled),
                                "friction": bool(o.friction), "deadband_rad_s": float(o.deadband),
                                "fraction": float(o.fraction), "ramp": bool(o.ramp), "final_pose_rad": st.pose.tolist()}
    law = (_rigid_design if rigid else _flexible_design)(st, o)
    settings.update(law.settings)
    notes = [f"parameters {', '.join(st.filled)} taken from the plant defaults"] if st.filled else []
    src = source if source is not None else (result.inputs[0] if result.inputs else None)
    return Controller(method=who, plant=o.plant, dt=st.dt, arrays=law.arrays, settings=settings,
                      params={f.name: getattr(st.params, f.name) for f in dataclasses.fields(st.params)},
                      source=src, design_poles=law.poles, warnings=tuple(notes))


class DecouplingRuntime:
    """Sampled law of a decoupling controller on a line task (see the module docstring).

    ``step(k, y)`` takes ``theta_m1``, ``theta_l2`` [rad] and ``q_j1`` [rad] (LVDT) and
    returns ``[torque1, torque2]`` [N m].
    """

    def __init__(self, ctrl: Controller, task: Any, *, torque_limits: np.ndarray | None = None) -> None:
        from flexid.plants.two_link import TwoLinkParams

        task = get_task(task)
        if task.kind != "line":
            raise OptionError(f"controller '{ctrl.method}': task '{task.name}' is not a Cartesian line task")
        self.ctrl, self.task, self.dt = ctrl, task, ctrl.dt
        self.rigid = ctrl.method == "rigid-decoupling"
        self.signals = ("theta_m1", "theta_l2") if self.rigid else ("theta_m1", "theta_l2", "q_j1")
        self.p = TwoLinkParams(**dict(ctrl.params))
        self.model = FlexibleJointModel(self.p)
        self.N = task.n_samples(self.dt)
        self.umax = np.array([200.0, 45.0]) if torque_limits is None else np.asarray(torque_limits, float)
        ds = desired_states(self.model, task, self.dt, self.N)
        # the torque is held over [t_k, t_k+1): feedforward from the mid-sample desired motion
        dm = desired_states(self.model, task, self.dt, self.N, t0=0.5 * self.dt)
        self.ds = ds
        self.k_end = int(math.ceil(task.T / self.dt))
        # the options read back into the design's options type: a key the file lacks takes the design's
        # default (the rigid baseline's law, 8.5.1, reads none of them)
        s = settings_options(DecouplingOptions, ctrl.settings, f"controller '{ctrl.method}'")
        if self.rigid:
            th = ds["theta"]
            self.Mr = np.empty((self.N, 2, 2))
            self.Fr = np.empty((2, self.N))
            for k in range(self.N):
                self.Mr[k], self.Fr[:, k] = _rigid_terms(self.p, th[0, :, k], th[1, :, k])
            self.acc_ff = dm["theta"][2]
            Mm = np.empty((self.N, 2, 2))
            Fm = np.empty((2, self.N))
            for k in range(self.N):
                Mm[k], Fm[:, k] = _rigid_terms(self.p, dm["theta"][0, :, k], dm["theta"][1, :, k])
            self.Tff_r = Fm + np.einsum("kij,jk->ik", Mm, self.acc_ff)
            self.Kp, self.Kd, self.Le = ctrl.array("Kp"), ctrl.array("Kd"), ctrl.array("Le")
        else:
            self.Tff = _feedforward(self.model, dm["x"], dm["qdd0"])
            self.W11i = np.empty((self.N, 2, 2))
            for k in range(self.N):
                W = self.model.W(ds["x"][:3, k])
                self.W11i[k] = np.linalg.inv(W[:2, :2])
            self.K, self.L, self.ki = ctrl.array("K"), ctrl.array("L"), ctrl.array("ki")
            self.K_seq = None
            if "K_table" in ctrl.arrays:
                tab, kt = ctrl.array("K_table"), ctrl.array("K_table_k")
                ks = np.arange(self.N)
                self.K_seq = np.stack([np.stack([np.interp(ks, kt, tab[:, i, j]) for j in range(tab.shape[2])], -1)
                                       for i in range(tab.shape[1])], 1)
        self.s = s
        self.reset()

    def reset(self) -> None:
        x0 = self.ds["x"][:, 0].copy()
        if self.rigid:
            th = self.ds["theta"]
            self.xr = np.array([[th[0, 0, 0], 0.0], [th[0, 1, 0], 0.0]])  # per axis [pos, vel] prediction
            self.acc_prev = np.zeros(2)
        else:
            self.xt = x0
        self.Ti = np.zeros(2)
        self.e_prev = np.zeros(2)

    def equilibrium_state(self) -> np.ndarray:
        """Internal state at rest on the final desired state (for linearising the loop)."""
        xf = self.ds["x"][:, -1]
        if self.rigid:
            th = self.ds["theta"][0, :, -1]
            return np.array([th[0], 0.0, th[1], 0.0])
        return xf.copy()

    def get_state(self) -> np.ndarray:
        return self.xr.ravel().copy() if self.rigid else self.xt.copy()

    def set_state(self, v: np.ndarray) -> None:
        if self.rigid:
            self.xr = np.array(v, float).reshape(2, 2)
        else:
            self.xt = np.array(v, float)

    def step(self, k: int, y: dict[str, float], *, linear: bool = False) -> np.ndarray:
        kk = min(int(k), self.N - 1)
        if self.rigid:
            return self._step_rigid(kk, y, linear)
        meas = np.array([y["theta_m1"], y["theta_l2"], y["q_j1"]], float)
        xh = self.xt + self.L @ (meas - self.xt[:3])
        self.x_hat = xh
        xd = self.ds["x"][:, kk]
        dx = xh - xd
        K = self.K if self.K_seq is None or linear else self.K_seq[kk]
        fb_flex = self.W11i[kk] @ (-K[:, [2, 5]] @ dx[[2, 5]])
        fb = self.W11i[kk] @ (-K @ dx)
        T = self.Tff[:, kk].copy()
        Tc = np.zeros(2)
        if not linear:
            s = self.s
            e = xd[:2] - meas[:2]
            scale = 1.0
            if kk >= self.k_end:
                if s.integral:
                    near = np.abs(e) < s.delta_i
                    if s.integral_reset:
                        # anti-windup: an axis whose error changed sign has crossed its target;
                        # the torque integrated to break it away would now drive it on
                        # (kinetic friction = breakaway friction), so it is dropped
                        crossed = (np.sign(e) != np.sign(self.e_prev)) & (self.e_prev != 0)
                        self.Ti = np.where(crossed, 0.0, self.Ti)
                    self.Ti = self.Ti + near * self.ki * self.dt * e
                self.e_prev = e.copy()
                if s.phasing:
                    if s.phasing_on == "link":
                        el = np.array([xd[0] + xd[2] - meas[0] - meas[2], e[1]])
                        V = float(el @ el)
                    else:
                        V = float(e @ e)
                    if V < s.delta_m:
                        scale = V / s.delta_m
                        if s.phasing_scope == "rigid":
                            fb = fb_flex + (fb - fb_flex) * (V / s.delta_m)
                        else:
                            fb = fb * (V / s.delta_m)
            if s.friction:
                from flexid.control.friction_compensation import coulomb_compensation

                Tc = coulomb_compensation(np.array([xh[3], xh[4]]), F=np.array([self.p.Fm1, self.p.Fm2]),
                                          deadband=s.deadband, fraction=s.fraction,
                                          ramp=bool(s.ramp))
                if s.phase_compensation:
                    Tc = Tc * scale
        T = T + fb + self.Ti
        u = T + Tc
        if not linear:
            u = np.clip(u, -self.umax, self.umax)
        T_model = u - Tc
        self.xt = self.model.rk4(xh, T_model, self.dt)
        return u

    def _step_rigid(self, kk: int, y: dict[str, float], linear: bool) -> np.ndarray:
        meas = np.array([y["theta_m1"], y["theta_l2"]], float)
        xh = self.xr + np.outer(meas - self.xr[:, 0], self.Le)
        th = self.ds["theta"]
        e = xh[:, 0] - th[0, :, kk]
        ed = xh[:, 1] - th[1, :, kk]
        fb = -self.Kp * e - self.Kd * ed
        acc = th[2, :, kk] + fb
        u = self.Tff_r[:, kk] + self.Mr[kk] @ fb
        if not linear:
            u = np.clip(u, -self.umax, self.umax)
        dt = self.dt
        # time update of the double-integrator estimator with the commanded acceleration
        self.xr = np.column_stack([xh[:, 0] + dt * xh[:, 1] + 0.5 * dt * dt * acc, xh[:, 1] + dt * acc])
        return u


def _register(name: str, rigid: bool, what: str) -> None:
    def design(model: Result, h2: Any = None, **options: Any) -> Controller:
        return design_decoupling(model, rigid=rigid, **options)

    register(name, design, runtime=DecouplingRuntime, options=DecouplingOptions, description=what,
             only=RIGID_OPTIONS if rigid else FLEXIBLE_OPTIONS)


_register("decoupling", False, "two-link: generalized nonlinear decoupling (thesis 8.4)")
_register("rigid-decoupling", True, "two-link: rigid nonlinear decoupling, the baseline of thesis 8.5.1 (eq. 8.13)")
