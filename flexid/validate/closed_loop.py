"""Closed-loop simulation of a controller on a plant, metrics and comparison tables (issue 7).

:func:`simulate_closed_loop` runs :func:`flexid.simulate.integrate.integrate` (RK4 with
zero-order hold at the control rate, stick-slip Coulomb friction) with the controller's
sampled law in the loop. The law never sees the true state: every sample the plant's
outputs are computed from it (:meth:`Plant.measure`) and quantised at the plant's sensor
resolutions (:func:`flexid.simulate.sensors.quantize`), unmeasured states are estimated
by the controller, and the torques are saturated at the plant's limits.

Metrics (:class:`ValidationResult`, ``metrics``):

* ``max_error_m`` - largest tip tracking error; for a Cartesian line also its normal and
  tangential components (``max_normal_error_m``, ``max_tangential_error_m``) and per joint
  (``max_joint_error_rad``);
* ``steady_state_error_m`` - mean tip error over the last 10 % of the run (>= 0.2 s);
  one-link also ``steady_state_offset_m`` (the signed mean there: the static offset with
  any ringing averaged out) and ``steady_state_motor_error_rad``;
* ``settling_time_s`` - time from the start of the motion after which the tip error stays
  below the task tolerance (``tolerance_m``); ``first_within_tolerance_s`` - the first
  time after the end of the reference at which it is below it;
* ``overshoot_m`` - largest tip excursion past the final position along the motion;
* ``max_closed_loop_pole_modulus`` - largest eigenvalue modulus of the loop linearised
  at the final pose (plant without Coulomb friction + controller + estimator, numerical
  Jacobian of one sample of the implemented law), < 1 means asymptotically stable;
* one-link only: ``residual_amplitude_res_m`` / ``residual_amplitude_antires_m`` - tip
  oscillation amplitude at the true resonance and anti-resonance from 0.5 s after the
  motion to the end, ``final_amplitude_res_m`` / ``final_amplitude_antires_m`` the same
  over the last second, and ``limit_cycle_pp_rad`` - peak-to-peak motor angle over the
  last second (with ``motor_velocity_reversals_last_s``); ``residual_oscillation_m`` - half
  the peak-to-peak tip error from the task's ``residual_after`` after the motion to the end
  (thesis 6.4.3: "the amplitude of the remaining oscillation", from 0.86 s).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from flexid.control.controller import Controller
from flexid.control.tasks import Task, get_task, link_reference
from flexid.errors import OptionError
from flexid.plants.base import Plant, get_plant
from flexid.results import NoDiagnostics, Result, Table
from flexid.simulate.integrate import integrate
from flexid.simulate.sensors import quantize

__all__ = ["ValidationResult", "ComparisonResult", "MeasuredLaw", "simulate_closed_loop", "closed_loop_poles", "comparison_table", "measure_outputs",
           "stick_substeps"]


@dataclass(frozen=True, eq=False, repr=False)
class ValidationResult(Result):
    """Result of :func:`simulate_closed_loop` (method ``"validate.closed_loop"``).

    ``fit`` holds the metrics (see the module docstring), ``arrays`` the time histories
    (``t``, ``u``, ``q``, tip and desired tip, errors), ``settings`` the task and controller;
    no diagnostics (:class:`~flexid.results.NoDiagnostics`).
    """

    diagnostics_type = NoDiagnostics

    @property
    def metrics(self) -> Mapping[str, float]:
        return self.fit


def _resolutions(plant: Plant) -> dict[str, float | None]:
    return {s.name: s.resolution for s in plant.signal_specs() if s.role == "output"}


def measure_outputs(plant: Plant, q: np.ndarray, qd: np.ndarray, names: Sequence[str], *,
                    quantise: bool = True) -> dict[str, float]:
    """Sensor values of ``names`` at one state, quantised at the plant's resolutions."""
    n = plant.n
    z = np.zeros((n, 1))
    vals = plant.measure(np.asarray(q, float).reshape(n, 1), np.asarray(qd, float).reshape(n, 1), z,
                         np.zeros((plant.m, 1)))
    res = _resolutions(plant)
    out = {}
    for nm in names:
        if nm not in vals:
            raise OptionError(f"measure_outputs: plant '{plant.name}' has no output '{nm}' the controller needs "
                              f"(has: {', '.join(vals)})")
        v = float(np.asarray(vals[nm]).ravel()[0])
        out[nm] = float(quantize(v, res.get(nm))) if quantise else v
    return out


class MeasuredLaw:
    """A controller runtime on sampled measurements as a law on the plant's state: the one adapter.

    flexid has two controller protocols, at two levels:

    * the simulator's, :class:`flexid.simulate.integrate.Controller`:
      ``u = law(k, t, q, qd)``, the plant's exact state at sample ``k``;
    * the runtime's, :meth:`flexid.control.controller.Controller.runtime`:
      ``u = runtime.step(k, y)`` with ``y`` the measured signals by name (``runtime.signals``),
      plus ``N`` and ``get_state``/``set_state``/``equilibrium_state`` to linearise the loop.

    A runtime is a sampled law on what the sensors give; this class runs it inside
    :func:`~flexid.simulate.integrate.integrate` by measuring the plant's outputs at each
    sample (:func:`measure_outputs`, quantised at the plant's resolutions unless
    ``quantise`` is false), calling ``step`` and clipping the torque at
    ``torque_limits``. It records which samples saturated (``saturated``) and the
    runtime's state estimate when it exposes one (``x_hat``, in ``estimates``).

    The Farah et al. SCARA laws (:class:`flexid.control.scara.ScaraController`) are
    simulator-level laws: they read the exact motor and link angles and speeds (as the
    paper's co-simulation gives them), and the speeds are not outputs of the plant, so
    they run in ``integrate`` directly (:func:`flexid.validate.scara.simulate_task`).

    Parameters
    ----------
    runtime : object
        ``signals``, ``step(k, y, *, linear=False) -> u`` (m,) [N*m].
    plant : Plant
        The simulated plant whose outputs are measured.
    quantise : bool
        Quantise the measured outputs.
    torque_limits : ndarray, shape (m,), optional
        Saturation [N*m]; default none.
    linear : bool
        Call ``step(..., linear=True)`` (the law without integral action, phasing and
        saturation, for the loop's linearisation).
    """

    def __init__(self, runtime: Any, plant: Plant, *, quantise: bool = True, torque_limits: np.ndarray | None = None,
                 linear: bool = False) -> None:
        self.runtime, self.plant, self.quantise, self.lim, self.linear = runtime, plant, quantise, torque_limits, linear
        self.saturated: list[bool] = []
        self.estimates: list[np.ndarray] = []

    def __call__(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        rt = self.runtime
        y = measure_outputs(self.plant, q, qd, rt.signals, quantise=self.quantise)
        if self.linear:
            return rt.step(k, y, linear=True)
        u = np.asarray(rt.step(k, y), float)
        if getattr(rt, "x_hat", None) is not None:
            self.estimates.append(np.array(rt.x_hat, float))
        if self.lim is None:
            return u
        uc = np.clip(u, -self.lim, self.lim)
        self.saturated.append(bool(np.any(uc != u)))
        return uc


def _limits(plant: Plant) -> np.ndarray:
    from flexid.simulate.experiments import torque_limits

    return torque_limits(plant)


def _start_state(plant: Plant, task: Task) -> tuple[np.ndarray, Any]:
    if task.kind == "line":
        p = plant.params
        from flexid.control.tasks import _ik

        t1, t2 = _ik(task, p.l1, p.l2, np.array([task.start[0]]), np.array([task.start[1]]))
        pose = [float(t1[0]), float(t2[0])]
    else:
        pose = [task.start[0]]
    return plant.equilibrium(pose).q, pose


def closed_loop_poles(ctrl: Controller, plant: Plant, task: Task | str, *, eps: float = 1e-7) -> np.ndarray:
    """Eigenvalues of the sampled loop linearised at the task's final pose (see module doc).

    The plant is copied with its Coulomb friction (the parameters it declares as
    ``friction_params``) set to zero (non-smooth at rest); the
    controller's integral action, phasing out and saturation are left out (they only act
    near the target or at the limits), and sensor quantisation is off.
    """
    task = get_task(task)
    lin_plant = plant.without_friction()
    rt = ctrl.runtime(task)
    # final equilibrium of the plant: run the reference to its end point
    if task.kind == "line":
        from flexid.control.tasks import _ik

        p = plant.params
        t1, t2 = _ik(task, p.l1, p.l2, np.array([task.end[0]]), np.array([task.end[1]]))
        q_eq = plant.equilibrium([float(t1[0]), float(t2[0])]).q
    else:
        q_eq = plant.equilibrium([task.end[0]]).q
    n = plant.n
    kf = rt.N - 1
    c0 = rt.equilibrium_state()
    fs = 1.0 / ctrl.dt
    law = MeasuredLaw(rt, lin_plant, quantise=False, linear=True)

    def one(x: np.ndarray) -> np.ndarray:
        q, qd, c = x[:n], x[n:2 * n], x[2 * n:]
        rt.set_state(c)
        u = law(kf, kf * ctrl.dt, q, qd)
        c1 = rt.get_state()
        tr = integrate(lin_plant, fs=fs, n_samples=2, u=np.column_stack([u, u]), q0=q, qd0=qd)
        return np.concatenate([tr.q[:, 1], tr.qd[:, 1], c1])

    x0 = np.concatenate([q_eq, np.zeros(n), c0])
    f0 = one(x0)
    J = np.zeros((x0.size, x0.size))
    for i in range(x0.size):
        h = eps * max(1.0, abs(x0[i]))
        xp = x0.copy()
        xp[i] += h
        xm = x0.copy()
        xm[i] -= h
        J[:, i] = (one(xp) - one(xm)) / (2 * h)
    del f0
    return np.linalg.eigvals(J)


def stick_substeps(plant: Plant, fs: float, q0: np.ndarray | None = None, *,
                   stick_velocity: float = 5e-3) -> int:
    """RK4 steps per sample for a closed loop on a plant with Coulomb friction.

    The integrator's Karnopp model locks a coordinate whose speed is below the speed
    friction can change in one step, ``v_tol = 2 F diag(M^-1) h`` (``h`` the RK4 step),
    while the holding force is within ``F``: a stop within the band is an instantaneous
    velocity jump of up to ``v_tol``. With one step per 5 ms sample that band is
    0.065 rad/s on the one-link beam (Fm = 6 N m) and 0.03 rad/s on motor 2 of the
    two-link robot - a hub that decelerates to rest through it is stopped by an impulse
    that rings the beam (clamped mode, 2-3 mm at the tip) and makes the light motor 2
    hunt. The substeps are raised until ``v_tol <= stick_velocity`` (default 5 mrad/s:
    the metrics change by less than the sensor resolutions beyond it, checked at twice
    and three times the steps), and never below
    :func:`flexid.simulate.integrate.choose_substeps`.

    Parameters
    ----------
    plant : Plant
    fs : float
        Control rate [Hz].
    q0 : ndarray, optional
        Configuration at which the mass matrix is evaluated (as the integrator does).
    stick_velocity : float
        Largest allowed stick band [rad/s], > 0.

    Returns
    -------
    int
    """
    from flexid.simulate.integrate import choose_substeps, stick_band

    if not stick_velocity > 0:
        raise OptionError(f"stick_substeps: stick_velocity must be > 0 rad/s, got {stick_velocity}")
    base = choose_substeps(plant, fs)
    if not np.any(np.asarray(plant.coulomb(), float) > 0):
        return base
    q = plant.equilibrium(None).q if q0 is None else np.asarray(q0, float)
    v_tol_1 = float(np.max(stick_band(plant, q, 1.0 / fs)))  # the band with one step per sample
    return max(base, int(math.ceil(v_tol_1 / stick_velocity)))


def _settling(t: np.ndarray, err: np.ndarray, tol: float) -> float | None:
    above = np.flatnonzero(err >= tol)
    if above.size == 0:
        return 0.0
    last = above[-1]
    if last == err.size - 1:
        return None
    return float(t[last + 1])


def _amp_at(x: np.ndarray, f: float, fs: float) -> float:
    """Amplitude of the sinusoid at ``f`` [Hz] in ``x`` (least squares with a linear trend)."""
    t = np.arange(x.size) / fs
    A = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t), t])
    c, *_ = np.linalg.lstsq(A, x, rcond=None)
    return float(math.hypot(c[0], c[1]))


def simulate_closed_loop(ctrl: Controller, plant: Plant | str, task: Task | str, *, quantise: bool = True,
                         substeps: int | None = None, stick_velocity: float = 5e-3, poles: bool = True,
                         name: str | None = None) -> ValidationResult:
    """Simulate ``ctrl`` on ``plant`` doing ``task`` and compute the metrics.

    Parameters
    ----------
    ctrl : Controller
    plant : Plant or str
        The simulated plant (its true, or perturbed, parameters).
    task : Task or str
    quantise : bool
        Quantise the measured outputs at the plant's resolutions.
    substeps : int, optional
        RK4 steps per control sample; default :func:`stick_substeps`.
    stick_velocity : float
        Largest stick band [rad/s] of the Karnopp friction model the default
        ``substeps`` allows (see :func:`stick_substeps`).
    poles : bool
        Also compute the linearised closed-loop eigenvalues.

    Returns
    -------
    ValidationResult
    """
    from flexid.control.registry import design_method

    if design_method(ctrl.method).own_closed_loop:  # the Farah et al. SCARA laws: their own loop
        from flexid.validate.scara import validate_scara_controller

        return validate_scara_controller(ctrl, plant, task if isinstance(task, str) else getattr(task, "name", task))
    plant = get_plant(plant) if isinstance(plant, str) else plant
    task = get_task(task)
    if plant.name != ctrl.plant:
        raise OptionError(f"simulate_closed_loop: controller '{ctrl.method}' is for plant '{ctrl.plant}', got plant "
                          f"'{plant.name}'")
    if task.plant != plant.name:
        raise OptionError(f"simulate_closed_loop: task '{task.name}' is for plant '{task.plant}', got plant "
                          f"'{plant.name}'")
    lim = _limits(plant)
    rt = ctrl.runtime(task, torque_limits=lim)
    N = rt.N
    fs = 1.0 / ctrl.dt
    q0, pose = _start_state(plant, task)
    law = MeasuredLaw(rt, plant, quantise=quantise, torque_limits=lim)
    if substeps is None:
        substeps = stick_substeps(plant, fs, q0, stick_velocity=stick_velocity)
    tr = integrate(plant, fs=fs, n_samples=N, controller=law, q0=q0, substeps=substeps)
    t = tr.t
    sat, est = np.zeros(N, bool), law.estimates
    sat[:len(law.saturated)] = law.saturated
    metrics: dict[str, float | None] = {}
    arrays: dict[str, np.ndarray] = {"t": t, "u": tr.u, "q": tr.q, "qd": tr.qd}
    if len(est) == N:
        arrays["x_hat"] = np.array(est).T
    k_end = int(math.ceil(task.T * fs))
    win = max(int(0.1 * N), int(0.2 * fs))
    if task.kind == "line":
        p = plant.params
        ref = link_reference(task, p.l1, p.l2, ctrl.dt, N)
        x, yy = plant.forward_kinematics(tr.q[1], tr.q[2])
        tip = np.vstack([x, yy])
        e = tip - ref.tip
        tan = ref.tangent
        nrm = np.array([-tan[1], tan[0]])
        e_t = tan @ e
        e_n = nrm @ e
        en = np.hypot(e[0], e[1])
        joint_err = tr.q[[1, 2]] - ref.theta[0]
        metrics.update({"max_error_m": float(en.max()), "max_normal_error_m": float(np.abs(e_n).max()),
                        "max_tangential_error_m": float(np.abs(e_t).max()),
                        "max_joint1_error_rad": float(np.abs(joint_err[0]).max()),
                        "max_joint2_error_rad": float(np.abs(joint_err[1]).max()),
                        "steady_state_error_m": float(en[-win:].mean()),
                        "steady_state_normal_error_m": float(np.abs(e_n[-win:]).mean()),
                        "steady_state_tangential_error_m": float(np.abs(e_t[-win:]).mean()),
                        "overshoot_m": float(max(0.0, (tan @ (tip - ref.tip[:, -1:]))[k_end:].max()))})
        arrays.update({"tip": tip, "tip_desired": ref.tip, "error_normal": e_n, "error_tangential": e_t})
        err = en
    else:
        meas = plant.measure(tr.q, tr.qd, tr.qdd, tr.u)
        l = float(getattr(plant.params, "l", 1.0))
        prof = task.profile()
        th_d = np.asarray(prof.position(t), float).reshape(-1)
        y_d = l * th_d
        y_tip = np.asarray(meas["y_tip"], float)
        e = y_tip - y_d
        err = np.abs(e)
        direction = np.sign(task.end[0] - task.start[0]) or 1.0
        th = tr.q[0]
        metrics.update({"max_error_m": float(err.max()), "max_joint1_error_rad": float(np.abs(th - th_d).max()),
                        "steady_state_error_m": float(err[-win:].mean()),
                        "steady_state_motor_error_rad": float(np.abs(th - th_d)[-win:].mean()),
                        "steady_state_offset_m": float(abs(e[-win:].mean())),
                        "final_error_m": float(err[-1]),
                        "overshoot_m": float(max(0.0, (direction * (y_tip - y_d[-1]))[k_end:].max()))})
        post = e[min(k_end + int(0.5 * fs), N - 1):]
        if post.size > int(fs):
            res_f = [float(f) for f in np.atleast_1d(plant.resonance_hz())][:1]
            anti_f = [float(f) for f in np.atleast_1d(plant.antiresonance_hz())][:1]
            metrics["residual_amplitude_res_m"] = _amp_at(post, res_f[0], fs)
            metrics["residual_amplitude_antires_m"] = _amp_at(post, anti_f[0], fs)
            last_s = e[-int(fs):]
            metrics["final_amplitude_res_m"] = _amp_at(last_s, res_f[0], fs)
            metrics["final_amplitude_antires_m"] = _amp_at(last_s, anti_f[0], fs)
        if task.residual_after is not None:
            tail = e[t >= task.T + task.residual_after]
            metrics["residual_oscillation_m"] = float(0.5 * np.ptp(tail)) if tail.size > 1 else None
        last = th[-int(fs):]
        metrics["limit_cycle_pp_rad"] = float(np.ptp(last))
        v = tr.qd[0, -int(fs):]
        metrics["motor_velocity_reversals_last_s"] = float(np.sum(np.diff(np.sign(v[np.abs(v) > 0])) != 0))
        arrays.update({"y_tip": y_tip, "y_desired": y_d, "error": e})
    ts = _settling(t, err, task.tolerance)
    metrics["settling_time_s"] = ts
    inside = np.flatnonzero((t >= task.T) & (err < task.tolerance))
    metrics["first_within_tolerance_s"] = float(t[inside[0]]) if inside.size else None
    metrics["tolerance_m"] = task.tolerance
    metrics["saturated_fraction"] = float(sat.mean())
    peak = np.abs(tr.u).max(axis=1)
    metrics["max_torque_Nm"] = [float(v) for v in peak] if peak.size > 1 else float(peak[0])
    if poles:
        ev = closed_loop_poles(ctrl, plant, task)
        metrics["max_closed_loop_pole_modulus"] = float(np.max(np.abs(ev)))
        arrays["closed_loop_poles"] = ev
    settings = {"controller": ctrl.method, "plant": plant.name, "task": task.to_dict(), "dt": ctrl.dt,
                "quantise": quantise, "controller_source": None if ctrl.source is None else ctrl.source.to_dict(),
                "plant_params": {f.name: getattr(plant.params, f.name) for f in dataclasses.fields(plant.params)}}
    warn = []
    if metrics["saturated_fraction"] > 0:
        warn.append(f"the torque saturated in {100 * metrics['saturated_fraction']:.1f} % of the samples")
    if ts is None:
        warn.append(f"the tip error did not settle within {task.tolerance * 1e3:g} mm by the end of the run")
    fit = {}
    for k, v in metrics.items():
        fit[k] = v
    return ValidationResult(method="validate.closed_loop", settings=settings, fit=fit, arrays=arrays,
                            warnings=tuple(warn), name=name or f"{ctrl.method}_{task.name}".replace("-", "_"))


@dataclass(frozen=True, eq=False, repr=False)
class ComparisonResult(Result):
    """Controllers compared (method ``"validate.compare"``, the batch step ``validate.compare``):
    the table ``comparison`` (:func:`comparison_table`), parameters
    ``<label>/<reference>:<metric>`` [1] when a reference is named; no diagnostics
    (:class:`~flexid.results.NoDiagnostics`)."""

    diagnostics_type = NoDiagnostics


def comparison_table(results: Sequence[ValidationResult], *, keys: Sequence[str] | None = None) -> Table:
    """Controllers side by side on one task: one row per metric, one column per result."""
    if not results:
        raise OptionError("comparison_table: no results given")
    if keys is None:
        keys = [k for k in results[0].fit if all(k in r.fit for r in results)
                and all(isinstance(r.fit[k], (int, float)) or r.fit[k] is None for r in results)]
    cols = ("metric",) + tuple(r.name for r in results)
    rows = [(k,) + tuple(r.fit.get(k) for r in results) for k in keys]
    return Table(cols, tuple(rows))
