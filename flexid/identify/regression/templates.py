"""Built-in jobs that reproduce the seeds' staged procedures, bound to a recording.

* ``two-link-flexible-joint`` (thesis 8.3): step 1 motor inertias and friction on the
  motor stands (random excitation, then run-downs with the inertia known), step 2
  ``Kj1`` from eq. 8.1, step 3 ``A1, A2, Ac`` from eq. 8.2-8.3 together, repeated at
  every pose (statistics over poses).
* ``kuka-ir161`` (thesis 9.4.1): rigid-body parameters from single-axis motions at
  several poses, eq. 9.6-9.7 stacked; the Coulomb friction is compensated in the
  excitation (``fixed`` Fm2, Fm3: the breakaway values of 9.4.1 unless the recording's
  ``/nominal`` has them; the friction pipeline's estimates belong there); the gravity
  constants come out of the same stage because the poses differ.
* ``scara-s600`` (Farah 2.4.2): dry and viscous friction first from the low-speed
  axis-by-axis motions (inertial terms neglected), then the inertial base parameters
  from the faster motion with the friction known (eq. 6: least squares on the torque),
  estimator ``"consistent"``: ``M(q2) >= 0``, i.e. ``[[ZZ1, MXL], [MXL, ZZ2]] >= 0`` with
  the motor inertias neglected (issue 18: a short record leaves MXL poorly determined).

Experiments are picked from the recording by the plant's documented kinds and canonical
signal names; when one setup has several sample rates of the same experiments the
highest is used unless ``fs`` names one (the derivative estimator is the accuracy limit,
see ``regress`` in docs; every stage result states its ``sample_rates_hz`` and
``derivative``). The job lists them by name, so it is explicit and editable.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Callable, Sequence

from flexid.data import Experiment, Recording, read
from flexid.errors import ConfigError, NotFoundError
from flexid.identify.regression.stages import _DERIV, Job, Processing, Selection, StageConfig

__all__ = ["TEMPLATES", "template", "template_names"]

def _processing(exps: Sequence[Experiment], cutoff_hz: float = 10.0) -> Processing:
    fs = min(e.sample_rate or 0.0 for e in exps)
    # the thesis' 100 Hz: the Kalman smoother and a 10 Hz prefilter (on fresh simulated 100 Hz
    # two-link records every Table 8.1 parameter within 0.85 %, and 84 % of the 95 % intervals
    # cover, against 33 % with eq. 8.4; on the embedded dataset's 100 Hz records within 0.11 %:
    # docs/methods.md, benchmarks/two_link_derivatives.py); at higher rates central differences
    # and, on the robot, a wider prefilter (measured in tests/identify)
    if fs < 150:
        return Processing(derivative="kalman")
    return Processing(derivative="central", prefilter_cutoff_hz=min(cutoff_hz, 0.2 * fs))


def _rundown_processing(exps: Sequence[Experiment]) -> Processing:
    # a run-down ends in a stop, where the acceleration steps from -F/J to 0: the smoother's
    # constant-jerk model spreads that step beyond the stiction margin (by an amount that
    # depends on where the stop falls between samples), central differences keep it within
    # one sample. Measured on fresh 100 Hz motor-2 run-downs (40 seeded records, 35-50 rows
    # each): Cm2 error spread 2.4 % -> 1.2 %, 95 % interval coverage 88 -> 92 % (Fm2 82 -> 88 %)
    pr = _processing(exps)
    return dataclasses.replace(pr, derivative="central") if pr.derivative == "kalman" else pr


def _best_rate(exps: list[Experiment]) -> list[Experiment]:
    if not exps:
        return exps
    top = max(e.sample_rate or 0.0 for e in exps)
    return [e for e in exps if (e.sample_rate or 0.0) == top]


def _need(exps: list[Experiment], what: str, rec: Recording, template: str) -> list[Experiment]:
    if not exps:
        have = ", ".join(f"{e.name} ({e.kind}, {', '.join(e.signals)})" for e in rec) or "none"
        raise NotFoundError(f"regress: template '{template}': {rec.path or 'the recording'} has no {what} "
                            f"(has: {have})")
    return exps


def _names(exps: Sequence[Experiment]) -> Selection:
    return Selection(names=tuple(e.name for e in exps))


def _has(e: Experiment, *sigs: str) -> bool:
    return all(s in e.signals for s in sigs)


def _two_link(rec: Recording) -> list[StageConfig]:
    t = "two-link-flexible-joint"
    st = {ax: [e for e in rec if e.attrs.get("stand") == ax] for ax in (1, 2)}
    robot = _best_rate(_need([e for e in rec if e.kind == "random" and "stand" not in e.attrs
                              and _has(e, "torque1", "torque2", "theta_m1", "theta_l2", "q_j1")],
                             "random experiments of the robot (signals torque1, torque2, theta_m1, theta_l2, q_j1)",
                             rec, t))
    stages: list[StageConfig] = []
    s1r = _best_rate(_need([e for e in st[1] if e.kind == "random" and _has(e, "torque1", "theta_m1")],
                           "motor-1 stand experiment (kind random, attribute stand = 1)", rec, t))
    pr = _processing(s1r)
    stages.append(StageConfig("stand1", ("stand1",), ("Im1", "Cm1", "Fm1"), _names(s1r), processing=pr, repeat=False))
    s1d = _best_rate([e for e in st[1] if e.kind == "rundown"])
    if s1d:
        stages.append(StageConfig("stand1_rundown", ("stand1",), ("Cm1", "Fm1"), _names(s1d), known=("Im1",),
                                  processing=_rundown_processing(s1d)))
    s2r = _best_rate([e for e in st[2] if e.kind == "random" and _has(e, "torque2", "theta_l2")])
    s2d = _best_rate([e for e in st[2] if e.kind == "rundown"])
    motor2 = bool(s2r)
    if motor2:
        stages.append(StageConfig("stand2", ("stand2",), ("Im2", "Cm2", "Fm2"), _names(s2r),
                                  processing=_processing(s2r), repeat=False))
        if s2d:
            stages.append(StageConfig("stand2_rundown", ("stand2",), ("Cm2", "Fm2"), _names(s2d), known=("Im2",),
                                      processing=_rundown_processing(s2d)))
    prr = _processing(robot, 20.0)
    prs = prr
    if prr.derivative == "kalman":
        # the motors reverse every few samples at 100 Hz: rows within 3 samples of a reversal or a
        # stop go (reported, with a warning); Kj1 bias -0.41 % -> -0.05 % (docs/methods.md)
        prs = dataclasses.replace(prr, reversal_margin=3, stiction_margin=3)
    # the spring stage at 100 Hz with a 20 Hz prefilter (the robot's cut-off at 400 Hz): at
    # 10 Hz the friction column's mismatch near motor 1's reversals spreads past the
    # reversal margin and Kj1 comes out -0.08 % (0.65 of its spread; A1, Ac inherit it); at
    # 20 Hz +0.01 % (30 fresh records, docs/methods.md). The link stage stays at 10 Hz (at
    # 20 Hz A2 -0.9 %, Ac -1.3 %).
    prk = dataclasses.replace(prs, prefilter_cutoff_hz=20.0) if prr.derivative == "kalman" else prs
    stages.append(StageConfig("spring", ("8.1",), ("Kj1",), _names(robot), known=("Im1", "Cm1", "Fm1"), processing=prk))
    if motor2:
        stages.append(StageConfig("links", ("8.2", "8.3"), ("A1", "A2", "Ac"), _names(robot),
                                  known=("Kj1", "Cm2", "Fm2"), estimator="wls", processing=prs))
    else:  # no motor-2 stand: its friction is estimated with the link inertias
        stages.append(StageConfig("links", ("8.2", "8.3"), ("A1", "A2", "Ac", "Cm2", "Fm2"), _names(robot),
                                  known=("Kj1",), estimator="wls", processing=prr))
    return stages


def _kuka(rec: Recording) -> list[StageConfig]:
    t = "kuka-ir161"
    sig = ("torque2", "torque3", "theta_m2", "theta_m3", "theta_l2", "theta_l3")
    single = [e for e in rec if e.kind in ("random", "trajectory", "sine") and _has(e, *sig)
              and e.excited is not None and len(e.excited) == 1]
    single = _best_rate(_need(single, "single-axis motions (kind random/trajectory with one excited input, "
                              "signals " + ", ".join(sig) + ")", rec, t))
    poses = {tuple(round(x, 6) for x in (e.pose or ())) for e in single}
    if len(poses) < 2:
        raise ConfigError(f"regress: template '{t}': the single-axis motions are all at one pose {sorted(poses)}; "
                          f"the two gravity constants need at least two poses (thesis 9.4.1 uses three)")
    fixed = {}
    for k, v in (("Fm2", 0.670), ("Fm3", 0.487)):
        fixed[k] = rec.nominal[k].value if k in rec.nominal else v
    return [StageConfig("rigid", ("9.6", "9.7"),
                        ("A2", "Ac", "Iz3", "Im2", "Im3", "m3gx3c", "m3gl2_m2gx2c", "Cm2", "Cm3"),
                        _names(single), fixed=fixed, estimator="consistent", processing=_processing(single))]


def _scara(rec: Recording) -> list[StageConfig]:
    t = "scara-s600"
    sig = ("torque1", "torque2", "theta_m1", "theta_m2", "q1", "q2")
    slow = _need([e for e in rec if e.kind == "constant_velocity" and _has(e, *sig)],
                 "low-speed axis-by-axis motions (kind constant_velocity)", rec, t)
    # experiments marked attrs["role"] = "validation" are held out (validate_on), never fitted
    fast = _need([e for e in rec if e.kind in ("random", "trajectory") and _has(e, *sig)
                  and e.attrs.get("role") != "validation"],
                 "faster motions (kind random or trajectory)", rec, t)
    stages = []
    for ax in (1, 2):
        mine = [e for e in slow if e.excited and e.excited[0] == f"torque{ax}"] or slow
        stages.append(StageConfig(f"friction{ax}", (f"joint{ax}",), (f"Fs{ax}", f"Fv{ax}"), _names(mine),
                                  neglect=tuple(p for p in ("Jm1", "ZZ1", "ZZ2", "MXL", "Jm2") if
                                                p in (("Jm1", "ZZ1", "ZZ2", "MXL") if ax == 1 else ("Jm2", "ZZ2", "MXL"))),
                                  processing=dataclasses.replace(_processing(mine), stiction_margin=20)))
    # Farah eq. 2 is the rigid model: the motor-side inertias (an assumption of the plant, not
    # in the paper, 0.02 kg m^2 against link inertias near 1 kg m^2) are neglected
    stages.append(StageConfig("inertia", ("joint1", "joint2"), ("ZZ1", "ZZ2", "MXL"), _names(fast),
                              known=("Fs1", "Fv1", "Fs2", "Fv2"), neglect=("Jm1", "Jm2"), estimator="consistent",
                              processing=dataclasses.replace(_processing(fast), stiction_margin=20)))
    return stages


TEMPLATES: dict[str, Callable[[Recording], list[StageConfig]]] = {
    "two-link-flexible-joint": _two_link, "kuka-ir161": _kuka, "scara-s600": _scara}


def template_names() -> list[str]:
    """Template names accepted by :func:`template` (plant names and their aliases, :class:`flexid.plants.PlantEntry`)."""
    from flexid.plants import plant_entry, plant_names

    return sorted(TEMPLATES) + sorted(a for n in plant_names() if n in TEMPLATES for a in plant_entry(n).aliases)


def _at_rate(rec: Recording, fs: float, template: str) -> Recording:
    """The experiments of ``rec`` sampled at ``fs`` [Hz] (the error lists the rates there are)."""
    if not (isinstance(fs, (int, float)) and fs > 0):
        raise ConfigError(f"regress: template '{template}': fs must be a sample rate > 0 [Hz], got {fs!r}")
    keep = [e for e in rec if e.sample_rate is not None and abs(e.sample_rate - fs) <= 1e-9 * fs]
    if not keep:
        rates = sorted({float(e.sample_rate) for e in rec if e.sample_rate})
        raise NotFoundError(f"regress: template '{template}': {rec.path or 'the recording'} has no experiment "
                            f"sampled at fs = {fs:g} Hz (has: {', '.join(f'{r:g}' for r in rates) or 'none'} Hz)")
    return dataclasses.replace(rec, experiments={e.name: e for e in keep})


def _with_derivative(stages: list[StageConfig], rec: Recording, derivative: str, template: str) -> list[StageConfig]:
    """Every stage's ``processing.derivative`` replaced (``"filtered"``: cut-off 0.2 fs of the stage's records)."""
    if derivative not in _DERIV:
        raise ConfigError(f"regress: template '{template}': derivative must be one of {', '.join(_DERIV)}, "
                          f"got {derivative!r}")
    out = []
    for st in stages:
        cut = None
        if derivative == "filtered":
            cut = 0.2 * min(rec.experiment(n).sample_rate or 0.0 for n in st.experiments.names)
        out.append(dataclasses.replace(st, processing=dataclasses.replace(st.processing, derivative=derivative,
                                                                          derivative_cutoff_hz=cut)))
    return out


def template(name: str, data: Recording | str | os.PathLike | None = None, *, fs: float | None = None,
             derivative: str | None = None) -> Job:
    """The seeds' procedure for a plant as a :class:`Job` bound to a recording.

    Parameters
    ----------
    name : str
        ``"two-link-flexible-joint"`` (``"two-link"``), ``"kuka-ir161"`` (``"kuka"``) or
        ``"scara-s600"`` (``"scara"``).
    data : Recording or path, optional
        Default: the embedded dataset of that plant (``datasets/*.h5``).
    fs : float, optional
        Sample rate [Hz] of the experiments to use, when the recording has the same
        experiments at several rates (the embedded two-link dataset: 100 Hz, the thesis',
        and 400 Hz). Default: the highest rate of each kind of experiment.
    derivative : {"gear5", "central", "filtered", "kalman"}, optional
        Every stage's ``processing.derivative`` (``"filtered"`` with the cut-off
        ``0.2 fs`` [Hz] of the stage's records). Default: the template's choice for the
        rate (the Kalman smoother below 150 Hz, central differences above; the two-link
        run-downs take central differences at every rate).

    Returns
    -------
    Job
        The stages, each naming its experiments; the processing (derivative, prefilter)
        follows the rate (``derivative = "kalman"`` below 150 Hz, central differences above;
        two-link: central differences on the run-downs, a 20 Hz prefilter on the spring
        stage at 100 Hz).

    Raises
    ------
    NotFoundError
        Unknown template, or no experiment at ``fs``.
    """
    from flexid.plants import plant_entry, resolve_plant_name

    key = resolve_plant_name(name)
    if key not in TEMPLATES:
        raise NotFoundError(f"regress: unknown template '{name}' (has: {', '.join(template_names())})")
    if data is None:
        from flexid.simulate.datasets import dataset_path

        sets = plant_entry(key).datasets
        if not sets:
            raise NotFoundError(f"regress: template '{key}': the plant declares no embedded dataset; give the data")
        data = dataset_path(sets[0])
    rec = data if isinstance(data, Recording) else read(data)
    if rec.setup and rec.setup != key:
        raise ConfigError(f"regress: template '{key}' needs a recording of setup '{key}', "
                          f"{rec.path or 'the recording'} is of setup '{rec.setup}'")
    sub = rec if fs is None else _at_rate(rec, fs, key)
    stages = TEMPLATES[key](sub)
    if derivative is not None:
        stages = _with_derivative(stages, sub, derivative, key)
    path = rec.path if rec.path else None
    return Job(model=key, stages=tuple(stages), data=os.path.abspath(path) if path else None, name=key.replace("-", "_"))
