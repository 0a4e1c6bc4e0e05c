"""Self-contained HTML reports from result objects (inline SVG plots, no scripts, escaped text).

>>> from flexid.report import write_report                       # doctest: +SKIP
>>> write_report(["arx.h5", "frf.h5"], "report.html", title="beam")  # doctest: +SKIP
"""

from flexid.report.render import (SECTION_HOOKS, build_job_report, compare_published, render_report, write_index,
                                  write_report)
from flexid.report.select import SelectedValue, check_selector, select_value

__all__ = ["render_report", "write_report", "write_index", "build_job_report", "compare_published", "SECTION_HOOKS",
           "select_value", "check_selector", "SelectedValue"]
