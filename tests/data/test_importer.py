"""`flexid import` of MATLAB files and awkward text (issue 16.3, issue 15.9).

Every file is written by a small generator in the test (a drive with a noisy measured
torque, an offset, an angle quantised in degrees, moving both ways); the imported
values are compared with the generator's arrays, not with the importer's own output.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import scipy.io
from typer.testing import CliRunner

from cli.main import app
from flexid.data import ColumnMap, import_files, parse_column_map, parse_rows, read, read_mat, read_table
from flexid.errors import DataFormatError, FlexidWarning, NotFoundError, OptionError

runner = CliRunner()
FS = 1000.0


def _drive(n: int = 400, seed: int = 3) -> dict[str, np.ndarray]:
    """A drive going forward then back: time [s], torque [N m] with noise and an offset,
    angle quantised to 0.1 degree [deg], current [A] with noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    tau = 0.03 * np.sign(np.sin(2 * np.pi * 2.5 * t)) + 0.004 + 1e-3 * rng.standard_normal(n)
    ang = np.round(np.cumsum(np.cumsum(tau - 0.004)) * 50.0 / 0.1) * 0.1
    cur = tau / 0.0458 + 0.02 * rng.standard_normal(n)
    return {"t": t, "tau": tau, "deg": ang, "cur": cur}


def _matrix(d: dict[str, np.ndarray]) -> np.ndarray:
    return np.column_stack([d["t"], d["tau"], d["deg"], d["cur"]])  # MATLAB shape (n, 4)


def _write_v73(path, variables: dict[str, np.ndarray]) -> None:
    """A MATLAB v7.3 file as MATLAB writes it: HDF5 after a 512-byte header, arrays column-major
    (h5py sees the transpose), a MATLAB_class attribute on every variable."""
    with h5py.File(path, "w", userblock_size=512) as f:
        for k, v in variables.items():
            ds = f.create_dataset(k, data=np.asarray(v, float).T)
            ds.attrs["MATLAB_class"] = np.bytes_("double")
        f.create_dataset("label", data=np.frombuffer("abc".encode("utf-16-le"), np.uint16).reshape(3, 1))
        f["label"].attrs["MATLAB_class"] = np.bytes_("char")
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Thu Dec 17 07:00:00 2026 HDF5 schema 1.00 .")


MAPS = ["tau=data[:,1]:N*m:role=input:quantity=torque", "theta=data[:,2]:rad:pi/180:role=output:quantity=angle",
        "data[:,3]=current:A"]


@pytest.mark.parametrize("version", ["v5", "v7.3"])
def test_mat_columns_units_and_scalars_match_the_generator(tmp_path, version):
    d = _drive()
    path = tmp_path / f"run_{version.replace('.', '')}.mat"
    if version == "v5":
        scipy.io.savemat(path, {"data": _matrix(d), "J": 1.2e-4, "tag": "rig 2"})
    else:
        _write_v73(path, {"data": _matrix(d), "J": np.array([[1.2e-4]])})
    rec = import_files([path], columns=[parse_column_map(m) for m in MAPS], kind="step", time_column="data[:,0]")
    e = rec[path.stem]
    assert e.kind == "step" and e.sample_rate == pytest.approx(FS, rel=1e-9)
    np.testing.assert_allclose(e["tau"], d["tau"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(e["theta"], d["deg"] * np.pi / 180, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(e["current"], d["cur"], rtol=0, atol=1e-15)
    assert e.signal("tau").role == "input" and e.signal("tau").quantity == "torque"
    assert e.signal("theta").role == "output" and e.signal("theta").units == "rad"
    assert e.attrs["mat.J"] == pytest.approx(1.2e-4, rel=1e-15)
    assert "mat.tag" not in e.attrs  # strings are not scalars


def test_v73_is_transposed_back_to_matlab_order(tmp_path):
    path = tmp_path / "m.mat"
    a = np.arange(12.0).reshape(3, 4)  # MATLAB: 3 rows, 4 columns
    _write_v73(path, {"a": a, "v": np.arange(5.0).reshape(5, 1)})
    got = read_mat(path)
    assert got["a"].shape == (3, 4) and np.array_equal(got["a"], a)
    assert got["v"].shape == (5, 1) and "label" not in got


def test_text_quoting_trailing_separator_comments_and_tabs(tmp_path):
    d = _drive(300, seed=5)
    sb = tmp_path / "sb.csv"  # the Silverbox header: quoted names and a trailing comma on every line
    sb.write_text('"V1","V2",\n' + "".join(f"{a:.9g},{b:.9g},\n" for a, b in zip(d["tau"], d["cur"])))
    cols, data = read_table(sb)
    assert cols == ["V1", "V2"] and data.shape == (300, 2)
    np.testing.assert_allclose(data[:, 0], d["tau"], rtol=1e-8)
    tab = tmp_path / "ruler.txt"  # two '#' header lines, a comment inside the data, CRLF line ends
    lines = [f"{a:.3f}\t{int(b)}\t{c:.9g}" for a, b, c in zip(d["t"], np.arange(300), d["deg"])]
    lines.insert(100, "# operator paused here")
    tab.write_bytes(("#RIG TEST\r\n#t\tn\t$\\theta$\r\n" + "\r\n".join(lines) + "\r\n").encode())
    cols, data = read_table(tab)
    assert cols == ["t", "n", "theta"] and data.shape == (300, 3)
    np.testing.assert_allclose(data[:, 2], d["deg"], rtol=1e-8, atol=1e-12)
    ws = tmp_path / "ws.dat"
    ws.write_text("".join(f"  {a:.6f}   {b:.9g}  \n" for a, b in zip(d["t"], d["tau"])))
    cols, data = read_table(ws)
    assert cols == ["0", "1"]
    np.testing.assert_allclose(data[:, 1], d["tau"], rtol=1e-8)


def test_row_range_quantity_role_and_sample_rate_from_the_kept_rows(tmp_path):
    d = _drive(200)
    t = d["t"].copy()
    t[:10] = np.arange(10) * 0.01  # a slower start the row range cuts away
    src = tmp_path / "r.csv"
    src.write_text("t,tau,deg\n" + "".join(f"{a:.6f},{b:.9g},{c:.9g}\n" for a, b, c in zip(t, d["tau"], d["deg"])))
    maps = [parse_column_map("tau=torque:N*m:role=input:quantity=torque"), parse_column_map("deg=theta:deg")]
    with pytest.raises(DataFormatError, match="not uniform"):
        import_files([src], columns=maps, kind="step", time_column="t")
    rec = import_files([src], columns=maps, kind="step", time_column="t", rows=(10, 150))
    e = rec["r"]
    assert e.n_samples == 140 and e.sample_rate == pytest.approx(FS)
    np.testing.assert_allclose(e["torque"], d["tau"][10:150], rtol=1e-8)
    assert e.signal("torque").quantity == "torque" and e.signal("torque").role == "input"
    assert "data rows 10:150" in e.notes


def test_files_with_different_columns_in_one_call(tmp_path):
    d = _drive(120)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("u,y,acc\n" + "".join(f"{x:.9g},{y:.9g},{z:.9g}\n" for x, y, z in zip(d["tau"], d["deg"], d["cur"])))
    b.write_text("u,y\n" + "".join(f"{x:.9g},{y:.9g}\n" for x, y in zip(d["tau"][::-1], d["deg"][::-1])))
    maps = [ColumnMap("u", "u", "N*m", role="input"), ColumnMap("y", "y", "deg"), ColumnMap("acc", "acc", "m/s^2")]
    rec = import_files([a, b], columns=maps, kind="random", sample_rate=FS)
    assert list(rec["a"].signals) == ["u", "y", "acc"] and list(rec["b"].signals) == ["u", "y"]
    np.testing.assert_allclose(rec["b"]["u"], d["tau"][::-1], rtol=1e-8)
    with pytest.raises(NotFoundError, match=r"a.csv: no column 'accel' \(has: u, y, acc"):
        import_files([a, b], columns=[*maps, ColumnMap("accel", "accel")], kind="random", sample_rate=FS)


def test_no_kind_warns_and_stores_random(tmp_path):
    src = tmp_path / "s.csv"
    src.write_text("u\n1\n2\n3\n")
    with pytest.warns(FlexidWarning, match=r"no --kind given; the experiments are stored as kind 'random'"):
        rec = import_files([src], columns=[ColumnMap("u", "u")], sample_rate=10.0)
    assert rec["s"].kind == "random"


@pytest.mark.parametrize("spec,match", [
    ("u=u:N*m:rol=input", "unknown field 'rol'"),
    ("u=u:N*m:role=sensor", "role must be one of input, output; got 'sensor'"),
    ("u=u:N*m:quantity=to rque", "quantity 'to rque' must match"),
    ("u=u:N*m:units=V", "field 'units' given twice"),
    ("u=u:N*m:1:0:7", "too many ':' fields"),
    ("data[:,2]", r"name the signal of a matrix column \(data\[:,2\]=SIGNAL"),
])
def test_bad_maps(spec, match):
    with pytest.raises(OptionError, match=match):
        parse_column_map(spec)


def test_bad_rows():
    assert parse_rows("5:") == (5, None) and parse_rows(":7") == (0, 7)
    with pytest.raises(OptionError, match=r"--rows must be START:STOP"):
        parse_rows("5-7")
    with pytest.raises(OptionError, match=r"--rows '7:5': need 0 <= START < STOP"):
        parse_rows("7:5")


def test_bad_files(tmp_path):
    d = _drive(50)
    m = tmp_path / "m.mat"
    scipy.io.savemat(m, {"data": _matrix(d)})
    cm = lambda s: [parse_column_map(s)]  # noqa: E731
    with pytest.raises(OptionError, match=r"variable 'data' has 4 columns \(0-based index 0..3\), got 4"):
        import_files([m], columns=cm("x=data[:,4]:rad"), kind="step", sample_rate=FS)
    with pytest.raises(OptionError, match=r"variable 'data' is a 50x4 matrix; choose a column with data\[:,k\]"):
        import_files([m], columns=cm("data=x"), kind="step", sample_rate=FS)
    with pytest.raises(NotFoundError, match=r"no numeric variable 'dat' \(has: data \(50x4\)\)"):
        import_files([m], columns=cm("x=dat[:,1]"), kind="step", sample_rate=FS)
    with pytest.raises(OptionError, match=r"--rows 10:60 is outside .*m.mat's 50 data rows"):
        import_files([m], columns=cm("x=data[:,1]"), kind="step", sample_rate=FS, rows=(10, 60))
    fake = tmp_path / "fake.mat"
    fake.write_bytes(b"\x00\x01not matlab at all" * 20)
    with pytest.raises(DataFormatError, match=r"fake.mat: not a MATLAB .mat file scipy can read"):
        read_mat(fake)
    bad = tmp_path / "bad.csv"
    bad.write_text("u,y\n1,2\n3,x\n5,6\n")
    with pytest.raises(DataFormatError, match=r"bad.csv: column 'y' data row 1 \(0-based\) is empty or not a number"):
        read_table(bad)
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("u,y\n1,2\n3,4,5\n")
    with pytest.raises(DataFormatError, match=r"ragged.csv: cannot parse numeric data"):
        read_table(ragged)
    binary = tmp_path / "b.txt"
    binary.write_bytes(b"\xff\xfe\x00\x81" * 10)
    with pytest.raises(DataFormatError, match=r"b.txt: not a text file"):
        read_table(binary)
    with pytest.raises(OptionError, match=r"--inputs names signal\(s\) \['tau'\] that no --map creates"):
        import_files([m], columns=cm("x=data[:,1]"), kind="step", sample_rate=FS, inputs=["tau"])


def test_cli_imports_a_mat_file_and_refuses_bad_input_with_exit_2(tmp_path):
    d = _drive(80)
    m = tmp_path / "m.mat"
    scipy.io.savemat(m, {"data": _matrix(d), "B": 7.03e-5})
    out = tmp_path / "m.h5"
    r = runner.invoke(app, ["import", str(m), "-o", str(out), "--kind", "step", "--time-column", "data[:,0]",
                            "--map", "theta=data[:,2]:rad:pi/180", "--map", "tau=data[:,1]:N*m", "--inputs", "tau"])
    assert r.exit_code == 0, r.output
    e = read(out)["m"]
    np.testing.assert_allclose(e["theta"], d["deg"] * np.pi / 180, rtol=1e-14)
    assert e.signal("tau").role == "input" and e.signal("theta").role == "output"
    assert float(e.attrs["mat.B"]) == pytest.approx(7.03e-5)
    r = runner.invoke(app, ["import", str(m), "-o", str(tmp_path / "x.h5"), "--sample-rate", "1000",
                            "--map", "theta=data[:,2]:rad"])
    assert r.exit_code == 0 and "flexid: warning: import: no --kind given" in r.stderr
    for args, msg in [(["--kind", "step", "--sample-rate", "1000", "--map", "t=data[:,9]"], "has 4 columns"),
                      (["--kind", "step", "--sample-rate", "1000", "--map", "t=data[:,1]", "--rows", "9"],
                       "--rows must be START:STOP"),
                      (["--kind", "step", "--sample-rate", "1000", "--map", "t=data[:,1]:1:role=in"],
                       "role must be one of")]:
        r = runner.invoke(app, ["import", str(m), "-o", str(tmp_path / "y.h5"), *args])
        assert r.exit_code == 2 and msg in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.output
    assert not (tmp_path / "y.h5").exists()
