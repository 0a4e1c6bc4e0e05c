"""The HDF5 contract: round trips and one broken file per validation rule."""

from __future__ import annotations

import os
import stat

import h5py
import numpy as np
import pytest

from flexid.data import (Experiment, Parameter, Recording, Segments, Signal, file_sha256, read, validate_file,
                         write)
from flexid.errors import DataFormatError, NotFoundError, ValidationError


def _rec() -> Recording:
    rng = np.random.default_rng(0)
    e1 = Experiment("noise_1", "random", [Signal("torque1", rng.normal(size=50), "N*m", "torque", 1, None, "input"),
                                          Signal("theta_m1", rng.normal(size=50), "rad", "angle", 1, 1e-5, "output")],
                    100.0, pose=(0.1, 0.2), clamped=("theta_m2",), excited=("torque1",), notes="n")
    e2 = Experiment("ss", "stepped_sine", [Signal("u", np.sin(np.arange(40.0)), "N*m"), Signal("y", np.ones(40), "rad")],
                    200.0, segments=Segments([1.0, 2.0], [0, 20], [20, 40], settle_periods=3))
    e3 = Experiment("loads", "static", [Signal("load", [1.0, 2.0, 3.0], "kg"), Signal("dq", [0.1, 0.2, 0.3], "rad")])
    e4 = Experiment("s1", "sine", [Signal("u", np.zeros(10), "V")], 50.0, attrs={"frequency": 2.5})
    return Recording([e1, e2, e3, e4], "synthetic", "two-link-flexible-joint", "a test",
                     {"Kj1": Parameter(1150.0, "N*m/rad")}, {"Kj1": Parameter(1223.0, "N*m/rad")})


def test_round_trip_every_object(tmp_path):
    rec = _rec()
    p = write(rec, tmp_path / "r.h5")
    back = read(p)
    assert back.source == "synthetic" and back.setup == "two-link-flexible-joint" and back.description == "a test"
    assert set(back.experiments) == set(rec.experiments)
    for e in rec:
        b = back[e.name]
        assert b.kind == e.kind and b.sample_rate == e.sample_rate and b.pose == e.pose
        assert b.clamped == e.clamped and b.excited == e.excited
        for s in e.signals.values():
            bs = b.signal(s.name)
            np.testing.assert_array_equal(bs.values, s.values)
            assert (bs.units, bs.quantity, bs.axis, bs.resolution, bs.role) == \
                (s.units, s.quantity, s.axis, s.resolution, s.role)
    seg = back["ss"].segments
    np.testing.assert_array_equal(seg.frequency, [1.0, 2.0])
    np.testing.assert_array_equal(seg.stop, [20, 40])
    assert seg.settle_periods == 3
    assert back["s1"].attrs["frequency"] == 2.5
    assert back.nominal["Kj1"] == Parameter(1150.0, "N*m/rad")
    assert back.truth["Kj1"].value == 1223.0
    assert back.sha256 == file_sha256(p)


def test_to_pandas_has_time_index_and_units():
    e = _rec()["noise_1"]
    df = e.to_pandas()
    assert list(df.columns) == ["torque1", "theta_m1"]
    assert df.index.name == "time_s" and df.index[1] == pytest.approx(0.01)
    assert df.attrs["units"] == {"torque1": "N*m", "theta_m1": "rad"}
    assert _rec()["loads"].to_pandas().index.name == "row"


def test_input_opened_read_only_and_unchanged(tmp_path):
    p = write(_rec(), tmp_path / "r.h5")
    os.chmod(p, stat.S_IRUSR)
    before = file_sha256(p)
    read(p)
    assert file_sha256(p) == before


def test_write_is_atomic_on_failure(tmp_path):
    bad = Recording([Experiment("x", "random", [Signal("u", [1.0, 2.0], "N*m")], 10.0)], "synthetic")
    object.__setattr__(bad["x"], "kind", "nonsense")  # break it after construction
    target = tmp_path / "out.h5"
    with pytest.raises(ValidationError, match="kind"):
        write(bad, target)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_write_refuses_to_overwrite_its_input(tmp_path):
    p = write(_rec(), tmp_path / "r.h5")
    rec = read(p)
    with pytest.raises(DataFormatError, match="inputs are never modified"):
        write(rec, p)


def test_unknown_experiment_and_signal_list_what_exists():
    rec = _rec()
    with pytest.raises(NotFoundError, match=r"no experiment 'nope' \(has: noise_1, ss, loads, s1\)"):
        rec.experiment("nope")
    with pytest.raises(NotFoundError, match=r"experiment 'noise_1' has no signal 'x' \(has: torque1, theta_m1\)"):
        rec["noise_1"].signal("x")


def test_select_by_kind_and_attrs():
    rec = _rec()
    assert [e.name for e in rec.select(kind="random")] == ["noise_1"]
    assert [e.name for e in rec.select(kind=["sine", "static"])] == ["loads", "s1"]
    assert [e.name for e in rec.select(pose=[0.1, 0.2])] == ["noise_1"]
    assert [e.name for e in rec.select(frequency=2.5)] == ["s1"]


# ------------------------------------------------------------------ broken files, one per rule
def _good_file(path):
    write(_rec(), path)
    return path


def _mutate(path, fn):
    with h5py.File(path, "r+") as f:
        fn(f)


@pytest.mark.parametrize("mutation, message", [
    (lambda f: f.attrs.__delitem__("flexid_format"), r"root attribute 'flexid_format' is missing"),
    (lambda f: f.attrs.__setitem__("flexid_format", 2), r"flexid_format 2 is not supported"),
    (lambda f: f.attrs.__setitem__("flexid_format", "one"), r"'flexid_format' must be an integer, got 'one'"),
    (lambda f: f.attrs.__delitem__("source"), r"root attribute 'source' is required"),
    (lambda f: f.attrs.__setitem__("source", "guessed"), r"'source' must be one of .* got 'guessed'"),
    (lambda f: f["experiments/noise_1"].attrs.__delitem__("kind"), r"experiment 'noise_1': attribute 'kind' is required"),
    (lambda f: f["experiments/noise_1"].attrs.__setitem__("kind", "wiggle"), r"experiment 'noise_1': attribute 'kind' must be one of .*got 'wiggle'"),
    (lambda f: f["experiments/noise_1"].attrs.__delitem__("sample_rate"), r"experiment 'noise_1': attribute 'sample_rate' \[Hz\] is required"),
    (lambda f: f["experiments/noise_1"].attrs.__setitem__("sample_rate", -5.0), r"'sample_rate' must be a finite number > 0 Hz, got -5.0"),
    (lambda f: f["experiments/noise_1"].attrs.__setitem__("sample_rate", 0.0), r"'sample_rate' must be a finite number > 0 Hz, got 0.0"),
    (lambda f: f["experiments/noise_1/theta_m1"].attrs.__delitem__("units"), r"experiment 'noise_1': signal 'theta_m1': attribute 'units' is required"),
    (lambda f: f["experiments/noise_1/theta_m1"].attrs.__setitem__("units", ""), r"signal 'theta_m1': attribute 'units' is required"),
    (lambda f: (f["experiments/noise_1"].__delitem__("theta_m1"), f["experiments/noise_1"].create_dataset("theta_m1", data=np.ones(49)).attrs.__setitem__("units", "rad")),
     r"experiment 'noise_1': all signals must have the same length; 'torque1' has 50 samples, 'theta_m1' has 49"),
    (lambda f: f["experiments/noise_1/theta_m1"].__setitem__(3, np.nan), r"signal 'theta_m1': values must be finite, got nan at sample 3"),
    (lambda f: f["experiments/noise_1/theta_m1"].__setitem__(7, np.inf), r"values must be finite, got inf at sample 7"),
    (lambda f: f["experiments/ss"].__delitem__("segments"), r"experiment 'ss': kind 'stepped_sine' needs a segments/ table"),
    (lambda f: f["experiments/ss/segments"].__delitem__("stop"), r"experiment 'ss': segments/ lacks dataset\(s\) stop"),
    (lambda f: f["experiments/ss/segments/stop"].__setitem__(1, 41), r"segments: row 1 \[start=20, stop=41\) must satisfy 0 <= start < stop <= 40"),
    (lambda f: f["experiments/ss/segments/start"].__setitem__(1, 15), r"segments: rows 0 \[0, 20\) and 1 \[15, 40\) overlap"),
    (lambda f: f["experiments/ss/segments/frequency"].__setitem__(0, -1.0), r"segments: frequency must be finite and > 0 Hz, got -1.0 in row 0"),
    (lambda f: f["experiments/s1"].attrs.__delitem__("frequency"), r"experiment 's1': kind 'sine' needs attribute 'frequency' > 0 Hz"),
    (lambda f: f["experiments/noise_1/theta_m1"].attrs.__setitem__("role", "both"), r"attribute 'role' must be one of"),
    (lambda f: f["experiments/noise_1"].attrs.__setitem__("excited", ["torque9"]), r"attribute 'excited' names signal\(s\) \['torque9'\]"),
    (lambda f: f["truth/Kj1"].attrs.__delitem__("units"), r"/truth/Kj1: attribute 'units' is required"),
    (lambda f: f.attrs.__setitem__("source", "recorded"), r"/truth is only allowed in synthetic recordings"),
    (lambda f: f.__delitem__("experiments"), r"group /experiments is missing"),
    (lambda f: f["experiments/noise_1"].create_dataset("two_d", data=np.ones((50, 2))), r"signal 'two_d': must be a 1-D dataset, got shape \(50, 2\)"),
])
def test_each_rule_is_checked_and_named(tmp_path, mutation, message):
    p = _good_file(tmp_path / "r.h5")
    _mutate(p, mutation)
    with pytest.raises(DataFormatError, match=message) as ei:
        read(p)
    assert str(p) in str(ei.value)  # every message names the file


def test_not_hdf5_and_missing_and_result_file(tmp_path):
    t = tmp_path / "x.h5"
    t.write_text("hello")
    with pytest.raises(DataFormatError, match="not an HDF5 file"):
        read(t)
    with pytest.raises(NotFoundError, match="no such file"):
        read(tmp_path / "missing.h5")
    r = tmp_path / "res.h5"
    with h5py.File(r, "w") as f:
        f.attrs["flexid_format"] = 1
        f.attrs["content"] = "result"
    with pytest.raises(DataFormatError, match="is a result file"):
        validate_file(r)


def test_in_memory_rules():
    with pytest.raises(ValidationError, match="name 'bad name' must match"):
        Experiment("bad name", "random", [Signal("u", [1.0], "N*m")], 1.0).validate()
    with pytest.raises(ValidationError, match="must hold integer sample indices"):
        Segments([1.0], [0.5], [3])
    with pytest.raises(ValidationError, match="only allowed for kind 'stepped_sine'"):
        Experiment("a", "random", [Signal("u", [1.0, 2.0], "N*m")], 1.0, segments=Segments([1.0], [0], [2])).validate()
    with pytest.raises(ValidationError, match="signals are empty"):
        Experiment("a", "random", [Signal("u", [], "N*m")], 1.0).validate()


def test_every_embedded_dataset_validates():
    from flexid.simulate.datasets import DATASETS, dataset_path

    for name in DATASETS:
        p = dataset_path(name)
        assert p.exists(), f"{p} missing: run `flexid datasets build`"
        assert p.stat().st_size < 5e6
        rec = validate_file(p)
        assert rec.source == "synthetic" and len(rec) >= 1 and rec.truth
