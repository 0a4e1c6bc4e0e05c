"""Batch identification jobs: TOML job files -> tasks -> in-process, process pool or Dask.

>>> from flexid.batch import load_job, run_job        # doctest: +SKIP
>>> summary = run_job(load_job("reports/one_link_arx.toml"), workers=2)  # doctest: +SKIP
>>> summary.exit_code, summary.summary_csv             # doctest: +SKIP

See :mod:`flexid.batch.job` for the job schema and :mod:`flexid.batch.steps` for the
step registry (how new pipelines plug in).
"""

from flexid.batch.job import Job, Published, ReportSpec, Step, expand_inputs, load_job, locate_key, parse_job
from flexid.batch.runner import BatchSummary, Progress, Task, TaskRecord, execute_task, plan_tasks, run_job
from flexid.batch.steps import STEPS, StepInput, StepKind, check_options, known_steps, register_lazy, register_step, run_step

__all__ = ["Job", "Step", "ReportSpec", "Published", "load_job", "parse_job", "locate_key", "expand_inputs",
           "BatchSummary", "Progress", "Task", "TaskRecord", "plan_tasks", "execute_task", "run_job",
           "STEPS", "StepKind", "StepInput", "register_step", "register_lazy", "check_options", "known_steps",
           "run_step"]
