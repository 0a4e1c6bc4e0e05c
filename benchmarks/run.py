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


def main(argv: list[str]) -> int:
    only = set(argv)
    sections = []
    for path in sorted(HERE.glob("bench_*.py")):
        if only and path.stem not in only and path.stem.removeprefix("bench_") not in only:
            continue
        spec = importlib.util.spec_from_file_location(path.stem, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[path.stem] = mod  # worker processes pickle the module's functions by name
        buf = io.StringIO()
        print(f"running {path.name} ...", file=sys.stderr)
        try:
            with contextlib.redirect_stdout(buf):
                spec.loader.exec_module(mod)
                out = mod.main()
                if isinstance(out, str) and not buf.getvalue().strip():
                    print(out)  # some benchmarks return their section instead of printing it
        except Exception:  # a failing benchmark is reported, the others still run
            buf.write(f"\n**{path.name} failed:**\n\n```\n{traceback.format_exc()}```\n")
        sections.append(buf.getvalue())
        sys.stderr.write(buf.getvalue())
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
