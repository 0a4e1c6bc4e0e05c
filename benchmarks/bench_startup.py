"""Start-up benchmark (issue 13.4): whole ``flexid`` processes against baselines of the same run.

Each process is started ``REPEAT`` times; the table gives the best wall time and the best
CPU time (user + sys of the child, which a loaded, shared machine disturbs less) and the
differences against

* ``python -c pass`` (the interpreter alone),
* the imports the command's own computation needs (``numpy, h5py`` for ``inspect``,
  ``numpy, h5py, scipy.signal`` for ``arx``; nothing for ``--help``),
* the library call alone as a process (imports + ``read`` + ``fit_arx``, no CLI).

Goals: ``flexid --help`` and ``flexid inspect`` at most 0.3 s over ``python -c pass``;
any command at most 0.3 s over the imports its own computation needs. The largest
imports of each command come from ``python -X importtime``.

Run: ``.venv/bin/python benchmarks/bench_startup.py [REPEAT]``.
"""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "datasets" / "one_link_beam.h5"
REPEAT = 7
GOAL = 0.3  # s
PY = sys.executable
ARX = ["arx", str(DATA), "-e", "noise_1", "--input", "torque", "--output", "strain", "--na", "2", "--nb", "2",
       "--nk", "1", "--solver", "iv"]
LIB_ARX = ("from flexid.data import read; from flexid.identify.arx import fit_arx; "
           f"r = read({str(DATA)!r}); fit_arx(r['noise_1'], input='torque', output='strain', na=2, nb=2, nk=1, "
           "solver='iv', recording=r)")

#: label -> argv (after the interpreter)
PROCESSES: dict[str, list[str]] = {
    "python -c pass": ["-c", "pass"],
    "python -c 'import numpy, h5py'": ["-c", "import numpy, h5py"],
    "python -c 'import numpy, h5py, scipy.signal'": ["-c", "import numpy, h5py, scipy.signal"],
    "library: read + fit_arx": ["-c", LIB_ARX],
    "flexid --help": ["-m", "cli.main", "--help"],
    "flexid inspect one_link_beam.h5": ["-m", "cli.main", "inspect", str(DATA)],
    "flexid arx ... --solver iv": ["-m", "cli.main", *ARX],
}
#: command -> (baseline of its own imports, goal over python -c pass?)
COMMANDS = {
    "flexid --help": ("python -c pass", True),
    "flexid inspect one_link_beam.h5": ("python -c 'import numpy, h5py'", True),
    "flexid arx ... --solver iv": ("python -c 'import numpy, h5py, scipy.signal'", False),
}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def run_once(argv: list[str]) -> tuple[float, float]:
    """Wall time and child CPU time (user + sys) [s] of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run([PY, *argv], cwd=ROOT, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{argv}: exit {proc.returncode}: {proc.stderr.decode()[-500:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def measure(repeat: int) -> dict[str, tuple[float, float]]:
    """Best wall and best CPU time of each process; the processes interleaved, so that a
    burst of load on the shared machine hits every one of them alike."""
    walls: dict[str, list[float]] = {k: [] for k in PROCESSES}
    cpus: dict[str, list[float]] = {k: [] for k in PROCESSES}
    for k, argv in PROCESSES.items():  # warm the file cache and the .pyc files
        run_once(argv)
    for _ in range(repeat):
        for k, argv in PROCESSES.items():
            w, c = run_once(argv)
            walls[k].append(w)
            cpus[k].append(c)
    return {k: (min(walls[k]), min(cpus[k])) for k in PROCESSES}


def library_call(repeat: int) -> float:
    """The ARX command's own work in-process: read + fit_arx [s], best of ``repeat``."""
    code = ("import time; " + LIB_ARX.split("; r = ")[0] + "\n"
            f"ts = []\nfor _ in range({repeat}):\n    t = time.perf_counter(); "
            + "r = " + LIB_ARX.split("; r = ")[1] + "; ts.append(time.perf_counter() - t)\nprint(min(ts))")
    out = subprocess.run([PY, "-c", code], cwd=ROOT, env=_env(), capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def heaviest_imports(argv: list[str], n: int = 4) -> str:
    """The ``n`` largest top-level imports (cumulative) of one process, from ``-X importtime``."""
    proc = subprocess.run([PY, "-X", "importtime", *argv], cwd=ROOT, env=_env(), stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    tops = []
    for line in proc.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| ( *)(\S+)", line)
        if m and len(m.group(2)) <= 1:  # a top-level import of this process
            tops.append((int(m.group(1)) / 1e6, m.group(3)))
    tops.sort(reverse=True)
    return ", ".join(f"{name} {t:.2f}" for t, name in tops[:n])


def main(repeat: int = REPEAT) -> None:
    load0 = os.getloadavg()[0]
    best = measure(repeat)
    lib = library_call(repeat)
    load1 = os.getloadavg()[0]
    base_w, base_c = best["python -c pass"]
    print(f"## Start-up (benchmarks/bench_startup.py): whole processes, best of {repeat}\n")
    print("Wall and CPU (user + sys) time of each process, and the differences against `python -c pass` "
          "and against the imports the command's own computation needs, all measured in this run "
          "(the processes interleaved). `python -m cli.main` stands for `flexid`.\n")
    print("| process | wall [s] | CPU [s] | wall over `python -c pass` [s] | CPU over `python -c pass` [s] |")
    print("|---|---:|---:|---:|---:|")
    for k, (w, c) in best.items():
        print(f"| `{k}` | {w:.3f} | {c:.3f} | {w - base_w:+.3f} | {c - base_c:+.3f} |")
    print()
    print(f"The ARX command's computation in-process (read + fit_arx, best of {repeat}): {lib:.3f} s.\n")
    print("| command | over its own imports: wall / CPU [s] | goal | met (CPU) | largest imports [s] |")
    print("|---|---:|---|---|---|")
    for k, (baseline, vs_pass) in COMMANDS.items():
        w, c = best[k]
        bw, bc = best[baseline]
        extra_w, extra_c = w - bw, c - bc
        if k.startswith("flexid arx"):  # its computation is part of the command, not of the overhead
            extra_w, extra_c = extra_w - lib, extra_c - lib
        goal = f"<= {GOAL} s over `{baseline}`" + (" and over `python -c pass`" if vs_pass and baseline != "python -c pass" else "")
        met = extra_c <= GOAL and (not vs_pass or c - base_c <= GOAL)
        print(f"| `{k}` | {extra_w:+.3f} / {extra_c:+.3f} | {goal} | {'yes' if met else 'no'} | "
              f"{heaviest_imports(PROCESSES[k])} |")
    lw, lc = best["library: read + fit_arx"]
    aw, ac = best["flexid arx ... --solver iv"]
    print(f"\n`flexid arx` over the library doing the same work as a process: {aw - lw:+.3f} s wall, "
          f"{ac - lc:+.3f} s CPU (the CLI: typer, its pydantic coercion layer, the command modules).")
    print(f"\nLoad average (1 min) at the start / end of the run: {load0:.1f} / {load1:.1f} on {os.cpu_count()} cores; "
          "above the core count the wall times, and to a lesser degree the CPU times, are inflated.")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else REPEAT)
