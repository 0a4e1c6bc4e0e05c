"""Run every benchmarks/bench_*.py and write benchmarks/RESULTS.md (``make bench``).

Each benchmark module has ``main()``, which measures ratios against a baseline in the
same run (never absolute timings alone) and prints a markdown section.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import importlib.util
import io
import os
import platform
import subprocess
import sys
import traceback

from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numpy
    import scipy

    return (f"{os.cpu_count()} cores, {cpu}; Python {platform.python_version()}, numpy {numpy.__version__}, "
            f"scipy {scipy.__version__}; {platform.system()} {platform.release()}")


def run_one(path: Path) -> str:
    """Run one benchmark module's ``main()`` and return its markdown section."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = mod  # worker processes pickle the module's functions by name
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf):
            spec.loader.exec_module(mod)
            out = mod.main()
            if isinstance(out, str) and not buf.getvalue().strip():
                print(out)  # some benchmarks return their section instead of printing it
    except Exception:  # a failing benchmark is reported, the others still run
        buf.write(f"\n**{path.name} failed:**\n\n```\n{traceback.format_exc()}```\n")
    return buf.getvalue()


def main(argv: list[str]) -> int:
    if argv[:1] == ["--one"]:  # child process: one benchmark, its section on stdout
        sys.argv = [argv[1]]  # the benchmark sees no options (some read sys.argv)
        sys.stdout.write(run_one(Path(argv[1])))
        return 0
    only = set(argv)
    sections = []
    for path in sorted(HERE.glob("bench_*.py")):
        if only and path.stem not in only and path.stem.removeprefix("bench_") not in only:
            continue
        print(f"running {path.name} ...", file=sys.stderr)
        # each benchmark in a fresh interpreter: the memory and caches an earlier one leaves
        # behind otherwise shift the next one's timings (seen: regression 2.7 alone, 3.9 after the others)
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--one", str(path)],
                              capture_output=True, text=True)
        text = proc.stdout
        if proc.returncode != 0:
            text += f"\n**{path.name} failed (exit {proc.returncode}):**\n\n```\n{proc.stderr[-4000:]}```\n"
        sections.append(text)
        sys.stderr.write(text)
    header = (f"# Benchmark results\n\nMeasured by `make bench` (benchmarks/run.py) on "
              f"{dt.date.today().isoformat()}: {machine()}.\nEvery number is a ratio against a baseline "
              f"measured in the same run, so it can be compared across machines.\n\n")
    out = HERE / "RESULTS.md"
    if only and out.exists():
        header = out.read_text() + "\n"
    out.write_text(header + "\n".join(sections))
    print(f"written: {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
