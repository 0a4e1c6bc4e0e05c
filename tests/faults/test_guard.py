"""Issue 22, "nothing lost, nothing stale, nothing hangs": each case through the CLI.

Every refused case must: exit 2, print one line on stderr naming the file, no traceback,
leave no temporary file (``.*.tmp``, ``.partial/``) and every input byte-identical
(SHA-256 before and after). The batch fault cases (a dead worker, a killed runner)
check that the fault ends cleanly instead.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from flexid.data import Experiment, Recording, Signal, write
from flexid.simulate.datasets import dataset_path

ROOT = Path(__file__).resolve().parents[2]
FS = 200.0

JOB = """\
name = "{name}"
inputs = [{inputs}]
output = "{output}"
workers = {workers}

[[steps]]
name = "fit"
run = "arx"
experiments = ["noise_1"]
[steps.options]
input = "torque"
output = "theta"
na = 2
nb = 1
nk = 1

[[steps]]
name = "iv"
run = "arx"
experiments = ["noise_1"]
[steps.options]
input = "torque"
output = "theta"
na = 2
nb = 1
solver = "iv"
{extra}"""


# ----------------------------------------------------------------------------- helpers
def _runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 keeps stderr apart by default
        return CliRunner()


def sha(p: Path) -> str:
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def signals(seed: int, n: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = lfilter([0, 0.01, 0.005], [1, -1.9 + 0.01 * seed, 0.95], u)
    return u, y + 1e-4 * rng.standard_normal(n)


def recording(path: Path, seed: int, n: int = 1500) -> Path:
    u, y = signals(seed, n)
    e = Experiment("noise_1", "random", [Signal("torque", u, "N*m"), Signal("theta", y, "rad")], FS)
    write(Recording([e]), path)
    return path


def job_file(tmp: Path, *, name: str = "j", inputs: str = '"data/*.h5"', output: str = "out", workers: int = 0,
             extra: str = "", file: str = "job.toml") -> Path:
    p = tmp / file
    p.write_text(JOB.format(name=name, inputs=inputs, output=output, workers=workers, extra=extra))
    return p


def leftovers(root: Path) -> list[Path]:
    return [q for q in root.rglob("*") if q.name == ".partial" or q.name.endswith(".tmp")]


def refused(args: list[str], inputs: list[Path], names: str, root: Path, *, cwd: Path | None = None):
    """Run ``args``; check exit 2, one line naming ``names``, no traceback, no temporary files, inputs intact."""
    before = {p: sha(p) for p in inputs}
    old = os.getcwd()
    if cwd is not None:
        os.chdir(cwd)
    try:
        r = _runner().invoke(app, args)
    finally:
        os.chdir(old)
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.exit_code == 2, (r.exit_code, r.output, r.stderr)
    assert len(err) == 1, r.stderr
    assert names in err[0] and err[0].startswith("flexid: error: "), err[0]
    assert "Traceback" not in r.output + r.stderr
    assert not leftovers(root), leftovers(root)
    for p, h in before.items():
        assert sha(p) == h, f"{p} was modified"
    return err[0]


def batch(args: list[str], *, cwd: Path | None = None) -> tuple[int, dict]:
    old = os.getcwd()
    if cwd is not None:
        os.chdir(cwd)
    try:
        r = _runner().invoke(app, ["batch", *args, "--no-progress", "--json"])
    finally:
        os.chdir(old)
    assert "Traceback" not in r.output + r.stderr, r.output + r.stderr
    try:
        return r.exit_code, json.loads(r.stdout)
    except ValueError:
        return r.exit_code, {"stderr": r.stderr, "stdout": r.stdout}


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def beam(tmp_path_factory):
    """A copy of the embedded one-link beam recording and an H1+H2 model file identified from it."""
    from flexid.data import read
    from flexid.identify.arx import fit_arx

    d = tmp_path_factory.mktemp("beam")
    rec = d / "beam.h5"
    shutil.copy(dataset_path("one_link_beam"), rec)
    e = read(rec).experiments["noise_1"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h1 = fit_arx(e, input="torque", output="strain", na=2, nb=0, nk=1, prefilter=(2, 10.0), name="H1")
        h2 = fit_arx(e, input="strain", output="theta_m", na=2, nb=2, nk=0, fixed_den=[1, -2, 1],
                     prefilter=(2, 10.0), name="H2")
    model = d / "model.h5"
    h1.save(model, also=[h2])
    h1one = d / "h1.h5"
    h1.save(h1one)
    return {"rec": rec, "model": model, "h1": h1one, "dir": d}


@pytest.fixture()
def case(beam, tmp_path):
    """Fresh copies (inputs that a faulty command could overwrite) in ``tmp_path``."""
    out = {}
    for k in ("rec", "model", "h1"):
        out[k] = tmp_path / beam[k].name
        shutil.copy(beam[k], out[k])
    return out


# ----------------------------------------------------------------------------- inputs overwritten
def test_design_output_is_the_tip_from_recording(case, tmp_path):
    refused(["design", str(case["model"]), "--method", "pole-placement", "--tip-from", str(case["rec"]),
             "-e", "noise_1", "-o", str(case["rec"])], [case["rec"], case["model"]], f"{case['rec']}: is an input",
            tmp_path)


def test_design_output_is_a_symlink_to_the_tip_from_recording(case, tmp_path):
    link = tmp_path / "link.h5"
    link.symlink_to(case["rec"])
    msg = refused(["design", str(case["model"]), "--method", "pole-placement", "--tip-from", str(case["rec"]),
                   "-e", "noise_1", "-o", str(link)], [case["rec"], case["model"]], str(link), tmp_path)
    assert "inputs are never modified" in msg and link.is_symlink()


def test_design_output_is_the_friction_file(case, tmp_path):
    from flexid.results import Result

    fric = tmp_path / "fric.h5"
    Result(method="friction.breakaway", names=("Fm",), values=[5.9], units=("N*m",)).save(fric)
    refused(["design", str(case["model"]), "--method", "pole-placement", "--tip", "123.4,0.84", "--friction",
             str(fric), "-o", str(fric)], [fric, case["model"]], f"{fric}: is an input", tmp_path)


@pytest.fixture(scope="module")
def ctrl_file(beam):
    """A pole-placement controller designed from the model (once per module)."""
    c = beam["dir"] / "ctrl.h5"
    r = _runner().invoke(app, ["design", str(beam["model"]), "--method", "pole-placement", "--tip", "123.4,0.84",
                               "-o", str(c)])
    assert r.exit_code == 0, r.output
    return c


@pytest.fixture()
def controller(ctrl_file, tmp_path):
    c = tmp_path / "ctrl.h5"
    shutil.copy(ctrl_file, c)
    return c


def test_validate_output_is_the_plant_params_json(controller, tmp_path):
    pp = tmp_path / "pp.json"
    pp.write_text(json.dumps({"f1": 4.9}))
    refused(["validate", str(controller), "--plant", "one-link-beam", "--task", "one-link-6.4.3",
             "--plant-params", str(pp), "-o", str(pp)], [pp, controller], f"{pp}: is an input", tmp_path)


def test_validate_output_is_the_plant_params_result(controller, tmp_path):
    from flexid.results import Result

    pp = tmp_path / "pp.h5"
    Result(method="regress", names=("f1",), values=[4.9], units=("Hz",)).save(pp)
    refused(["validate", str(controller), "--plant", "one-link-beam", "--task", "one-link-6.4.3",
             "--plant-params", str(pp), "-o", str(pp)], [pp, controller], f"{pp}: is an input", tmp_path)


def test_spring_output_is_a_result_named_in_the_table(case, tmp_path):
    table = tmp_path / "table.json"
    table.write_text(json.dumps([{"result": str(case["h1"]), "kind": "resonance", "input": "torque",
                                  "output": "strain"}]))
    refused(["spring", "stepped-sine", "--plant", "kuka-ir161", "--table", str(table), "--param", "Kj2",
             "-o", str(case["h1"])], [table, case["h1"]], f"{case['h1']}: is an input", tmp_path)


# ----------------------------------------------------------------------------- batch outputs
@pytest.fixture()
def data(tmp_path):
    (tmp_path / "data").mkdir()
    return [recording(tmp_path / "data" / f"rec{i}.h5", i) for i in range(2)]


@pytest.mark.parametrize("target, what", [
    ("../data/rec0.h5", "an input of the job"),
    ("rec1/fit.h5", "the result file of task rec1/fit"),
    ("../job.toml", "the job file"),
])
def test_batch_report_file_is_an_input_or_a_result(data, tmp_path, target, what):
    job = job_file(tmp_path, extra=f'\n[report]\nfile = "{target}"\n')
    msg = refused(["batch", str(job), "--no-progress"], [*data, job], f"{(tmp_path / 'out' / target)}: is {what}",
                  tmp_path)
    assert "report.file" in msg
    assert not list((tmp_path / "out").rglob("*.h5")) if (tmp_path / "out").exists() else True


def test_batch_report_file_is_a_result_of_an_earlier_run(data, tmp_path):
    job = job_file(tmp_path)
    code, s = batch([str(job)])
    assert code == 0 and s["ok"] == 4
    res = tmp_path / "out" / "rec0" / "fit.h5"
    job_file(tmp_path, extra='\n[report]\nfile = "rec0/fit.h5"\n')
    refused(["batch", str(job), "--no-progress", "--force"], [*data, res], f"{res}: is the result file", tmp_path)


def test_two_jobs_one_output_folder(data, tmp_path):
    a = job_file(tmp_path, name="a", file="a.toml")
    b = job_file(tmp_path, name="b", file="b.toml")
    code, s = batch([str(a)])
    assert code == 0 and s["ok"] == 4
    results = sorted((tmp_path / "out").rglob("*.h5"))
    msg = refused(["batch", str(b), "--no-progress"], [*data, *results], f"{tmp_path / 'out'}: output folder of",
                  tmp_path)
    assert str(a) in msg and "--force" in msg
    code, s = batch([str(a)])  # the owner still reuses its results
    assert code == 0 and s["cached"] == 4
    code, s = batch([str(b), "--force"])  # told to share
    assert code == 0 and s["ok"] == 4


# ----------------------------------------------------------------------------- stale results
def _linked_recording(tmp: Path, kind: str) -> tuple[Path, Path]:
    """A recording whose signals live in another file: HDF5 external links or virtual datasets."""
    (tmp / "data").mkdir(exist_ok=True)
    src = tmp / "data" / "signals.bin"
    u, y = signals(1)
    with h5py.File(src, "w") as f:
        f["torque"], f["theta"] = u, y
    rec = tmp / "data" / "linked.h5"
    with h5py.File(rec, "w") as f:
        f.attrs["flexid_format"], f.attrs["source"] = 1, "synthetic"
        g = f.create_group("experiments").create_group("noise_1")
        g.attrs["kind"], g.attrs["sample_rate"] = "random", FS
        for name, units in (("torque", "N*m"), ("theta", "rad")):
            if kind == "external":
                g[name] = h5py.ExternalLink(str(src), f"/{name}")
            else:
                lay = h5py.VirtualLayout(shape=(len(u),), dtype="f8")
                lay[:] = h5py.VirtualSource(str(src), f"/{name}", shape=(len(u),))
                g.create_virtual_dataset(name, lay)
            g[name].attrs["units"] = units
    return rec, src


@pytest.mark.parametrize("kind", ["external", "virtual"])
def test_linked_signals_change_recomputes(tmp_path, kind):
    from flexid.results import load_result

    rec, src = _linked_recording(tmp_path, kind)
    job = job_file(tmp_path)
    code, s = batch([str(job)])
    assert code == 0 and s["ok"] == 2, s
    before = load_result(tmp_path / "out" / "linked" / "fit.h5").values
    h = sha(rec)
    u, y = signals(7)  # the linked file changes; the recording itself does not
    with h5py.File(src, "r+") as f:
        f["torque"][...], f["theta"][...] = u, y
    assert sha(rec) == h
    code, s = batch([str(job)])
    assert code == 0 and s["cached"] == 0 and s["ok"] == 2, s
    after = load_result(tmp_path / "out" / "linked" / "fit.h5").values
    assert not np.allclose(before, after)
    code, s = batch([str(job)])
    assert s["cached"] == 2  # and nothing changed since: reused


def test_input_glob_never_matches_the_output_folder(tmp_path, data):
    job = job_file(tmp_path, inputs='"**/*.h5"', output="out")
    code, s = batch([str(job)])
    assert code == 0 and s["tasks"] == 4 and s["ok"] == 4, s
    code, s = batch([str(job)])
    assert code == 0 and s["tasks"] == 4 and s["cached"] == 4 and s["failed"] == 0, s


# ----------------------------------------------------------------------------- named pipes
def _in_child(args: list[str], fifo: Path, timeout: float = 15.0):
    """Invoke the CLI in a forked child (h5py holds the GIL while an open blocks); kill it if it blocks."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    rd, wr = ctx.Pipe(duplex=False)

    def go() -> None:
        r = _runner().invoke(app, args)
        wr.send((r.exit_code, r.stdout, r.stderr))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # fork with threads (3.12+)
        p = ctx.Process(target=go, daemon=True)
        p.start()
    ok = rd.poll(timeout)
    if not ok:
        p.kill()
        p.join()
        pytest.fail(f"flexid {' '.join(args)} blocked on the named pipe {fifo}")
    code, out, err = rd.recv()
    p.join(5)
    return code, out, err


@pytest.mark.parametrize("where", ["recording", "plant-params", "job-input"])
def test_named_pipe_is_refused(tmp_path, where, controller):
    fifo = tmp_path / "pipe.h5"
    os.mkfifo(fifo)
    if where == "recording":
        args = ["inspect", str(fifo)]
    elif where == "plant-params":
        args = ["validate", str(controller), "--plant", "one-link-beam", "--task", "one-link-6.4.3", "--plant-params",
                str(fifo)]
    else:
        job = job_file(tmp_path, inputs=f'"{fifo}"')
        args = ["batch", str(job), "--no-progress"]
    code, out, stderr = _in_child(args, fifo)
    err = [ln for ln in stderr.splitlines() if ln.strip()]
    assert code == 2 and len(err) == 1, out + stderr
    assert str(fifo) in err[0] and "named pipe" in err[0] and "Traceback" not in stderr
    assert not leftovers(tmp_path)


# ----------------------------------------------------------------------------- processes and pools
def _children(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from /proc)."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            ppid = int(stat[stat.rfind(")") + 2:].split()[1])
            kids.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rfind(")") + 2:].split()[0] not in ("Z", "X")


def _workers(runner_pid: int) -> list[int]:
    """The pool workers: children of the forkserver (or of the runner with spawn)."""
    out = []
    for c in _children(runner_pid):
        try:
            cmd = Path(f"/proc/{c}/cmdline").read_bytes()
            ppid = int(Path(f"/proc/{c}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError):
            continue
        if b"resource_tracker" in cmd or (ppid == runner_pid and b"forkserver" in cmd):
            continue  # the helpers, not workers
        out.append(c)
    return out


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")


@needs_proc
@pytest.mark.slow  # a real pool in a subprocess: 10-25 s, most of it starting Python and the forkserver
def test_killing_one_worker_fails_only_its_task(tmp_path):
    (tmp_path / "data").mkdir()
    inputs = [recording(tmp_path / "data" / f"rec{i}.h5", i, n=300000) for i in range(5)]
    before = {p: sha(p) for p in inputs}
    job = job_file(tmp_path, workers=2)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "cli.main", "batch", str(job), "--no-progress", "--json"],
                         cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    victim = None
    t0 = time.time()
    while time.time() - t0 < 60 and p.poll() is None:
        ws = _workers(p.pid)
        if len(ws) == 2 and list((tmp_path / "out").rglob("rec*/*.h5")):
            victim = ws[0]
            os.kill(victim, signal.SIGKILL)
            break
        time.sleep(0.02)
    out, err = p.communicate(timeout=120)
    assert victim is not None, "the run ended before a worker could be killed"
    assert "Traceback" not in err, err
    s = json.loads(out)
    assert p.returncode == 1 and s["tasks"] == 10, s
    assert s["failed"] == 1, s["failures"]
    assert s["ok"] == 9
    e = s["failures"][0]["error"]
    assert f"worker process {victim}" in e and "SIGKILL" in e, e
    assert not leftovers(tmp_path)
    assert {q: sha(q) for q in inputs} == before


@needs_proc
@pytest.mark.slow  # a real pool in a subprocess (see above); the fast twin is test_worker_watchdog_*
def test_workers_exit_when_the_runner_is_killed(tmp_path):
    (tmp_path / "data").mkdir()
    for i in range(8):
        recording(tmp_path / "data" / f"rec{i}.h5", i, n=300000)
    job = job_file(tmp_path, workers=2)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "cli.main", "batch", str(job), "--no-progress"], cwd=tmp_path,
                         env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    kids: set[int] = set()
    while time.time() - t0 < 60 and p.poll() is None:
        if len(_workers(p.pid)) == 2 and list((tmp_path / "out").rglob("rec*/*.h5")):
            kids = _children(p.pid)
            break
        time.sleep(0.02)
    assert kids, "the run ended before it could be killed"
    os.kill(p.pid, signal.SIGKILL)  # the runner only, not its process group
    p.wait()
    t1 = time.time()
    while time.time() - t1 < 5 and any(_alive(k) for k in kids):
        time.sleep(0.05)
    left = [k for k in kids if _alive(k)]
    for k in left:  # do not leave them to the next test
        os.kill(k, signal.SIGKILL)
    assert not left, f"{len(left)} of {len(kids)} child processes outlived the runner"
    n = len(list((tmp_path / "out").rglob("rec*/*.h5")))
    time.sleep(0.5)
    assert len(list((tmp_path / "out").rglob("rec*/*.h5"))) == n  # nobody writes results any more


_CHAIN = """
import os, subprocess, sys, time
if sys.argv[1] == "runner":
    subprocess.Popen([sys.executable, "-c", sys.argv[2], "worker", sys.argv[2], str(os.getpid())])
    time.sleep(60)
else:
    import importlib.util
    spec = importlib.util.spec_from_file_location("wi", {root!r} + "/flexid/batch/_worker_init.py")
    wi = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(wi)
    wi.init_worker(1, int(sys.argv[3]))
    print(os.getpid(), flush=True)
    time.sleep(60)
"""


@needs_proc
def test_worker_watchdog_exits_when_the_runner_is_killed(tmp_path):
    """The pool initializer (flexid.batch._worker_init.init_worker) on a runner -> worker chain, without numpy."""
    code = _CHAIN.format(root=str(ROOT))
    p = subprocess.Popen([sys.executable, "-c", code, "runner", code], stdout=subprocess.PIPE, text=True)
    worker = int(p.stdout.readline())
    assert _alive(worker)
    time.sleep(0.3)
    assert _alive(worker)  # a live runner keeps it
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    t0 = time.time()
    while time.time() - t0 < 3 and _alive(worker):
        time.sleep(0.02)
    gone = not _alive(worker)
    if not gone:
        os.kill(worker, signal.SIGKILL)
    assert gone, "the worker outlived its runner"
