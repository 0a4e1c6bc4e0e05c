"""SCARA S600 closed loop (Farah Table 3 task): real-time factor and the Table 5 sweep time.

* One closed-loop simulation of the Table 3 task, 2 s at a 1 kHz control rate, for each
  law (``flexid.validate.scara.simulate_task``, 6 RK4 substeps): ``integrate``'s scalar
  fast path, taken because the plant declares its motors decoupled in M
  (``Plant.rotor_dynamics``), against its general numpy path on the same plant with the
  declaration removed (same controller, same results to rounding): real-time factor =
  simulated time / wall time (target >= 2).
* The Table 5 sweep (inertia 6 x 2 %, stiffness 5 x 1 %, damping 5 x 1 %, plus the
  nominal cases) with ``ProcessPoolExecutor(2)`` against one worker (target < 120 s).
"""

from __future__ import annotations

import os
import time

import numpy as np

from flexid.control.scara import TABLE3_Q0, design_scara
from flexid.plants.scara_s600 import ScaraS600
from flexid.simulate.integrate import integrate
from flexid.validate.scara import sensitivity, simulate_task

T_R = {"mbc": 0.0125, "rigid-ct": 0.27, "ff-pd": 0.21}
SWEEP = (("inertia", 6), ("stiffness", 5), ("damping", 5))


class _General(ScaraS600):
    """The same plant without its rotor declaration: integrate's general loop."""

    def rotor_dynamics(self):
        return None


def _sweep(workers: int) -> float:
    t0 = time.perf_counter()
    for p, n in SWEEP:
        sensitivity(p, n, t_r0=T_R["mbc"], workers=workers)
    return time.perf_counter() - t0


def main() -> None:
    plant = ScaraS600()
    lines = ["## SCARA S600 closed loop (Farah Table 3 task, 2 s at 1 kHz)", "",
             f"{os.cpu_count()} cores. Real-time factor = 2 s simulated / wall time (target >= 2). "
             "`simulate_task` runs `integrate`'s scalar fast path (the plant declares its motors decoupled "
             "in M); 'general path' is `integrate` on the same plant without the declaration.", "",
             "| law | t_r5% [s] | simulate_task (fast path) [s] | real-time factor | general path [s] | "
             "RTF general | general / fast |",
             "|---|---|---|---|---|---|---|"]
    for law, t_r in T_R.items():
        ctrl = design_scara(law, t_r, plant)
        simulate_task(ctrl, plant, duration=0.1)  # warm-up
        t0 = time.perf_counter()
        simulate_task(ctrl, plant, duration=2.0, substeps=6)
        w = time.perf_counter() - t0
        ctrl.reset()
        t0 = time.perf_counter()
        integrate(_General(), fs=1000.0, n_samples=2000, controller=ctrl,
                  q0=np.concatenate([TABLE3_Q0, TABLE3_Q0]), substeps=6)
        g = time.perf_counter() - t0
        lines.append(f"| {law} | {t_r:g} | {w:.3f} | {2.0 / w:.2f}x | {g:.3f} | {2.0 / g:.2f}x | {g / w:.2f} |")
    s2 = _sweep(2)
    s1 = _sweep(1)
    n = sum(n + 1 for _, n in SWEEP)
    lines += ["", f"Table 5 sweep ({n} closed-loop runs, MBC at t_r5% = {T_R['mbc']} s): "
              f"{s2:.1f} s with ProcessPoolExecutor(2), {s1:.1f} s with one worker "
              f"(speed-up {s1 / s2:.2f}x; target < 120 s).", ""]
    print("\n".join(lines))


if __name__ == "__main__":
    main()
