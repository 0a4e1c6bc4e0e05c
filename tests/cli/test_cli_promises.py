"""The CLI keeps its own promises (issue 13, point 3): version, help text, one spelling per
concept, strict options, --json everywhere, completion, progress, file modes, no tracebacks."""

from __future__ import annotations

import json
import os
import re
import stat
from collections import defaultdict
from pathlib import Path

import h5py
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from cli.main import app
from flexid import __version__
from flexid.data import Experiment, Recording, Signal, read, write
from flexid.errors import DataFormatError, OptionError

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
runner = CliRunner()


def _commands():
    """(path, click command) for the root, every group and every command."""
    def walk(cmd, path):
        yield path, cmd
        for name, sub in (getattr(cmd, "commands", None) or {}).items():
            yield from walk(sub, path + [name])

    return list(walk(typer.main.get_command(app), []))


def _leaves():
    return [(p, c) for p, c in _commands() if not getattr(c, "commands", None)]


def _options(cmd):
    return [p for p in cmd.params if p.param_type_name == "option"]


def _squash(text: str) -> str:
    return "".join(text.split())  # help wraps lines (and breaks at hyphens)


@pytest.fixture()
def beam(tmp_path):
    """A small one-link beam recording with one random experiment."""
    rng = np.random.default_rng(0)
    u = rng.standard_normal(400)
    y = np.convolve(u, [0.0, 0.5, 0.2])[:400]
    e = Experiment("noise_1", "random", [Signal("torque", u, "N*m"), Signal("strain", y, "1")], 100.0)
    p = tmp_path / "beam.h5"
    write(Recording({"noise_1": e}, source="synthetic", setup="one-link-beam"), p)
    return p


# ------------------------------------------------------------------------------ version
def test_version_prints_the_version_and_exits_0():
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0, r.output
    assert r.stdout.strip() == __version__


# ------------------------------------------------------------------------------ help text
def test_every_bracketed_token_of_the_help_sources_shows_in_help():
    checked = 0
    for path, cmd in _commands():
        sources = [cmd.help or ""] + [getattr(p, "help", None) or "" for p in cmd.params]
        tokens = {t for s in sources for t in re.findall(r"\[\[[^\]]*\]\]|\[[^\[\]]*\]", s)}
        if not tokens:
            continue
        r = runner.invoke(app, path + ["--help"], terminal_width=80)
        assert r.exit_code == 0, (path, r.output)
        shown = _squash(r.stdout)
        missing = [t for t in tokens if _squash(t) not in shown]
        assert not missing, f"flexid {' '.join(path)} --help lost {missing}"
        checked += len(tokens)
    assert checked >= 25  # distinct per command: the units and the [job]/[[stage]] tables


def test_regress_help_shows_the_toml_tables():
    r = runner.invoke(app, ["regress", "--help"])
    assert "[job]" in r.stdout and "[[stage]]" in r.stdout
    r = runner.invoke(app, ["arx", "--help"])
    assert "Input delay [samples]." in " ".join(r.stdout.split())


# ------------------------------------------------------------------------------ spellings
def test_one_spelling_per_concept():
    problems = []
    short_to_long = defaultdict(set)
    long_to_short = defaultdict(set)
    for path, cmd in _commands():
        where = "flexid " + " ".join(path)
        for p in _options(cmd):
            opts = set(p.opts + p.secondary_opts)
            shorts = {o for o in opts if not o.startswith("--")}
            longs = {o for o in opts if o.startswith("--")}
            for s in shorts:
                short_to_long[s].add(tuple(sorted(longs)))
            for lo in longs:
                if shorts:
                    long_to_short[lo].add(tuple(sorted(shorts)))
            # the output file/folder is -o/--out, nothing else
            if opts & {"-o", "--out"} and opts != {"-o", "--out"}:
                problems.append(f"{where}: output file is {sorted(opts)}, expected -o/--out")
            for bad in ("--out-file", "--output-file", "--dir", "--outdir", "--no-quantize", "--outputs", "--signal"):
                if bad in opts:
                    problems.append(f"{where}: {bad} (use the one spelling)")
            # signals are -u/--input and -y/--output
            if opts & {"--input", "-u"} and opts != {"-u", "--input"}:
                problems.append(f"{where}: input signal is {sorted(opts)}, expected -u/--input")
            if opts & {"--output", "-y"} and opts != {"-y", "--output"}:
                problems.append(f"{where}: output signal is {sorted(opts)}, expected -y/--output")
    for s, longs in short_to_long.items():
        if len(longs) > 1:
            problems.append(f"short option {s} means {sorted(longs)}")
    for lo, shorts in long_to_short.items():
        if len(shorts) > 1:
            problems.append(f"{lo} has short forms {sorted(shorts)}")
    assert not problems, "\n".join(problems)


def test_every_command_has_json():
    missing = [" ".join(p) for p, c in _leaves() if not any("--json" in o.opts for o in _options(c))]
    assert not missing, f"no --json on: {missing}"


# ------------------------------------------------------------------------------ strict options
def test_non_repeatable_option_given_twice_is_an_error(beam):
    # --input and --output repeat since issue 17 (multivariable ARX); --solver does not
    r = runner.invoke(app, ["arx", str(beam), "-e", "noise_1", "--input", "torque", "--solver", "qr",
                            "--output", "strain", "--na", "1", "--nb", "1", "--solver", "iv"])
    assert r.exit_code == 2
    assert "--solver" in r.output and "given 2 times" in r.output
    r = runner.invoke(app, ["arx", str(beam), "-e", "noise_1", "-u", "torque", "-y", "strain", "--na", "1",
                            "--nb", "1", "--na", "2"])
    assert r.exit_code == 2 and "--na given 2 times" in r.output


def test_repeatable_option_still_repeats(beam):
    r = runner.invoke(app, ["arx", str(beam), "-e", "noise_1", "-e", "noise_1", "-u", "torque", "-y", "strain",
                            "--na", "1", "--nb", "1", "--json"])
    assert r.exit_code == 0, r.output


# ------------------------------------------------------------------------------ --json
def test_report_json(beam, tmp_path):
    res = tmp_path / "arx.h5"
    r = runner.invoke(app, ["arx", str(beam), "-e", "noise_1", "-u", "torque", "-y", "strain", "--na", "1",
                            "--nb", "1", "-o", str(res)])
    assert r.exit_code == 0, r.output
    html = tmp_path / "r.html"
    r = runner.invoke(app, ["report", str(res), "-o", str(html), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["report"] == str(html) and d["results"] == [str(res)] and html.exists()


def test_datasets_build_json_with_progress_on_stderr(tmp_path, monkeypatch):
    from flexid.simulate import datasets as ds

    spec = ds.DatasetSpec("tiny", "one-link-beam", "a tiny test dataset",
                          (ds.ExperimentSpec("noise_a", "random", {"duration": 0.5}),
                           ds.ExperimentSpec("noise_b", "random", {"duration": 0.5})))
    monkeypatch.setitem(ds.DATASETS, "tiny", spec)
    r = runner.invoke(app, ["datasets", "build", "tiny", "-o", str(tmp_path), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)  # progress did not leak into stdout
    assert d["written"][0]["path"] == str(tmp_path / "tiny.h5") and d["written"][0]["size_bytes"] > 0
    assert "tiny: noise_a" in r.stderr and "tiny: noise_b" in r.stderr
    assert set(read(tmp_path / "tiny.h5").experiments) == {"noise_a", "noise_b"}


def test_demo_progress_on_stderr_json_on_stdout(tmp_path, monkeypatch):
    import flexid.demo as demo

    one = [s for s in demo.DEMO_STEPS["one_link_beam"] if s["name"] in ("H1", "H2")]
    monkeypatch.setattr(demo, "DEMO_STEPS", {"one_link_beam": one})
    r = runner.invoke(app, ["demo", "-o", str(tmp_path / "demo"), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert [s["name"] for s in d["steps"]] == ["H1", "H2"]
    assert "one_link_beam: 1/2" in r.stderr and "one_link_beam: 2/2" in r.stderr and "report:" in r.stderr
    r = runner.invoke(app, ["demo", "-o", str(tmp_path / "demo"), "--json", "--no-progress"])
    assert r.exit_code == 0 and r.stderr == ""


# ------------------------------------------------------------------------------ completion
def test_shell_completion(monkeypatch):
    r = runner.invoke(app, ["--help"])
    assert "--install-completion" in r.stdout
    # with shellingham installed, typer's --show-completion is a switch that detects the
    # calling shell from the process tree; a run with no shell above it (a detached CI job)
    # detects none and exits 1, so the test names the shell instead of depending on its parent
    import typer.completion

    monkeypatch.setattr(typer.completion, "_get_shell_name", lambda: "bash")
    r = runner.invoke(app, ["--show-completion"], prog_name="flexid")
    assert r.exit_code == 0 and "_FLEXID_COMPLETE" in r.stdout
    r = runner.invoke(app, [], prog_name="flexid",
                      env={"_FLEXID_COMPLETE": "complete_bash", "COMP_WORDS": "flexid fr", "COMP_CWORD": "1"})
    assert r.stdout.split() == ["frf", "friction"]


# ------------------------------------------------------------------------------ file modes
@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_outputs_get_the_umask(beam, tmp_path, mask, mode):
    old = os.umask(mask)
    try:
        out = tmp_path / "res.h5"
        r = runner.invoke(app, ["arx", str(beam), "-e", "noise_1", "-u", "torque", "-y", "strain", "--na", "1",
                                "--nb", "1", "-o", str(out)])
        assert r.exit_code == 0, r.output
        rec = tmp_path / "copy.h5"
        write(read(beam), rec)
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == mode
    assert stat.S_IMODE(rec.stat().st_mode) == mode


# ------------------------------------------------------------------------------ no tracebacks
def test_friction_map_asymmetric_runs():
    r = runner.invoke(app, ["friction", "map", str(DATASETS / "scara_s600.h5"), "-e", "const_vel_1",
                            "--torque", "torque1", "--angle", "theta_m1", "--asymmetric", "--json"])
    assert r.exit_code == 0, r.output
    params = json.loads(r.stdout)["params"]
    assert set(params) == {"Cm1", "Fm1_pos", "Fm1_neg"}
    assert params["Fm1_pos"]["value"] == pytest.approx(params["Fm1_neg"]["value"], rel=1e-3)  # symmetric plant


def test_string_pose_is_a_one_line_error(beam, tmp_path):
    bad = tmp_path / "pose.h5"
    bad.write_bytes(beam.read_bytes())
    with h5py.File(bad, "a") as f:
        f["experiments/noise_1"].attrs["pose"] = "30 deg"
    with pytest.raises(DataFormatError, match=r"pose\.h5: experiment 'noise_1': attribute 'pose' must be .*'30 deg'"):
        read(bad)
    r = runner.invoke(app, ["inspect", str(bad)])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "attribute 'pose'" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_fit_arx_one_signal_name_and_known_keywords(beam):
    from flexid.identify.arx import fit_arx

    e = read(beam)["noise_1"]
    # lists of names are multivariable ARX since issue 17; what is not a name or a list of names is refused
    with pytest.raises(OptionError, match=r"fit_arx: input must be a signal name \(str\) or a non-empty list.*got \[\]"):
        fit_arx(e, input=[], output="strain", na=1, nb=1)
    with pytest.raises(OptionError, match=r"fit_arx: signal 'torque' is both an input and an output"):
        fit_arx(e, input="torque", output=["strain", "torque"], na=1, nb=1)
    with pytest.raises(OptionError, match=r"fit_arx: unknown option\(s\) nkk \(options: input, output, na"):
        fit_arx(e, input="torque", output="strain", na=1, nb=1, nkk=1)


@pytest.mark.parametrize("value, ok", [("1", False), (1.0, False), (True, False), (np.int64(1), True)])
def test_flexid_format_must_be_an_integer(beam, tmp_path, value, ok):
    p = tmp_path / "f.h5"
    p.write_bytes(beam.read_bytes())
    with h5py.File(p, "a") as f:
        f.attrs["flexid_format"] = value
    if ok:
        assert read(p).experiments
        return
    with pytest.raises(DataFormatError, match=r"f\.h5: root attribute 'flexid_format' must be an integer, got"):
        read(p)
    r = runner.invoke(app, ["inspect", str(p)])
    assert r.exit_code == 2 and "must be an integer" in r.stderr
