"""The report in a real browser: headless Chromium (Debian package ``chromium``).

Loads the page from a file URL, checks that nothing is logged to the console (the page
has no scripts, so any console line is an error: a CSP violation, an injected script),
that the injected ``<script>`` in a description did not run, that the SVG plots are in
the DOM, and takes a screenshot.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from flexid.report import write_report

from .helpers import EVIL, make_results

_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
          "--disable-component-update", "--disable-sync", "--no-first-run", "--enable-logging=stderr", "--v=0",
          "--disable-extensions", "--mute-audio"]


def _chromium() -> str:
    for c in ("/usr/bin/chromium", shutil.which("chromium") or "", shutil.which("chromium-browser") or ""):
        if c and os.path.exists(c):
            return c
    if hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("apt-get"):
        try:  # CI runs as root: install once
            subprocess.run(["apt-get", "install", "-y", "chromium"], check=False, capture_output=True, timeout=900)
        except (OSError, subprocess.TimeoutExpired):
            pass
        if os.path.exists("/usr/bin/chromium"):
            return "/usr/bin/chromium"
    pytest.skip("headless Chromium not available: /usr/bin/chromium is missing and `apt-get install -y chromium` "
                "failed or is not allowed (not root)")


def _run(browser: str, tmp: Path, url: str, *extra: str) -> subprocess.CompletedProcess:
    prof = tmp / f"profile{len(list(tmp.glob('profile*')))}"
    return subprocess.run([browser, *_FLAGS, f"--user-data-dir={prof}", *extra, url], capture_output=True,
                          text=True, timeout=120)


def _console(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if ":CONSOLE" in line or "Uncaught" in line]


def test_report_in_headless_chromium(tmp_path):
    browser = _chromium()
    _, results = make_results(tmp_path, description=EVIL)
    page = write_report(results, tmp_path / "report.html", title="browser test", description=EVIL)
    url = page.resolve().as_uri()

    # control: the harness does see a script that runs and its console output
    ctl = tmp_path / "control.html"
    ctl.write_text("<html><head><title>x</title></head><body><script>document.title='PWNED';"
                   "console.log('hello')</script></body></html>")
    c = _run(browser, tmp_path, ctl.resolve().as_uri(), "--dump-dom")
    assert "<title>PWNED</title>" in c.stdout and _console(c.stderr)

    r = _run(browser, tmp_path, url, "--dump-dom")
    assert r.returncode == 0, r.stderr[-2000:]
    dom = r.stdout
    assert not _console(r.stderr), _console(r.stderr)
    assert "<title>browser test</title>" in dom and "PWNED" not in re.sub(r"&lt;.*?&gt;", "", dom.split("<body")[0])
    assert "<script" not in dom.lower()
    assert dom.count("<svg") >= 6 and "<polyline" in dom and "<circle" in dom
    # issue 19's figures, as the browser parsed them: the pole-zero map's unit circle and pole
    # regions, the shaded residual region and model band, units on the magnitude axis
    assert 'class="unit-circle"' in dom and 'class="ellipse"' in dom and "<polygon" in dom
    assert "confidence region" in dom and "dB re 1 rad/(N*m)" in dom
    shot = tmp_path / "report.png"
    s = _run(browser, tmp_path, url, f"--screenshot={shot}", "--window-size=1200,2400", "--hide-scrollbars")
    assert s.returncode == 0 and shot.exists() and shot.stat().st_size > 10_000
    assert not _console(s.stderr)
