"""SCARA S600 control laws of Farah et al. (2021), sec. 3: MBC, rigid computed torque, FF + PD.

Three sampled control laws for the ``scara-s600`` plant (coordinates ``theta_m1,
theta_m2, q1, q2``, all link side of the gearbox; inputs the joint motor torques):

``mbc`` (fig. 10, eq. 7-8, 11-12)
    ``U = q''_d + Kp e + Kd e'`` on the link-side error ``e = q_d - q_e``; the link
    torque ``Gamma = A^(q_e) U + C^(q_e, q_e') q_e'`` (eq. 11) must pass through the
    joint spring, so the controller computes the deflection it needs,
    ``Delta q_e = Gamma / (k^ + p xi^)`` (eq. 7, a first-order filter discretised exactly
    at the control rate), the motor reference ``theta_m,ref = q_e + Delta q_e`` and the
    motor torque ``Gamma_m = Gamma + Jm^ U + Fv^ theta_m' + Fs^ sgn + motor servo``.
    The servo ``Kpm (theta_m,ref - theta_m) + Kdm (theta_m,ref' - theta_m')`` stands in
    for the motion-controlled 0.15 kg segments of the authors' Adams model (sec. 3.2):
    flexid's plant has a torque-driven rotor inertia ``Jm`` (assumed, see the plant).
    The link angle ``q_e`` is the plant's link coordinate (the paper's co-simulation
    has it too); the identified ``k^, xi^`` act through the deflection the motor is
    asked to produce, so their errors reach the link torque as ``(k + p xi)/(k^ + p xi^)``.
    ``link="estimated"`` is the literal reading of eq. 7: ``q_e = theta_m - Delta q_e``
    with the deflection estimated from the motor-side elastic torque (held torque minus
    friction and rotor inertia, one sample late). At 1 kHz with flexid's rotor inertia
    it is stable only for slow gains (t_r5% >= about 0.5 s; refused below by the
    sampled-loop check), so Tables 4 and 5 use the measured link angle.
``rigid-ct`` (fig. 13)
    Computed torque of the rigid model on the *motor-side* angles (the encoders are
    before the transmission): ``Gamma_m = (A^(theta_m) + Jm^) U + C^ theta_m' + F^``.
``ff-pd`` (fig. 14, eq. 10)
    ``Gamma_m = rigid inverse dynamics of (q_d, q_d', q_d'') + Kp e_m + Kd e_m'`` on the
    motor-side error.

Gains: eq. 9 (``wd = 5/t_r5%``, ``Kp = wd^2``, ``Kd = 2 wd``) for ``mbc`` and
``rigid-ct``; eq. 10 for ``ff-pd`` read as ``Kp = a11 wd^2``, ``Kd = 2 a11 xi wd - c11``
(xi = 1). The printed eq. 10 has ``Kp = a11 wd``, and the text swaps Kp and Kd with
respect to Table 4. ``a11 wd^2`` with a11 = 1.9117 gives Table 4's Kp = 4441 for
wd = 48.2 rad/s (t_r5% = 0.1037 s); the stated t_r5% = 0.103 s gives wd = 48.54 rad/s and
Kp = 4505, so the paper rounded the time. Table 4 is followed. (a11 = 1.9117 is A11(q2 = 0)
of the uncorrected eq. 2 with Lc1 in the coupling terms: 1.919 from Table 2, against 2.342
with Lc2; docs/methods.md, errata.)

Dry friction is compensated with the sign of the motor speed, and at rest (|speed|
below ``v_rest``) with the sign of the PD/servo correction, so that the loop is not
left stuck at ``Fs / Kp`` from the target (the paper has no integrator, sec. 3.1).

Every design is refused when its gains make the sampled loop unstable at the control
rate: the one-sample map of the closed loop (plant RK4 under zero-order hold +
controller, friction off) is linearised at the target pose and its spectral radius
must be below 1.

The model parameters come from a parameter :class:`~flexid.results.Result` (e.g. the
modal fit of k1, k2, c1, c2); anything it lacks is filled from the named defaults of
:class:`~flexid.plants.scara_s600.ScaraS600Params` and recorded in
:attr:`ScaraModel.sources`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping

import numpy as np

from flexid.control.controller import Controller, DesignError
from flexid.control.options import settings_options
from flexid.control.registry import register
from flexid.errors import OptionError
from flexid.identify.options import finite_positive, option, takes_options
from flexid.plants.scara_s600 import ScaraS600, ScaraS600Params
from flexid.results import InputRef, Result
from flexid.signals.trajectories import PolyTrajectory, poly_limited

__all__ = ["LAWS", "SCARA_MODEL_PARAMS", "ScaraModel", "ScaraGains", "ScaraController", "scara_model",
           "gains_eq9", "gains_eq10", "fmt_gain", "design_scara", "table3_trajectory", "closed_loop_spectral_radius",
           "TABLE3_Q0", "TABLE3_Q1", "SCARA_VMAX", "SCARA_AMAX", "ScaraLawOptions", "law_options",
           "design_scara_controller"]

LAWS = ("mbc", "rigid-ct", "ff-pd")

#: parameters the three laws use (all of ScaraS600Params except the current constants)
SCARA_MODEL_PARAMS = ("m1", "m2", "Lc1", "Lc2", "I1", "I2", "L1", "L2", "Fs1", "Fs2", "Fv1", "Fv2",
                      "k1", "k2", "c1", "c2", "Jm1", "Jm2")

#: Farah Table 3: initial and desired link angles [rad]
TABLE3_Q0 = np.array([math.pi / 2, -math.pi / 2])
TABLE3_Q1 = np.array([3 * math.pi / 4, -1.0])
#: sec. 3.3: joint limits 386 and 720 deg/s, 386 and 720 deg/s^2
SCARA_VMAX = np.radians([386.0, 720.0])
SCARA_AMAX = np.radians([386.0, 720.0])

#: eq. 10: c11 = 1.14 (paper's value, its definition is not given); a11 is computed from the model
C11_PAPER = 1.14


def table3_trajectory(t_motion: float | None = None) -> PolyTrajectory:
    """Farah Table 3 task: q = (pi/2, -pi/2) -> (3 pi/4, -1) rad, fifth-degree.

    Parameters
    ----------
    t_motion : float, optional
        Motion duration [s]. Default: the shortest within sec. 3.3's joint limits
        (0.820 s, acceleration-limited on axis 1; the paper does not give its duration,
        and its acceleration limits repeat the velocity limits, see docs/methods.md).
    """
    if t_motion is None:
        return poly_limited(TABLE3_Q0, TABLE3_Q1, vmax=SCARA_VMAX, amax=SCARA_AMAX, order=5)
    if not (t_motion > 0 and math.isfinite(t_motion)):
        raise OptionError(f"scara control: t_motion must be > 0 s, got {t_motion}")
    from flexid.signals.trajectories import poly5

    return poly5(TABLE3_Q0, TABLE3_Q1, float(t_motion))


# ---------------------------------------------------------------------------- model
@dataclass(frozen=True)
class ScaraModel:
    """Identified SCARA model the controllers use.

    Attributes
    ----------
    params : ScaraS600Params
    sources : mapping of str to str
        Per parameter: ``"result:<method>"`` (taken from the parameter result) or
        ``"default:<source>"`` (filled from ScaraS600Params).
    """

    params: ScaraS600Params
    sources: Mapping[str, str] = field(default_factory=dict)

    @property
    def plant(self) -> ScaraS600:
        return ScaraS600(self.params)

    @property
    def from_defaults(self) -> list[str]:
        return [k for k, v in self.sources.items() if v.startswith("default")]

    def scaled(self, *, inertia: float = 1.0, stiffness: float = 1.0, damping: float = 1.0) -> "ScaraModel":
        """The model with inertial parameters (m, I, Jm), k and c multiplied by the factors."""
        p = self.params
        ch = dict(m1=p.m1 * inertia, m2=p.m2 * inertia, I1=p.I1 * inertia, I2=p.I2 * inertia,
                  Jm1=p.Jm1 * inertia, Jm2=p.Jm2 * inertia, k1=p.k1 * stiffness, k2=p.k2 * stiffness,
                  c1=p.c1 * damping, c2=p.c2 * damping)
        return ScaraModel(dataclasses.replace(p, **ch), dict(self.sources))


def _model_name(obj: Any) -> str | None:
    for key in ("plant", "model", "robot"):
        for src in (getattr(obj, "settings", {}) or {}, getattr(obj, "diagnostics", {}) or {}):
            v = src.get(key) if hasattr(src, "get") else None
            if isinstance(v, str):
                return v
    return None


def scara_model(params: Any = None) -> ScaraModel:
    """Build the controller's model from a parameter result.

    Parameters
    ----------
    params : Result, mapping, ScaraS600, ScaraModel or None
        A :class:`~flexid.results.Result` (or ``{name: value}``) holding some of
        :data:`SCARA_MODEL_PARAMS` (e.g. k1, k2, c1, c2 from the modal fit); a
        ``scara-s600`` plant; or None (all defaults, recorded as such).

    Raises
    ------
    OptionError
        For a non-SCARA model: a plant other than scara-s600, a result whose
        ``settings['plant']`` names another plant, or a result with none of the SCARA
        parameters.
    """
    if isinstance(params, ScaraModel):
        return params
    defaults = ScaraS600Params()
    meta = {f.name: f.metadata.get("source", "") for f in dataclasses.fields(ScaraS600Params)}
    if params is None:
        return ScaraModel(defaults, {k: f"default:{meta[k]}" for k in SCARA_MODEL_PARAMS})
    if hasattr(params, "params") and hasattr(params, "coordinates") and hasattr(params, "name"):  # a Plant
        if not isinstance(params, ScaraS600):
            raise OptionError(f"scara control: model '{params.name}' is not a SCARA S600 model "
                              f"(need plant 'scara-s600' with coordinates theta_m1, theta_m2, q1, q2)")
        return ScaraModel(params.params, {k: "plant" for k in SCARA_MODEL_PARAMS})
    name = _model_name(params)
    if name is not None and name != "scara-s600":
        raise OptionError(f"scara control: model '{name}' is not a SCARA S600 model (need 'scara-s600')")
    if hasattr(params, "names") and hasattr(params, "values"):
        vals = {n: float(v) for n, v in zip(params.names, params.values)}
        tag = f"result:{getattr(params, 'method', 'result')}"
    elif isinstance(params, Mapping):
        vals = {str(k): float(v) for k, v in params.items()}
        tag = "result:mapping"
    else:
        raise OptionError(f"scara control: cannot read a SCARA model from {type(params).__name__}")
    found = {k: v for k, v in vals.items() if k in SCARA_MODEL_PARAMS}
    if not found:
        raise OptionError(f"scara control: the parameter result holds none of the SCARA S600 parameters "
                          f"({', '.join(SCARA_MODEL_PARAMS)}); got {sorted(vals)[:8]} — not a SCARA model")
    p = dataclasses.replace(defaults, **found)
    return ScaraModel(p, {k: (tag if k in found else f"default:{meta[k]}") for k in SCARA_MODEL_PARAMS})


# ---------------------------------------------------------------------------- gains
@dataclass(frozen=True)
class ScaraGains:
    """PD gains of one law (same on both axes, as in the paper)."""

    law: str
    t_r: float
    wd: float
    kp: float | tuple[float, float]
    kd: float | tuple[float, float]
    rule: str

    @property
    def kp_vec(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.kp, float), (2,))

    @property
    def kd_vec(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.kd, float), (2,))


def fmt_gain(g) -> str:
    """``4441`` or ``5905/1366`` (per axis)."""
    if isinstance(g, (tuple, list, np.ndarray)):
        return "/".join(f"{float(x):.6g}" for x in g)
    return f"{float(g):.6g}"


def gains_eq9(t_r: float, law: str = "mbc") -> ScaraGains:
    """Eq. 9: ``wd = 5/t_r5%``, ``Kp = wd^2``, ``Kd = 2 wd``."""
    if not (t_r > 0 and math.isfinite(t_r)):
        raise OptionError(f"scara control: t_r5% must be > 0 s, got {t_r}")
    wd = 5.0 / t_r
    return ScaraGains(law, float(t_r), wd, wd * wd, 2.0 * wd, "eq. 9")


def gains_eq10(t_r: float, a11, c11: float = C11_PAPER, xi: float = 1.0) -> ScaraGains:
    """Eq. 10 (as Table 4 uses it): ``Kp = a11 wd^2``, ``Kd = 2 a11 xi wd - c11``.

    ``a11`` may be one value (the paper: the largest element of A_max, same gains on both
    axes) or one per axis (``diag A_max``, then the gains are per axis).
    """
    if not (t_r > 0 and math.isfinite(t_r)):
        raise OptionError(f"scara control: t_r5% must be > 0 s, got {t_r}")
    wd = 5.0 / t_r
    a = np.asarray(a11, float)
    kp = a * wd * wd
    kd = 2.0 * a * xi * wd - c11
    if a.ndim:
        return ScaraGains("ff-pd", float(t_r), wd, tuple(kp.tolist()), tuple(kd.tolist()), "eq. 10 per axis")
    return ScaraGains("ff-pd", float(t_r), wd, float(kp), float(kd), "eq. 10")


# ---------------------------------------------------------------------------- controller
@dataclass
class ScaraController:
    """A sampled SCARA law, callable as ``u = ctrl(k, t, q, qd)`` (see :func:`flexid.simulate.integrate`).

    A law on the plant's state (the simulator's
    :class:`~flexid.simulate.integrate.Controller` protocol), not a runtime on measured
    signals (``step(k, y)``, run through :class:`flexid.validate.closed_loop.MeasuredLaw`):
    it reads the exact motor and link angles and speeds, as the paper's co-simulation
    gives them, and the speeds are not outputs of the plant.
    Stateful for ``mbc`` (the deflection filter): call :meth:`reset` before a new run.
    """

    law: str
    gains: ScaraGains
    model: ScaraModel
    fs: float
    trajectory: PolyTrajectory
    friction: bool = True
    v_rest: float = 1e-4
    link: str = "measured"
    servo_kpm: np.ndarray = field(default_factory=lambda: np.zeros(2))
    servo_kdm: np.ndarray = field(default_factory=lambda: np.zeros(2))
    spectral_radius: float = float("nan")

    def __post_init__(self) -> None:
        p = self.model.params
        self._plant = ScaraS600(p)
        self._k = np.array([p.k1, p.k2])
        self._c = np.array([p.c1, p.c2])
        self._jm = np.array([p.Jm1, p.Jm2])
        self._fv = np.array([p.Fv1, p.Fv2])
        self._fs = np.array([p.Fs1, p.Fs2])
        T = 1.0 / self.fs
        with np.errstate(divide="ignore"):
            self._a = np.where(self._c > 0, np.exp(-self._k * T / np.where(self._c > 0, self._c, 1.0)), 0.0)
        if self.law == "mbc" and not np.any(self.servo_kdm):
            # motor servo: damp the rotor-spring mode (Jm s^2 + (c + Kdm) s + k + Kpm) to zeta ~ 0.7
            # within the sampled-loop limit Kdm T / Jm <= 0.5
            kpm = 0.0 * self._k
            wn = np.sqrt((self._k + kpm) / self._jm)
            kdm = np.clip(2 * 0.7 * wn * self._jm - self._c, 0.0, 0.5 * self._jm * self.fs)
            self.servo_kpm, self.servo_kdm = kpm, kdm
        self.reset()

    def reset(self) -> None:
        self._delta = None  # deflection filter state [rad]
        self._est = None  # link estimator: [delta_hat(2), u_prev(2), th_prev(2), thd_prev(2), ge_prev(2)]

    @property
    def state(self) -> np.ndarray:
        d = np.zeros(2) if self._delta is None else self._delta
        if self.link == "estimated":
            return np.concatenate([d, np.zeros(10) if self._est is None else self._est])
        return d.copy()

    @state.setter
    def state(self, v: np.ndarray) -> None:
        v = np.array(v, float)
        self._delta = v[:2].copy()
        if self.link == "estimated":
            self._est = v[2:12].copy()

    def _link_estimate(self, th: np.ndarray, thd: np.ndarray):
        """Eq. 7: q_e = theta_m - Delta q_e, Delta q_e = Gamma_e / (k^ + p xi^), Gamma_e from the motor side.

        Gamma_e over the last interval = held torque - Fv^ (mean rotor speed) - Jm^ (mean rotor
        acceleration) - dry friction (its sign from the motion; a rotor that did not move is
        assumed to hold Gamma_e within Fs^ of its previous value).
        """
        if self._est is None:
            self._est = np.concatenate([np.zeros(2), np.zeros(2), th, thd, np.zeros(2)])
            return th.copy(), thd.copy()
        T = 1.0 / self.fs
        dh, up, thp, thdp, gep = (self._est[i:i + 2] for i in range(0, 10, 2))
        dth = th - thp
        ge = up - self._fv * dth / T - self._jm * (thd - thdp) / T
        if self.friction:
            moved = (np.abs(dth) > 0) | (thd != 0) | (thdp != 0)
            fr = np.where(moved, self._fs * np.sign(dth), np.clip(ge - gep, -self._fs, self._fs))
            ge = ge - fr
        dh = self._a * dh + (1.0 - self._a) * ge / self._k
        ddh = np.where(self._c > 0, (ge - self._k * dh) / np.where(self._c > 0, self._c, 1.0), 0.0)
        self._est = np.concatenate([dh, up, th, thd, ge])
        return th - dh, thd - ddh

    def desired(self, t: float):
        tr = self.trajectory
        return tr.position(t), tr.velocity(t), tr.acceleration(t)

    def _coulomb(self, v: np.ndarray, push: np.ndarray) -> np.ndarray:
        if not self.friction:
            return np.zeros(2)
        s = np.where(np.abs(v) > self.v_rest, np.sign(v), np.sign(push))
        return self._fs * s

    def __call__(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        qd_d, vd_d, ad_d = self.desired(t)
        g = self.gains
        th, thd = q[:2], qd[:2]
        pl = self._plant
        fv = self._fv * thd if self.friction else np.zeros(2)
        if self.law == "mbc":
            if self.link == "estimated":
                qe, qed = self._link_estimate(th, thd)
            else:
                qe, qed = q[2:], qd[2:]
            U = ad_d + g.kp * (qd_d - qe) + g.kd * (vd_d - qed)
            tau = pl.link_mass_matrix(float(qe[1])) @ U + pl.coriolis(float(qe[1]), float(qed[0]), float(qed[1]))
            # eq. 7: Delta q_e = Gamma / (k + p xi), ZOH-exact first order
            if self._delta is None:
                self._delta = tau / self._k
            delta_prev = self._delta
            self._delta = self._a * delta_prev + (1.0 - self._a) * tau / self._k
            ddelta = np.where(self._c > 0, (tau - self._k * self._delta) / np.where(self._c > 0, self._c, 1.0), 0.0)
            th_ref = qe + self._delta
            thd_ref = qed + ddelta
            servo = self.servo_kpm * (th_ref - th) + self.servo_kdm * (thd_ref - thd)
            out = tau + self._jm * U + fv + self._coulomb(thd, servo) + servo
            if self._est is not None:
                self._est[2:4] = out
            return out
        e, ed = qd_d - th, vd_d - thd
        if self.law == "rigid-ct":
            U = ad_d + g.kp * e + g.kd * ed
            A = pl.link_mass_matrix(float(th[1])) + np.diag(self._jm)
            pd = A @ (g.kp * e + g.kd * ed)
            return A @ U + pl.coriolis(float(th[1]), float(thd[0]), float(thd[1])) + fv + self._coulomb(thd, pd)
        if self.law == "ff-pd":
            A = pl.link_mass_matrix(float(qd_d[1])) + np.diag(self._jm)
            ff = A @ ad_d + pl.coriolis(float(qd_d[1]), float(vd_d[0]), float(vd_d[1]))
            pd = g.kp_vec * e + g.kd_vec * ed
            ffv = self._fv * vd_d if self.friction else 0.0
            return ff + ffv + pd + self._coulomb(thd, pd)
        raise OptionError(f"scara control: unknown law '{self.law}' (choose {', '.join(LAWS)})")


# ---------------------------------------------------------------------------- discrete stability
def _rk4_sample(plant: ScaraS600, q: np.ndarray, qd: np.ndarray, u: np.ndarray, T: float, substeps: int):
    """State after one control period ``T`` with ``u`` held (the simulator's RK4, no second copy)."""
    from flexid.simulate.integrate import integrate

    tr = integrate(plant, fs=1.0 / T, n_samples=2, u=np.column_stack([u, u]), q0=q, qd0=qd, substeps=substeps)
    return tr.q[:, 1], tr.qd[:, 1]


def closed_loop_spectral_radius(ctrl: ScaraController, plant: ScaraS600, *, substeps: int = 8,
                                eps: float = 1e-7) -> float:
    """Spectral radius of the sampled closed loop linearised at the end of the task (friction off)."""
    T = 1.0 / ctrl.fs
    t_end = ctrl.trajectory.T + 1.0
    qf = np.asarray(ctrl.trajectory.position(t_end), float)
    c0 = dataclasses.replace(ctrl, friction=False)
    pl = ScaraS600(dataclasses.replace(plant.params, Fs1=0.0, Fs2=0.0))
    xc = np.zeros(12 if ctrl.link == "estimated" else 2)
    if ctrl.link == "estimated":
        xc[6:8] = qf
    x0 = np.concatenate([qf, qf, np.zeros(4), xc])  # theta_m, q, velocities, controller state

    def step(x):
        c0.state = x[8:]
        q, qd = x[:4].copy(), x[4:8].copy()
        u = c0(0, t_end, q, qd)
        q1, qd1 = _rk4_sample(pl, q, qd, u, T, substeps)
        return np.concatenate([q1, qd1, c0.state])

    n = x0.size
    J = np.empty((n, n))
    scale = np.array([1.0] * 4 + [100.0] * 4 + [1.0] * xc.size) * eps
    if ctrl.link == "estimated":
        scale[8 + 2:8 + 4] *= 1e4  # torques
        scale[8 + 6:8 + 8] *= 100.0  # speeds
        scale[8 + 8:8 + 10] *= 1e4
    for i in range(n):
        dx = np.zeros(n)
        dx[i] = scale[i]
        J[:, i] = (step(x0 + dx) - step(x0 - dx)) / (2 * scale[i])
    if ctrl.law != "mbc":  # the filter state is unused: drop it (eigenvalue of the a-factor otherwise)
        J = J[:8, :8]
    elif ctrl.link == "estimated":  # keep the states the loop uses
        J = J[np.ix_(list(range(10)) + list(range(10, 20)), list(range(10)) + list(range(10, 20)))]
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def design_scara(law: str, t_r: float, params: Any = None, *, fs: float = 1000.0,
                 trajectory: PolyTrajectory | None = None, plant: ScaraS600 | None = None,
                 check: bool = True, margin: float = 0.999, ff_per_axis: bool = True,
                 link: str = "measured") -> ScaraController:
    """Design one SCARA law at a chosen t_r5%.

    Parameters
    ----------
    law : {"mbc", "rigid-ct", "ff-pd"}
    t_r : float
        Response time at 5 % [s]; gains by eq. 9 (mbc, rigid-ct) or eq. 10 (ff-pd).
    params : Result, mapping, plant or None
        The controller's model (:func:`scara_model`).
    fs : float
        Control rate [Hz].
    trajectory : PolyTrajectory, optional
        Default :func:`table3_trajectory`.
    plant : ScaraS600, optional
        The plant the stability check linearises; default the model itself.
    check : bool
        Refuse gains whose sampled loop is unstable (spectral radius >= ``margin``).

    Raises
    ------
    OptionError
        Unknown law, non-SCARA model, t_r <= 0, or an unstable sampled loop (the message
        gives the spectral radius, wd * T and the control rate).
    """
    if law not in LAWS:
        raise OptionError(f"scara control: unknown law '{law}' (choose {', '.join(LAWS)})")
    if not (fs > 0):
        raise OptionError(f"scara control: control rate must be > 0 Hz, got {fs}")
    model = scara_model(params)
    if law == "ff-pd":
        amax = np.max([np.diag(model.plant.link_mass_matrix(q2)) for q2 in np.linspace(-math.pi, math.pi, 73)],
                      axis=0) + np.array([model.params.Jm1, model.params.Jm2])
        gains = gains_eq10(t_r, amax if ff_per_axis else float(amax[0]))
    else:
        gains = gains_eq9(t_r, law)
    gains = dataclasses.replace(gains, law=law)
    if link not in ("measured", "estimated"):
        raise OptionError(f"scara control: link must be 'measured' or 'estimated', got {link!r}")
    ctrl = ScaraController(law, gains, model, float(fs), trajectory or table3_trajectory(), link=link)
    if check:
        rho = closed_loop_spectral_radius(ctrl, plant if plant is not None else model.plant)
        ctrl.spectral_radius = rho
        if not (rho < margin):
            raise OptionError(
                f"scara control: {law} with t_r5% = {t_r:g} s (wd = {gains.wd:.4g} rad/s, Kp = {fmt_gain(gains.kp)}, "
                f"Kd = {fmt_gain(gains.kd)}) is unstable at the control rate {fs:g} Hz: the sampled closed loop has "
                f"spectral radius {rho:.4f} >= 1 (wd*T = {gains.wd / fs:.3g}); choose a longer t_r5%")
    return ctrl


@dataclass(frozen=True)
class ScaraLawOptions:
    """The options of :func:`design_scara_controller` (methods ``mbc``, ``rigid-ct``, ``ff-pd``):
    the design function's keywords, the batch design steps' check of ``design_options`` and
    ``flexid design --t-r/--fs`` derive from them, and the closed loop and the sensitivity of a
    controller file read them back from its settings (:func:`flexid.control.options.settings_options`,
    through :attr:`SETTINGS_KEYS`), so a file without ``fs`` takes this default."""

    t_r: float | None = option(None, "5 % response time [s] of the SCARA laws (mbc | rigid-ct | ff-pd; eq. 9-10).",
                               units="s", rule="> 0 s", check=finite_positive)
    fs: float = option(1000.0, "Control rate [Hz] of the SCARA laws (default 1000).", units="Hz", rule="> 0 Hz",
                       check=finite_positive)

    #: field -> controller settings key
    SETTINGS_KEYS: ClassVar[dict[str, str]] = {"t_r": "t_r", "fs": "fs"}


def law_options(controller: Any, who: str) -> ScaraLawOptions:
    """The :class:`ScaraLawOptions` a SCARA controller file was designed with (its ``settings``).

    Raises
    ------
    OptionError
        A stored value that breaks its rule, or no ``t_r`` (the gains are made from it).
    """
    o = settings_options(ScaraLawOptions, controller.settings, who)
    if o.t_r is None:
        raise OptionError(f"{who}: controller '{controller.method}' holds no t_r (the 5 % response time [s] its "
                          f"gains are made from) in its settings")
    return o


@takes_options(ScaraLawOptions)
def design_scara_controller(model: Result, *, law: str, source: InputRef | None = None,
                            options: ScaraLawOptions) -> Controller:
    """A Farah et al. SCARA law (``mbc``, ``rigid-ct``, ``ff-pd``) as a :class:`Controller` file.

    The options are the fields of :class:`ScaraLawOptions` (keyword arguments; the
    parameters below).

    Parameters
    ----------
    model : Result
        A SCARA parameter result (e.g. the modal fit with k1, k2, c1, c2, or a regression
        of Farah eq. 2); what it lacks comes from the plant's named defaults, recorded in
        ``settings["model_sources"]``.
    law : {"mbc", "rigid-ct", "ff-pd"}
    t_r : float
        Response time at 5 % [s] for the gain rules eq. 9 / 10 (the shortest one at which
        the closed loop still settles is searched by ``flexid scara compare``,
        :func:`flexid.validate.scara.search_t_r`); required.
    fs : float
        Control rate [Hz], default 1000.
    source : InputRef, optional
        Provenance of ``model``.

    Raises
    ------
    DesignError
        The result names no SCARA parameter, or the gains make the sampled loop unstable.
    OptionError
        ``t_r`` not given, a value that breaks its :class:`ScaraLawOptions` rule, or an
        unknown keyword.
    """
    t_r, fs = options.t_r, options.fs
    names = set(getattr(model, "names", ()))
    if not names & set(SCARA_MODEL_PARAMS):
        raise DesignError(f"design: method '{law}' needs a SCARA (scara-s600) parameter result naming some of "
                          f"{', '.join(SCARA_MODEL_PARAMS)}; got a '{getattr(model, 'method', '?')}' result with "
                          f"{', '.join(sorted(names)) or 'no parameters'}")
    if t_r is None or not float(t_r) > 0:
        raise OptionError(f"design: method '{law}' needs t_r > 0 s (the 5 % response time of eq. 9), got {t_r}")
    m = scara_model(model)
    try:
        ctrl = design_scara(law, float(t_r), m, fs=fs)
    except OptionError as e:
        raise DesignError(str(e)) from None
    g = ctrl.gains
    arrays = {"kp": np.asarray(g.kp_vec, float), "kd": np.asarray(g.kd_vec, float), "wd": np.array([g.wd])}
    filled = m.from_defaults
    warn = (f"parameters {', '.join(filled)} taken from the plant defaults",) if filled else ()
    return Controller(method=law, plant="scara-s600", dt=1.0 / fs, arrays=arrays,
                      settings={"t_r": float(t_r), "fs": float(fs), "model_sources": dict(m.sources),
                                "spectral_radius": float(ctrl.spectral_radius), "gain_rule": g.rule},
                      params={k: float(getattr(m.params, k)) for k in SCARA_MODEL_PARAMS},
                      source=source, warnings=warn)


def _register(law: str, what: str) -> None:
    def design(model: Result, h2: Any = None, **options: Any) -> Controller:
        return design_scara_controller(model, law=law, **options)

    register(law, design, options=ScaraLawOptions, own_closed_loop=True, description=what)


_register("mbc", "Farah et al. model-based vibration control (eq. 7, 9)")
_register("rigid-ct", "Farah et al. rigid computed torque on the motor angles")
_register("ff-pd", "Farah et al. rigid feedforward + PD (eq. 10)")
