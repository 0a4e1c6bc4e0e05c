"""Fingerprint of what ``make lock`` resolves: pyproject.toml's dependencies, the locked
extras, requires-python and build requirements, and requirements-build.in.

``make lock`` writes it as the last line of requirements.lock; a test
(tests/meta/test_declared_dependencies.py) recomputes it, so a dependency change in
pyproject.toml without a new lock fails the suite instead of installing other versions on a
fresh machine. Entry points, tool settings and metadata do not enter it.

Usage: ``python .ci/lock_inputs.py`` prints the line.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the extras `make lock` passes to `uv pip compile` (keep in step with the Makefile)
LOCKED_EXTRAS = ("test", "dask", "plot", "parquet")
PREFIX = "# lock inputs sha256:"


def fingerprint(root: Path = ROOT) -> str:
    """sha256 of the lock's inputs, as a hex string."""
    py = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))
    proj = py.get("project", {})
    extras = proj.get("optional-dependencies", {})
    inputs = {"dependencies": proj.get("dependencies", []),
              "extras": {k: extras.get(k, []) for k in LOCKED_EXTRAS},
              "requires-python": proj.get("requires-python"),
              "build-system": py.get("build-system", {}).get("requires", []),
              "requirements-build.in": (root / "requirements-build.in").read_text(encoding="utf-8")}
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


if __name__ == "__main__":
    print(f"{PREFIX} {fingerprint()} (pyproject.toml dependencies, extras {', '.join(LOCKED_EXTRAS)}, "
          "requires-python, build-system; requirements-build.in)")
