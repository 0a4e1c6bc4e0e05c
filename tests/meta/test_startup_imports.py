"""Start-up (issue 13.4): a module imports what it uses, where it uses it.

Checked in a fresh interpreter: the CLI's help and the ARX and inspect commands do not
load pandas, cvxpy, dask, rich or the report; ``--help`` loads no numerical library.
Timings are in benchmarks/bench_startup.py (not a test: the machine is shared).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("pandas", "cvxpy", "dask", "rich", "flexid.report", "matplotlib")


def _loaded(code: str) -> set[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys, json\nprint(json.dumps(sorted(sys.modules)))"],
                         cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def _run_cli(args: list[str]) -> str:
    return ("import contextlib, io\nfrom cli.main import app\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            f"    try:\n        app({args!r}, prog_name='flexid')\n    except SystemExit:\n        pass\n")


def _heavy(mods: set[str], extra: tuple[str, ...] = ()) -> list[str]:
    return sorted(m for m in mods if any(m == h or m.startswith(h + ".") for h in HEAVY + extra))


def test_help_loads_no_numerical_library():
    assert _heavy(_loaded(_run_cli(["--help"])), ("numpy", "scipy", "h5py")) == []


@pytest.mark.parametrize("args", [
    ["inspect", "datasets/one_link_beam.h5"],
    ["arx", "datasets/one_link_beam.h5", "-e", "noise_1", "-u", "torque", "-y", "strain", "--na", "2", "--nb", "2"],
])
def test_commands_load_only_what_they_use(args):
    mods = _loaded(_run_cli(args))
    assert _heavy(mods) == []
    assert "flexid.identify.regression" not in mods and "flexid.identify.stepped_sine" not in mods
    if args[0] == "inspect":
        assert not any(m == "scipy.signal" or m.startswith("flexid.identify") for m in mods)
