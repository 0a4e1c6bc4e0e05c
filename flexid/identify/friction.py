"""Motor friction: run-down (coast-down) fits, breakaway torques and friction maps.

* :func:`fit_rundown` (thesis 8.3 step 1): after the torque is switched off at speed,
  ``I th'' = T - C th' - F sgn(th')`` with the inertia ``I`` known and ``T`` the measured
  torque level after the switch (zero in the thesis; noise around a small offset when the
  drive records current times torque constant). :func:`detect_rundown` finds the switch
  as a step in the torque against the noise floor of the record's own tail. Two methods:
  ``"ls"`` (least squares on the decay, velocity and acceleration by central
  differences of the encoder) and ``"trajectory"`` (the closed-form piecewise solution
  fitted to the angle itself by nonlinear least squares, no differentiation). Several
  run-downs (different speeds, both directions) are fitted together; ``asymmetric=True``
  gives ``F_pos``/``F_neg``.
* :func:`fit_breakaway` (thesis 9.4.1): ``F = (T+ - T-)/2`` from slow torque ramps in
  both directions, one event per ramp (a record may hold several cycles); motion onset
  from the encoder with a threshold in counts, relative to the rest angle just before
  each ramp.
* :func:`fit_friction_map` (Farah fig. 8, thesis fig. 8.3): mean torque against mean
  velocity on constant-velocity plateaus, Coulomb + viscous by linear least squares,
  optionally a Stribeck curve by nonlinear least squares.

Parameter names follow the seeds: ``Cm<axis>`` [N*m*s/rad] and ``Fm<axis>`` [N*m]
(``C``/``F`` when the angle signal carries no axis number).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from flexid.data import Experiment
from flexid.errors import IdentificationError, OptionError
from flexid.identify.options import finite_positive, finite_real, option, takes_options
from flexid.results import Diagnostics, Result, Table, diagnostic, provenance

__all__ = ["RundownSegment", "detect_rundown", "fit_rundown", "fit_breakaway", "fit_friction_map",
           "stribeck_torque", "friction_names", "RundownOptions",
           "FrictionMapOptions", "RundownDiagnostics", "RundownResult", "BreakawayDiagnostics",
           "BreakawayResult", "FrictionMapDiagnostics", "FrictionMapResult"]


# ====================================================================== result classes
@dataclass(frozen=True, repr=False)
class RundownDiagnostics(Diagnostics):
    """The diagnostics of :func:`fit_rundown` (method ``"friction.rundown"``); the lists hold
    one entry per run-down, in the order of the experiments."""

    condition_number: float = diagnostic("Condition number of the fit's Jacobian, columns scaled by the "
                                         "estimates [1].")
    n_rundowns: int = diagnostic("Run-downs fitted [count].")
    torque_off_time_s: list = diagnostic("Per run-down, the switch-off instant from the first sample [s].")
    torque_noise_floor_Nm: list = diagnostic("Per run-down, the robust standard deviation of the torque after "
                                             "the switch (1.4826 MAD) [N*m].")
    torque_offset_Nm: list = diagnostic("Per run-down, the median torque after the switch (kept on the "
                                        "right-hand side of the fit) [N*m].")
    torque_offset_stderr_Nm: list = diagnostic("Per run-down, the standard error of torque_offset_Nm [N*m].")
    switch_band_Nm: list = diagnostic("Per run-down, the half-width of the switched-off band around the "
                                      "final torque level [N*m].")
    smoothing_samples: list = diagnostic("Per run-down, the moving mean the switch was detected on [samples].")


@dataclass(frozen=True, eq=False, repr=False)
class RundownResult(Result):
    """Result of :func:`fit_rundown` (method ``"friction.rundown"``): ``C`` and ``F`` (or
    ``F_pos``/``F_neg``), the table ``rundowns``; diagnostics a :class:`RundownDiagnostics`."""

    diagnostics_type = RundownDiagnostics
    options_type = "flexid.identify.friction:RundownOptions"


@dataclass(frozen=True, repr=False)
class BreakawayDiagnostics(Diagnostics):
    """The diagnostics of :func:`fit_breakaway` (method ``"friction.breakaway"``); the lists
    hold one entry per experiment."""

    torque_noise_floor_Nm: list = diagnostic("Per experiment, the torque noise from second differences "
                                             "(1.4826 MAD / sqrt 6; 0 for a noise-free torque) [N*m].")
    torque_reference_Nm: list = diagnostic("Per experiment, the torque the excursions are measured from [N*m].")
    smoothing_samples: list = diagnostic("Per experiment, the moving mean the excursions were detected on "
                                         "[samples].")
    n_events_pos: int = diagnostic("Motion onsets under positive torque [count].")
    n_events_neg: int = diagnostic("Motion onsets under negative torque [count].")
    n_excursions_skipped: int = diagnostic("Torque excursions without motion, skipped [count].")


@dataclass(frozen=True, eq=False, repr=False)
class BreakawayResult(Result):
    """Result of :func:`fit_breakaway` (method ``"friction.breakaway"``): ``F``, ``T_pos``,
    ``T_neg``, ``T_offset``, the table ``onsets``; diagnostics a :class:`BreakawayDiagnostics`."""

    diagnostics_type = BreakawayDiagnostics
    options_type = "flexid.identify.friction:BreakawayOptions"


@dataclass(frozen=True, repr=False)
class FrictionMapDiagnostics(Diagnostics):
    """The diagnostics of :func:`fit_friction_map` (method ``"friction.map"``; none on its
    Coulomb + viscous stage)."""

    n_plateaus: int = diagnostic("Constant-velocity plateaus fitted [count].")


@dataclass(frozen=True, eq=False, repr=False)
class FrictionMapResult(Result):
    """Result of :func:`fit_friction_map` (method ``"friction.map"``): the Coulomb + viscous
    (or Stribeck, its linear fit then the stage ``coulomb_viscous``) parameters, the table
    ``map``; diagnostics a :class:`FrictionMapDiagnostics`."""

    diagnostics_type = FrictionMapDiagnostics
    options_type = "flexid.identify.friction:FrictionMapOptions"


def _as_list(x: Experiment | Sequence[Experiment], who: str) -> list[Experiment]:
    exps = [x] if isinstance(x, Experiment) else list(x)
    if not exps:
        raise OptionError(f"{who}: no experiment given")
    for e in exps:
        if not isinstance(e, Experiment):
            raise OptionError(f"{who}: expected Experiment objects, got {type(e).__name__}")
        if not e.sample_rate:
            raise OptionError(f"{who}: experiment '{e.name}' has no sample_rate")
    return exps


def _pick(exp: Experiment, name: str | None, quantity: str, who: str) -> str:
    if name is not None:
        exp.signal(name)  # raises with the list of signals
        return name
    cands = [s.name for s in exp.signals.values() if s.quantity == quantity and s.role != "input"]
    if quantity == "torque":
        cands = [s.name for s in exp.signals.values() if s.quantity == "torque" and s.role == "input"] or \
                [s.name for s in exp.signals.values() if s.quantity == "torque"]
    if exp.excited and quantity == "torque":
        ex = [c for c in cands if c in exp.excited]
        cands = ex or cands
    if len(cands) != 1:
        raise OptionError(f"{who}: experiment '{exp.name}' has {len(cands)} {quantity} signals "
                          f"({', '.join(cands) or 'none'}); name one with the "
                          f"{'torque' if quantity == 'torque' else 'angle'} option")
    return cands[0]


def friction_names(axis: int | None, asymmetric: bool = False) -> tuple[str, ...]:
    """``("Cm1", "Fm1")`` for axis 1 (``("C", "F")`` without axis); asymmetric: ``Fm1_pos``, ``Fm1_neg``."""
    s = "" if axis is None else f"m{axis}"
    if asymmetric:
        return (f"C{s}", f"F{s}_pos", f"F{s}_neg")
    return (f"C{s}", f"F{s}")


def _resolution(exp: Experiment, angle: str, resolution: float | None) -> float:
    r = resolution if resolution is not None else exp.signal(angle).resolution
    if r is None or not r > 0:
        raise OptionError(f"experiment '{exp.name}': signal '{angle}' has no encoder resolution; "
                          f"pass resolution= (rad per count)")
    return float(r)


# ====================================================================== run-down
@dataclass(frozen=True)
class RundownSegment:
    """The coast-down part of one run-down record.

    Attributes
    ----------
    experiment : str
    start : int
        First sample after the torque step (the switch-off instant).
    stop : int
        First sample at rest (angle constant within the threshold from there on), or the
        record length when the motor is still turning at the end (``at_rest`` False).
    direction : int
        +1 or -1, sign of the velocity while coasting.
    switch_time : float
        ``start`` in seconds from the first sample [s].
    noise_floor : float
        Robust standard deviation of the torque after the switch, ``1.4826 MAD`` of the
        record's tail [N*m] (0 for a noise-free torque).
    offset : float
        Median torque after the switch [N*m]: a sensor offset (or a residual drive
        torque); it stays on the right-hand side of the fit.
    offset_stderr : float
        Standard error of ``offset``, ``1.2533 noise_floor / sqrt(n)`` [N*m].
    at_rest : bool
        The motor comes to rest before the end of the record.
    band : float
        Half-width of the switched-off band around the final level [N*m].
    smoothing : int
        Length of the moving mean the switch was detected on [samples].
    """

    experiment: str
    start: int
    stop: int
    direction: int
    switch_time: float = 0.0
    noise_floor: float = 0.0
    offset: float = 0.0
    offset_stderr: float = 0.0
    at_rest: bool = True
    band: float = 0.0
    smoothing: int = 1


def _moving_mean(x: np.ndarray, w: int) -> np.ndarray:
    """Centred moving mean over ``w`` samples (shrinking window at the ends)."""
    if w <= 1:
        return x.copy()
    c = np.concatenate([[0.0], np.cumsum(x)])
    n = len(x)
    lo = np.clip(np.arange(n) - w // 2, 0, n)
    hi = np.clip(np.arange(n) + (w - w // 2), 0, n)
    return (c[hi] - c[lo]) / (hi - lo)


def _switch_sample(u: np.ndarray, k: int, w: int) -> int:
    """The sample near ``k`` that best splits ``u`` into two constant levels (least squares),
    searched over ``k - 2w .. k + 2w`` with ``2w`` samples on each side."""
    n = len(u)
    best, kb = -np.inf, k
    for j in range(max(1, k - 2 * w), min(n - 1, k + 2 * w) + 1):
        a, b = u[max(0, j - 2 * w):j], u[j:min(n, j + 2 * w)]
        stat = (a.mean() - b.mean()) ** 2 * len(a) * len(b) / (len(a) + len(b))
        if stat > best:
            best, kb = stat, j
    return kb


def detect_rundown(exp: Experiment, *, torque: str | None = None, angle: str | None = None,
                   torque_tol: float | None = None, stop_counts: float = 2.0,
                   resolution: float | None = None) -> RundownSegment:
    """Find the switch-off (a step in the torque) and the stop of a run-down record.

    The torque after the switch is characterised by the record's tail (the last tenth,
    at least 10 samples): its median is the ``offset`` and ``1.4826 MAD`` the noise floor
    ``sigma``. The torque is smoothed by a centred moving mean of ``w`` samples (``w = 1``
    for a noise-free torque, else ``n // 200``, at least 5) and the switch is the end of
    the last stretch where the smoothed torque lies outside ``offset +- tol`` with
    ``tol = torque_tol`` or ``max(5 sigma / sqrt(w), 1e-6 peak)`` (``peak`` the largest
    ``|torque - offset|``). With noise the switch sample is refined to the best
    two-level split within ``2w`` samples. The stop is the first sample after which
    the angle stays within ``max(stop_counts counts, 5 sigma_angle)`` of its final
    value; a motor still turning at the end is accepted only when the torque after the
    switch is not zero (``|offset| > tol``, a step to another drive level: the fit then
    runs to the end of the record).

    Parameters
    ----------
    exp : Experiment
        One run-down record (``sample_rate`` set).
    torque, angle : str, optional
        Signal names (default: the only torque input / angle output).
    torque_tol : float, optional
        Band around the offset that counts as "switched off" [N*m].
    stop_counts : float
        Rest threshold [encoder counts].
    resolution : float, optional
        Encoder step [rad] (default: the angle signal's ``resolution``).

    Returns
    -------
    RundownSegment

    Raises
    ------
    IdentificationError
        No torque step in the record, no motion after the switch, or (with zero torque
        after the switch) no stop before the end of the record.
    """
    who = f"detect_rundown: experiment '{exp.name}'"
    if torque_tol is not None and not (math.isfinite(torque_tol) and torque_tol > 0):
        raise OptionError(f"detect_rundown: torque_tol must be a finite torque > 0 N*m, got {torque_tol}")
    if not (math.isfinite(stop_counts) and stop_counts > 0):
        raise OptionError(f"detect_rundown: stop_counts must be > 0 encoder counts, got {stop_counts}")
    tq = _pick(exp, torque, "torque", "detect_rundown")
    an = _pick(exp, angle, "angle", "detect_rundown")
    u = np.asarray(exp[tq], float)
    th = np.asarray(exp[an], float)
    res = _resolution(exp, an, resolution)
    n = len(u)
    tail_u = u[n - max(10, n // 10):]
    offset = float(np.median(tail_u))
    sigma = 1.4826 * float(np.median(np.abs(tail_u - offset)))
    w = 1 if sigma == 0.0 else max(5, n // 200)
    peak = float(np.max(np.abs(u - offset))) if n else 0.0
    tol = torque_tol if torque_tol is not None else max(5.0 * sigma / math.sqrt(w), 1e-6 * max(peak, 1e-12))
    us = _moving_mean(u, w)
    off = np.abs(us - offset) <= tol
    if peak <= tol or not off[-1] or off.all():
        raise IdentificationError(f"{who}: no switch-off in signal '{tq}' (no zero-torque segment after a driven "
                                  f"phase: the torque must leave the band {offset:.3g} +- {tol:.3g} N*m of its final "
                                  f"level and stay in it from the switch to the end; peak deviation {peak:.3g} N*m, "
                                  f"noise floor {sigma:.3g} N*m)")
    k0 = int(np.nonzero(~off)[0][-1]) + 1
    if w > 1:
        k0 = _switch_sample(u, k0, w)
    # the level and noise of the torque over the whole coast phase
    offset = float(np.median(u[k0:]))
    sigma = 1.4826 * float(np.median(np.abs(u[k0:] - offset)))
    driven_after = abs(offset) > tol
    # rest angle and noise level from the tail (the record must end at rest)
    tail = th[max(k0, len(th) - max(10, (len(th) - k0) // 10)):]
    final = float(np.median(tail))
    sig_th = float(np.std(np.diff(tail, 2)) / math.sqrt(6.0)) if tail.size > 3 else 0.0
    thr = max(stop_counts * res, 5.0 * sig_th)
    far = np.abs(th - final) > thr
    far[:k0] = True
    idx = np.nonzero(far)[0]
    k1 = int(idx[-1]) + 1 if idx.size else k0
    at_rest = k1 < len(th) - 1
    if not at_rest:
        if not driven_after:
            raise IdentificationError(f"{who}: the motor does not come to rest before the end of the record "
                                      f"(angle still changing by more than {thr:.3g} rad at the last samples)")
        k1 = len(th)
    if k1 - k0 < 8:
        raise IdentificationError(f"{who}: only {k1 - k0} samples of coasting after torque-off at sample {k0}; "
                                  f"need at least 8 (start the run-down from a higher speed)")
    d = int(np.sign(th[k1 - 1] - th[k0]))
    if d == 0:
        raise IdentificationError(f"{who}: no motion after torque-off (sample {k0})")
    return RundownSegment(exp.name, k0, k1, d, switch_time=k0 / exp.sample_rate, noise_floor=sigma,
                          offset=offset, offset_stderr=1.2533 * sigma / math.sqrt(n - k0), at_rest=bool(at_rest),
                          band=float(tol), smoothing=int(w))


def _coast_trajectory(h: float, u: np.ndarray, v0: float, C: float, F: float, I: float) -> np.ndarray:
    """Angle change from the first sample of ``I th'' = u - C th' - F sgn(th')`` [rad], shape (m,).

    ``u`` [N*m] is held over each sample interval (zero-order hold); the speed starts at
    ``v0`` [rad/s] and keeps its sign until it reaches zero, after which the motor rests
    (the torque after a switch-off is below breakaway). Exact per interval, so for
    ``u = 0`` it is the closed-form run-down.
    """
    if C <= 0:
        raise IdentificationError(f"fit_rundown: trajectory fit reached C = {C:.3g} N*m*s/rad <= 0")
    from scipy.signal import lfilter

    s = 1.0 if v0 >= 0 else -1.0
    tau = I / C
    a = math.exp(-h / tau)
    vinf = (np.asarray(u, float) - max(F, 0.0) * s) / C
    vend = lfilter([1.0 - a], [1.0, -a], vinf, zi=[a * v0])[0]
    vbeg = np.concatenate([[v0], vend[:-1]])
    dth = vinf * h + (vbeg - vinf) * tau * (1.0 - a)
    cross = np.nonzero(s * vend <= 0)[0]
    if cross.size:
        j = int(cross[0])
        vb, vi = vbeg[j], vinf[j]
        ts = tau * math.log((vb - vi) / -vi) if s * vb > 0 and s * vi < 0 else 0.0
        dth[j] = vi * ts + (vb - vi) * tau * (-math.expm1(-ts / tau))
        dth[j + 1:] = 0.0
    return np.concatenate([[0.0], np.cumsum(dth)[:-1]])


@dataclass(frozen=True)
class RundownOptions:
    """The options of :func:`fit_rundown`: its signature and the ``friction.rundown``
    batch step derive from them, ``flexid friction rundown`` is checked against them."""

    method: str = option("trajectory", "trajectory (closed form to the angle) or ls.",
                         choices=("trajectory", "ls"), short="-m")
    asymmetric: bool = option(False, "Separate F_pos / F_neg.")
    torque: str | None = option(None, "Torque signal.")
    angle: str | None = option(None, "Angle signal.")
    resolution: float | None = option(None, "Encoder step [rad] (default: the angle signal's resolution).",
                                      units="rad", rule="a finite step > 0 rad", check=finite_positive)
    stop_counts: float = option(2.0, "Rest detection threshold [encoder counts].", units="counts",
                                rule="> 0 encoder counts", check=finite_positive)
    edge_samples: int = option(3, "Samples dropped at each end of the coast (ls).", integer=True, minimum=0)
    torque_tol: float | None = option(None, "Switch-off band around the final torque level [N*m] "
                                            "(default: 5 noise floors of the smoothed torque).",
                                      units="N*m", rule="a finite torque > 0 N*m", check=finite_positive)


@takes_options(RundownOptions)
def fit_rundown(experiments: Experiment | Sequence[Experiment], *, inertia: float,
                options: RundownOptions) -> RundownResult:
    """Viscous and Coulomb friction from one or several run-downs (thesis 8.3 step 1).

    The coast phase after the switch-off found by :func:`detect_rundown` obeys
    ``I th'' = T - C th' - F sgn(th')`` with ``T`` the **measured** torque level after the
    switch (its median, reported as the offset): a drive that records current times
    torque constant leaves noise and a small residual torque there, and the residual
    stays on the right-hand side while the measurement noise is not integrated. For
    ``T = 0`` this is the thesis' ``-I th'' = C th' + F sgn(th')``.

    Parameters
    ----------
    experiments : Experiment or sequence of Experiment
        Run-down records (torque then (near) zero torque, coasting to rest), any speeds and
        directions; fitted together. A record whose torque steps to another non-zero
        level is fitted the same way up to its end.
    inertia : float
        Known motor inertia ``I`` [kg*m^2] (``/nominal``, or an earlier result).
    method : {"trajectory", "ls"}
        ``"trajectory"``: the exact solution ``th(t)`` under the torque level ``T``
        fitted to the angle (per record the initial angle and speed are nuisance
        parameters). ``"ls"``: least squares of ``[th', sgn th'] [C, F]^T = T - I th''``
        on central differences, ``edge_samples`` dropped at the switch and at the stop.
    asymmetric : bool
        Separate Coulomb levels for positive and negative speed (``F..._pos``, ``F..._neg``).
    torque, angle : str, optional
        Signal names (default: the experiment's only torque input / angle output).
    resolution : float, optional
        Encoder step [rad] (default: the angle signal's ``resolution``).
    stop_counts : float
        Rest detection threshold [counts].
    edge_samples : int
        Samples dropped at each end of the coast phase by ``method="ls"``.
    torque_tol : float, optional
        Switch-off band around the final torque level [N*m] (default: from the noise
        floor, see :func:`detect_rundown`).

    Returns
    -------
    RundownResult
        ``method = "friction.rundown"``, params ``Cm<axis>`` [N*m*s/rad], ``Fm<axis>``
        [N*m] (or ``_pos``/``_neg``) with standard errors; per-record table ``rundowns``
        with the detected switch-off sample and time [s], the torque noise floor and
        offset after the switch [N*m] and whether the motor came to rest.

    Examples
    --------
    >>> import math
    >>> from flexid.simulate import simulate_experiment
    >>> e = simulate_experiment("motor-stand", "rundown", velocity=5.0, resolution={"theta": 2 * math.pi / 2**20})
    >>> r = fit_rundown(e, inertia=1.936)
    >>> abs(r["Cm1"] / 1.4 - 1) < 0.01 and abs(r["Fm1"] / 5.28 - 1) < 0.01
    True
    """
    method, asymmetric, torque, angle = options.method, options.asymmetric, options.torque, options.angle
    resolution, stop_counts, edge_samples, torque_tol = (options.resolution, options.stop_counts,
                                                         options.edge_samples, options.torque_tol)
    exps = _as_list(experiments, "fit_rundown")
    if not (inertia > 0 and math.isfinite(inertia)):
        raise OptionError(f"fit_rundown: inertia must be > 0 kg*m^2, got {inertia}")
    segs = [detect_rundown(e, torque=torque, angle=angle, stop_counts=stop_counts, resolution=resolution,
                           torque_tol=torque_tol) for e in exps]
    an = [_pick(e, angle, "angle", "fit_rundown") for e in exps]
    axis = exps[0].signal(an[0]).axis
    dirs = {s.direction for s in segs}
    if asymmetric and len(dirs) < 2:
        raise IdentificationError(f"fit_rundown: asymmetric friction needs run-downs in both directions; "
                                  f"all {len(segs)} go {'positive' if 1 in dirs else 'negative'}")
    names = friction_names(axis, asymmetric)
    units = ("N*m*s/rad",) + ("N*m",) * (len(names) - 1)
    I = float(inertia)
    warnings: list[str] = []
    speeds = []
    if method == "ls":
        from flexid.signals import central_difference

        A_rows, b_rows = [], []
        for e, s, a in zip(exps, segs, an):
            th = np.asarray(e[a], float)
            k0, k1 = s.start, min(s.stop, len(th) - 1)
            # derivatives from the coasting part only (no kink from the torque switch)
            part = th[k0:k1 + 1]
            v = central_difference(part, e.sample_rate, order=1)
            acc = central_difference(part, e.sample_rate, order=2)
            # the second difference at sample k spans the hold intervals k-1 and k
            sl = slice(edge_samples, len(part) - 1 - edge_samples)
            v, acc = v[sl], acc[sl]
            if v.size < 4:
                raise IdentificationError(f"fit_rundown: experiment '{e.name}' has {v.size} usable coasting "
                                          f"samples after dropping {edge_samples} at each end; need >= 4")
            cols = [v]
            if asymmetric:
                cols += [(v > 0).astype(float), -(v < 0).astype(float)]
            else:
                cols += [np.sign(v)]
            A_rows.append(np.column_stack(cols))
            b_rows.append(s.offset - I * acc)
            speeds.append(float(np.max(np.abs(v))))
        A = np.vstack(A_rows)
        b = np.concatenate(b_rows)
        theta, *_ = np.linalg.lstsq(A, b, rcond=None)
        r = b - A @ theta
        dof = max(len(b) - len(theta), 1)
        s2 = float(r @ r) / dof
        AtA_inv = np.linalg.inv(A.T @ A)
        cov = s2 * AtA_inv
        # the torque level of each record is estimated too: propagate its standard error
        ends = np.cumsum([0] + [len(br) for br in b_rows])
        for k, sg in enumerate(segs):
            g = AtA_inv @ A[ends[k]:ends[k + 1]].sum(axis=0)
            cov = cov + np.outer(g, g) * sg.offset_stderr ** 2
        cond = float(np.linalg.cond(A))
        fit = {"rms_residual_Nm": math.sqrt(s2), "n_samples": int(len(b))}
        arrays = {"residual_Nm": r}
    else:
        from scipy.optimize import least_squares

        data = []
        for e, s, a in zip(exps, segs, an):
            th = np.asarray(e[a], float)
            k0 = s.start
            k1 = min(len(th), s.stop + max(5, (s.stop - s.start) // 10))
            y = th[k0:k1]
            v_init = (th[k0 + 2] - th[k0]) * e.sample_rate / 2
            data.append((1.0 / e.sample_rate, s.offset, y, v_init))
        nf = 2 if asymmetric else 1
        # start: from the LS method on the same data (robust and close)
        x0_phys = _ls_start(exps, segs, an, I, asymmetric, torque, torque_tol)
        x0 = list(x0_phys)
        for h, T, y, v_init in data:
            x0 += [y[0], v_init]
        x0 = np.asarray(x0, float)
        scale = np.abs(x0) + 1e-6

        def one(x: np.ndarray, k: int, T: float) -> np.ndarray:
            h, _, y, _ = data[k]
            th0, v0 = x[1 + nf + 2 * k], x[2 + nf + 2 * k]
            F = x[1] if nf == 1 else (x[1] if v0 >= 0 else x[2])
            return th0 + _coast_trajectory(h, np.full(len(y), T), v0, x[0], F, I) - y

        def resid(x: np.ndarray) -> np.ndarray:
            return np.concatenate([one(x, k, d[1]) for k, d in enumerate(data)])

        sol = least_squares(resid, x0, x_scale=scale, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14)
        x = sol.x
        r = sol.fun
        J = sol.jac
        dof = max(len(r) - len(x), 1)
        s2 = float(r @ r) / dof
        try:
            covx = s2 * np.linalg.inv(J.T @ J)
        except np.linalg.LinAlgError:
            raise IdentificationError("fit_rundown: the trajectory fit is singular (are C and F both "
                                      "identifiable? need a record that decays visibly and stops)") from None
        # the torque level of each record is estimated too: propagate its standard error
        ends = np.cumsum([0] + [len(d[2]) for d in data])
        JtJ_inv = covx / s2 if s2 > 0 else np.linalg.inv(J.T @ J)
        for k, (sg, d) in enumerate(zip(segs, data)):
            if sg.offset_stderr > 0:
                dT = 1e-3 * max(sg.offset_stderr, 1e-12)
                dR = np.zeros(len(r))
                dR[ends[k]:ends[k + 1]] = (one(x, k, d[1] + dT) - one(x, k, d[1] - dT)) / (2 * dT)
                g = -JtJ_inv @ (J.T @ dR)
                covx = covx + np.outer(g, g) * sg.offset_stderr ** 2
        theta = x[:1 + nf]
        cov = covx[:1 + nf, :1 + nf]
        cond = float(np.linalg.cond(J / np.maximum(np.abs(x), 1e-12)))
        fit = {"rms_residual_rad": math.sqrt(s2), "rms_residual_counts":
               math.sqrt(s2) / _resolution(exps[0], an[0], resolution), "n_samples": int(len(r))}
        arrays = {"residual_rad": r}
        speeds = [float(abs(x[2 + nf + 2 * k])) for k in range(len(exps))]
        if not sol.success:
            warnings.append(f"trajectory fit did not converge: {sol.message}")
        if fit["rms_residual_counts"] > 10.0:
            warnings.append(f"trajectory fit residual {fit['rms_residual_counts']:.3g} encoder counts rms (more than 10): "
                            f"the model I th'' = T - C th' - F sgn(th') does not describe the record; the standard "
                            f"errors assume it does and are too small")
    if theta[0] <= 0 or np.any(theta[1:] < 0):
        warnings.append(f"non-physical estimate {dict(zip(names, np.round(theta, 6).tolist()))}: "
                        f"C must be > 0 and F >= 0")
    rows = []
    for e, s, v0 in zip(exps, segs, speeds):
        rows.append((e.name, s.start, s.switch_time, s.stop, s.direction, v0, s.noise_floor, s.offset, s.at_rest))
        if not s.at_rest:
            warnings.append(f"experiment '{e.name}': the torque steps to {s.offset:.3g} N*m, not to zero, and the "
                            f"motor is still turning at the end; fitted as a driven transient with the measured "
                            f"torque on the right-hand side (C and F then carry that torque's calibration)")
    table = Table(("experiment", "torque_off_sample", "torque_off_time_s", "stop_sample", "direction",
                   "speed0_rad_s", "torque_noise_floor_Nm", "torque_offset_Nm", "at_rest"), rows)
    diagnostics = RundownDiagnostics(
        condition_number=cond, n_rundowns=len(exps), torque_off_time_s=[s.switch_time for s in segs],
        torque_noise_floor_Nm=[s.noise_floor for s in segs], torque_offset_Nm=[s.offset for s in segs],
        torque_offset_stderr_Nm=[s.offset_stderr for s in segs], switch_band_Nm=[s.band for s in segs],
        smoothing_samples=[s.smoothing for s in segs])
    return RundownResult(method="friction.rundown", names=names, values=theta, units=units, covariance=cov,
                  settings={"method": method, "inertia_kgm2": I, "asymmetric": asymmetric,
                            "stop_counts": stop_counts, "edge_samples": edge_samples, "torque_tol": torque_tol,
                            "torque": torque, "angle": angle, "resolution": resolution,
                            "experiments": [e.name for e in exps]}, inputs=provenance(exps),
                  fit=fit, diagnostics=diagnostics,
                  warnings=tuple(warnings), tables={"rundowns": table}, arrays=arrays)


def _ls_start(exps, segs, an, I, asymmetric, torque, torque_tol) -> np.ndarray:
    res = fit_rundown(exps, inertia=I, method="ls", asymmetric=asymmetric, torque=torque, torque_tol=torque_tol,
                      angle=an[0] if len(set(an)) == 1 else None)
    v = res.values.copy()
    v[0] = max(v[0], 1e-6)
    v[1:] = np.maximum(v[1:], 1e-9)
    return v


# ====================================================================== breakaway
def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of each run of True in ``mask`` (stop exclusive)."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.nonzero(d == 1)[0].tolist(), np.nonzero(d == -1)[0].tolist()))


def _local_line(u: np.ndarray, lo: int, hi: int) -> tuple[np.ndarray, float]:
    """Least-squares line through ``u[lo:hi]`` against the sample index: coefficients
    (``polyfit`` order) and the residual variance [N*m^2]."""
    k = np.arange(lo, hi, dtype=float)
    p = np.polyfit(k, u[lo:hi], 1)
    r = u[lo:hi] - np.polyval(p, k)
    return p, float(r @ r) / max(hi - lo - 2, 1)


def _motion_start(k: np.ndarray, d: np.ndarray) -> float | None:
    """Start ``k0`` of ``d = A (k - k0)^p`` fitted to displacements ``d`` >= 0 at samples ``k``,
    for ``p`` in 2..3 (2: a jump of the net torque at breakaway, static above kinetic
    friction; 3: a torque ramp through a continuous friction level): for each ``p`` a line
    through ``d^(1/p)`` gives ``k0``, ``A`` follows by least squares, and the ``p`` with the
    smallest residual in ``d`` wins. None when no ``p`` gives a rising line."""
    best, k_best = np.inf, None
    for p in np.linspace(2.0, 3.0, 11):
        c = np.polyfit(k, d ** (1.0 / p), 1)
        if not c[0] > 0:
            continue
        k0 = -c[1] / c[0]
        base = np.clip(k - k0, 0.0, None) ** p
        A = float(base @ d) / max(float(base @ base), 1e-300)
        r = float(np.sum((d - A * base) ** 2))
        if r < best:
            best, k_best = r, float(k0)
    return k_best


@dataclass(frozen=True)
class BreakawayOptions:
    """The options of :func:`fit_breakaway`: its signature and the ``friction.breakaway``
    batch step derive from them, ``flexid friction breakaway`` is checked against them
    (``refine`` is on by default, so the command line spells only ``--no-refine``)."""

    threshold_counts: float = option(1.0, "Motion onset threshold [encoder counts].", units="counts",
                                     rule="> 0 encoder counts", check=finite_positive)
    refine: bool = option(True, "Back-extrapolate the onset to the start of the motion.",
                          negated="Torque at the threshold crossing, no back-extrapolation.")
    torque: str | None = option(None, "Torque signal.")
    angle: str | None = option(None, "Angle signal.")
    resolution: float | None = option(None, "Encoder step [rad] (default: the angle signal's resolution).",
                                      units="rad", rule="a finite step > 0 rad", check=finite_positive)
    reference_torque: float | None = option(None, "Torque at rest [N*m] the ramps start from "
                                                  "(default: the torque the record starts with).",
                                            units="N*m", rule="a finite torque [N*m]",
                                            check=finite_real)


@takes_options(BreakawayOptions)
def fit_breakaway(experiments: Experiment | Sequence[Experiment], *, options: BreakawayOptions) -> BreakawayResult:
    """Coulomb friction from the breakaway torques of slow ramps, thesis 9.4.1.

    A record may hold any number of ramps ("excursions") in either direction, e.g. a lab
    cycle: ramp up until the axis moves, back to the reference torque, down until it
    moves the other way, repeated. The reference torque ``u_ref`` is the torque the record
    starts with (the torque that holds the axis, or the sensor offset): ``u[0]`` for a
    noise-free torque, else the median of the first ``w`` samples, with ``w = n // 200``
    (at least 5) and the torque's noise floor ``sigma_u = 1.4826 median|diff2(u)| / sqrt(6)``
    (zero for noise-free ramps).
    An excursion is a run of samples where the torque, smoothed by a centred moving mean of
    ``w`` samples (``w = 1`` without noise), lies more than ``5 sigma_u / sqrt(w)`` above
    (positive) or below (negative) ``u_ref``. For **each** excursion the rest angle is the
    median of its first 10 samples and the angle noise ``sigma`` comes from second
    differences over its first tenth; the onset is the first sample of the excursion at
    which the angle has moved more than ``max(threshold_counts counts, 5 sigma)`` from that
    rest angle, and the breakaway torque is the torque there (with noise: a least-squares
    line through the torque over ``w`` samples on either side). With ``refine`` the onset
    is moved back to where the motion began: after breakaway under a linear torque ramp the
    displacement grows as ``(t - t0)^p``, ``p = 3`` when the friction level is continuous and
    ``p = 2`` when the static friction is above the kinetic one (a jump of the net torque);
    ``d = A (t - t0)^p`` is fitted over the samples up to 20 thresholds for ``p`` in 2..3
    and ``t0`` of the best fit is the onset. ``F = (T+ - T-)/2`` and the offset
    ``(T+ + T-)/2`` from the means over all events of each direction.

    Parameters
    ----------
    experiments : Experiment or sequence of Experiment
        Breakaway records (``sample_rate`` set), each starting at rest at the reference
        torque.
    threshold_counts : float
        Motion threshold [encoder counts].
    refine : bool
        Back-extrapolate the onset to the start of the motion.
    torque, angle : str, optional
        Signal names (default: the only torque input / angle output).
    resolution : float, optional
        Encoder step [rad] (default: the angle signal's ``resolution``).
    reference_torque : float, optional
        The torque at rest [N*m] that excursions are measured from (default: the torque
        the record starts with, see above); e.g. 0 for a record that starts with the torque
        already stepped on.

    Returns
    -------
    BreakawayResult
        ``method = "friction.breakaway"``, params ``Fm<axis>`` [N*m], ``T_pos``,
        ``T_neg``, ``T_offset`` [N*m]: means over the events of each direction with the
        standard error of the mean (at least the per-event error: half a torque step of
        the ramp over sqrt(3), or the local line's prediction error plus one sample of
        ramp over sqrt(12), over sqrt(number of events)). Table ``onsets``: one row per
        event (experiment, direction, cycle, onset sample and time, rest angle, torque).

    Raises
    ------
    IdentificationError
        No motion onset in any excursion of a direction (torque too small or threshold too
        large), or no excursion in a direction. Excursions without motion while the same
        direction has events elsewhere are skipped, counted and named in a warning.
    """
    o = options
    threshold_counts, refine, torque, angle, resolution, reference_torque = (
        o.threshold_counts, o.refine, o.torque, o.angle, o.resolution, o.reference_torque)
    exps = _as_list(experiments, "fit_breakaway")
    tp, tn, se_p, se_n, rows = [], [], [], [], []
    axis = None
    floors: list[float] = []
    refs: list[float] = []
    smoothing: list[int] = []
    warnings: list[str] = []
    skipped: list[str] = []
    for e in exps:
        tq = _pick(e, torque, "torque", "fit_breakaway")
        an = _pick(e, angle, "angle", "fit_breakaway")
        axis = e.signal(an).axis
        u = np.asarray(e[tq], float)
        th = np.asarray(e[an], float)
        res = _resolution(e, an, resolution)
        n = len(u)
        # noise floor from second differences: zero for noise-free ramps and plateaus
        sig_u = 1.4826 * float(np.median(np.abs(np.diff(u, 2)))) / math.sqrt(6.0) if n > 3 else 0.0
        w = 1 if sig_u == 0.0 else max(5, n // 200)
        # directions are taken relative to the torque the record starts with: an axis under
        # gravity is ramped up and down around the torque that holds it (T_offset)
        if reference_torque is not None:
            u_ref = float(reference_torque)
        else:
            u_ref = float(u[0]) if w == 1 else float(np.median(u[:w]))
        us = _moving_mean(u, w)
        band = 5.0 * sig_u / math.sqrt(w) + 1e-12 * max(1.0, abs(u_ref))
        floors.append(sig_u)
        refs.append(u_ref)
        smoothing.append(w)
        du = us - u_ref
        for sgn, store, sstore in ((1, tp, se_p), (-1, tn, se_n)):
            # a record may hold one direction only (each started from rest, which keeps the
            # elastic preload of a stiff joint out of the other direction); checked below
            runs = [(a, b) for a, b in _runs(sgn * du > band) if b - a >= max(4, w)]
            for cycle, (a, b) in enumerate(runs, start=1):
                word = "positive" if sgn > 0 else "negative"
                # rest angle and sensor noise from the start of this excursion (before any motion)
                quiet = th[a:a + max(10, (b - a) // 10)]
                rest = float(np.median(quiet[:10]))
                sigma = float(np.std(np.diff(quiet, 2)) / math.sqrt(6.0)) if quiet.size > 3 else 0.0
                thr = max(threshold_counts * res, 5.0 * sigma)
                moved = np.abs(th[a:b] - rest) > thr
                if not moved.any():
                    skipped.append(f"experiment '{e.name}': {word} excursion {cycle} (samples {a}-{b}, peak "
                                   f"{float(np.max(sgn * (u[a:b] - u_ref))):.3g} N*m from the reference "
                                   f"{u_ref:.3g} N*m; the angle never moved more than {thr / res:.3g} counts)")
                    continue
                k = a + int(np.nonzero(moved)[0][0])
                if w == 1:
                    def T_at(kf: float) -> float:
                        return float(np.interp(kf, np.arange(n), u))
                    step = float(np.median(np.abs(np.diff(u[a:k + 1])))) if k > a else abs(float(u[k]) - u_ref)
                    se = step / math.sqrt(12.0)
                else:
                    lo, hi = max(a, k - w), min(b, k + w + 1)
                    p, s2 = _local_line(u, lo, hi)
                    def T_at(kf: float, p: np.ndarray = p) -> float:
                        return float(np.polyval(p, kf))
                    kk = np.arange(lo, hi, dtype=float)
                    se = math.sqrt(s2 * (1.0 / len(kk) + (k - kk.mean()) ** 2 / float(np.sum((kk - kk.mean()) ** 2)))
                                   + p[0] ** 2 / 12.0)
                T_thr = T_at(k)
                T = T_thr
                how = "threshold"
                if refine:
                    lim = np.nonzero(np.abs(th[k:b] - rest) > 20 * thr)[0]
                    kend = k + (int(lim[0]) if lim.size else 0)
                    idx = np.arange(k, max(kend, k + 4))
                    idx = idx[idx < b]
                    d = np.abs(th[idx] - rest)
                    k0 = _motion_start(idx.astype(float), d) if idx.size >= 4 else None
                    if k0 is not None and a <= k0 <= k:
                        T = T_at(k0)
                        how = "power-law back-extrapolation"
                if (k - a) < 10:
                    warnings.append(f"experiment '{e.name}': {word} excursion {cycle} moved {k - a} samples after "
                                    f"the torque left the reference: a step, not a slow ramp; its torque "
                                    f"{T:.4g} N*m is an upper bound of the breakaway torque")
                store.append(T)
                sstore.append(se)
                rows.append((e.name, word, cycle, k, k / e.sample_rate, rest, T_thr, T, se, how))
    for lst, word in ((tp, "positive"), (tn, "negative")):
        miss = [m for m in skipped if f": {word} excursion" in m]
        if not lst and miss:
            raise IdentificationError(f"fit_breakaway: no motion onset detected for {word} torque in "
                                      f"{'; '.join(miss)}; raise the ramp peak or lower threshold_counts")
        if not lst:
            raise IdentificationError(f"fit_breakaway: no {word} torque ramp in "
                                      f"{', '.join(repr(e.name) for e in exps)}; ramps in both directions are needed "
                                      f"(in one record or in separate records)")
    Tp = float(np.mean(tp))
    Tn = float(np.mean(tn))
    sp = math.sqrt(max(float(np.var(tp, ddof=1)) if len(tp) > 1 else 0.0, float(np.mean(se_p)) ** 2) / len(tp))
    sn = math.sqrt(max(float(np.var(tn, ddof=1)) if len(tn) > 1 else 0.0, float(np.mean(se_n)) ** 2) / len(tn))
    F = 0.5 * (Tp - Tn)
    names = (friction_names(axis)[1], "T_pos", "T_neg", "T_offset")
    J = np.array([[0.5, -0.5], [1, 0], [0, 1], [0.5, 0.5]])
    cov = J @ np.diag([sp**2, sn**2]) @ J.T
    if skipped:
        warnings.append(f"{len(skipped)} torque excursion(s) without motion skipped: {'; '.join(skipped)}")
    if F <= 0:
        warnings.append(f"T+ = {Tp:.4g} N*m is not above T- = {Tn:.4g} N*m: no friction seen")
    return BreakawayResult(method="friction.breakaway", names=names, values=[F, Tp, Tn, 0.5 * (Tp + Tn)],
                  units=("N*m",) * 4, covariance=cov,
                  settings={"threshold_counts": threshold_counts, "refine": refine,
                            "reference_torque": reference_torque, "torque": torque, "angle": angle,
                            "resolution": resolution, "experiments": [e.name for e in exps]}, inputs=provenance(exps),
                  diagnostics=BreakawayDiagnostics(
                      torque_noise_floor_Nm=floors, torque_reference_Nm=refs, smoothing_samples=smoothing,
                      n_events_pos=len(tp), n_events_neg=len(tn), n_excursions_skipped=len(skipped)),
                  warnings=tuple(warnings),
                  tables={"onsets": Table(("experiment", "direction", "cycle", "onset_sample", "onset_time_s",
                                           "rest_angle_rad", "torque_at_threshold_Nm", "breakaway_torque_Nm",
                                           "stderr_Nm", "onset_method"), rows)})


# ====================================================================== friction map
def stribeck_torque(v: np.ndarray, *, C: float, Fc: float, Fs: float, vs: float, delta: float = 2.0) -> np.ndarray:
    """Stribeck friction ``sgn(v) (Fc + (Fs - Fc) exp(-|v/vs|^delta)) + C v`` [N*m]."""
    v = np.asarray(v, float)
    return np.sign(v) * (Fc + (Fs - Fc) * np.exp(-np.abs(v / vs) ** delta)) + C * v


def _plateaus(exp: Experiment, setpoint: str, settle: float) -> list[tuple[int, int, float]]:
    sp = np.asarray(exp[setpoint], float)
    edges = np.nonzero(np.diff(sp) != 0)[0] + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [len(sp)]])
    out = []
    for a, b in zip(starts, stops):
        a2 = a + int(settle * (b - a))
        if b - a2 >= 4:
            out.append((int(a2), int(b), float(sp[a])))
    return out


def _fraction(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v < 1


@dataclass(frozen=True)
class FrictionMapOptions:
    """The options of :func:`fit_friction_map`: its signature and the ``friction.map``
    batch step derive from them, ``flexid friction map`` is checked against them."""

    stribeck: bool = option(False, "Also fit a Stribeck curve (NLS).")
    asymmetric: bool = option(False, "Separate F_pos / F_neg.")
    torque: str | None = option(None, "Torque signal.")
    angle: str | None = option(None, "Angle signal.")
    setpoint: str = option("velocity_setpoint", "Signal whose constant stretches are the plateaus (a velocity "
                                                "setpoint, or the torque input of a torque-controlled drive).")
    settle: float = option(0.5, "Fraction of each plateau dropped at its start, in [0, 1).", units="1",
                           rule="in [0, 1)", check=_fraction)
    delta: float = option(2.0, "Stribeck shape exponent (fixed).", units="1")


@takes_options(FrictionMapOptions)
def fit_friction_map(experiments: Experiment | Sequence[Experiment], *, options: FrictionMapOptions) -> FrictionMapResult:
    """Friction torque against velocity from constant-velocity plateaus.

    Each plateau (a constant value of the ``setpoint`` signal) after its first
    ``settle`` fraction gives one point: mean torque and mean velocity (slope of the
    angle by least squares). Coulomb + viscous ``T = C v + F sgn(v)`` is fitted by linear
    least squares; with ``stribeck=True`` also ``sgn(v)(Fc + (Fs - Fc) exp(-|v/vs|^delta)) +
    C v`` by nonlinear least squares (``delta`` fixed). Confidence intervals come from
    the covariance (``Result.conf_int``).

    Returns
    -------
    FrictionMapResult
        ``method = "friction.map"``, params ``Cm<axis>``, ``Fm<axis>`` (and
        ``Fs<axis>``, ``vs<axis>`` [rad/s] with Stribeck; then ``Fm`` is the Coulomb
        level ``Fc``); table ``map`` with one row per plateau.
    """
    stribeck, asymmetric, torque, angle = options.stribeck, options.asymmetric, options.torque, options.angle
    setpoint, settle, delta = options.setpoint, options.settle, options.delta
    exps = _as_list(experiments, "fit_friction_map")
    V, T, rows = [], [], []
    axis = None
    for e in exps:
        tq = _pick(e, torque, "torque", "fit_friction_map")
        an = _pick(e, angle, "angle", "fit_friction_map")
        axis = e.signal(an).axis
        if setpoint not in e:
            raise IdentificationError(f"fit_friction_map: experiment '{e.name}' has no plateau signal '{setpoint}' "
                                      f"(has: {', '.join(e.signals)})")
        th = np.asarray(e[an], float)
        u = np.asarray(e[tq], float)
        for a, b, lev in _plateaus(e, setpoint, settle):
            if lev == 0:
                continue
            t = np.arange(a, b) / e.sample_rate
            v = float(np.polyfit(t, th[a:b], 1)[0])
            tm = float(np.mean(u[a:b]))
            V.append(v)
            T.append(tm)
            rows.append((e.name, a, b, lev, v, tm, float(np.std(u[a:b], ddof=1) / math.sqrt(b - a))))
    V = np.asarray(V)
    T = np.asarray(T)
    if V.size < 3 or not (np.any(V > 0) or np.any(V < 0)):
        raise IdentificationError(f"fit_friction_map: {V.size} non-zero velocity plateaus found; need at least 3")
    if asymmetric and not (np.any(V > 0) and np.any(V < 0)):
        raise IdentificationError("fit_friction_map: asymmetric friction needs plateaus in both directions")
    names = list(friction_names(axis, asymmetric))
    A = np.column_stack([V, (V > 0) * 1.0, (V < 0) * -1.0]) if asymmetric else np.column_stack([V, np.sign(V)])
    if A.shape[0] <= A.shape[1]:
        raise IdentificationError(f"fit_friction_map: {A.shape[0]} plateaus for {A.shape[1]} parameters")
    theta, *_ = np.linalg.lstsq(A, T, rcond=None)
    r = T - A @ theta
    s2 = float(r @ r) / (len(T) - len(theta))
    cov = s2 * np.linalg.inv(A.T @ A)
    units = ["N*m*s/rad"] + ["N*m"] * (len(names) - 1)
    fit = {"rms_residual_Nm": math.sqrt(s2)}
    warnings = []
    stages = ()
    lin = FrictionMapResult(method="friction.map", names=names, values=theta, units=units, covariance=cov,
                 name="coulomb_viscous", fit=fit)
    if stribeck:
        from scipy.optimize import least_squares

        if asymmetric:
            raise OptionError("fit_friction_map: stribeck=True with asymmetric=True is not supported")
        if len(T) <= 4:
            raise IdentificationError(f"fit_friction_map: Stribeck model has 4 parameters; {len(T)} plateaus given")
        C0, F0 = theta
        lowv = np.min(np.abs(V))
        x0 = np.array([C0, F0, F0 * 1.3, max(lowv, 1e-3) * 2])

        def res(x):
            return stribeck_torque(V, C=x[0], Fc=x[1], Fs=x[2], vs=abs(x[3]), delta=delta) - T

        sol = least_squares(res, x0, method="lm", x_scale=np.abs(x0) + 1e-9)
        x = sol.x.copy()
        x[3] = abs(x[3])
        J = sol.jac
        dof = len(T) - 4
        s2s = float(sol.fun @ sol.fun) / dof
        try:
            covs = s2s * np.linalg.inv(J.T @ J)
        except np.linalg.LinAlgError:
            covs = None
            warnings.append("Stribeck fit: singular Jacobian (plateaus do not resolve the Stribeck region)")
        stages = (lin,)
        names = [names[0], names[1], names[1].replace("F", "Fs", 1), "vs" + names[1][1:]]
        theta, cov, units = x, covs, ["N*m*s/rad", "N*m", "N*m", "rad/s"]
        fit = {"rms_residual_Nm": math.sqrt(s2s), "rms_residual_coulomb_viscous_Nm": lin.fit["rms_residual_Nm"]}
    table = Table(("experiment", "start", "stop", "setpoint_rad_s", "velocity_rad_s", "torque_Nm", "torque_stderr_Nm"),
                  rows)
    return FrictionMapResult(method="friction.map", names=tuple(names), values=theta, units=tuple(units),
                  covariance=cov, settings={"stribeck": stribeck, "asymmetric": asymmetric, "settle": settle,
                                            "delta": delta, "torque": torque, "angle": angle, "setpoint": setpoint,
                                            "experiments": [e.name for e in exps]},
                  inputs=provenance(exps), fit=fit, diagnostics=FrictionMapDiagnostics(n_plateaus=int(len(T))), warnings=tuple(warnings),
                  tables={"map": table}, stages=stages)
