"""Small synthetic recordings and job files for the batch tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import signal as ss

from flexid.data import Experiment, Recording, Signal, write

FS = 200.0


def pair(f: float, z: float) -> np.ndarray:
    w = 2 * np.pi * f
    p = np.exp((-z * w + 1j * w * np.sqrt(1 - z * z)) / FS)
    return np.real(np.poly([p, np.conj(p)]))


def make_recording(path: Path, seed: int, n: int = 2000, *, signal_name: str = "theta",
                   description: str | None = None) -> Path:
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = ss.lfilter([0, 0.01, 0.005], pair(5.0 + 0.1 * seed, 0.03), u) + 1e-4 * rng.standard_normal(n)
    e = Experiment("noise_1", "random", [Signal("torque", u, "N*m"), Signal(signal_name, y, "rad")], FS)
    write(Recording([e], description=description), path)
    return path


JOB = """\
name = "t"
description = "test job"
inputs = ["data/*.h5"]
output = "out"
workers = 1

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
"""


def make_job(tmp: Path, n_inputs: int = 3, *, n: int = 2000, bad: int | None = None, text: str = JOB) -> Path:
    (tmp / "data").mkdir(exist_ok=True)
    for i in range(n_inputs):
        make_recording(tmp / "data" / f"rec{i:03d}.h5", i, n, signal_name="other" if i == bad else "theta")
    p = tmp / "job.toml"
    p.write_text(text)
    return p
