"""Simulator speed against scipy's LSODA at equal or better accuracy (foundation issue).

10 s of the two-link flexible-joint plant (Table 8.1 parameters) under band-limited
random torques held by a zero-order hold, output at 1 kHz. Both integrators are
compared with a tight reference (DOP853, rtol 1e-10, integrated interval by interval
so the input steps fall on interval boundaries). Coulomb friction is switched off for
the accuracy comparison because LSODA has no stick-slip model (with sgn() it chatters
at every velocity reversal); the flexid time with friction on is reported too.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from flexid.plants import get_plant
from flexid.signals.excitation import band_limited_noise
from flexid.simulate import integrate


def _inputs(N: int, fs: float) -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.vstack([band_limited_noise(N, fs, cutoff_hz=20.0, rms=20.0, rng=rng),
                      band_limited_noise(N, fs, cutoff_hz=20.0, rms=4.0, rng=rng)])


def _reference(plant, u, fs):
    n = plant.n
    x = np.zeros(2 * n)
    out = np.empty((n, u.shape[1]))
    for k in range(u.shape[1]):
        out[:, k] = x[:n]
        uk = u[:, k]
        sol = solve_ivp(lambda t, z: np.concatenate([z[n:], plant.accelerations(z[:n], z[n:], uk)]),
                        (0.0, 1.0 / fs), x, method="DOP853", rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
    return out


def _lsoda(plant, u, fs):
    n = plant.n
    N = u.shape[1]

    def rhs(t, z):
        k = min(int(t * fs), N - 1)
        return np.concatenate([z[n:], plant.accelerations(z[:n], z[n:], u[:, k])])

    t_eval = np.arange(N) / fs
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), np.zeros(2 * n), method="LSODA", rtol=1e-6, t_eval=t_eval)
    return sol.y[:n]


def main() -> dict:
    fs, T = 1000.0, 10.0
    N = int(T * fs)
    plant = get_plant("two-link-flexible-joint", Fm1=0.0, Fm2=0.0)
    u = _inputs(N, fs)
    t0 = time.perf_counter()
    tr = integrate(plant, fs=fs, n_samples=N, u=u)
    t_flexid = time.perf_counter() - t0
    t0 = time.perf_counter()
    q_ls = _lsoda(plant, u, fs)
    t_lsoda = time.perf_counter() - t0
    ref = _reference(plant, u, fs)
    scale = np.abs(ref).max()
    e_flexid = np.abs(tr.q - ref).max() / scale
    e_lsoda = np.abs(q_ls - ref).max() / scale
    plant_f = get_plant("two-link-flexible-joint")
    t0 = time.perf_counter()
    integrate(plant_f, fs=fs, n_samples=N, u=u)
    t_friction = time.perf_counter() - t0
    res = {"flexid_s": t_flexid, "lsoda_s": t_lsoda, "ratio": t_flexid / t_lsoda, "err_flexid": e_flexid,
           "err_lsoda": e_lsoda, "substeps": tr.substeps, "flexid_with_friction_s": t_friction}
    print("## Simulator: 10 s of the two-link plant, 1 kHz output\n")
    print("| integrator | time [s] | max angle error / motion |")
    print("|---|---|---|")
    print(f"| flexid RK4 + ZOH ({tr.substeps} substep/sample) | {t_flexid:.3f} | {e_flexid:.2e} |")
    print(f"| solve_ivp LSODA rtol=1e-6 | {t_lsoda:.3f} | {e_lsoda:.2e} |")
    print(f"\nratio flexid / LSODA = **{res['ratio']:.2f}** (target <= 1 at equal or better accuracy); "
          f"flexid with stick-slip Coulomb friction on: {t_friction:.3f} s\n")
    return res


if __name__ == "__main__":
    main()
