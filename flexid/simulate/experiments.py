"""Experiment generators: simulate a plant under the excitations the data contract names.

Every generator returns an :class:`~flexid.data.Experiment` whose signals follow the
plant's canonical names and units; :func:`simulate` wraps one or several into a
:class:`~flexid.data.Recording` with ``/truth`` (the parameters used) and
``/nominal`` (the plant's analytical values).

Where an experiment needs it (a robot with a rigid-body mode drifts away under random
torques), a stabilising state feedback runs at the sample rate, as in a real
closed-loop excitation: its torque is part of the recorded torques, so pipelines see
the torque that actually drove the plant. The feedback is an LQR design on the
plant's linearisation at the pose (Coulomb friction left out), with a low bandwidth
so that the excitation dominates above ~1 Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from flexid.data import Experiment, Recording, Segments, Signal
from flexid.errors import OptionError
from flexid.plants.base import Plant, get_plant
from flexid.simulate.integrate import Trajectory, integrate
from flexid.simulate.sensors import SensorOptions, apply_sensors

__all__ = ["EXPERIMENT_KINDS", "simulate", "simulate_experiment", "stabilizer", "default_noise", "torque_limits", "kind_options"]

EXPERIMENT_KINDS = ("random", "stepped_sine", "sine", "rundown", "breakaway", "static", "quasi_static",
                    "constant_velocity", "trajectory", "step", "free", "multisine")


def torque_limits(plant: Plant) -> np.ndarray:
    """Input torque limits [N*m], shape (m,): the plant's ``torque_limits()``, else 100 N*m."""
    fn = getattr(plant, "torque_limits", None)
    if callable(fn):
        lim = fn()
        if lim is not None:
            return np.asarray(lim, float).reshape(plant.m)
    names = [f"max_torque{j + 1}" for j in range(plant.m)]
    if all(hasattr(plant, n) for n in names):
        return np.array([getattr(plant, n) for n in names], float)
    if plant.m == 1 and hasattr(plant, "max_torque"):
        return np.array([plant.max_torque], float)
    if hasattr(plant.params, "torque_limit"):
        return np.full(plant.m, float(plant.params.torque_limit))
    return np.full(plant.m, 100.0)


def default_noise(plant: Plant) -> dict[str, float]:
    """Default sensor noise: one resolution step (std) on every quantised output."""
    return {s.name: s.resolution for s in plant.signal_specs() if s.role == "output" and s.resolution}


def _input_coordinates(plant: Plant) -> list[int]:
    B = plant.input_matrix()
    return [int(np.argmax(np.abs(B[:, j]))) for j in range(plant.m)]


def low_frequency_inertia(plant: Plant, pose=None, j: int = 0, *, freq_hz: float = 0.05) -> float:
    """Inertia [kg*m^2] input ``j`` drives below the flexible modes.

    From the linearisation ``H`` of input ``j`` to the coordinate it acts on,
    ``Re(1/H(j omega)) = K - J omega^2`` at two low frequencies (``freq_hz`` and twice
    that) gives ``J`` whatever the damping and any (gravity) stiffness. Below the flexible
    modes a joint spring is rigid, so this is the motor plus everything it carries (the
    mass-matrix diagonal alone would give the rotor only).
    """
    i = _input_coordinates(plant)[j]
    lin = plant.linearize(pose, outputs=[plant.coordinates[i]])
    f = np.array([freq_hz, 2 * freq_hz])
    h = lin.freqresp(f)[0, j, :]
    w2 = (2 * math.pi * f) ** 2
    re = np.real(1.0 / h)
    J = float((re[0] - re[1]) / (w2[1] - w2[0]))
    return J if J > 0 else float(plant.mass_matrix(plant.equilibrium(pose).q)[i, i])


def stabilizer(plant: Plant, pose=None, *, bandwidth_hz: float = 0.5, damping: float = 0.9) -> np.ndarray:
    """State-feedback gain K, shape (m, 2n), holding the plant near ``pose``.

    LQR on the linearisation (``scipy.linalg.solve_continuous_are``) with weights
    chosen so the slowest closed-loop modes sit near ``bandwidth_hz``.
    """
    from scipy.linalg import solve_continuous_are

    lin = plant.linearize(pose)
    n = plant.n
    A, B = lin.A, lin.B
    M = plant.mass_matrix(plant.equilibrium(pose).q)
    # inertia each input sees at low frequency: the rigid sum of the mass matrix rows it drives
    J = np.array([max(float(np.sum(M[i])), float(M[i, i])) for i in _input_coordinates(plant)])
    wc = 2 * math.pi * bandwidth_hz
    # with R = I, Q_pos = (J wc^2)^2 gives Kp ~ J wc^2 on a rigid body
    qpos = np.zeros(n)
    qvel = np.zeros(n)
    for j, i in enumerate(_input_coordinates(plant)):
        qpos[i] = (J[j] * wc**2) ** 2
        qvel[i] = (2 * damping * J[j] * wc) ** 2 * 0.25
    Q = np.diag(np.concatenate([qpos, qvel])) + 1e-9 * np.eye(2 * n)
    R = np.eye(plant.m)
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


@dataclass
class _Feedback:
    K: np.ndarray
    q_ref: Callable[[float], np.ndarray]
    qd_ref: Callable[[float], np.ndarray]
    u0: np.ndarray
    limit: np.ndarray

    def __call__(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        x = np.concatenate([q - self.q_ref(t), qd - self.qd_ref(t)])
        return self.u0 - self.K @ x


def _const(v: np.ndarray) -> Callable[[float], np.ndarray]:
    return lambda t: v


def _biased_feedback(plant: Plant, ctrl: "_Feedback | None", pose: np.ndarray, j: int, v: float,
                     lim: np.ndarray) -> "_Feedback":
    """The stabilising feedback made to track ``v t`` on the coordinate driven by input ``j``, plus friction feedforward."""
    if ctrl is None:
        raise OptionError("simulate: velocity_bias needs the stabilising feedback (feedback=True) to hold the speed")
    if not math.isfinite(v):
        raise OptionError(f"simulate: velocity_bias must be a finite speed [rad/s], got {v}")
    i = _input_coordinates(plant)[j]
    e = np.zeros(plant.n)
    e[i] = 1.0
    moved = np.array(pose, float)  # link angles; input j drives link j
    if j < moved.size:
        moved[j] += 1.0
    if not np.allclose(plant.linearize(pose).A, plant.linearize(moved).A, rtol=1e-9, atol=1e-12):
        raise OptionError(f"simulate: velocity_bias: the dynamics of plant '{plant.name}' depend on the pose of the "
                          f"driven coordinate; a constant-velocity bias would sweep the pose during the measurement")
    q0 = ctrl.q_ref(0.0).copy()
    qd = v * e
    u0 = ctrl.u0.copy()
    u0[j] += plant.coulomb()[i] * math.copysign(1.0, v) + plant.smooth_forces(q0, qd)[i]
    if abs(u0[j]) >= lim[j]:
        raise OptionError(f"simulate: velocity_bias {v:g} rad/s needs {u0[j]:.3g} N*m of friction torque, at or "
                          f"above the torque limit {lim[j]:g} N*m")
    return _Feedback(ctrl.K, lambda t: q0 + qd * t, lambda t: qd, u0, ctrl.limit)


def _pose(plant: Plant, pose) -> np.ndarray:
    return plant.default_pose() if pose is None else np.asarray(pose, float)


def _make_experiment(plant: Plant, traj: Trajectory, *, name: str, kind: str, fs: float, rng: np.random.Generator,
                     sensors: SensorOptions, pose, extra_signals: Mapping[str, Signal] | None = None,
                     segments: Segments | None = None, attrs: Mapping[str, Any] | None = None,
                     excited: Sequence[str] | None = None, notes: str | None = None,
                     clamped: Sequence[str] | None = None) -> Experiment:
    true = plant.measure(traj.q, traj.qd, traj.qdd, traj.u)
    inputs = {nm: traj.u[j] for j, nm in enumerate(plant.inputs)}
    sigs = apply_sensors(plant, true, inputs, rng, sensors)
    if extra_signals:
        sigs.update(extra_signals)
    return Experiment(name, kind, sigs, fs, tuple(np.asarray(pose, float)), clamped, excited, notes, segments,
                      dict(attrs or {}))


def _resolve_inputs(plant: Plant, excited: Sequence[str] | None) -> list[int]:
    if excited is None:
        return list(range(plant.m))
    bad = [e for e in excited if e not in plant.inputs]
    if bad:
        raise OptionError(f"simulate: plant '{plant.name}' has no input(s) {bad} (has: {', '.join(plant.inputs)})")
    return [plant.inputs.index(e) for e in excited]


#: options read by the context every kind shares (besides ``seed`` and ``name``)
_CONTEXT_OPTIONS = ("fs", "pose", "noise", "quantize", "resolution")
#: the common options in the order :func:`kind_options` lists them
_COMMON_OPTIONS = ("fs", "pose", "noise", "quantize", "resolution", "substeps", "duration")
#: kinds without a time axis (rows are load cases): they do not read ``fs``
_NO_TIME_AXIS = ("static",)


@dataclass(frozen=True)
class _Ctx:
    """What every generator shares: the plant at its pose, the sample rate, the sensors and the seed."""

    plant: Plant
    name: str
    fs: float
    rng: np.random.Generator
    sensors: SensorOptions
    pose: np.ndarray
    lim: np.ndarray
    eq: Any

    def experiment(self, traj: Trajectory, **kw: Any) -> Experiment:
        return _make_experiment(self.plant, traj, name=self.name, fs=self.fs, rng=self.rng, sensors=self.sensors,
                                pose=self.pose, **kw)

    def feedback(self, on: bool) -> "_Feedback | None":
        """The stabilising LQR feedback about the pose's equilibrium, or None."""
        if not on:
            return None
        K = stabilizer(self.plant, self.pose)
        return _Feedback(K, _const(self.eq.q), _const(np.zeros(self.plant.n)), self.eq.u, self.lim)

    def level(self, value: Any, default_fraction: float, j: int) -> float:
        """A per-input level (rms, amplitude) for input ``j``: ``value`` or a fraction of the torque limit."""
        return float(np.broadcast_to(np.asarray(default_fraction * self.lim if value is None else value, float),
                                     (self.plant.m,))[j])

    def run(self, n: int, *, substeps: int | None, u: np.ndarray | None = None, controller: Any = None,
            q0: np.ndarray | None = None) -> Trajectory:
        return integrate(self.plant, fs=self.fs, n_samples=n, u=u, controller=controller,
                         q0=self.eq.q if q0 is None else q0, substeps=substeps)


def _random(c: _Ctx, *, substeps, duration, excited, rms, cutoff_hz, feedback) -> Experiment:
    from flexid.signals.excitation import band_limited_noise

    plant = c.plant
    ctrl = c.feedback(feedback)
    N = int(round((duration or 60.0) * c.fs))
    idx = _resolve_inputs(plant, excited)
    u = np.zeros((plant.m, N))
    for j in idx:
        u[j] = band_limited_noise(N, c.fs, cutoff_hz=cutoff_hz, rms=c.level(rms, 0.05, j), rng=c.rng)
    traj = c.run(N, u=u, controller=ctrl, substeps=substeps)
    return c.experiment(traj, kind="random", excited=[plant.inputs[j] for j in idx], attrs={"cutoff_hz": cutoff_hz},
                        notes="band-limited random torque with a stabilising LQR feedback; recorded torques "
                              "include the feedback" if ctrl else None)


def _multisine(c: _Ctx, *, substeps, duration, excited, rms, f_min, f_max, periods, feedback) -> Experiment:
    from flexid.signals.excitation import random_odd_multisine

    plant, fs = c.plant, c.fs
    ctrl = c.feedback(feedback)
    idx = _resolve_inputs(plant, excited or [plant.inputs[0]])
    T = duration or 60.0
    Np = 2 * int(round(T * fs / (periods + 1) / 2))   # one leading period for the transient
    res, anti = _interesting_frequencies(plant, c.pose, idx[0])
    lo = f_min or max(2 * fs / Np, 0.3 * (min(anti + res) if (anti + res) else 1.0))
    hi = f_max or min(0.45 * fs, 2.5 * (max(anti + res) if (anti + res) else 10.0))
    ms = random_odd_multisine(Np, fs, f_min=lo, f_max=hi, rms=c.level(rms, 0.05, idx[0]), periods=periods + 1,
                              rng=c.rng)
    u = np.zeros((plant.m, ms.values.size))
    u[idx[0]] = ms.values
    traj = c.run(ms.values.size, u=u, controller=ctrl, substeps=substeps)
    return c.experiment(traj, kind="multisine", excited=[plant.inputs[idx[0]]],
                        attrs={"period_samples": Np, "settle_periods": 1, "f_min": lo, "f_max": hi,
                               "excited_lines": ms.excited_lines.tolist(),
                               "detection_lines": ms.detection_lines.tolist()},
                        notes="random-phase odd multisine (one odd line in three left out); the first "
                              "period holds the transient")


def _sine_drive(c: _Ctx, excited, amplitude, feedback: bool, velocity_bias: float | None):
    """The driven input, its amplitude and the feedback (biased if asked) of a sine kind."""
    j = _resolve_inputs(c.plant, excited or [c.plant.inputs[0]])[0]
    ctrl = c.feedback(feedback)
    if velocity_bias is not None and velocity_bias != 0:
        ctrl = _biased_feedback(c.plant, ctrl, c.pose, j, float(velocity_bias), c.lim)
    return j, c.level(amplitude, 0.05, j), ctrl


def _stepped_sine(c: _Ctx, *, substeps, excited, amplitude, f_min, f_max, periods, settle_periods, feedback,
                  velocity_bias) -> Experiment:
    from flexid.signals.excitation import stepped_sine_plan, stepped_sine_signal

    plant, fs = c.plant, c.fs
    j, amp, ctrl = _sine_drive(c, excited, amplitude, feedback, velocity_bias)
    idx = [j]
    res, anti = _interesting_frequencies(plant, c.pose, idx[0])
    lo = f_min or max(0.2, 0.3 * (min(anti + res) if (anti + res) else 1.0))
    hi = f_max or min(0.45 * fs, 2.5 * (max(anti + res) if (anti + res) else 10.0))
    res = [f for f in res if lo < f < hi]
    anti = [f for f in anti if lo < f < hi]
    plan = stepped_sine_plan(lo, hi, resonances=res, antiresonances=anti, periods=periods,
                             settle_periods=settle_periods, fs=fs)
    sig = stepped_sine_signal(plan, amplitude=amp, fs=fs)
    N = len(sig.u)
    u = np.zeros((plant.m, N))
    u[idx[0]] = sig.u
    traj = c.run(N, u=u, controller=ctrl, substeps=substeps)
    seg = Segments(sig.segments.freq_hz, sig.segments.start, sig.segments.stop, None)
    return c.experiment(traj, kind="stepped_sine", excited=[plant.inputs[idx[0]]], segments=seg,
                        attrs={"resonances_hz": list(res), "antiresonances_hz": list(anti)})


def _sine(c: _Ctx, *, substeps, duration, excited, amplitude, frequency, periods, settle_periods, feedback,
          velocity_bias) -> Experiment:
    plant, fs = c.plant, c.fs
    j, amp, ctrl = _sine_drive(c, excited, amplitude, feedback, velocity_bias)
    idx = [j]
    if frequency is None or not frequency > 0:
        raise OptionError(f"simulate: a sine experiment needs frequency > 0 Hz, got {frequency}")
    if frequency >= fs / 2:
        raise OptionError(f"simulate: frequency {frequency} Hz must be below the Nyquist frequency {fs / 2} Hz")
    N = int(round((duration or (periods + settle_periods) / frequency) * fs))
    u = np.zeros((plant.m, N))
    u[idx[0]] = amp * np.sin(2 * np.pi * frequency * np.arange(N) / fs)
    traj = c.run(N, u=u, controller=ctrl, substeps=substeps)
    return c.experiment(traj, kind="sine", excited=[plant.inputs[idx[0]]], attrs={"frequency": float(frequency)})


def _rundown(c: _Ctx, *, substeps, duration, excited, velocity) -> Experiment:
    plant, lim = c.plant, c.lim
    j = _resolve_inputs(plant, excited or [plant.inputs[0]])[0]
    i = _input_coordinates(plant)[j]
    v0 = 5.0 if velocity is None else float(velocity)
    if v0 == 0:
        raise OptionError("simulate: a run-down needs a start velocity != 0 rad/s")
    J = low_frequency_inertia(plant, c.pose, j)
    spin = 1.0
    kv = J * 2 * math.pi * 5.0  # 5 Hz velocity loop

    def spin_up(k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        u = np.zeros(plant.m)
        if t < spin:
            u[j] = np.clip(kv * (v0 * min(1.0, t / (0.5 * spin)) - qd[i]) + plant.coulomb()[i] * np.sign(v0)
                           + plant.smooth_forces(q, qd)[i], -lim[j], lim[j])
        return u

    N = int(round((duration or (spin + _rundown_time(plant, i, v0) + 0.5)) * c.fs))
    traj = c.run(N, controller=spin_up, substeps=substeps)
    return c.experiment(traj, kind="rundown", excited=[plant.inputs[j]], attrs={"torque_off_s": spin, "velocity0": v0})


def _breakaway(c: _Ctx, *, substeps, excited, amplitude, ramp_rate, directions) -> Experiment:
    plant, fs = c.plant, c.fs
    j = _resolve_inputs(plant, excited or [plant.inputs[0]])[0]
    i = _input_coordinates(plant)[j]
    Fc = float(plant.coulomb()[i])
    peak = float(amplitude) if amplitude is not None else max(1.5 * Fc, 0.01 * c.lim[j])
    rate = ramp_rate or peak / 5.0
    tr = peak / rate
    # for each direction: 0 -> peak -> 0, then a 1 s pause (slow ramps, thesis 9.4.1)
    if not directions or any(d not in (1, -1) for d in directions):
        raise OptionError(f"simulate: breakaway directions must be 1 and/or -1, got {list(directions)}")
    seq = np.concatenate([np.concatenate([np.linspace(0, d * peak, int(tr * fs)),
                                          np.linspace(d * peak, 0, int(tr * fs)), np.zeros(int(fs))])
                          for d in directions])
    # ramps on top of the torques that hold the pose (gravity), so motion starts at breakaway
    u = np.repeat(c.eq.u[:, None], len(seq), axis=1)
    u[j] += seq
    traj = c.run(len(seq), u=u, substeps=substeps)
    return c.experiment(traj, kind="breakaway", excited=[plant.inputs[j]], attrs={"ramp_rate": rate})


def _static_kind(c: _Ctx, *, loads, poses) -> Experiment:
    return _static(c.plant, name=c.name, loads=loads, poses=poses, pose=c.pose, rng=c.rng, sensors=c.sensors)


def _quasi_static(c: _Ctx, *, substeps, duration, excited, amplitude, feedback) -> Experiment:
    from flexid.signals.excitation import steps

    plant = c.plant
    ctrl = c.feedback(feedback)
    idx = _resolve_inputs(plant, excited or [plant.inputs[0]])
    T = duration or 40.0
    st = steps(c.fs, step=c.level(amplitude, 0.1, idx[0]) / 4, n_steps=4, hold_time=T / 17)
    u = np.zeros((plant.m, len(st)))
    u[idx[0]] = st
    traj = c.run(len(st), u=u, controller=ctrl, substeps=substeps)
    return c.experiment(traj, kind="quasi_static", excited=[plant.inputs[idx[0]]])


def _constant_velocity(c: _Ctx, *, substeps, duration, excited, velocities) -> Experiment:
    plant, fs, lim, eq = c.plant, c.fs, c.lim, c.eq
    j = _resolve_inputs(plant, excited or [plant.inputs[0]])[0]
    i = _input_coordinates(plant)[j]
    levels = list(velocities) if velocities is not None else [s * v for v in (0.05, 0.1, 0.2, 0.4, 0.8)
                                                               for s in (1, -1)]
    plateau = duration / len(levels) if duration else 3.0
    J = low_frequency_inertia(plant, c.pose, j)
    kv = J * 2 * math.pi * 8.0
    ki = kv * 2 * math.pi * 1.0
    N = int(round(plateau * fs)) * len(levels)
    state = {"int": 0.0}
    K = stabilizer(plant, c.pose)

    def vel_loop(k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        lev = levels[min(int(t // plateau), len(levels) - 1)]
        e = lev - qd[i]
        state["int"] += e / fs
        u = eq.u - K @ np.concatenate([q - eq.q, qd]) if plant.m > 1 else np.zeros(plant.m)
        u = np.array(u, float)
        u[j] = kv * e + ki * state["int"]
        return np.clip(u, -lim, lim)

    traj = c.run(N, controller=vel_loop, substeps=substeps)
    lv = np.repeat(np.asarray(levels, float), int(round(plateau * fs)))
    extra = {"velocity_setpoint": Signal("velocity_setpoint", lv, "rad/s", "velocity", j + 1, None, "input")}
    return c.experiment(traj, kind="constant_velocity", excited=[plant.inputs[j]], extra_signals=extra,
                        attrs={"plateau_s": plateau})


def _trajectory(c: _Ctx, *, substeps, duration, target, order) -> Experiment:
    from flexid.signals.trajectories import poly5, poly9

    plant, pose_v, eq = c.plant, c.pose, c.eq
    npose = len(pose_v)
    tgt = np.asarray(target if target is not None else pose_v + 0.5, float)
    if tgt.shape != (npose,):
        raise OptionError(f"simulate: target must have {npose} link angles, got {tgt.tolist()}")
    if order not in (5, 9):
        raise OptionError(f"simulate: trajectory order must be 5 or 9, got {order}")
    Tm = 1.0
    prof = (poly5 if order == 5 else poly9)(0.0, 1.0, Tm)  # normalised path s(t) in [0, 1]
    names = plant.pose_names()
    dq = plant.equilibrium(tgt).q - eq.q

    def q_ref(t: float) -> np.ndarray:
        return eq.q + float(np.ravel(prof.position(t))[0]) * dq

    def qd_ref(t: float) -> np.ndarray:
        return float(np.ravel(prof.velocity(t))[0]) * dq

    fb = _Feedback(stabilizer(plant, pose_v, bandwidth_hz=2.0), q_ref, qd_ref, eq.u, c.lim)
    N = int(round((duration or 3.0) * c.fs))
    traj = c.run(N, controller=fb, substeps=substeps)
    s_t = np.ravel(prof.position(np.arange(N) / c.fs))
    extra = {f"{nm}_desired": Signal(f"{nm}_desired", pose_v[k] + s_t * (tgt[k] - pose_v[k]), "rad", "angle",
                                     k + 1, None, "input") for k, nm in enumerate(names)}
    return c.experiment(traj, kind="trajectory", extra_signals=extra,
                        attrs={"order": order, "move_time_s": Tm, "target": tgt.tolist()})


def _step(c: _Ctx, *, substeps, duration, excited, amplitude, feedback) -> Experiment:
    plant = c.plant
    ctrl = c.feedback(feedback)
    idx = _resolve_inputs(plant, excited or [plant.inputs[0]])
    N = int(round((duration or 5.0) * c.fs))
    u = np.zeros((plant.m, N))
    u[idx[0], int(0.1 * N):] = c.level(amplitude, 0.05, idx[0])
    traj = c.run(N, u=u, controller=ctrl, substeps=substeps)
    return c.experiment(traj, kind="step", excited=[plant.inputs[idx[0]]])


def _free(c: _Ctx, *, substeps, duration, deflection) -> Experiment:
    """Free vibration: release from a deflected state with the inputs at their equilibrium values."""
    plant = c.plant
    N = int(round((duration or 5.0) * c.fs))
    q0 = c.eq.q.copy()
    if deflection is not None:
        # an impact-like release: the link coordinates displaced from equilibrium by `deflection`
        names = plant.pose_names()
        d = np.asarray(deflection, float)
        if d.shape != (len(names),):
            raise OptionError(f"simulate: deflection must hold {len(names)} link offsets [rad] ({', '.join(names)}), "
                              f"got {d.tolist()}")
        for k, nm in enumerate(names):
            q0[plant.coordinates.index(nm)] += d[k]
        how = f"release from link offsets {d.tolist()} rad"
    else:
        lin = plant.linearize(c.pose)
        nf = lin.A.shape[0] // 2
        w2, V = np.linalg.eig(-lin.A[nf:, :nf])
        flex = [k for k in np.argsort(w2.real) if w2[k].real > 1e-6]
        if flex:
            mode = V[:, flex[0]].real
            # an eigenvector's sign is arbitrary and differs between LAPACK builds: fix it
            # (largest component positive) so the release is the same on every machine
            big = int(np.argmax(np.abs(mode)))
            mode = mode * np.sign(mode[big]) / abs(mode[big])
            q0 = q0 + 0.01 * mode
        how = "release from a deflection along the first flexible mode"
    traj = c.run(N, u=np.repeat(c.eq.u[:, None], N, axis=1), q0=q0, substeps=substeps)
    return c.experiment(traj, kind="free", notes=how)


#: one generator per kind; the keyword-only parameters of each are the options that kind reads
_GENERATORS: dict[str, Callable[..., Experiment]] = {
    "random": _random, "stepped_sine": _stepped_sine, "sine": _sine, "rundown": _rundown, "breakaway": _breakaway,
    "static": _static_kind, "quasi_static": _quasi_static, "constant_velocity": _constant_velocity,
    "trajectory": _trajectory, "step": _step, "free": _free, "multisine": _multisine,
}


def _generator_options(kind: str) -> tuple[str, ...]:
    import inspect

    return tuple(p.name for p in inspect.signature(_GENERATORS[kind]).parameters.values() if p.kind is p.KEYWORD_ONLY)


def kind_options(kind: str) -> tuple[str, ...]:
    """The options of :func:`simulate_experiment` that experiment ``kind`` reads (besides seed, name).

    Derived from the kind's generator: the context options (``fs`` unless the kind has no
    time axis, ``pose``, ``noise``, ``quantize``, ``resolution``) and the generator's own
    keyword parameters.
    """
    own = _generator_options(kind)
    ctx = tuple(o for o in _CONTEXT_OPTIONS if not (o == "fs" and kind in _NO_TIME_AXIS))
    common = tuple(o for o in _COMMON_OPTIONS if o in ctx or o in own)
    return common + tuple(o for o in own if o not in _COMMON_OPTIONS)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return list(a) == list(b)
    try:
        return bool(a == b)
    except ValueError:  # arrays
        return False


def _check_options(kinds: Sequence[str], given: Mapping[str, Any]) -> None:
    """Refuse an option none of ``kinds`` reads (it would be ignored without a word)."""
    import inspect

    defaults = {k: p.default for k, p in inspect.signature(simulate_experiment).parameters.items()}
    used = {o for k in kinds for o in kind_options(k)}
    for opt, v in given.items():
        if opt in ("seed", "name") or opt in used or _same(v, defaults.get(opt)):
            continue
        takers = [k for k in EXPERIMENT_KINDS if opt in kind_options(k)]
        what = f"a '{kinds[0]}' experiment does not use" if len(kinds) == 1 else \
            f"none of the experiments {', '.join(kinds)} uses"
        raise OptionError(f"simulate: {what} option '{opt}' (got {v!r}; it applies to: "
                          f"{', '.join(takers) or 'no kind'})")


def simulate_experiment(plant: Plant | str, kind: str, *, seed: int = 0, duration: float | None = None,
                        fs: float | None = None, pose: Sequence[float] | None = None, name: str | None = None,
                        noise: Mapping[str, float] | None = None, quantize: bool = True,
                        resolution: Mapping[str, float] | None = None, excited: Sequence[str] | None = None,
                        rms: float | Sequence[float] | None = None, cutoff_hz: float = 20.0,
                        amplitude: float | Sequence[float] | None = None, frequency: float | None = None,
                        f_min: float | None = None, f_max: float | None = None, periods: int = 20,
                        settle_periods: int = 30, velocity: float | None = None, velocities: Sequence[float] | None = None,
                        ramp_rate: float | None = None, loads: Sequence[Sequence[float]] | None = None,
                        poses: Sequence[Sequence[float]] | None = None, target: Sequence[float] | None = None,
                        order: int = 5, feedback: bool = True, substeps: int | None = None,
                        directions: Sequence[int] = (1, -1),
                        deflection: Sequence[float] | None = None,
                        velocity_bias: float | None = None) -> Experiment:
    """Simulate one experiment of ``kind`` on ``plant``.

    Parameters
    ----------
    plant : Plant or str
        A plant object or a registered plant name.
    kind : str
        One of :data:`EXPERIMENT_KINDS` (docs/data-format.md).
    seed : int
        Seed of the random generator (excitation and noise).
    duration : float, optional
        [s]; default per kind.
    fs : float, optional
        Sample rate [Hz]; default :meth:`Plant.default_sample_rate`.
    pose : sequence of float, optional
        Link angles [rad] to start from / hold.
    noise : mapping of str to float, optional
        Sensor noise std per output signal (in its units); default one quantisation
        step on each quantised output. Pass ``{}`` for none.
    quantize : bool
        Quantise outputs to their resolution.
    resolution : mapping, optional
        Resolution overrides (e.g. ``{"theta": 2*pi/2**20}``).
    excited : sequence of str, optional
        Inputs to drive (default: all for random, the first for single-axis kinds).
    rms : float or sequence, optional
        RMS of the random torque [N*m]; default 5 % of the torque limits.
    cutoff_hz : float
        Bandwidth of the random torque [Hz] (thesis 8.3: 20 Hz).
    amplitude : float or sequence, optional
        Sine / step / ramp amplitude [N*m].
    frequency : float, optional
        Frequency of a ``sine`` experiment [Hz].
    f_min, f_max : float, optional
        Range of a stepped sine [Hz]; the grid is denser near the plant's resonances
        and anti-resonances at the pose.
    periods, settle_periods : int
        Measured and settling periods per stepped-sine segment; ``multisine``: the
        number of periods measured after one leading (transient) period, each
        ``duration / (periods + 1)`` long, band ``f_min .. f_max``.
    velocity : float, optional
        Run-down start speed [rad/s]; constant-velocity level.
    velocities : sequence of float, optional
        Constant-velocity plateaus [rad/s].
    ramp_rate : float, optional
        Breakaway torque ramp rate [N*m/s].
    loads : sequence of sequence of float, optional
        ``static``: external torques on the link coordinates per load case [N*m].
    poses : sequence of sequence of float, optional
        ``static``: pose per load case (default ``pose`` for all).
    target : sequence of float, optional
        ``trajectory``: final link angles [rad].
    order : int
        ``trajectory``: polynomial order 5 or 9.
    feedback : bool
        Add the stabilising feedback where the kind uses one.
    directions : sequence of {1, -1}
        ``breakaway``: ramp directions, in order (a joint with a stiff spring keeps an
        elastic preload after slipping, so each direction is best measured from rest in
        a record of its own).
    deflection : sequence of float, optional
        ``free``: initial offsets of the link angles from equilibrium [rad] (an impact-like
        release that excites every mode); default a deflection along the first mode (0.01 rad on its largest
        component, taken positive).
    velocity_bias : float, optional
        ``sine`` / ``stepped_sine``: constant velocity [rad/s] of the driven coordinate
        that the sine rides on. The stabilising feedback tracks the ramp and a
        feedforward supplies the friction at that speed. When the bias exceeds the
        velocity amplitude of the response, the motor never reverses, Coulomb friction
        is a constant torque (taken up by the offset term of the FRF estimator) and
        the measured FRF is that of the linear plant with its viscous friction, instead
        of a friction-dependent describing function (the classical way to measure
        FRFs of axes with stick-slip). Only for plants whose dynamics do not depend on
        the driven coordinate (the one-link beam, a motor stand); on a real rotating
        beam the bias also stiffens the bending modes (centrifugal stiffening, about
        ``omega^2 + 1.2 Omega^2`` for a uniform clamped-free beam), which the thesis'
        model (eq. 3.4) and this simulator leave out: keep the bias well below the
        first resonance.

    Returns
    -------
    Experiment
    """
    if isinstance(plant, str):
        plant = get_plant(plant)
    if kind not in EXPERIMENT_KINDS:
        raise OptionError(f"simulate: --experiment must be one of {', '.join(EXPERIMENT_KINDS)}; got {kind!r}")
    given = {k: v for k, v in locals().items() if k not in ("plant", "kind")}
    _check_options([kind], given)
    fs = float(fs or plant.default_sample_rate())
    if not fs > 0:
        raise OptionError(f"simulate: fs must be > 0 Hz, got {fs}")
    if duration is not None and not duration > 0:
        raise OptionError(f"simulate: duration must be > 0 s, got {duration}")
    pose_v = _pose(plant, pose)
    sensors = SensorOptions(quantize=quantize, noise=default_noise(plant) if noise is None else noise,
                            resolution=resolution)
    ctx = _Ctx(plant, name or kind, fs, np.random.default_rng(seed), sensors, pose_v, torque_limits(plant),
               plant.equilibrium(pose_v))
    return _GENERATORS[kind](ctx, **{o: given[o] for o in _generator_options(kind)})


def _rundown_time(plant: Plant, i: int, v0: float) -> float:
    J = low_frequency_inertia(plant, None, _input_coordinates(plant).index(i))
    z = np.zeros(plant.n)
    dv = np.zeros(plant.n)
    dv[i] = 1.0
    C = float(plant.smooth_forces(z, dv)[i] - plant.smooth_forces(z, z)[i])
    F = float(plant.coulomb()[i])
    if C > 0 and F > 0:
        return J / C * math.log1p(abs(v0) * C / F) * 1.1
    if F > 0:
        return J * abs(v0) / F * 1.1
    if C > 0:
        return 5 * J / C
    raise OptionError(f"simulate: coordinate '{plant.coordinates[i]}' has no friction; a run-down never stops")


def _interesting_frequencies(plant: Plant, pose, j: int) -> tuple[list[float], list[float]]:
    """Resonances and anti-resonances [Hz] of input j to the coordinate it drives."""
    i = _input_coordinates(plant)[j]
    lin = plant.linearize(pose, outputs=[plant.coordinates[i]])
    res = [float(f) for f in plant.natural_frequencies(pose)]
    try:
        tf = lin.transfer_function(j, 0)
        z = tf.zero_modes()
        # lightly damped complex zeros only: real zeros (e.g. a free link with viscous friction)
        # are not anti-resonances worth a denser grid
        anti = sorted(float(m.freq_hz) for m in z if m.freq_hz > 1e-3 and m.damping < 0.5)
    except (ValueError, np.linalg.LinAlgError):  # pragma: no cover
        anti = []
    return res, anti


def _static(plant: Plant, *, name: str, loads, poses, pose, rng, sensors) -> Experiment:
    """Load cases: external link torques at poses, motors held by brakes; rows are load cases."""
    from scipy.optimize import fsolve

    names = plant.pose_names()
    if loads is None:
        loads = [[0.0] * len(names)] + [[s * 0.1 * float(l) for l in torque_limits(plant)[: len(names)]]
                                        for s in (1, -1, 2, -2)]
    loads = np.asarray(loads, float)
    if loads.ndim != 2 or loads.shape[1] != len(names):
        raise OptionError(f"simulate: static loads must be rows of {len(names)} torques ({', '.join(names)}), "
                          f"got shape {loads.shape}")
    poses_a = np.asarray(poses, float) if poses is not None else np.repeat(np.asarray(pose, float)[None, :], len(loads), 0)
    if poses_a.shape != loads.shape:
        raise OptionError(f"simulate: static poses must match the loads' shape {loads.shape}, got {poses_a.shape}")
    pose_idx = [plant.coordinates.index(nm) for nm in names]
    actuated = set(_input_coordinates(plant))
    # links driven directly by a motor (no spring between) are held by that motor's brake
    link_idx = [i for i in pose_idx if i not in actuated]
    motor_idx = [i for i in range(plant.n) if i not in link_idx]
    free_cols = [c for c, i in enumerate(pose_idx) if i in link_idx]
    rows_q = []
    for load, ps in zip(loads, poses_a):
        eq = plant.equilibrium(ps)  # unloaded: motors where they hold the links at the pose
        qm = eq.q[motor_idx]
        load_f = load[free_cols]

        def resid(ql: np.ndarray) -> np.ndarray:
            q = eq.q.copy()
            q[link_idx] = ql
            q[motor_idx] = qm
            f = plant.smooth_forces(q, np.zeros(plant.n))
            return f[link_idx] - (load_f + plant.smooth_forces(eq.q, np.zeros(plant.n))[link_idx])

        ql, info, ier, msg = fsolve(resid, eq.q[link_idx], full_output=True, xtol=1e-13)
        if ier != 1 and np.max(np.abs(resid(ql))) > 1e-9 * (1 + np.max(np.abs(load_f))):
            raise OptionError(f"simulate: static equilibrium not found for load {load.tolist()} ({msg.strip()})")
        q = eq.q.copy()
        q[link_idx] = ql
        rows_q.append(q)
    Q = np.array(rows_q).T
    Z = np.zeros_like(Q)
    U = np.zeros((plant.m, Q.shape[1]))
    true = plant.measure(Q, Z, Z, U)
    sigs = apply_sensors(plant, true, {}, rng, sensors)
    for c, nm in enumerate(names):
        sigs[f"load_torque{c + 1}"] = Signal(f"load_torque{c + 1}", loads[:, c], "N*m", "torque", c + 1, None, "input")
        sigs[f"pose{c + 1}"] = Signal(f"pose{c + 1}", poses_a[:, c], "rad", "angle", c + 1, None, "input")
    clamped = tuple(plant.coordinates[i] for i in motor_idx)
    return Experiment(name, "static", sigs, None, tuple(np.asarray(pose, float)), clamped, None,
                      "rows are load cases: external torque on the links with the motors clamped", None, {})


def simulate(plant: Plant | str, kind: str | Sequence[str], *, seed: int = 0, description: str | None = None,
             **options: Any) -> Recording:
    """Simulate one experiment (or one per kind in a list) and return a Recording with /truth.

    Options are those of :func:`simulate_experiment`.
    """
    if isinstance(plant, str):
        plant = get_plant(plant)
    kinds = [kind] if isinstance(kind, str) else list(kind)
    bad = [k for k in kinds if k not in EXPERIMENT_KINDS]
    if bad:
        raise OptionError(f"simulate: --experiment must be one of {', '.join(EXPERIMENT_KINDS)}; got {bad[0]!r}")
    # options shared by several kinds: each must be read by at least one of them, and goes to those that read it
    _check_options(kinds, options)
    exps = [simulate_experiment(plant, k, seed=seed + i,
                                **{o: v for o, v in options.items() if o in kind_options(k) or o == "name"})
            for i, k in enumerate(kinds)]
    return Recording(exps, "synthetic", plant.name, description or f"simulated by flexid: {plant.name}",
                     plant.nominal(), plant.truth())
