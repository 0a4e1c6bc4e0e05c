"""The embedded datasets (``datasets/*.h5``): one small recording per setup.

Each dataset is a list of :class:`ExperimentSpec` simulated with a fixed seed by
:func:`build_dataset`; ``flexid datasets build`` regenerates every file, so the data
in the repository is reproducible from this module alone. Keep each file < 5 MB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from flexid.data import Experiment, Recording, Signal, read, write
from flexid.errors import NotFoundError
from flexid.plants import get_plant
from flexid.simulate.experiments import simulate_experiment

__all__ = ["ExperimentSpec", "DatasetSpec", "DATASETS", "dataset_dir", "dataset_path", "build_dataset",
           "build_all", "list_datasets"]


@dataclass(frozen=True)
class ExperimentSpec:
    """One experiment of a dataset: a kind plus options of :func:`simulate_experiment`.

    ``plant`` overrides the dataset's plant (e.g. a motor stand); ``params`` are plant
    parameter overrides; ``rename`` maps plant signal names to the dataset's names.
    """

    name: str
    kind: str
    options: dict[str, Any] = field(default_factory=dict)
    plant: str | None = None
    params: dict[str, float] = field(default_factory=dict)
    rename: dict[str, str] = field(default_factory=dict)
    attrs: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DatasetSpec:
    """A dataset: file name, plant, description and its experiments."""

    name: str
    plant: str
    description: str
    experiments: tuple[ExperimentSpec, ...]
    seed: int = 1


def _two_link_stand(axis: int) -> dict[str, float]:
    p = get_plant("two-link-flexible-joint").params
    if axis == 1:
        return {"I": p.Im1, "C": p.Cm1, "F": p.Fm1, "counts_per_rev": 1024000.0, "torque_limit": 200.0}
    im2 = getattr(p, "Im2", 0.25)
    return {"I": im2, "C": p.Cm2, "F": p.Fm2, "counts_per_rev": 655360.0, "torque_limit": 45.0}


def _two_link_stands(rate: float | None = None, *, rms_fraction: float | None = None,
                     substeps: int | None = None) -> tuple[ExperimentSpec, ...]:
    """Random excitation and run-downs (both directions) of each two-link motor on its stand.

    With ``rate`` [Hz] the same experiments are sampled at that rate (names get ``_<rate>``).
    ``rms_fraction``: random torque rms as a fraction of the stand's torque limit (default
    the simulator's 5 %); ``substeps``: RK4 steps per sample (default the simulator's).
    """
    specs = []
    for ax in (1, 2):
        rename = {"torque": f"torque{ax}", "theta": "theta_m1" if ax == 1 else "theta_l2"}
        lvl = {} if rms_fraction is None else {"rms": rms_fraction * _two_link_stand(ax)["torque_limit"]}
        sub = {} if substeps is None else {"substeps": substeps}
        for nm, kind, opt in ((f"stand{ax}_random", "random", {"duration": 30.0, "feedback": True, **lvl, **sub}),
                              (f"stand{ax}_rundown_pos", "rundown", {"velocity": 3.0, **sub}),
                              (f"stand{ax}_rundown_neg", "rundown", {"velocity": -2.0, **sub})):
            attrs: dict[str, Any] = {"stand": ax}
            if rate is not None:
                nm, opt = f"{nm}_{rate:g}", dict(opt, fs=rate)
                attrs["rate"] = int(rate) if float(rate).is_integer() else rate
            specs.append(ExperimentSpec(nm, kind, opt, plant="motor-stand", params=_two_link_stand(ax),
                                        rename=rename, attrs=attrs))
    return tuple(specs)


DATASETS: dict[str, DatasetSpec] = {
    "one_link_beam": DatasetSpec(
        "one_link_beam", "one-link-beam",
        "one-link flexible beam (thesis ch. 3, 6): random excitation for ARX, stepped sine for the FRF",
        (
            # 60 N m rms (30 % of the 200 N m limit) keeps the 6 N m Coulomb friction small
            # against the excitation, as in the thesis' experiments
            ExperimentSpec("noise_1", "random", {"duration": 60.0, "cutoff_hz": 20.0, "rms": 60.0}),
            ExperimentSpec("noise_2", "random", {"duration": 30.0, "cutoff_hz": 20.0, "rms": 60.0}),
            # the sine rides on 10 rad/s (the response's velocity amplitude is at most 6.5 rad/s at
            # the resonance), so the motor never reverses and its Coulomb friction is a constant
            # torque: the FRF is the linear plant's, not a friction describing function (without
            # the bias: 29 % / 18 deg errors at the anti-resonance, damping 0.047 for 0.03)
            ExperimentSpec("stepped_sine", "stepped_sine", {"f_min": 1.0, "f_max": 12.0, "periods": 10,
                                                            "settle_periods": 30, "amplitude": 60.0,
                                                            "velocity_bias": 10.0}),
        ),
    ),
    "two_link": DatasetSpec(
        "two_link", "two-link-flexible-joint",
        "two-link robot with a flexible first joint (thesis ch. 8): motor stands, noise at poses",
        (
            # motor 2 on its own stand too (thesis 8.3 step 1); the stand's inertia Im2 = 0.25 kg m^2
            # is an assumed value (the two-link plant has no Im2: A2 contains it), see _two_link_stand.
            # At the thesis' 100 Hz (issue 18): random torque rms 10 % of the limits (20 and 4.5 N m;
            # at the default 5 % the motors sit in Coulomb friction most of the time and the stiction
            # rule drops 91 % of the stand-1 rows) and 10 RK4 steps per sample (the simulator's stick
            # band 2 F h / I at one step per sample is 0.055 rad/s for motor 1: the motor locks from
            # there in one step, an acceleration no torque explains, Im1 -1 to -1.5 %). Before: Im1
            # +4.8 %, Cm1 -8.5 %, Ac -2.4 % with the template's Kalman-smoother derivatives.
            *_two_link_stands(rms_fraction=0.10, substeps=10),
            # the robot at 100 Hz likewise at [20, 4.5] N m rms, with 8 RK4 steps per sample
            *(ExperimentSpec(f"noise_pose{i}", "random", {"duration": 60.0, "pose": pose, "rms": [20.0, 4.5],
                                                         "substeps": 8})
              for i, pose in enumerate(([0.0, 0.0], [0.0, math.pi / 2], [0.0, -math.pi / 3]))),
            # the same procedure sampled at 400 Hz, the experiments as before issue 18 (their seeds
            # follow their position in this list): at 100 Hz eq. 8.4 and central differences limit
            # the regressor stages to 2-7 % (issue 5, regress)
            *_two_link_stands(400.0),
            # random torque rms 10 % of the limits (the default 5 % leaves the motors stuck in Coulomb
            # friction most of the time, which costs the link stage its information on Ac)
            *(ExperimentSpec(f"noise_pose{i}_400", "random", {"duration": 30.0, "fs": 400.0, "pose": pose,
                                                             "rms": [20.0, 4.5]}, attrs={"rate": 400})
              for i, pose in enumerate(([0.0, 0.0], [0.0, math.pi / 2], [0.0, -math.pi / 3]))),
        ),
    ),
    "kuka_ir161": DatasetSpec(
        "kuka_ir161", "kuka-ir161",
        "KUKA IR 161/60 axes 2-3 (thesis ch. 9): static loads, quasi-static steps, breakaway, noise",
        (
            ExperimentSpec("static_loads", "static", {}),
            ExperimentSpec("quasi_static_2", "quasi_static", {"excited": ["torque2"], "duration": 30.0}),
            # one direction per record, each from rest: after slipping, the stiff joint keeps an
            # elastic preload that would shift the breakaway torque of the other direction
            ExperimentSpec("breakaway_2_pos", "breakaway", {"excited": ["torque2"], "directions": [1]}),
            ExperimentSpec("breakaway_2_neg", "breakaway", {"excited": ["torque2"], "directions": [-1]}),
            ExperimentSpec("noise", "random", {"duration": 40.0}),
        ) + tuple(
            # single-axis motions at three poses for the rigid-body stage (thesis 9.4.1)
            ExperimentSpec(f"axis_pose{i}_{ax}", "random", {"duration": 8.0, "pose": list(pose), "excited": [ax]})
            for i, pose in enumerate([(math.pi / 4, -math.pi / 4), (math.pi / 3, -math.pi / 3),
                                      (math.pi / 2, -math.pi / 2)])
            for ax in ("torque2", "torque3")
        ),
    ),
    "scara_s600": DatasetSpec(
        "scara_s600", "scara-s600",
        "SCARA Adept Cobra S600 with flexible joints (Farah et al. 2021): low-speed axis motion, free vibration",
        (
            ExperimentSpec("const_vel_1", "constant_velocity", {"excited": ["torque1"], "duration": 30.0}),
            ExperimentSpec("const_vel_2", "constant_velocity", {"excited": ["torque2"], "duration": 30.0}),
            ExperimentSpec("free_pose0", "free", {"duration": 1.0, "pose": [math.pi / 2, 0.0]}),
            ExperimentSpec("noise", "random", {"duration": 10.0}),
        ) + tuple(
            # modal tests (Farah 2.4.3): motors held (rotor inertia raised to 1e6 kg m^2), links released
            # from an impact-like offset at three elbow angles
            ExperimentSpec(f"modal_q2_{deg}", "free",
                           {"duration": 1.0, "pose": [math.pi / 2, math.radians(deg)], "deflection": [0.002, -0.002]},
                           params={"Jm1": 1e6, "Jm2": 1e6}, attrs={"motors": "held"})
            for deg in (0, 45, 90)
        ) + (
            # a second random motion, held out of the identification (attrs role = validation): Farah
            # 2.4.2 validates the identified parameters on "a random trajectory" (torque error 1.4 / 3 N m)
            ExperimentSpec("noise_validation", "random", {"duration": 10.0}, attrs={"role": "validation"}),
        ),
    ),
}


def dataset_dir() -> Path:
    """The repository's ``datasets/`` folder."""
    return Path(__file__).resolve().parents[2] / "datasets"


def dataset_path(name: str) -> Path:
    """Path of an embedded dataset by name (``one_link_beam``...); the error lists the names."""
    if name not in DATASETS:
        raise NotFoundError(f"dataset_path: no dataset '{name}' (has: {', '.join(DATASETS)})")
    return dataset_dir() / f"{name}.h5"


def _built_with() -> dict[str, str]:
    """Provenance attributes of a simulated experiment: the library versions that computed it."""
    import numpy
    import scipy

    from flexid import __version__

    return {"flexid_version": __version__, "numpy_version": numpy.__version__, "scipy_version": scipy.__version__}


def _experiment(spec: ExperimentSpec, default_plant: str, seed: int) -> Experiment:
    plant = get_plant(spec.plant or default_plant, **spec.params)
    e = simulate_experiment(plant, spec.kind, seed=seed, name=spec.name, **spec.options)
    sigs = {}
    for s in e.signals.values():
        n = spec.rename.get(s.name, s.name)
        sigs[n] = Signal(n, s.values, s.units, s.quantity, s.axis, s.resolution, s.role)
    excited = tuple(spec.rename.get(x, x) for x in e.excited) if e.excited else None
    attrs = dict(e.attrs)
    attrs.update(spec.attrs)
    if spec.plant:
        attrs["plant"] = spec.plant
        for k, v in spec.params.items():
            attrs[f"plant_{k}"] = v
    attrs.update(_built_with())
    return Experiment(e.name, e.kind, sigs, e.sample_rate, e.pose, e.clamped, excited, e.notes, e.segments, attrs)


def build_dataset(name: str, *, folder: Path | None = None, progress: Callable[[str], None] | None = None) -> Path:
    """Simulate and write one dataset; returns its path."""
    spec = DATASETS.get(name)
    if spec is None:
        raise NotFoundError(f"build_dataset: no dataset '{name}' (has: {', '.join(DATASETS)})")
    plant = get_plant(spec.plant)
    exps = []
    for i, es in enumerate(spec.experiments):
        if progress:
            progress(f"{name}: {es.name}")
        exps.append(_experiment(es, spec.plant, spec.seed * 1000 + i))
    rec = Recording(exps, "synthetic", plant.name, spec.description, plant.nominal(), plant.truth())
    out = (folder or dataset_dir()) / f"{name}.h5"
    out.parent.mkdir(parents=True, exist_ok=True)
    write(rec, out)
    return out


def build_all(*, folder: Path | None = None, names: list[str] | None = None,
              progress: Callable[[str], None] | None = None) -> list[Path]:
    """Build every dataset (or ``names``)."""
    return [build_dataset(n, folder=folder, progress=progress) for n in (names or list(DATASETS))]


def list_datasets(folder: Path | None = None) -> list[dict[str, Any]]:
    """Name, plant, description, path, size and experiments of each embedded dataset."""
    out = []
    for n, spec in DATASETS.items():
        p = (folder or dataset_dir()) / f"{n}.h5"
        d: dict[str, Any] = {"name": n, "plant": spec.plant, "description": spec.description, "path": str(p),
                             "exists": p.exists()}
        if p.exists():
            rec = read(p)
            d["size_bytes"] = p.stat().st_size
            d["experiments"] = [{"name": e.name, "kind": e.kind, "n_samples": e.n_samples} for e in rec]
        out.append(d)
    return out
