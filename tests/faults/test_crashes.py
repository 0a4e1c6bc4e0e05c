"""Issue 22, crashes / silent garbage / code from data: every case is one line on stderr, exit 2.

Each CLI case checks: exit code 2, exactly one line on stderr naming the file or option,
no traceback, no file left behind, every input byte-identical (SHA-256) afterwards.
Data come from small generators here (never from datasets/ in place).
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.signal as ss
from typer.testing import CliRunner

from cli.main import app
from flexid.data import Experiment, Recording, Segments, Signal, read, write
from flexid.errors import ConfigError, DataFormatError, FlexidWarning, OptionError, ValidationError

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()


# ----------------------------------------------------------------------------- generators
def _random_exp(name: str = "noise", n: int = 1500, fs: float = 100.0, seed: int = 0, y=None) -> Experiment:
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    if y is None:
        y = ss.lfilter([0.0, 0.5, 0.2], [1.0, -1.2, 0.5], u) + 0.01 * rng.standard_normal(n)
    return Experiment(name, "random", [Signal("u", u, "N*m", role="input"), Signal("y", y, "rad", role="output")], fs)


def _stepped_exp(fs: float = 200.0) -> Experiment:
    freqs = np.array([1.0, 2.0, 4.0])
    seg_n = 400
    t = np.arange(seg_n) / fs
    u = np.concatenate([np.sin(2 * np.pi * f * t) for f in freqs])
    y = np.concatenate([0.5 * np.sin(2 * np.pi * f * t - 0.3) for f in freqs])
    starts = np.arange(3) * seg_n
    return Experiment("ss", "stepped_sine", [Signal("u", u, "N*m", role="input"), Signal("y", y, "rad", role="output")],
                      fs, segments=Segments(freqs, starts, starts + seg_n, settle_periods=1))


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """rec.h5 (random + stepped sine) and arx.h5 (an ARX result on it), written once."""
    d = tmp_path_factory.mktemp("base")
    rec = Recording([_random_exp(), _stepped_exp()], "synthetic", "test-rig")
    write(rec, d / "rec.h5")
    r = runner.invoke(app, ["arx", str(d / "rec.h5"), "-e", "noise", "--input", "u", "--output", "y", "--na", "2", "--nb", "1",
                            "-o", str(d / "arx.h5")])
    assert r.exit_code == 0, r.output
    return d


def _copy(base: Path, tmp: Path, name: str) -> Path:
    dst = tmp / name
    shutil.copy(base / name, dst)
    return dst


def _hashes(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _fails(tmp: Path, args: list[str], *needles: str, created: tuple[str, ...] = ()) -> str:
    """Run the CLI in-process; exit 2, one stderr line containing every needle, nothing changed in ``tmp``."""
    before = _hashes(tmp)
    r = runner.invoke(app, [str(a) for a in args])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.exit_code == 2, (r.exit_code, r.output, r.exception)
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("flexid: error: "), lines
    assert "Traceback" not in r.output
    for n in needles:
        assert n in lines[0], (n, lines[0])
    after = _hashes(tmp)
    assert after == before, f"files changed or left behind: {set(after) ^ set(before)}"
    return lines[0]


def _set_attr(path: Path, obj: str, key: str, value) -> None:
    with h5py.File(path, "a") as f:
        f[obj].attrs[key] = value


# ----------------------------------------------------------------------------- crashes and hangs
def test_import_map_huge_power_refused_without_hanging(tmp_path):
    csv = tmp_path / "data.csv"
    csv.write_text("t,u\n" + "".join(f"{i / 100},{np.sin(i)}\n" for i in range(50)))
    before = _hashes(tmp_path)
    p = subprocess.run([sys.executable, "-m", "cli.main", "import", str(csv), "-o", str(tmp_path / "out.h5"),
                        "--map", "u=u:N*m:9**9**9**9", "--sample-rate", "100"],
                       capture_output=True, text=True, timeout=30, cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "--map" in lines[0] and "exponent" in lines[0], p.stderr
    assert _hashes(tmp_path) == before


def test_map_expression_library():
    from flexid.data.importer import parse_column_map

    assert parse_column_map("theta=theta_m:rad:2*pi/4096").scale == pytest.approx(2 * np.pi / 4096)
    with pytest.raises(OptionError, match=r"--map.*exponents"):
        parse_column_map("a=b:1:9**9**9**9")
    with pytest.raises(OptionError, match=r"--map.*float range"):
        parse_column_map("a=b:1:1e308*1e308")
    with pytest.raises(OptionError, match=r"float range"):
        parse_column_map("a=b:1:-1e200*1e200")
    with pytest.raises(OptionError, match=r"at most 200"):
        parse_column_map("a=b:1:" + "1*" * 150 + "1")


@pytest.mark.parametrize("cmd", [
    ["arx", "{f}", "-e", "noise", "--input", "u", "--output", "y", "--na", "2", "--nb", "1"],
    ["frf", "{f}", "-e", "ss", "--input", "u", "--output", "y"],
    ["stepped-sine", "{f}", "-e", "ss", "--input", "u", "--output", "y", "--na", "2", "--nb", "1"],
    ["friction", "rundown", "{f}", "-e", "noise", "--inertia", "0.1"],
    ["inspect", "{f}"],
])
def test_absurd_sample_rate_refused_at_the_boundary(base, tmp_path, cmd):
    f = _copy(base, tmp_path, "rec.h5")
    _set_attr(f, "experiments/noise", "sample_rate", 1e300)
    _fails(tmp_path, [a.replace("{f}", str(f)) for a in cmd], str(f), "sample_rate", "1e+300")


def test_absurd_sample_rate_regress(tmp_path):
    job = tmp_path / "job.toml"
    r = runner.invoke(app, ["regress", "--template", "two-link", "-d", str(ROOT / "datasets" / "two_link.h5"),
                            "-o", str(job)])
    assert r.exit_code == 0, r.output
    f = tmp_path / "two_link.h5"
    shutil.copy(ROOT / "datasets" / "two_link.h5", f)
    with h5py.File(f, "a") as h:
        first = next(iter(h["experiments"]))
        h["experiments"][first].attrs["sample_rate"] = 1e300
    _fails(tmp_path, ["regress", job, "--data", f], str(f), "sample_rate", "1e+300")


def test_sample_rate_range_library():
    # experiments validate themselves on construction (issue 14), so the object cannot even be built
    with pytest.raises(ValidationError, match=r"sample_rate' must be between .* got 1e\+300"):
        _random_exp(fs=1e300)
    with pytest.raises(ValidationError, match=r"experiment 'noise': attribute 'sample_rate' must be between .* "
                                              r"got 1e-300"):
        _random_exp(fs=1e-300)


def _bad_units(path: Path) -> None:
    with h5py.File(path, "a") as f:
        ds = f["experiments/noise/u"]
        del ds.attrs["units"]
        ds.attrs["units"] = np.bytes_(b"N\xffm")


@pytest.mark.parametrize("cmd", [
    ["inspect", "{f}"],
    ["arx", "{f}", "-e", "noise", "--input", "u", "--output", "y", "--na", "2", "--nb", "1"],
    ["frf", "{f}", "-e", "ss", "--input", "u", "--output", "y"],
])
def test_units_not_utf8(base, tmp_path, cmd):
    f = _copy(base, tmp_path, "rec.h5")
    _bad_units(f)
    _fails(tmp_path, [a.replace("{f}", str(f)) for a in cmd], str(f), "units", "UTF-8")


def test_units_not_utf8_vlen_surrogates(base, tmp_path):
    f = _copy(base, tmp_path, "rec.h5")
    with h5py.File(f, "a") as h:
        ds = h["experiments/noise/u"]
        del ds.attrs["units"]
        ds.attrs.create("units", np.bytes_(b"N\xfe"), dtype=h5py.string_dtype("utf-8"))
    _fails(tmp_path, ["inspect", f], str(f), "UTF-8")


def test_job_includes_itself(tmp_path):
    job = tmp_path / "self.toml"
    job.write_text('include = ["self.toml"]\n')
    _fails(tmp_path, ["batch", job], str(job), "includes itself")


def test_job_includes_deeply(tmp_path):
    for i in range(30):
        (tmp_path / f"j{i}.toml").write_text(f'include = ["j{i + 1}.toml"]\n')
    (tmp_path / "j30.toml").write_text('include = ["j0.toml"]\n')
    _fails(tmp_path, ["batch", tmp_path / "j0.toml"], "j", "levels deep")


@pytest.mark.parametrize("cmd", ["batch", "regress"])
def test_job_nested_too_deeply(tmp_path, cmd):
    job = tmp_path / "deep.toml"
    job.write_text("a = " + "[" * 20000 + "]" * 20000 + "\n")
    _fails(tmp_path, [cmd, job], str(job), "nested too deeply")


@pytest.mark.parametrize("cmd", ["batch", "regress"])
def test_job_not_utf8(tmp_path, cmd):
    job = tmp_path / "latin1.toml"
    job.write_bytes('name = "Müller"\n'.encode("latin-1"))
    _fails(tmp_path, [cmd, job], str(job), "not UTF-8")


def test_huge_orders_checked_before_allocating(base, tmp_path):
    f = _copy(base, tmp_path, "rec.h5")
    _fails(tmp_path, ["arx", f, "-e", "noise", "--input", "u", "--output", "y", "--na", "1000000000", "--nb", "1"],
           "na=1000000000", "noise", "1500")


def test_empty_output_path(base, tmp_path, monkeypatch):
    f = _copy(base, tmp_path, "rec.h5")
    monkeypatch.chdir(tmp_path)
    _fails(tmp_path, ["arx", f, "-e", "noise", "--input", "u", "--output", "y", "--na", "2", "--nb", "1", "-o", ""],
           "is a folder")


def _arx_out(f: Path, out: Path) -> list[str]:
    return ["arx", str(f), "-e", "noise", "--input", "u", "--output", "y", "--na", "2", "--nb", "1", "-o", str(out)]


def test_disk_full_names_the_target_and_leaves_no_temporary(base, tmp_path, monkeypatch):
    f = _copy(base, tmp_path, "rec.h5")
    real = h5py.Group.create_dataset

    def full(self, name, *a, **k):
        if name == "params":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, name, *a, **k)

    monkeypatch.setattr(h5py.Group, "create_dataset", full)
    out = tmp_path / "out.h5"
    line = _fails(tmp_path, _arx_out(f, out), str(out), "No space left on device")
    assert ".tmp" not in line


def test_permission_denied_names_the_target(base, tmp_path, monkeypatch):
    import tempfile

    f = _copy(base, tmp_path, "rec.h5")

    def denied(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / ".out.h5.xyz.h5.tmp"))

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    out = tmp_path / "out.h5"
    line = _fails(tmp_path, _arx_out(f, out), str(out), "Permission denied")
    assert ".tmp" not in line


def test_read_only_target_names_the_target(base, tmp_path, monkeypatch):
    f = _copy(base, tmp_path, "rec.h5")

    def ro(src, dst):
        raise OSError(errno.EROFS, "Read-only file system", str(src))

    monkeypatch.setattr(os, "replace", ro)
    out = tmp_path / "out.h5"
    line = _fails(tmp_path, _arx_out(f, out), str(out), "Read-only file system")
    assert ".tmp" not in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root is not denied by chmod")
def test_read_only_folder_real(base, tmp_path):  # pragma: no cover - runs for non-root users
    f = _copy(base, tmp_path, "rec.h5")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        _fails(tmp_path, _arx_out(f, ro / "out.h5"), str(ro / "out.h5"))
    finally:
        ro.chmod(0o700)


# ----------------------------------------------------------------------------- result files
def _corrupt(path: Path, how: str) -> None:
    with h5py.File(path, "a") as h:
        g = h["results/arx"]
        if how == "no-params":
            del g["params"]
        elif how == "string-params":
            names = g["params"].attrs["names"]
            units = g["params"].attrs["units"]
            del g["params"]
            ds = g.create_dataset("params", data=np.array([b"a"] * len(names)))
            ds.attrs["names"], ds.attrs["units"] = names, units
        elif how == "settings-json":
            g.attrs["settings"] = "{not json"
        elif how in ("nan-param", "inf-cov", "neg-var", "asym-cov"):
            if how == "nan-param":
                v = g["params"][()]
                v[1] = np.nan
                g["params"][...] = v
            else:
                c = g["covariance"][()]
                if how == "inf-cov":
                    c[0, 0] = np.inf
                elif how == "neg-var":
                    c[0, 0] = -1.0
                else:
                    c[0, 1] = c[1, 0] + 1.0
                g["covariance"][...] = c
        elif how == "wrong-shape":
            g["params"].attrs["names"] = ["a1", "a2"]
        elif how == "duplicate-names":
            n = list(g["params"].attrs["names"])
            g["params"].attrs["names"] = [n[0]] * len(n)
        elif how in ("dt-zero", "dt-negative", "empty-den"):
            md = json.loads(g["model"].attrs["json"])
            if how == "empty-den":
                md["den"] = []
            else:
                md["dt"] = 0.0 if how == "dt-zero" else -0.01
            g["model"].attrs["json"] = json.dumps(md)


RESULT_CASES = {
    "no-params": "'params' is missing",
    "string-params": "numeric",
    "settings-json": "'settings' is not valid JSON",
    "nan-param": "parameter 'a2' must be finite",
    "inf-cov": "covariance of 'a1' and 'a1' must be finite",
    "neg-var": "'a1' has a negative variance",
    "asym-cov": "symmetric",
    "wrong-shape": "2 names",
    "duplicate-names": "unique",
    "dt-zero": "dt must be",
    "dt-negative": "dt must be",
    "empty-den": "denominator",
}


@pytest.mark.parametrize("how", list(RESULT_CASES))
def test_bad_result_files_validate_model(base, tmp_path, how):
    f = _copy(base, tmp_path, "rec.h5")
    m = _copy(base, tmp_path, "arx.h5")
    _corrupt(m, how)
    _fails(tmp_path, ["validate-model", m, "--data", f, "-e", "noise"], str(m), RESULT_CASES[how])


@pytest.mark.parametrize("how", ["no-params", "nan-param", "neg-var", "settings-json"])
@pytest.mark.parametrize("cmd", ["design", "compare"])
def test_bad_result_files_design_compare(base, tmp_path, how, cmd):
    m = _copy(base, tmp_path, "arx.h5")
    _corrupt(m, how)
    args = {"design": ["design", m, "--method", "pole-placement", "-o", tmp_path / "ctrl.h5"],
            "compare": ["compare", m, "--frf", m]}[cmd]
    _fails(tmp_path, args, str(m), RESULT_CASES[how])


def test_report_warns_on_non_finite_parameter(base, tmp_path):
    from flexid.results import load_result

    m = _copy(base, tmp_path, "arx.h5")
    _corrupt(m, "nan-param")
    with pytest.warns(FlexidWarning, match=r"arx\.h5.*parameter 'a2' must be finite"):
        r = load_result(m, check="warn")
    assert np.isnan(r.values[1])
    assert any("parameter 'a2' must be finite" in w for w in r.warnings)  # a note in the report
    with pytest.raises(DataFormatError, match=r"arx\.h5: /results/arx: parameter 'a2' must be finite"):
        load_result(m)


def test_report_structural_errors_are_one_line(base, tmp_path):
    m = _copy(base, tmp_path, "arx.h5")
    _corrupt(m, "no-params")
    _fails(tmp_path, ["report", m, "-o", tmp_path / "r.html"], str(m), "'params' is missing")


def test_check_result_library():
    from flexid.results import Result, check_result

    ok = Result("x", ("a", "b"), [1.0, 2.0], covariance=[[1.0, 0.1], [0.1, 1.0]])
    assert check_result(ok) == []
    not_psd = Result("x", ("a", "b"), [1.0, 2.0], covariance=[[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(DataFormatError, match="positive semidefinite"):
        check_result(not_psd)
    tiny_asym = Result("x", ("a", "b"), [1.0, 2.0], covariance=[[1.0, 0.1], [0.1 + 1e-12, 1.0]])
    assert check_result(tiny_asym) == []  # tolerance-based


# ----------------------------------------------------------------------------- segments
def _bad_segments(path: Path, how: str) -> None:
    with h5py.File(path, "a") as h:
        g = h["experiments/ss/segments"]
        if how == "float-indices":
            s = g["start"][()].astype(float) + 0.5
            del g["start"]
            g["start"] = s
        elif how == "tiny":
            st = g["stop"][()]
            st[0] = g["start"][0] + 2
            g["stop"][...] = st
        elif how == "nyquist":
            fr = g["frequency"][()]
            fr[2] = 150.0
            g["frequency"][...] = fr


@pytest.mark.parametrize("how,needle", [("float-indices", "integer sample indices"), ("tiny", "2 samples long"),
                                        ("nyquist", "Nyquist")])
@pytest.mark.parametrize("cmd", ["inspect", "frf"])
def test_malformed_segments_name_the_file(base, tmp_path, how, needle, cmd):
    f = _copy(base, tmp_path, "rec.h5")
    _bad_segments(f, how)
    args = ["inspect", f] if cmd == "inspect" else ["frf", f, "-e", "ss", "--input", "u", "--output", "y"]
    _fails(tmp_path, args, str(f), "segments", needle)


# ----------------------------------------------------------------------------- silent garbage: ARX
def test_arx_warns_when_the_model_explains_nothing():
    from flexid.identify import fit_arx

    e = _random_exp(y=np.random.default_rng(5).standard_normal(1500))
    with pytest.warns(FlexidWarning, match=r"explains nothing of output 'y': one-step fit -?\d+\.\d+ %"):
        r = fit_arx(e, input="u", output="y", na=2, nb=1, nk=1)
    assert any("explains nothing" in w for w in r.warnings)
    assert "explains nothing" in r.summary().text


def test_arx_detects_gross_outliers():
    from flexid.identify import fit_arx

    e0 = _random_exp(n=3000)
    y = e0["y"].copy()
    rng = np.random.default_rng(1)
    idx = rng.choice(y.size, y.size // 100, replace=False)
    y[idx] += 1000 * np.std(y) * rng.choice([-1.0, 1.0], idx.size)
    e = _random_exp(n=3000, y=y)
    with pytest.warns(FlexidWarning, match=r"gross outliers: \d+ residuals .* robust scale 1\.4826\*MAD"):
        r = fit_arx(e, input="u", output="y", na=2, nb=1, nk=1)
    assert r.diagnostics["residual_scale_ls"] > 3 * r.diagnostics["residual_scale_robust"]
    assert r.diagnostics["residual_outliers"] > 0
    with warnings.catch_warnings():  # and the clean record raises neither warning
        warnings.simplefilter("error", FlexidWarning)
        try:
            clean = fit_arx(e0, input="u", output="y", na=2, nb=1, nk=1, solver="iv")
        except FlexidWarning as w:
            assert "outliers" not in str(w) and "explains nothing" not in str(w)
        else:
            assert not any("outliers" in w for w in clean.warnings)


def test_arx_orders_library():
    from flexid.identify import fit_arx

    with pytest.raises(OptionError, match=r"na=1000000000.*'noise' has 1500"):
        fit_arx(_random_exp(), input="u", output="y", na=10**9, nb=1, nk=1)


# ----------------------------------------------------------------------------- code from data
def test_regress_job_model_code_needs_permission(base, tmp_path):
    f = _copy(base, tmp_path, "rec.h5")
    job = tmp_path / "job.toml"
    job.write_text('[job]\nmodel = "this:MODEL"\n[[stage]]\nname = "s"\nequations = ["e"]\nunknowns = ["a"]\n'
                   'experiments = ["noise"]\n')
    line = _fails(tmp_path, ["regress", job, "--data", f], str(job), "this.py", "--allow-model-code")
    assert "Beautiful is better" not in line


def test_regress_local_model_py_does_not_run(base, tmp_path, monkeypatch):
    f = _copy(base, tmp_path, "rec.h5")
    (tmp_path / "model.py").write_text("open(__file__ + '.ran', 'w').close()\n")
    job = tmp_path / "job.toml"
    job.write_text('[job]\nmodel = "model:MODEL"\n[[stage]]\nname = "s"\nequations = ["e"]\nunknowns = ["a"]\n'
                   'experiments = ["noise"]\n')
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    _fails(tmp_path, ["regress", job, "--data", f], str(tmp_path / "model.py"), "--allow-model-code")
    assert not (tmp_path / "model.py.ran").exists()


def test_model_code_library_flag(tmp_path, monkeypatch):
    from flexid.errors import NotFoundError
    from flexid.identify.regression import get_model

    (tmp_path / "my_models_x22.py").write_text("RAN = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ConfigError, match=r"job\.toml: model = 'my_models_x22:MODEL' .*my_models_x22\.py"):
        get_model("my_models_x22:MODEL", source="job.toml")
    assert "my_models_x22" not in sys.modules
    with pytest.raises(NotFoundError, match="has no RegressorModel"):  # imported only when allowed
        get_model("my_models_x22:MODEL", allow_code=True)
    assert sys.modules["my_models_x22"].RAN
    assert get_model("two-link-flexible-joint").name  # built-in models need no permission


def test_batch_job_cannot_grant_model_code(tmp_path):
    from flexid.batch.job import parse_job

    with pytest.raises(ConfigError, match=r"allow_model_code.*permission"):
        parse_job('inputs = ["x.h5"]\n[[steps]]\nname = "r"\nrun = "regress"\noptions = {job = "j.toml", '
                  'allow_model_code = true}\n', path=tmp_path / "b.toml")


# ----------------------------------------------------------------------------- memory, usage, locks
def test_inspect_reads_shapes_not_samples(base, tmp_path):
    f = _copy(base, tmp_path, "rec.h5")
    from flexid.data.inventory import inventory

    lazy = read(f, samples=False)
    assert lazy["noise"].signal("u").values.strides == (0,)  # a placeholder, no samples kept
    assert inventory(lazy) == inventory(read(f))
    with h5py.File(f, "a") as h:
        h["experiments/noise/y"][700] = np.nan
    with pytest.raises(DataFormatError, match=r"signal 'y': values must be finite, got nan at sample 700"):
        read(f, samples=False)


def _main(monkeypatch, capsys, args):
    from cli.main import main

    monkeypatch.setattr(sys, "argv", ["flexid", *args])
    with pytest.raises(SystemExit) as ex:
        main()
    return ex.value.code, capsys.readouterr()


@pytest.mark.parametrize("args,needle", [
    (["arx", "x.h5", "-e", "noise", "--input", "u", "--output", "y", "--nb", "1"], "--na"),
    (["arx", "x.h5", "-e", "noise", "--input", "u", "--output", "y", "--na", "two", "--nb", "1"], "--na"),
    (["arx"], "file"),
    (["no-such-command"], "no-such-command"),
])
def test_usage_errors_are_one_line(monkeypatch, capsys, args, needle):
    code, out = _main(monkeypatch, capsys, args)
    lines = [ln for ln in out.err.splitlines() if ln.strip()]
    assert code == 2
    assert len(lines) == 1 and lines[0].startswith("flexid: error: ") and needle in lines[0], out.err
    assert "╭" not in out.err and "Traceback" not in out.err


def test_locked_file_is_reported_as_locked(base, tmp_path):
    if os.environ.get("HDF5_USE_FILE_LOCKING", "").upper() == "FALSE":
        pytest.skip("HDF5 file locking is switched off")
    f = _copy(base, tmp_path, "rec.h5")
    with open(f, "rb+") as fd:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # what an h5py writer in another process holds
        line = _fails(tmp_path, ["inspect", f], str(f), "is locked by another process")
    assert "not an HDF5 file" not in line


def test_import_absurd_sample_rate_names_the_option(tmp_path):
    csv = tmp_path / "d.csv"
    csv.write_text("t,u\n0,1\n0.01,2\n0.02,3\n0.03,1\n")
    _fails(tmp_path, ["import", csv, "-o", tmp_path / "o.h5", "--map", "u=u:N*m", "--sample-rate", "1e300"],
           "--sample-rate", "1e+300")
