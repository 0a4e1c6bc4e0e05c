"""Results for the report tests: an ARX fit, a measured FRF and a stepped-sine fit (simulated)."""

from __future__ import annotations

import warnings

import numpy as np
from scipy import signal as ss

from flexid.data import Experiment, Recording, Segments, Signal, write
from flexid.errors import FlexidWarning
from flexid.identify import fit_arx, fit_frf, measure_frf

FS = 200.0
EVIL = "<script>document.title='PWNED'</script><img src=x onerror=\"document.title='PWNED'\">"


def _pair(f, z):
    w = 2 * np.pi * f
    p = np.exp((-z * w + 1j * w * np.sqrt(1 - z * z)) / FS)
    return np.real(np.poly([p, np.conj(p)]))


A, B = _pair(5.0, 0.05), [0, 0.01, 0.005]


def make_results(tmp_path, *, description: str = "beam"):
    rng = np.random.default_rng(0)
    u = rng.standard_normal(4000)
    y = ss.lfilter(B, A, u) + 1e-4 * rng.standard_normal(u.size)
    noise = Experiment("noise_1", "random", [Signal("torque", u, "N*m"), Signal("theta", y, "rad")], FS,
                       notes=description)
    freqs = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 15.0])
    us, starts, stops, k = [], [], [], 0
    for f in freqs:
        n = int(round(40 * FS / f))
        us.append(np.sin(2 * np.pi * f * np.arange(n) / FS))
        starts.append(k)
        k += n
        stops.append(k)
    su = np.concatenate(us)
    sy = ss.lfilter(B, A, su) + 1e-5 * rng.standard_normal(su.size)
    sine = Experiment("stepped_sine", "stepped_sine", [Signal("torque", su, "N*m"), Signal("theta", sy, "rad")], FS,
                      segments=Segments(freqs, np.array(starts), np.array(stops)))
    path = tmp_path / "rec.h5"
    write(Recording([noise, sine], description=description, nominal={"a1": (float(A[1]), "1")},
                    truth={"a1": (float(A[1]), "1"), "a2": (float(A[2]), "1")}), path)
    from flexid.data import read

    rec = read(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        arx = fit_arx(["noise_1"], recording=rec, input="torque", output="theta", na=2, nb=1, nk=1, name="arx")
        frf = measure_frf(rec.experiment("stepped_sine"), input="torque", output="theta")
        ssr = fit_frf(frf, na=2, nb=1, nk=1)
    from flexid.results import input_ref

    frf = frf.replace(inputs=(input_ref(rec, "stepped_sine"),))
    ssr = ssr.replace(inputs=(input_ref(rec, "stepped_sine"),))
    return path, [arx, frf, ssr]
