"""The end-to-end demo (``make demo``, ``flexid demo``) on the embedded datasets.

Identify (ARX and stepped sine on the one-link beam; friction, staged regression and
springs on the two-link setup), design, validate, and report. Each step is a batch step
(:mod:`flexid.batch.steps`), i.e. the same library function the CLI calls; steps whose
pipeline is not installed yet are listed in :attr:`DemoSummary.unavailable` instead of
failing. Results go to ``<out>/<dataset>/<input>/<step>.h5``, the report to
``<out>/report.html``. Nothing is printed: :func:`run_demo` returns a :class:`DemoSummary`.

To add a pipeline to the demo, append its step to :data:`DEMO_STEPS` (the options are
those of the library function, exactly as in a job file).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from flexid.batch.job import Job, Step
from flexid.batch.runner import BatchSummary, run_job
from flexid.batch.steps import STEPS, check_options
from flexid.errors import ConfigError

__all__ = ["DEMO_STEPS", "DemoStep", "DemoSummary", "run_demo", "default_out"]

#: dataset -> steps (name, run, experiments, uses, options), in order
DEMO_STEPS: dict[str, list[dict[str, Any]]] = {
    "one_link_beam": [
        {"name": "H1", "run": "arx", "experiments": ["noise_1"],
         "options": {"input": "torque", "output": "strain", "na": 2, "nb": 0, "nk": 1, "prefilter": [2, 10.0],
                     "validate_on": ["noise_2"]}},
        {"name": "H2", "run": "arx", "experiments": ["noise_1"],
         "options": {"input": "strain", "output": "theta_m", "na": 2, "nb": 2, "nk": 0,
                     "fixed_den": [1.0, -2.0, 1.0], "prefilter": [2, 10.0]}},
        {"name": "H3", "run": "arx.series", "uses": {"h1": "H1", "h2": "H2"}},
        {"name": "FRF", "run": "frf", "experiments": ["stepped_sine"],
         "options": {"input": "torque", "output": ["theta_m", "strain"]}},
        {"name": "SS", "run": "frf.fit", "uses": {"frf": "FRF"}, "options": {"output": "theta_m", "na": 2, "nb": 3, "nk": 1,
                                                                       "den_factor": [1.0, -2.0, 1.0]}},
        {"name": "H3_vs_FRF", "run": "compare", "uses": {"model": "H3", "frf": "FRF"}, "options": {"output": "theta_m"}},
        # design + validate (thesis 6.4): state feedback from the identified series model, tracking the
        # tip through the static relation of eq. 6.6 fitted on the same record, closed loop on the beam
        {"name": "TIP", "run": "tip_relation", "experiments": ["noise_1"]},
        {"name": "pole_placement", "run": "design.validate", "uses": {"model": "H3", "tip": "TIP"},
         "options": {"method": "pole-placement", "plant": "one-link-beam", "task": "one-link-6.4.3"}},
        {"name": "lqr", "run": "design.validate", "uses": {"model": "H3", "tip": "TIP"},
         "options": {"method": "lqr", "plant": "one-link-beam", "task": "one-link-6.4.3"}},
        {"name": "beam_control", "run": "validate.compare", "uses": {"pp": "pole_placement", "lqr": "lqr"},
         "options": {"labels": ["pole placement", "LQR"]}},
    ],
    "two_link": [
        {"name": "regress", "run": "regress", "options": {"template": "two-link"}},
        # the run-down needs the rotor inertia: the one the regression identified (thesis 8.3 step 1)
        {"name": "friction1", "run": "friction.rundown", "experiments": ["stand1_rundown_pos", "stand1_rundown_neg"],
         "uses": {"regress": "regress"}, "options": {"inertia": "result:regress:Im1"}},
        # design + validate (thesis 8.5): generalized vs rigid decoupling from the identified model
        {"name": "decoupling", "run": "design.validate", "uses": {"model": "regress"},
         "options": {"method": "decoupling", "plant": "two-link-flexible-joint", "task": "two-link-line",
                     "design_options": {"task": "two-link-line", "fill_defaults": ["l1", "l2"]}}},
        {"name": "rigid", "run": "design.validate", "uses": {"model": "regress"},
         "options": {"method": "rigid-decoupling", "plant": "two-link-flexible-joint", "task": "two-link-line",
                     "design_options": {"task": "two-link-line", "fill_defaults": ["l1", "l2"]}}},
        {"name": "controllers", "run": "validate.compare", "uses": {"decoupling": "decoupling", "rigid": "rigid"},
         "options": {"labels": ["generalized decoupling", "rigid decoupling"]}},
    ],
    "scara_s600": [
        # k1, k2, c1, c2 from the modal tests (Farah eq. 4, 2.4.3), then the three control laws of
        # Farah Table 4 designed on that model and run on the simulated robot
        {"name": "modal", "run": "spring.modal_data", "experiments": ["modal_q2_0", "modal_q2_45", "modal_q2_90"]},
        {"name": "table4", "run": "scara.compare", "uses": {"params": "modal"}, "options": {"workers": 2}},
    ],
}


@dataclass(frozen=True)
class DemoStep:
    """One step of the demo: where it ran, how it went, one line of numbers."""

    dataset: str
    name: str
    run: str
    status: str
    seconds: float
    headline: str = ""
    error: str | None = None
    result_file: str | None = None


@dataclass(frozen=True)
class DemoSummary:
    """What :func:`run_demo` did."""

    out: Path
    report: Path | None
    steps: tuple[DemoStep, ...]
    unavailable: tuple[str, ...]
    seconds: float
    batches: tuple[BatchSummary, ...] = field(default=(), repr=False)

    @property
    def ok(self) -> bool:
        return self.report is not None and all(s.status != "failed" for s in self.steps)

    def text(self) -> str:
        """The short summary ``flexid demo`` prints."""
        lines = [f"flexid demo: {len(self.steps)} steps in {self.seconds:.1f} s"]
        for s in self.steps:
            lines.append(f"  {s.dataset:14s} {s.name:15s} {s.run:18s} {s.status:7s} {s.headline or (s.error or '')}")
        if self.unavailable:
            lines.append("  not available yet: " + ", ".join(self.unavailable))
        lines.append(f"report: {self.report}")
        return "\n".join(lines)


def default_out() -> Path:
    """``reports/_build/demo`` of the repository."""
    return Path(__file__).resolve().parents[1] / "reports" / "_build" / "demo"


def _headline(path: str | None) -> str:
    if not path:
        return ""
    from flexid.results import load_result

    r = load_result(path)
    modes = [m for m in r.poles if 0 < m.damping < 1 and m.freq_hz > 0]
    if modes:
        return "poles " + ", ".join(f"{m.freq_hz:.3g} Hz (zeta {m.damping:.2g})" for m in modes[:2])
    if r.method == "validate.closed_loop":
        st = r.fit.get("settling_time_s")
        tol = 1e3 * float(r.fit.get("tolerance_m", float("nan")))
        if not isinstance(st, (int, float)):
            tail = "does not settle in the task time"
        elif st == 0:
            tail = f"within {tol:.3g} mm throughout"
        else:
            tail = f"within {tol:.3g} mm from {st:.3g} s"
        return f"max tip error {1e3 * r.fit.get('max_error_m', float('nan')):.3g} mm, " + tail
    if r.method == "compare":
        return (f"max |error| {r.fit.get('max_mag_error_db', float('nan')):.2g} dB, "
                f"{100 * r.fit.get('fraction_inside_ci95', float('nan')):.0f} % inside the 95 % band")
    if r.names:
        ps = list(r.params.values())[:3]
        return ", ".join(f"{e.name} = {e.value:.4g} {e.units}" for e in ps)
    return ""


def _step_progress(dataset: str, progress: Callable[[str], None]) -> Callable[[Any], None]:
    """A batch progress callback that reports each finished step of ``dataset`` as one line."""

    def update(p: Any) -> None:
        finished = p.done + p.failed + p.cached
        if p.last is not None:
            progress(f"{dataset}: {finished}/{p.total} {p.last}")

    return update


def run_demo(out: str | Path | None = None, *, workers: int = 0, force: bool = True,
             progress: Callable[[str], None] | None = None) -> DemoSummary:
    """Run the demo chain and write the report; returns a :class:`DemoSummary`.

    Parameters
    ----------
    out : path, optional
        Output folder (default ``reports/_build/demo``).
    workers : int
        0 runs in this process (fastest for the small embedded data).
    force : bool
        Recompute every step (default) rather than reuse current result files.
    progress : callable, optional
        Called with a one-line message (``"one_link_beam: 3/7 arx"``) as each step ends and
        before the report is written; the demo takes tens of seconds.
    """
    from flexid.report import write_report
    from flexid.results import load_result

    t0 = time.perf_counter()
    out = Path(out) if out is not None else default_out()
    out.mkdir(parents=True, exist_ok=True)
    unavailable: list[str] = []
    batches: list[BatchSummary] = []
    for ds, steps in DEMO_STEPS.items():
        have: set[str] = set()
        job_steps = []
        for s in steps:
            if s["run"] not in STEPS or any(ref not in have for ref in s.get("uses", {}).values()):
                unavailable.append(f"{ds}:{s['name']} ({s['run']})")
                continue
            problem = check_options(s["run"], s.get("options", {}))
            if problem is not None:
                raise ConfigError(f"demo: step {s['name']}: option {problem[0] or ''}: {problem[1]}")
            job_steps.append(Step(s["name"], s["run"], dict(s.get("options", {})), tuple(s.get("experiments", ())),
                                  dict(s.get("uses", {}))))
            have.add(s["name"])
        if not job_steps:
            continue
        job = Job(name=f"demo_{ds}", path=None, inputs=(f"dataset:{ds}",), output=out / ds, steps=tuple(job_steps),
                  root=out)
        batches.append(run_job(job, workers=workers, force=force, report=False,
                               progress=_step_progress(ds, progress) if progress is not None else None))
    records = [(b.job.removeprefix("demo_"), r) for b in batches for r in b.records]
    results = [load_result(r.result_file) for _, r in records if r.status in ("ok", "cached") and r.result_file]
    if progress is not None:
        progress(f"report: {len(results)} results")
    report = write_report(results, out / "report.html", title="flexid demo: identification, design, validation",
                          description="The whole flexid chain on the embedded (simulated) datasets: ARX and stepped "
                                      "sine on the one-link flexible beam; friction, regression and springs on the "
                                      "two-link robot; design and validation where available.",
                          tasks=[r for _, r in records])
    steps_out = tuple(DemoStep(ds, r.step, r.run, r.status, r.seconds,
                               _headline(r.result_file) if r.status != "failed" else "", r.error, r.result_file)
                      for ds, r in records)
    return DemoSummary(out, report, steps_out, tuple(unavailable), time.perf_counter() - t0, tuple(batches))
