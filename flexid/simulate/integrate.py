"""Fixed-step integration of a :class:`~flexid.plants.Plant` under sampled inputs.

The input is held constant over each sample interval (zero-order hold, as a digital
controller or a data-acquisition card applies it). Each interval is integrated with
``substeps`` classical Runge-Kutta (RK4) steps, so the input discontinuities fall on
step boundaries and never inside a step: the local error is O(h^5) of the smooth
dynamics only. The number of substeps is chosen from the fastest mode of the plant's
linearisation (``omega_max * h <= 0.25`` by default, where RK4's error per step is
below 1e-5 of the mode's amplitude).

Coulomb friction ``F sgn(q')`` is handled as a stick-slip (Karnopp) model, not by a
smoothed sign: at the start of every step a coordinate whose speed is below the
velocity change friction can cause in one step is tested for sticking — the friction
force needed to hold it at rest is computed from the equations of motion with that
coordinate locked, and the coordinate sticks (speed exactly zero) while that force is
within ``F``. Otherwise it slips with the sign of the force that drives it. The sign is
frozen over a step. This reproduces the exact stop of a run-down and the breakaway
torque of a ramp, which a smoothed sign cannot (it creeps below breakaway).

A plant whose rotors are decoupled in the mass matrix and carry all its Coulomb
friction (a flexible-joint robot) may declare it (:meth:`Plant.rotor_dynamics
<flexid.plants.base.Plant.rotor_dynamics>`); :func:`integrate` then runs the same
scheme on Python floats with one scalar stick test per rotor, several times faster than
the general numpy loop (``benchmarks/bench_scara.py``), with the same results to
rounding (``tests/simulate/test_rotor_fast_path.py``).

Integration error is measured in ``tests/simulate/test_simulate.py`` against
``scipy.integrate.solve_ivp(method="DOP853", rtol=1e-11)`` integrated interval by
interval: on 2 s of the two-link plant under random torques at 100 Hz the largest
angle error is 2.4e-6 of the motion with the default substeps (2), 1.5e-7 with 4 and
9e-9 with 8 (fourth-order convergence).
"""

from __future__ import annotations

import contextlib
import functools
import math
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Callable, Iterator, Protocol

import numpy as np

from flexid.errors import OptionError, SimulationError
from flexid.plants.base import Plant, RotorDynamics

__all__ = ["Trajectory", "Controller", "integrate", "choose_substeps", "stick_band", "sample_horizon"]

#: samples each :func:`integrate` call computes at most (None: all); see :func:`sample_horizon`
_HORIZON: ContextVar[int | None] = ContextVar("flexid_simulate_horizon", default=None)


@contextlib.contextmanager
def sample_horizon(n_samples: int) -> Iterator[None]:
    """Within the block, :func:`integrate` computes only the first ``n_samples`` samples.

    The excitation, the sensor noise and every other random draw are made for the full
    record as usual, so the first ``n_samples`` samples of a simulated experiment are
    exactly those of the full simulation; the rest of the trajectory holds the last
    computed state (and is not a simulation). This is what the datasets'
    reproducibility check uses to re-simulate a prefix of every experiment quickly.

    Parameters
    ----------
    n_samples : int
        Samples to integrate per call, >= 1.
    """
    if int(n_samples) < 1:
        raise OptionError(f"simulate: the sample horizon must be >= 1 sample, got {n_samples}")
    token = _HORIZON.set(int(n_samples))
    try:
        yield
    finally:
        _HORIZON.reset(token)


class Controller(Protocol):
    """A sampled feedback law on the plant's state: ``u_k = controller(k, t_k, q_k, qd_k)``, shape (m,).

    The simulator's protocol. A designed controller's runtime, which sees measured
    signals (``step(k, y)``), is run through it by the one adapter
    :class:`flexid.validate.closed_loop.MeasuredLaw`.
    """

    def __call__(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class Trajectory:
    """Sampled motion of a plant.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    q, qd, qdd : ndarray, shape (n, N)
        Coordinates, velocities and accelerations at the sample instants (``qdd`` is
        the acceleration at the start of the interval, with the input held then).
    u : ndarray, shape (m, N)
        Input held over ``[t_k, t_k+1)``.
    substeps : int
        RK4 steps per sample interval that were used.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    substeps: int


def stick_band(plant: Plant, q: np.ndarray, h: float) -> np.ndarray:
    """Karnopp stick band per coordinate [rad/s]: the speed friction can change in one step, with margin.

    ``v_tol = 2 F |diag(M(q)^-1)| h`` for a step ``h`` [s]; a coordinate slower than this
    is tested for sticking at the start of a step (module docstring). Shape (n,).
    """
    F = np.asarray(plant.coulomb(), float)
    return 2.0 * F * np.abs(np.diag(np.linalg.inv(plant.mass_matrix(q)))) * h


def choose_substeps(plant: Plant, fs: float, *, pose=None, omega_h: float = 0.25) -> int:
    """RK4 steps per sample so that ``omega_max * h <= omega_h``.

    ``omega_max`` is the largest eigenvalue modulus of the linearisation at ``pose``.
    """
    try:
        lin = plant.linearize(pose)
        wmax = float(np.max(np.abs(np.linalg.eigvals(lin.A)))) if lin.A.size else 0.0
    except np.linalg.LinAlgError:  # pragma: no cover - singular mass matrix
        wmax = 0.0
    return max(1, int(np.ceil(wmax / (fs * omega_h))))


def integrate(plant: Plant, *, fs: float, n_samples: int, u: np.ndarray | None = None,
              controller: Controller | None = None, q0: np.ndarray | None = None,
              qd0: np.ndarray | None = None, substeps: int | None = None,
              pose=None) -> Trajectory:
    """Simulate ``plant`` for ``n_samples`` samples at ``fs`` [Hz].

    Parameters
    ----------
    plant : Plant
    fs : float
        Sample (and zero-order-hold) rate [Hz].
    n_samples : int
        Number of samples N.
    u : ndarray, shape (m, N), optional
        Open-loop input torques [N*m] per sample.
    controller : callable, optional
        Feedback evaluated at every sample from the state at that sample; its output is
        ADDED to ``u`` and the sum is recorded in the trajectory.
    q0, qd0 : ndarray, shape (n,), optional
        Initial state; default the equilibrium of ``pose``, at rest.
    substeps : int, optional
        RK4 steps per sample; default :func:`choose_substeps`.

    Returns
    -------
    Trajectory
    """
    if not (fs > 0):
        raise OptionError(f"simulate: fs must be > 0 Hz, got {fs}")
    if n_samples < 1:
        raise OptionError(f"simulate: n_samples must be >= 1, got {n_samples}")
    n, m = plant.n, plant.m
    if u is None:
        u = np.zeros((m, n_samples))
    u = np.asarray(u, float).reshape(m, n_samples) if m else np.zeros((0, n_samples))
    if not np.all(np.isfinite(u)):
        raise SimulationError("simulate: input torques must be finite")
    eq = plant.equilibrium(pose)
    q = np.array(eq.q if q0 is None else q0, float)
    qd = np.zeros(n) if qd0 is None else np.array(qd0, float)
    if substeps is None:
        substeps = choose_substeps(plant, fs, pose=pose)
    h = 1.0 / (fs * substeps)
    F = np.asarray(plant.coulomb(), float)
    has_coulomb = bool(np.any(F > 0))
    cidx = np.flatnonzero(F > 0)
    B = plant.input_matrix()
    Q = np.empty((n, n_samples))
    QD = np.empty((n, n_samples))
    QDD = np.empty((n, n_samples))
    U = np.empty((m, n_samples))
    acc = plant.accelerations

    def accel_stuck(qq: np.ndarray, vv: np.ndarray, uu: np.ndarray, sign: np.ndarray, stuck: np.ndarray) -> np.ndarray:
        rhs = B @ uu - plant.smooth_forces(qq, vv) - F * sign
        a = np.zeros(n)
        free = ~stuck
        M = plant.mass_matrix(qq)
        a[free] = np.linalg.solve(M[np.ix_(free, free)], rhs[free])
        return a

    def stick_state(qq: np.ndarray, vv: np.ndarray, uu: np.ndarray, vtol: np.ndarray):
        """Sign to use and stuck mask at the start of a step (Karnopp)."""
        sign = np.sign(vv)
        stuck = np.zeros(n, dtype=bool)
        cand = [i for i in cidx if abs(vv[i]) <= vtol[i]]
        if not cand:
            return sign, stuck
        stuck[cand] = True
        M = plant.mass_matrix(qq)
        for _ in range(len(cand) + 1):
            sign_c = sign.copy()
            sign_c[stuck] = 0.0
            rhs = B @ uu - plant.smooth_forces(qq, vv * ~stuck) - F * sign_c
            a = np.zeros(n)
            free = ~stuck
            if free.any():
                a[free] = np.linalg.solve(M[np.ix_(free, free)], rhs[free])
            need = rhs - M @ a  # friction each locked coordinate must supply (positive = along +q)
            release = [i for i in np.flatnonzero(stuck) if abs(need[i]) > F[i]]
            if not release:
                break
            for i in release:
                stuck[i] = False
                sign[i] = np.sign(need[i])
        return sign, stuck

    vtol = stick_band(plant, q, h) if has_coulomb else np.zeros(n)

    t = np.arange(n_samples) / fs
    horizon = _HORIZON.get()
    n_run = n_samples if horizon is None else min(n_samples, horizon)
    rotors = plant.rotor_dynamics()
    if rotors is not None:
        _check_rotors(plant, rotors, q, F)
        q, qd = _integrate_rotors(plant, rotors, h, substeps, u, controller, q, qd, t, n_run, Q, QD, QDD, U)
    for k in range(n_run if rotors is None else 0):
        uk = _sample(k, t, u, controller, q, qd, Q, QD, U)
        for s in range(substeps):
            if has_coulomb:
                sign, stuck = stick_state(q, qd, uk, vtol)
                if stuck.any():
                    qd = qd * ~stuck
                    f = lambda qq, vv: accel_stuck(qq, vv, uk, sign, stuck)  # noqa: E731
                else:
                    f = lambda qq, vv: acc(qq, vv, uk, sign)  # noqa: E731
            else:
                sign = None
                f = lambda qq, vv: acc(qq, vv, uk, None)  # noqa: E731
            a1 = f(q, qd)
            if s == 0:
                QDD[:, k] = a1
            k1q, k1v = qd, a1
            k2q = qd + 0.5 * h * k1v
            k2v = f(q + 0.5 * h * k1q, k2q)
            k3q = qd + 0.5 * h * k2v
            k3v = f(q + 0.5 * h * k2q, k3q)
            k4q = qd + h * k3v
            k4v = f(q + h * k3q, k4q)
            q = q + (h / 6.0) * (k1q + 2 * k2q + 2 * k3q + k4q)
            qd = qd + (h / 6.0) * (k1v + 2 * k2v + 2 * k3v + k4v)
            if has_coulomb and sign is not None:
                # a slipping coordinate whose speed changed sign within the step stopped in it
                for i in cidx:
                    if sign[i] != 0 and qd[i] * sign[i] < 0 and abs(qd[i]) <= vtol[i]:
                        qd[i] = 0.0
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise SimulationError(f"simulate: plant '{plant.name}' diverged at t = {t[k]:.4g} s "
                                  f"(substeps={substeps}; increase substeps or lower the excitation)")
    if n_run < n_samples:  # sample_horizon: hold the last state (not a simulation)
        Q[:, n_run:] = Q[:, n_run - 1:n_run]
        QD[:, n_run:] = QD[:, n_run - 1:n_run]
        QDD[:, n_run:] = 0.0
        U[:, n_run:] = u[:, n_run:]
    return Trajectory(t, Q, QD, QDD, U, substeps)


def _sample(k: int, t: np.ndarray, u: np.ndarray, controller: Controller | None, q: np.ndarray, qd: np.ndarray,
            Q: np.ndarray, QD: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Input held over sample ``k`` (open loop + feedback on the state), recorded with the state."""
    uk = u[:, k]
    if controller is not None:
        uk = uk + np.asarray(controller(k, t[k], q, qd), float).reshape(u.shape[0])
    U[:, k] = uk
    Q[:, k] = q
    QD[:, k] = qd
    return uk


def _check_rotors(plant: Plant, rd: RotorDynamics, q: np.ndarray, F: np.ndarray) -> None:
    """Refuse a :class:`~flexid.plants.base.RotorDynamics` declaration the plant does not satisfy (at ``q``)."""
    M = np.asarray(plant.mass_matrix(q), float)
    rot = list(rd.rotors)
    off = M[rot].copy()
    off[np.arange(len(rot)), rot] = 0.0
    others = np.setdiff1d(np.arange(plant.n), rot)
    if np.any(off != 0.0) or np.any(F[others] != 0.0):
        raise SimulationError(f"simulate: plant '{plant.name}' declares rotors {rot} decoupled in M (rotor_dynamics) "
                              f"but its mass matrix couples them or another coordinate has Coulomb friction")


@functools.lru_cache(maxsize=32)
def _scalar_substep(n: int, tested: tuple[tuple[int, int, float, float], ...], h: float) -> Callable[..., tuple]:
    """One RK4 step with the rotors' Karnopp test on ``n`` Python floats, unrolled.

    ``step(acc, hold, q, qd, u, sign, stuck) -> (q1, qd1, a)`` (lists; ``a`` the
    acceleration at the start of the step; ``sign`` and ``stuck`` updated in place).
    ``tested`` lists ``(j, i, F_i, v_tol_i)`` per rotor with friction: the stick test at
    the start, ``|hold(j, q, qd, u)| <= F_i`` when ``|qd_i| <= v_tol_i``, and the stop of
    a rotor whose speed changed sign within the step at the end, as :func:`integrate`'s
    general loop does them; the stages and their order of operations are those of the
    general loop (``q + h/6 (k1 + 2 k2 + 2 k3 + k4)``). Written out per coordinate because
    on a few floats a loop or a comprehension per stage costs more than the arithmetic
    (generated once per structure, as :mod:`dataclasses` generates its methods).
    """
    ix = range(n)

    def vec(fmt: str) -> str:
        return "(" + ", ".join(fmt.format(i=i) for i in ix) + ",)"

    def unpack(name: str) -> str:
        return ", ".join(f"{name}{i}" for i in ix) + ","

    lines = ["def step(acc, hold, x, v, u, sign, stuck):"]
    for j, i, _, _ in tested:
        lines += [f"    w = v[{i}]",
                  f"    if abs(w) <= VT{j}:",
                  f"        need = hold({j}, x, v, u)",
                  f"        if abs(need) <= F{j}:",
                  f"            stuck[{j}] = True; sign[{j}] = 0.0; v[{i}] = 0.0",
                  "        else:",
                  f"            stuck[{j}] = False; sign[{j}] = copysign(1.0, need)",
                  "    else:",
                  f"        stuck[{j}] = False; sign[{j}] = copysign(1.0, w)"]
    lines += [
        f"    {unpack('x')} = x",
        f"    {unpack('v')} = v",
        "    a = acc(x, v, u, sign, stuck)",
        f"    {unpack('a')} = a",
        f"    y = {vec('v{i} + hh * a{i}')}",
        f"    {unpack('b')} = acc({vec('x{i} + hh * v{i}')}, y, u, sign, stuck)",
        f"    {unpack('y')} = y",
        f"    z = {vec('v{i} + hh * b{i}')}",
        f"    {unpack('c')} = acc({vec('x{i} + hh * y{i}')}, z, u, sign, stuck)",
        f"    {unpack('z')} = z",
        f"    r = {vec('v{i} + h * c{i}')}",
        f"    {unpack('d')} = acc({vec('x{i} + h * z{i}')}, r, u, sign, stuck)",
        f"    {unpack('r')} = r",
        f"    v = [{', '.join(f'v{i} + h6 * (a{i} + 2 * b{i} + 2 * c{i} + d{i})' for i in ix)}]"]
    for j, i, _, _ in tested:  # a slipping rotor whose speed changed sign within the step stopped in it
        lines += [f"    s = sign[{j}]",
                  f"    if s != 0 and v[{i}] * s < 0 and abs(v[{i}]) <= VT{j}:",
                  f"        v[{i}] = 0.0"]
    lines.append(f"    return [{', '.join(f'x{i} + h6 * (v{i} + 2 * y{i} + 2 * z{i} + r{i})' for i in ix)}], v, a")
    env: dict = {"h": h, "hh": 0.5 * h, "h6": h / 6.0, "copysign": math.copysign}
    for j, _, Fj, vtj in tested:
        env[f"F{j}"], env[f"VT{j}"] = Fj, vtj
    exec(compile("\n".join(lines), f"<flexid.simulate.integrate substep n={n}>", "exec"), env)  # noqa: S102
    return env["step"]


def _integrate_rotors(plant: Plant, rd: RotorDynamics, h: float, substeps: int, u: np.ndarray,
                      controller: Controller | None, q: np.ndarray, qd: np.ndarray, t: np.ndarray, n_run: int,
                      Q: np.ndarray, QD: np.ndarray, QDD: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`integrate`'s loop for a plant with decoupled rotors, in Python floats (fills Q, QD, QDD, U).

    The same RK4 stages, zero-order hold and Karnopp test as the general loop, in the same
    order of operations; the stick test of rotor ``i`` is the scalar ``|(B u)_i - h_i| <= F_i``
    with its speed set to zero (the general loop's locked solve reduces to it when row
    ``i`` of ``M`` is ``J_i e_i``), and its band ``2 F_i / J_i h`` (:func:`stick_band`).
    """
    M0 = plant.mass_matrix(q)
    Fc = plant.coulomb()
    rot = tuple(int(i) for i in rd.rotors)
    fric = [float(Fc[i]) for i in rot]
    vt = [2.0 * fric[j] / float(M0[i, i]) * h for j, i in enumerate(rot)]
    tested = [(j, i, fric[j], vt[j]) for j, i in enumerate(rot) if fric[j] > 0]
    acc, hold = rd.accelerations, rd.holding_torque
    step = _scalar_substep(plant.n, tuple(tested), h)
    sign = [0.0] * len(rot)
    stuck = [False] * len(rot)
    x, v = q.tolist(), qd.tolist()
    for k in range(n_run):
        ul = _sample(k, t, u, controller, np.array(x), np.array(v), Q, QD, U).tolist()
        try:
            x, v, a = step(acc, hold, x, v, ul, sign, stuck)
            QDD[:, k] = a
            for _ in range(substeps - 1):
                x, v, a = step(acc, hold, x, v, ul, sign, stuck)
        except (ValueError, OverflowError, ZeroDivisionError):  # math on inf / nan: the state diverged
            x = v = [float("nan")] * len(x)
        if not all(map(math.isfinite, x + v)):
            raise SimulationError(f"simulate: plant '{plant.name}' diverged at t = {t[k]:.4g} s "
                                  f"(substeps={substeps}; increase substeps or lower the excitation)")
    return np.array(x), np.array(v)
