"""Provenance: a result's ``inputs`` are the same whether a pipeline runs from the library,
the CLI or a batch step (issue 14: filled one way, by :func:`flexid.results.provenance`).

The known truth is the input file's path, its SHA-256 computed here with hashlib, and the
experiment names the test passes; the fitted numbers are not what is checked.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import signal as ss
from typer.testing import CliRunner

from cli.main import app
from flexid.batch.steps import StepInput, run_step
from flexid.data import Experiment, Recording, Segments, Signal, read, write
from flexid.results import InputRef, Result, load_result, provenance

FS = 200.0
RES = {"theta": 2 * math.pi / 2**20}


def _sha(p: Path) -> str:
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def _lti_recording(path: Path) -> Path:
    """A lightly damped 2nd-order plant (5 Hz, zeta 0.05), torque [N*m] -> angle [rad], with an
    offset and noise on both signals: one random record and one stepped sine."""
    rng = np.random.default_rng(14)
    w = 2 * np.pi * 5.0
    p = np.exp((-0.05 * w + 1j * w * math.sqrt(1 - 0.05**2)) / FS)
    den = np.real(np.poly([p, np.conj(p)]))
    num = [0.0, 0.01, 0.005]
    u = rng.standard_normal(3000)
    y = ss.lfilter(num, den, u) + 0.02 + 1e-4 * rng.standard_normal(u.size)
    noise = Experiment("noise_1", "random", [Signal("torque", u + 1e-3 * rng.standard_normal(u.size), "N*m"),
                                             Signal("y", y, "rad")], FS)
    freqs = np.geomspace(2.0, 30.0, 6)
    lengths = (2.0 * FS + 10 * FS / freqs).astype(int)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    us = np.concatenate([np.sin(2 * np.pi * f * np.arange(n) / FS) for f, n in zip(freqs, lengths)])
    ys = ss.lfilter(num, den, us) + 1e-4 * rng.standard_normal(us.size)
    sweep = Experiment("sweep", "stepped_sine", [Signal("torque", us, "N*m"), Signal("y", ys, "rad")], FS,
                       segments=Segments(freqs, starts, starts + lengths))
    write(Recording([noise, sweep]), path)
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    # the friction and spring records come from the plants' simulators, like the CLI tests
    # of those commands: they only have to be fittable here
    from flexid.plants import get_plant
    from flexid.simulate import simulate_experiment

    d = tmp_path_factory.mktemp("prov")
    quiet = {"resolution": RES, "noise": {}}
    plan = {"motor.h5": ("motor-stand", [("rundown", "rd0", {"seed": 0, "velocity": 5.0, **quiet}),
                                         ("rundown", "rd1", {"seed": 1, "velocity": -4.0, **quiet}),
                                         ("breakaway", "ba", {"seed": 3, **quiet}),
                                         ("constant_velocity", "cv", {"seed": 4, "resolution": RES})]),
            "kuka.h5": ("kuka-ir161", [("static", "st", {"seed": 1}),
                                       ("quasi_static", "qs2", {"seed": 1, "excited": ["torque2"], "duration": 6.0})])}
    for fname, (plant, kinds) in plan.items():
        p = get_plant(plant)
        exps = [simulate_experiment(p, kind, name=name, **kw) for kind, name, kw in kinds]
        write(Recording(exps, "synthetic", p.name, None, p.nominal(), p.truth()), d / fname)
    _lti_recording(d / "lti.h5")
    return d


def _known(rec) -> dict:
    from flexid.plants import get_plant

    p = get_plant(rec.setup).params
    kn = {f.name: float(getattr(p, f.name)) for f in dataclasses.fields(p) if isinstance(getattr(p, f.name), (int, float))}
    return kn | {n: v.value for n, v in rec.nominal.items()}


def _lib_rundown(rec):
    from flexid.identify.friction import fit_rundown
    return fit_rundown([rec["rd0"], rec["rd1"]], inertia=1.936)


def _lib_breakaway(rec):
    from flexid.identify.friction import fit_breakaway
    return fit_breakaway([rec["ba"]])


def _lib_map(rec):
    from flexid.identify.friction import fit_friction_map
    return fit_friction_map([rec["cv"]])


def _lib_static(rec):
    from flexid.identify.springs import fit_static_springs
    return fit_static_springs(rec["st"])


def _lib_quasi_static(rec):
    from flexid.identify.springs import fit_quasi_static_springs
    return fit_quasi_static_springs([rec["qs2"]], known=_known(rec))


def _lib_arx(rec):
    from flexid.identify.arx import fit_arx
    return fit_arx(["noise_1"], recording=rec, input="torque", output="y", na=2, nb=2)


def _lib_ss(rec):
    from flexid.identify.subspace import fit_subspace
    return fit_subspace(["noise_1"], recording=rec, input=["torque"], output=["y"], order=2)


def _lib_frf(rec):
    from flexid.identify.stepped_sine import measure_frf
    return measure_frf([rec["sweep"]], input="torque", output="y")


# (id, file, experiments, library call, CLI arguments after the file, batch step and options)
CASES = [
    ("friction.rundown", "motor.h5", ["rd0", "rd1"], _lib_rundown,
     ["friction", "rundown", "{f}", "-e", "rd0", "-e", "rd1", "--inertia", "1.936"], ("friction.rundown", {"inertia": 1.936})),
    ("friction.breakaway", "motor.h5", ["ba"], _lib_breakaway,
     ["friction", "breakaway", "{f}", "-e", "ba"], ("friction.breakaway", {})),
    ("friction.map", "motor.h5", ["cv"], _lib_map, ["friction", "map", "{f}", "-e", "cv"], ("friction.map", {})),
    ("spring.static", "kuka.h5", ["st"], _lib_static, ["spring", "static", "{f}", "-e", "st"], ("spring.static", {})),
    ("spring.quasi_static", "kuka.h5", ["qs2"], _lib_quasi_static,
     ["spring", "quasi-static", "{f}", "-e", "qs2"], ("spring.quasi_static", {})),
    ("arx", "lti.h5", ["noise_1"], _lib_arx,
     ["arx", "{f}", "-e", "noise_1", "-u", "torque", "-y", "y", "--na", "2", "--nb", "2"],
     ("arx", {"input": "torque", "output": "y", "na": 2, "nb": 2})),
    ("ss", "lti.h5", ["noise_1"], _lib_ss, ["ss", "{f}", "-e", "noise_1", "-u", "torque", "-y", "y", "--order", "2"],
     ("ss", {"input": ["torque"], "output": ["y"], "order": 2})),
    ("frf", "lti.h5", ["sweep"], _lib_frf, ["frf", "{f}", "-e", "sweep", "-u", "torque", "-y", "y"],
     ("frf", {"input": "torque", "output": "y"})),
]


def _cli_inputs(args: list[str]) -> list[tuple]:
    r = CliRunner().invoke(app, args + ["--json"])
    assert r.exit_code == 0, r.stderr
    return [(i["path"], i["sha256"], i["experiment"]) for i in json.loads(r.stdout)["inputs"]]


def _refs(res) -> list[tuple]:
    return [(i.path, i.sha256, i.experiment) for i in res.inputs]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_cli_and_batch_step_record_the_file_and_experiments(files, case):
    _, fname, names, _, cli, (run, options) = case
    f = str(files / fname)
    want = [(f, _sha(files / fname), n) for n in names]
    assert _cli_inputs([a.format(f=f) for a in cli]) == want
    assert _refs(run_step(run, StepInput(f, tuple(names)), options)) == want


@pytest.mark.parametrize("case", CASES,
                         ids=[c[0] for c in CASES])
def test_library_records_the_same_provenance(files, case):
    _, fname, names, lib, _, _ = case
    f = str(files / fname)
    assert _refs(lib(read(f))) == [(f, _sha(files / fname), n) for n in names]


@pytest.mark.slow
def test_regression_same_provenance_in_library_cli_and_batch(tmp_path):
    from flexid.identify.regression import run_job
    from flexid.identify.regression.templates import template
    from flexid.simulate.datasets import dataset_path

    f = str(dataset_path("two_link"))
    rec = read(f)
    lib = _refs(run_job(template("two-link-flexible-joint", rec), rec))
    job = tmp_path / "j.toml"
    r = CliRunner().invoke(app, ["regress", "--template", "two-link-flexible-joint", "--data", f, "-o", str(job)])
    assert r.exit_code == 0, r.stderr
    cli = _cli_inputs(["regress", str(job)])
    batch = _refs(run_step("regress", StepInput(f), {"template": "two-link-flexible-joint"}))
    sha = _sha(Path(f))
    assert lib and all(p == f and s == sha and e in rec.experiments for p, s, e in lib)
    assert cli == lib and batch == lib


def test_results_read_from_files_record_their_inputs_then_the_file(files, tmp_path):
    """spring compare: library, CLI and batch (which loads earlier results from their files)."""
    f = str(files / "kuka.h5")
    rec = read(f)
    a, b = str(tmp_path / "a.h5"), str(tmp_path / "b.h5")
    _lib_static(rec).save(a)
    _lib_quasi_static(rec).save(b)
    sha = _sha(Path(f))
    want = [(f, sha, "st"), (a, _sha(Path(a)), None), (f, sha, "qs2"), (b, _sha(Path(b)), None)]
    from flexid.identify.springs import compare_springs

    assert _refs(compare_springs([Result.load(a), Result.load(b)])) == want
    assert _cli_inputs(["spring", "compare", a, b]) == want
    batch = run_step("spring.compare", StepInput(f, (), {"a": load_result(a), "b": load_result(b)}), {})
    assert _refs(batch) == want
    # in memory, a result stands for the data it was computed from
    assert _refs(compare_springs([_lib_static(rec), _lib_quasi_static(rec)])) == [(f, sha, "st"), (f, sha, "qs2")]


def test_circle_points_file_is_the_provenance(files, tmp_path):
    from flexid.identify.geometry import CircleMeasurements, fit_circles

    t = np.linspace(0, 1.5, 25)
    rng = np.random.default_rng(3)
    c1 = np.column_stack([0.6 * np.cos(t), 0.6 * np.sin(t), np.zeros_like(t)]) + 1e-5 * rng.standard_normal((25, 3))
    c2 = np.column_stack([0.3 + 0.25 * np.cos(t), 0.25 * np.sin(t), np.zeros_like(t)]) + 1e-5 * rng.standard_normal((25, 3))
    pts = tmp_path / "points.json"
    pts.write_text(json.dumps({"points_q1": c1.tolist(), "points_q2": c2.tolist()}))
    want = [(str(pts), _sha(pts), None)]
    assert _refs(fit_circles(CircleMeasurements.load(pts))) == want
    assert _cli_inputs(["geometry", "circles", str(pts)]) == want
    assert fit_circles(CircleMeasurements.from_dict(json.loads(pts.read_text()))).inputs == ()


def _coast(name: str, v0: float, rng) -> Experiment:
    """A run-down: torque switched off at 0.5 s, J w' = -C w - F sign(w) to rest (J 2, C 1.4, F 5.3)."""
    J, C, F, n, fs = 2.0, 1.4, 5.3, 4000, 1000.0
    t = np.arange(n) / fs
    s = np.sign(v0)
    tau = np.clip(t - 0.5, 0, None)
    w = s * np.clip((abs(v0) + F / C) * np.exp(-C * tau / J) - F / C, 0, None)
    q = np.round(np.cumsum(w) / fs / RES["theta"]) * RES["theta"]
    T = np.where(t < 0.5, s * (C * abs(v0) + F), 0.0) + 0.01 * rng.standard_normal(n) + 0.02
    return Experiment(name, "rundown", [Signal("torque", T, "N*m", "torque", 1, None, "input"),
                                        Signal("theta", q, "rad", "angle", 1, RES["theta"], "output")], fs)


def test_in_memory_experiments_have_memory_provenance():
    from flexid.identify.friction import fit_rundown

    rng = np.random.default_rng(7)
    exps = [_coast("up", 4.0, rng), _coast("down", -3.0, rng)]
    res = fit_rundown(exps, inertia=2.0)
    assert res.inputs == (InputRef("<memory>", None, "up"), InputRef("<memory>", None, "down"))
    assert res["Cm1"] == pytest.approx(1.4, rel=0.05)  # the coast it was given
    e = Experiment.from_arrays({"u": rng.standard_normal(50)}, units={"u": "N*m"}, sample_rate=100.0, name="arr")
    assert provenance([e]) == (InputRef("<memory>", None, "arr"),)
    # names in an in-memory recording: the recording's (absent) file, as input_ref gives it
    assert provenance(["up"], Recording(exps)) == (InputRef("<memory>", None, "up"),)
    # a slice is new data: it does not carry the file it was cut from
    rec_like = exps[0].slice(0, 100)
    assert provenance(rec_like) == (InputRef("<memory>", None, "up"),)


def test_tf_fit_and_compare_record_the_data_then_the_result_files(files, tmp_path):
    """flexid tf-fit and compare: the FRF's (and the model's) data, then each result file,
    the same from the library (results loaded from files) and the CLI."""
    from flexid.identify.stepped_sine import compare_model_frf, fit_frf

    f = str(files / "lti.h5")
    rec = read(f)
    sha = _sha(Path(f))
    frf_file, arx_file = str(tmp_path / "frf.h5"), str(tmp_path / "arx.h5")
    _lib_frf(rec).save(frf_file)
    _lib_arx(rec).save(arx_file)
    frf_ref = (frf_file, _sha(Path(frf_file)), None)
    want_fit = [(f, sha, "sweep"), frf_ref]
    assert _refs(fit_frf(Result.load(frf_file), na=2, nb=2)) == want_fit
    assert _cli_inputs(["tf-fit", frf_file, "--na", "2", "--nb", "2"]) == want_fit
    want_cmp = [(f, sha, "noise_1"), (arx_file, _sha(Path(arx_file)), None), (f, sha, "sweep"), frf_ref]
    assert _refs(compare_model_frf(Result.load(arx_file), Result.load(frf_file))) == want_cmp
    assert _cli_inputs(["compare", arx_file, "--frf", frf_file]) == want_cmp
    # in memory, results stand for the data they were computed from
    assert _refs(compare_model_frf(_lib_arx(rec), _lib_frf(rec))) == [(f, sha, "noise_1"), (f, sha, "sweep")]


def test_validating_on_the_record_the_model_was_fitted_on_lists_it_once(files):
    # validate_model adds the validation record to the model's inputs; the same file and
    # experiment is one input, listed once (it was listed twice)
    from flexid.identify.arx import fit_arx
    from flexid.validate.model import validate_model

    f = str(files / "lti.h5")
    rec = read(f)
    model = fit_arx(["noise_1"], recording=rec, input="torque", output="y", na=2, nb=2)
    assert _refs(model) == [(f, _sha(files / "lti.h5"), "noise_1")]
    v = validate_model(model, rec.experiments["noise_1"], recording=rec)
    assert _refs(v) == [(f, _sha(files / "lti.h5"), "noise_1")]
