"""SCARA S600: the Table 3 task, the Table 4 comparison and the Table 5 sensitivity (Farah et al. 2021).

* :func:`simulate_task` runs one closed loop of the Table 3 pick-and-place motion on the
  ``scara-s600`` plant with :func:`flexid.simulate.integrate.integrate` (RK4, zero-order
  hold at the control rate, Karnopp stick-slip of the motors' dry friction). The plant's
  mass matrix is block diagonal (rotors decoupled from the links), which it declares
  (:meth:`~flexid.plants.base.Plant.rotor_dynamics`), so the integrator takes its scalar
  fast path: one scalar stick test per motor, RK4 stages on Python floats.
* :func:`task_metrics`: the largest Cartesian tracking error in x and y, the time from
  which the tip stays within 1 um of the target of Table 3, and the final precision
  (largest distance to the target over the last 50 ms).
* :func:`search_t_r`: for one law, the shortest t_r5% on a grid whose sampled loop is
  stable and whose simulation settles within 1 um without sustained vibration.
* :func:`compare`: Table 4 (flexid beside the paper) and the ordering check.
* :func:`sensitivity`: Table 5, model errors in inertia (2 % steps), stiffness (1 %)
  or damping (1 %), run in a ``ProcessPoolExecutor(2)``.

Findings (default plant, 1 kHz, MBC at its shortest settling t_r5% = 0.0125 s, measured
link angle): Table 4's ordering holds (time to 1 um: MBC 0.817 s, FF+PD 1.190 s, rigid
CT 1.201 s; the FF+PD / rigid CT margin is only 1 %: both are limited by the sampled
loop's stability on the rotor-spring mode of the assumed Jm, not by link vibration).
Table 5: the paper's steps (inertia to 12 %, stiffness and damping to 5 %) never cause
vibration. Wider sweeps: vibration from +26 % on damping and from -26 % on stiffness
(both lengthen the deflection filter xi/k of eq. 7; retuned t_r5% 0.0143 and 0.0167 s),
inertia from +74 % / -66 %. Damping and stiffness are the critical ones, as the paper
concludes, but at about ten times the paper's 3 % onset.

Table 4's tracking errors (0.6-1.4 mm), one factor at a time (docs/methods.md): for rigid
CT and FF+PD the trajectory (a 0.41 s motion gives 1.23 / 0.75-0.77 mm; the baseline
0.820 s one 0.28-0.29 / 0.19 mm); the rotor inertia and the loop rate change them by less
than 15 %. For the MBC only the estimated link angle (eq. 7 as written, ``link="estimated"``,
stable from t_r5% = 0.35 s) gives tenths of a millimetre (0.13 / 0.21 mm); with the
measured angle it stays below 2 um whatever the other factors.
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from flexid.control.scara import (LAWS, fmt_gain, TABLE3_Q0, ScaraController, ScaraModel, design_scara, law_options,
                                  scara_model, table3_trajectory)
from flexid.errors import OptionError, SimulationError
from flexid.plants.scara_s600 import ScaraS600
from flexid.results import Diagnostics, Result, Table, diagnostic
from flexid.simulate.integrate import integrate

__all__ = ["TaskRun", "simulate_task", "task_metrics", "search_t_r", "compare", "sensitivity",
           "T_R_GRID", "PAPER_TABLE4", "PAPER_TABLE5", "SENSITIVITY_STEPS", "ScaraCompareDiagnostics",
           "ScaraCompareResult", "ScaraSensitivityDiagnostics", "ScaraSensitivityResult"]


@dataclass(frozen=True, repr=False)
class ScaraCompareDiagnostics(Diagnostics):
    """The diagnostics of :func:`compare` (method ``"scara.compare"``)."""

    ordering_holds: bool = diagnostic("Whether the laws reach 1 um in the paper's order: MBC first, FF+PD "
                                      "second, rigid CT last (false unless all three ran and reached it).")
    all_stable: bool = diagnostic("Whether every law's sampled loop has spectral radius < 1 and its run settled.")
    time_to_1um: dict = diagnostic("``{law: time to 1 um [s]}`` (None: never within the run).")
    laws: dict = diagnostic("``{law: {t_r [s], kp, kd, rule, spectral_radius, the run's metrics, rejected "
                            "[[t_r, reason]], paper_gains_spectral_radius}}``: each law's tuning and run.")


@dataclass(frozen=True, eq=False, repr=False)
class ScaraCompareResult(Result):
    """Result of :func:`compare` (method ``"scara.compare"``, Farah Table 4): parameters
    ``<law>.<quantity>``, table ``table4``; diagnostics a :class:`ScaraCompareDiagnostics`."""

    diagnostics_type = ScaraCompareDiagnostics


@dataclass(frozen=True, repr=False)
class ScaraSensitivityDiagnostics(Diagnostics):
    """The diagnostics of :func:`sensitivity` (method ``"scara.sensitivity"``)."""

    onset_error: float = diagnostic("First model error (fraction, signed) at which the nominal gains no longer "
                                    "settle [1]; None if none in the sweep.")
    paper_onset_error: float = diagnostic("Where the paper's text says vibration starts for this parameter "
                                          "(fraction) [1].")
    rows: list = diagnostic("The rows of table ``table5`` (defect, settles, t_r5% [s], Kp, Kd, time to 1 um [s], "
                            "reason).")


@dataclass(frozen=True, eq=False, repr=False)
class ScaraSensitivityResult(Result):
    """Result of :func:`sensitivity` (method ``"scara.sensitivity"``, Farah Table 5): tables
    ``table5``, ``table5_paper``; diagnostics a :class:`ScaraSensitivityDiagnostics`."""

    diagnostics_type = ScaraSensitivityDiagnostics

#: candidate t_r5% [s], shortest first: wd = 5 / t_r from 500 down to 6 rad/s, 10 ms steps in 0.2-0.4 s
T_R_GRID = tuple(sorted(set([round(5.0 / wd, 5) for wd in (500, 400, 350, 300, 250, 200, 175, 150, 125, 100, 85, 70,
                                                        60, 50, 42, 35, 30)]
                            + [round(0.2 + 0.01 * i, 5) for i in range(21)] + [0.5, 0.6, 0.7, 0.85])))

#: Farah Table 4: law -> (max err x [m], max err y [m], t_r5% [s], Kp, Kd, time to 1 um [s], final precision [m])
PAPER_TABLE4 = {
    "mbc": (1.1e-3, 0.58e-3, 0.0143, 122500.0, 700.0, 0.913, 1e-9),
    "rigid-ct": (1.4e-3, 0.6e-3, 0.3846, 169.0, 26.0, 1.498, 1e-6),
    "ff-pd": (1.2e-3, 0.58e-3, 0.103, 4441.0, 184.0, 1.0205, 1e-6),
}
#: Farah Table 5: defect -> (t_r5% [s], Kp, Kd, time to 1 um [s]); sec. 4: vibration from 12 % (inertia),
#: 3 % (stiffness), 3 % (damping)
PAPER_TABLE5 = {
    "none": (0.0143, 122500.0, 700.0, 0.913),
    "inertia": (0.0154, 105625.0, 650.0, 0.923, 0.12),
    "stiffness": (0.0286, 30625.0, 350.0, 0.932, 0.03),
    "damping": (0.0358, 19600.0, 280.0, 0.942, 0.03),
}
#: the error each Table 5 row names (the text's onsets are PAPER_TABLE5[...][4])
PAPER_TABLE5_ROW_ERROR = {"inertia": 0.12, "stiffness": 0.10, "damping": 0.10}
#: sec. 4: error steps
SENSITIVITY_STEPS = {"inertia": 0.02, "stiffness": 0.01, "damping": 0.01}

TOL = 1e-6  # 1 um


@dataclass(frozen=True)
class TaskRun:
    """One closed-loop run: samples ``t`` (N,), ``q``/``qd`` (4, N), ``u`` (2, N), and metrics."""

    law: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    metrics: dict


def simulate_task(ctrl: ScaraController, plant: ScaraS600 | None = None, *, duration: float = 2.0,
                  substeps: int = 6) -> TaskRun:
    """Closed loop of the Table 3 task at ``ctrl.fs`` for ``duration`` s.

    :func:`flexid.simulate.integrate.integrate` with the law in the loop (its scalar
    fast path: the plant's motors are decoupled in M), from rest at Table 3's start.

    Raises
    ------
    SimulationError
        If the state diverges (non-finite, or an angle beyond 1000 rad; reported with the time).
    """
    plant = plant if plant is not None else ctrl.model.plant
    if not isinstance(plant, ScaraS600):
        raise OptionError(f"simulate_task: plant '{getattr(plant, 'name', plant)}' is not scara-s600")
    fs = ctrl.fs
    n = int(round(duration * fs))
    T = 1.0 / fs
    ctrl.reset()
    last = [0]

    def law(k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        if k and np.max(np.abs(q)) > 1e3:  # diverging (still finite) after sample k - 1
            raise SimulationError(f"the state left |q| <= 1e3 rad after sample {k - 1}")
        last[0] = k
        return ctrl(k, k * T, q, qd)  # the law's clock: k T (integrate's t_k is k / fs, one ulp apart)

    try:
        tr = integrate(plant, fs=fs, n_samples=n, controller=law, q0=np.concatenate([TABLE3_Q0, TABLE3_Q0]),
                       qd0=np.zeros(4), substeps=substeps)
    except SimulationError:
        raise SimulationError(f"scara {ctrl.law}: closed loop diverged at t = {last[0] * T:.4g} s "
                              f"(t_r5% = {ctrl.gains.t_r:g} s)") from None
    run = TaskRun(ctrl.law, np.arange(n) * T, tr.q, tr.qd, tr.u, {})
    return dataclasses.replace(run, metrics=task_metrics(plant, ctrl, run))


def task_metrics(plant: ScaraS600, ctrl: ScaraController, run: TaskRun, *, tol: float = TOL) -> dict:
    """Table 4 metrics of one run.

    Returns
    -------
    dict
        ``max_err_x``, ``max_err_y`` [m] (tip tracking error against the desired motion),
        ``t_1um`` [s] (time from which the tip stays within ``tol`` of the Table 3 target;
        None if it does not by the end, or stays less than 0.1 s), ``final_precision`` [m]
        (largest distance to the target over the last 50 ms), ``residual_vibration`` [m]
        (peak-to-peak of the tip distance over the last 0.2 s), ``settled`` (bool).
    """
    tr = ctrl.trajectory
    x, y = plant.forward_kinematics(run.q[2], run.q[3])
    qd = tr.position(run.t).T
    xd, yd = plant.forward_kinematics(qd[0], qd[1])
    qf = tr.position(tr.T + 1.0)
    xf, yf = plant.forward_kinematics(qf[0], qf[1])
    dist = np.hypot(x - xf, y - yf)
    out = np.flatnonzero(~(dist <= tol))
    fs = ctrl.fs
    duration = run.t[-1] + 1.0 / fs
    if out.size == 0:
        t1 = 0.0
    elif out[-1] + 1 < run.t.size:
        t1 = float(run.t[out[-1] + 1])
    else:
        t1 = None
    if t1 is not None and duration - t1 < 0.1:
        t1 = None
    tail = dist[-max(1, int(0.05 * fs)):]
    tail2 = dist[-max(1, int(0.2 * fs)):]
    return {
        "max_err_x": float(np.max(np.abs(x - xd))),
        "max_err_y": float(np.max(np.abs(y - yd))),
        "t_1um": t1,
        "final_precision": float(np.max(tail)),
        "residual_vibration": float(np.max(tail2) - np.min(tail2)),
        "settled": t1 is not None,
    }


def _try(law: str, t_r: float, model: ScaraModel, plant: ScaraS600, duration: float, substeps: int,
         design: dict | None = None):
    try:
        ctrl = design_scara(law, t_r, model, plant=plant, **_design_kw(design))
    except OptionError as e:
        return None, None, f"refused: {e}"
    try:
        run = simulate_task(ctrl, plant, duration=duration, substeps=substeps)
    except SimulationError as e:
        return ctrl, None, str(e)
    if not run.metrics["settled"]:
        return ctrl, run, "does not settle within 1 um (sustained vibration or offset)"
    return ctrl, run, ""


def _design_kw(design: dict | None) -> dict:
    """design_scara keywords from ``{fs, link, t_motion}`` (the trajectory built once here)."""
    d = dict(design or {})
    kw: dict = {}
    if "fs" in d:
        kw["fs"] = float(d["fs"])
    if d.get("link") is not None:
        kw["link"] = d["link"]
    if d.get("t_motion") is not None:
        from flexid.control.scara import table3_trajectory

        kw["trajectory"] = table3_trajectory(d["t_motion"])
    return kw


def search_t_r(law: str, params: Any = None, *, plant: ScaraS600 | None = None,
               grid: Sequence[float] = T_R_GRID, duration: float = 2.0, substeps: int = 6,
               fs: float = 1000.0, link: str = "measured", t_motion: float | None = None):
    """Shortest t_r5% of ``grid`` at which ``law`` is stable and settles on ``plant``.

    ``fs`` [Hz], ``link`` (MBC: ``"measured"`` or ``"estimated"`` link angle, eq. 7) and
    ``t_motion`` [s] are passed to :func:`flexid.control.scara.design_scara`.

    Returns
    -------
    (ScaraController, TaskRun, list of (t_r, reason))
        The chosen design and its run, and the candidates tried before it with the
        reason each was rejected.

    Raises
    ------
    OptionError
        If no candidate settles.
    """
    model = scara_model(params)
    plant = plant if plant is not None else model.plant
    rejected = []
    design = {"fs": fs, "link": link, "t_motion": t_motion}
    for t_r in sorted(grid):
        ctrl, run, why = _try(law, t_r, model, plant, duration, substeps, design)
        if not why:
            return ctrl, run, rejected
        rejected.append((t_r, why))
    raise OptionError(f"scara {law}: no t_r5% in [{min(grid):g}, {max(grid):g}] s settles; last: {rejected[-1][1]}")


def _law_job(args):
    law, model, plant, grid, duration, substeps, design = args
    ctrl, run, rejected = search_t_r(law, model, plant=plant, grid=grid, duration=duration, substeps=substeps,
                                     **design)
    return law, ctrl.gains, ctrl.spectral_radius, run.metrics, rejected


def compare(params: Any = None, *, plant: ScaraS600 | None = None, t_r: dict | None = None,
            grid: Sequence[float] = T_R_GRID, duration: float = 2.0, substeps: int = 6,
            workers: int = 2, fs: float = 1000.0, link: str = "measured", t_motion: float | None = None,
            laws: Sequence[str] = LAWS) -> ScaraCompareResult:
    """Table 4: the three laws on the Table 3 task, each at its shortest settling t_r5%.

    Parameters
    ----------
    params : parameter Result, mapping, plant or None
        The controllers' model (:func:`flexid.control.scara.scara_model`); what it lacks
        comes from named defaults, listed in ``settings['model_sources']``.
    plant : ScaraS600, optional
        The simulated robot; default the plant with its true (default) parameters.
    t_r : dict, optional
        ``{law: t_r5%}`` to skip the search for some laws.
    fs : float
        Control rate [Hz] (the paper: 1 kHz).
    link : {"measured", "estimated"}
        MBC link angle: the plant's link coordinate, or eq. 7's estimate from the motor
        side (the paper's reading, see :class:`~flexid.control.scara.ScaraController`).
    t_motion : float, optional
        Duration of the Table 3 motion [s]; default the shortest within sec. 3.3's limits
        (0.820 s).
    laws : sequence of str
        The laws to run (default all three; the ordering check needs all three).

    Returns
    -------
    ScaraCompareResult
        method ``"scara.compare"``; ``tables['table4']`` with flexid's and the paper's
        numbers; ``diagnostics['ordering_holds']`` (MBC reaches 1 um first, FF+PD second,
        rigid CT last) and ``diagnostics['all_stable']``; parameters ``<law>.paper_gains_spectral_radius``:
        the spectral radius of the sampled loop with Table 4's own gains (FF+PD's Kp = 4441,
        Kd = 184 give 5.1 at 1 kHz with the assumed rotor inertia 0.02 kg m^2: the motor-side
        derivative loop needs ``Kd T / Jm < 2``; stable from Jm = 0.1 kg m^2 or fs = 5 kHz).
    """
    model = scara_model(params)
    plant = plant if plant is not None else ScaraS600()
    bad = [law for law in laws if law not in LAWS]
    if bad or not laws:
        raise OptionError(f"compare: laws must be some of {', '.join(LAWS)}, got {list(laws)}")
    design = {"fs": float(fs), "link": link, "t_motion": t_motion}
    _design_kw(design)  # validates t_motion
    jobs = []
    for law in laws:
        g = (t_r[law],) if t_r and law in t_r else tuple(grid)
        jobs.append((law, model, plant, g, duration, substeps, design))
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            out = list(ex.map(_law_job, jobs))
    else:
        out = [_law_job(j) for j in jobs]
    rows, names, values, units = [], [], [], []
    per = {}
    for law, gains, rho, m, rejected in out:
        pp = PAPER_TABLE4[law]
        per[law] = {"t_r": gains.t_r, "kp": fmt_gain(gains.kp), "kd": fmt_gain(gains.kd), "rule": gains.rule, "spectral_radius": rho, **m,
                    "rejected": [[a, b] for a, b in rejected]}
        rows.append((law, m["max_err_x"] * 1e3, pp[0] * 1e3, m["max_err_y"] * 1e3, pp[1] * 1e3, gains.t_r, pp[2],
                     fmt_gain(gains.kp), pp[3], fmt_gain(gains.kd), pp[4], m["t_1um"], pp[5], m["final_precision"], pp[6], rho))
        for key, val, unit in (("t_r", gains.t_r, "s"),
                               ("kp1", gains.kp_vec[0], "gain"), ("kp2", gains.kp_vec[1], "gain"),
                               ("kd1", gains.kd_vec[0], "gain"), ("kd2", gains.kd_vec[1], "gain"),
                               ("t_1um", m["t_1um"] if m["t_1um"] is not None else math.nan, "s"),
                               ("max_err_x", m["max_err_x"], "m"), ("max_err_y", m["max_err_y"], "m"),
                               ("final_precision", m["final_precision"], "m")):
            names.append(f"{law}.{key}")
            values.append(val)
            units.append(unit)
    # the paper's own Table 4 gains in flexid's sampled loop (stable or not: a finding, not a refusal)
    from flexid.control.scara import ScaraGains, closed_loop_spectral_radius

    kw = _design_kw(design)
    for law in laws:
        pp = PAPER_TABLE4[law]
        g = ScaraGains(law, pp[2], 5.0 / pp[2], pp[3], pp[4], "Table 4")
        c = ScaraController(law, g, model, kw.get("fs", 1000.0), kw.get("trajectory") or table3_trajectory(),
                            link=kw.get("link", "measured"))
        rho_paper = closed_loop_spectral_radius(c, plant)
        per[law]["paper_gains_spectral_radius"] = rho_paper
        names.append(f"{law}.paper_gains_spectral_radius")
        values.append(rho_paper)
        units.append("1")
    t1 = {law: per[law]["t_1um"] for law in laws}
    ordering = (set(laws) == set(LAWS) and all(v is not None for v in t1.values())
                and t1["mbc"] < t1["ff-pd"] < t1["rigid-ct"])
    stable = all(per[law]["spectral_radius"] < 1 and per[law]["settled"] for law in laws)
    table = Table(("law", "max err x flexid [mm]", "max err x paper [mm]", "max err y flexid [mm]",
                   "max err y paper [mm]", "t_r5% flexid [s]", "t_r5% paper [s]", "Kp flexid", "Kp paper",
                   "Kd flexid", "Kd paper", "time to 1 um flexid [s]", "time to 1 um paper [s]",
                   "final precision flexid [m]", "final precision paper [m]", "spectral radius"), rows)
    warnings = []
    if model.from_defaults:
        warnings.append("model parameters filled from defaults: " + ", ".join(model.from_defaults))
    return ScaraCompareResult("scara.compare", tuple(names), np.array(values, float), tuple(units),
                  settings={"fs": float(fs), "duration": duration, "substeps": substeps, "plant": "scara-s600",
                            "grid": list(grid), "model_sources": dict(model.sources), "link": link,
                            "t_motion": t_motion, "laws": list(laws),
                            "task": "Farah Table 3: q (pi/2, -pi/2) -> (3pi/4, -1) rad, poly5 "
                                    + ("within limits" if t_motion is None else f"in {t_motion:g} s")},
                  diagnostics=ScaraCompareDiagnostics(ordering_holds=bool(ordering), all_stable=bool(stable),
                                                      time_to_1um=t1, laws=per),
                  warnings=tuple(warnings), tables={"table4": table}, name="scara_compare")


# ---------------------------------------------------------------------------- sensitivity
def _sens_job(args):
    parameter, err, model, plant, t_r0, grid, duration, substeps = args
    wrong = model.scaled(**{parameter: 1.0 + err})
    ctrl, run, why = _try("mbc", t_r0, wrong, plant, duration, substeps)
    nominal_ok = not why
    if nominal_ok:
        return err, True, why, ctrl.gains, run.metrics
    longer = [t for t in grid if t > t_r0]
    try:
        ctrl, run, _ = search_t_r("mbc", wrong, plant=plant, grid=longer, duration=duration, substeps=substeps)
    except OptionError as e:
        return err, False, why + f"; no retuning settles ({e})", None, None
    return err, False, why, ctrl.gains, run.metrics


def sensitivity(parameter: str, steps: int, params: Any = None, *, step: float | None = None,
                plant: ScaraS600 | None = None, t_r0: float | None = None, grid: Sequence[float] = T_R_GRID,
                duration: float = 2.0, substeps: int = 6, workers: int = 2, sign: float = 1.0) -> ScaraSensitivityResult:
    """Table 5: MBC with a model error on one parameter, in ``steps`` steps.

    The controller's model carries ``(1 + sign * i * step)`` times the plant's inertial
    parameters (m1, m2, I1, I2, Jm), stiffnesses (k1, k2) or damping (c1, c2), for
    ``i = 1..steps`` (default step: 2 % inertia, 1 % stiffness and damping, sec. 4).
    For each error the MBC at the nominal t_r5% (default: the shortest settling one on
    the exact model) is simulated; if it does not settle, the shortest longer t_r5% of
    ``grid`` that settles is found (the retuned gains).

    Returns
    -------
    ScaraSensitivityResult
        ``method = "scara.sensitivity"``; parameters ``onset_error`` (first error at which
        the nominal gains no longer settle, nan if none), ``t_r0`` [s], and at the error
        Table 5's row names (12 % inertia, 10 % stiffness or damping; nan when the sweep
        does not reach it) ``t_r_at_row_error`` [s] (the retuned t_r5%, or the nominal one
        when no retuning is needed), ``t_r_ratio_at_row_error`` (over ``t_r0``; the paper:
        1.077, 2.0, 2.5) and ``t_1um_at_row_error`` [s]; tables ``table5`` and ``table5_paper``.

    Raises
    ------
    OptionError
        Unknown parameter, or ``steps < 1``.
    """
    if parameter not in SENSITIVITY_STEPS:
        raise OptionError(f"sensitivity: parameter must be one of {', '.join(SENSITIVITY_STEPS)}, "
                          f"got {parameter!r}")
    if not isinstance(steps, (int, np.integer)) or steps < 1:
        raise OptionError(f"sensitivity: need at least one error step (--steps >= 1), got {steps!r}")
    step = SENSITIVITY_STEPS[parameter] if step is None else float(step)
    if not (step > 0):
        raise OptionError(f"sensitivity: step must be > 0, got {step}")
    if sign * step * steps <= -1.0:
        raise OptionError(f"sensitivity: {steps} steps of {-step * 100:g} % would make {parameter} <= 0")
    model = scara_model(params)
    plant = plant if plant is not None else ScaraS600(model.params)
    if t_r0 is None:
        ctrl0, _, _ = search_t_r("mbc", model, plant=plant, grid=grid, duration=duration, substeps=substeps)
        t_r0 = ctrl0.gains.t_r
    errs = [sign * step * i for i in range(0, steps + 1)]
    jobs = [(parameter, e, model, plant, t_r0, tuple(grid), duration, substeps) for e in errs]
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            out = list(ex.map(_sens_job, jobs))
    else:
        out = [_sens_job(j) for j in jobs]
    rows = []
    onset = None
    row_err = sign * PAPER_TABLE5_ROW_ERROR[parameter]   # the error Table 5's row was retuned at
    at_row = (math.nan, math.nan)
    for err, ok, why, gains, m in out:
        if abs(err - row_err) < 1e-9 and gains is not None:
            at_row = (gains.t_r, m["t_1um"] if m and m["t_1um"] is not None else math.nan)
        if not ok and onset is None and err != 0:
            onset = err
        rows.append((f"{err * 100:+.0f}% on {parameter}" if err else "no", bool(ok),
                     gains.t_r if gains else None, fmt_gain(gains.kp) if gains else None,
                     fmt_gain(gains.kd) if gains else None,
                     m["t_1um"] if m else None, why or ""))
    pp = PAPER_TABLE5[parameter]
    table = Table(("type of defect", "settles at nominal gains", "t_r5% [s]", "Kp", "Kd",
                   "time to 1 um [s]", "reason at nominal gains"), rows)
    # two readings of the paper: Table 5's row names the error it was retuned at (12 % inertia,
    # 10 % stiffness and damping); the text (sec. 4.1-4.3) says where vibration starts (12 %,
    # 3 %, 3 %). Both are shown; the onset is compared with the text.
    paper = Table(("type of defect", "t_r5% [s]", "Kp", "Kd", "time to 1 um [s]", "vibration from (text)"),
                  (("no",) + PAPER_TABLE5["none"] + (None,),
                   (f"{PAPER_TABLE5_ROW_ERROR[parameter] * 100:.0f}% on {parameter} (Table 5's row)",) + pp[:4]
                   + (pp[4],)))
    return ScaraSensitivityResult("scara.sensitivity", ("onset_error", "t_r0", "t_r_at_row_error", "t_r_ratio_at_row_error",
                                        "t_1um_at_row_error"),
                  np.array([math.nan if onset is None else onset, t_r0, at_row[0], at_row[0] / t_r0, at_row[1]]),
                  ("1", "s", "s", "1", "s"),
                  settings={"parameter": parameter, "steps": int(steps), "step": step, "sign": sign,
                            "duration": duration, "substeps": substeps, "model_sources": dict(model.sources)},
                  diagnostics=ScaraSensitivityDiagnostics(onset_error=onset, paper_onset_error=pp[4],
                                                          rows=[list(r) for r in rows]),
                  tables={"table5": table, "table5_paper": paper}, name=f"scara_sensitivity_{parameter}")


def _plants_running(method: str) -> list[str]:
    """The registered plants that declare the state law ``method`` (:attr:`flexid.plants.base.Plant.state_laws`)."""
    from flexid.plants import plant_entries

    return [e.name for e in plant_entries() if method in e.cls.state_laws]


def controller_sensitivity(controller: Any, parameter: str, steps: int) -> ScaraSensitivityResult:
    """:func:`sensitivity` for a saved MBC controller (``flexid sensitivity CONTROLLER.h5``).

    The controller's model parameters and t_r5% are the nominal design; the sweep puts
    errors on ``parameter`` in that model against the simulated plant.
    """
    from flexid.control.controller import DesignError

    if getattr(controller, "method", None) != "mbc" or \
            getattr(controller, "plant", None) not in _plants_running("mbc"):
        raise DesignError("controller_sensitivity: needs an MBC controller for the scara-s600 (flexid design "
                          "--method mbc); "
                          f"got method {getattr(controller, 'method', None)!r} for {getattr(controller, 'plant', None)!r}")
    t_r0 = law_options(controller, "controller_sensitivity").t_r
    return sensitivity(parameter, steps, dict(controller.params), t_r0=t_r0)


def validate_scara_controller(controller: Any, plant: Any = None, task: str = "farah-table3") -> Result:
    """Closed loop of a SCARA controller file (``flexid validate CTRL.h5 --plant scara-s600``).

    The law is rebuilt from the controller's model parameters and t_r5%, run on ``plant``
    (default: the plant with its true parameters) doing the Farah Table 3 task, and the
    Table 4 metrics are returned.
    """
    from flexid.control.scara import design_scara

    if task not in ("farah-table3", "table3"):
        raise OptionError("validate_scara_controller: a SCARA controller runs the task 'farah-table3' (Farah Table "
                          f"3), got {task!r}")
    if plant is None or isinstance(plant, str):
        from flexid.plants import get_plant

        plant = get_plant(plant or controller.plant)
    if controller.method not in getattr(plant, "state_laws", ()):   # the plant declares the laws it runs
        raise OptionError(f"validate_scara_controller: controller '{controller.method}' is for plant "
                          f"{' or '.join(map(repr, _plants_running(controller.method)))}, "
                          f"got '{getattr(plant, 'name', plant)}'")
    # t_r and fs as designed; a missing fs: the design's default
    o = law_options(controller, "validate_scara_controller")
    sc = design_scara(controller.method, float(o.t_r), dict(controller.params), fs=float(o.fs))
    run = simulate_task(sc, plant)
    m = task_metrics(plant, sc, run)
    fit = {k: v for k, v in m.items() if isinstance(v, (int, float, bool)) or v is None}
    from flexid.validate.closed_loop import ValidationResult

    return ValidationResult(method="validate.closed_loop", name=f"{controller.method}_farah_table3",
                  settings={"controller": controller.method, "plant": plant.name, "task": "farah-table3",
                            "t_r": float(o.t_r)},
                  fit=fit, arrays={"t": run.t, "q": run.q, "u": run.u}, warnings=tuple(controller.warnings))
