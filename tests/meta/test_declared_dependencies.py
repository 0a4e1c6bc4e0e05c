"""Every package pyproject.toml declares is used (issue 18): imported somewhere under
flexid/ or cli/. A dependency nobody imports is a cost for every user and a test failure."""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: distribution name -> import name, where they differ (and the ones worth stating)
IMPORT_NAME = {"control": "control", "filterpy": "filterpy", "threadpoolctl": "threadpoolctl",
               "h5py": "h5py", "jinja2": "jinja2", "pyarrow": "pyarrow", "matplotlib": "matplotlib",
               "pyyaml": "yaml", "scikit-learn": "sklearn"}
#: extras used by the tests or the tooling, not by the package
NOT_IMPORTED_BY_PACKAGE = {"test"}


def _dist(req: str) -> str:
    return re.split(r"[\s\[<>=!~;]", req.strip(), maxsplit=1)[0].lower()


def _names(req: str) -> set[str]:
    """Import names that count as using ``req``: the distribution's, and those of the
    extras it is declared with (``dask[distributed]`` is used as ``import distributed``)."""
    d = _dist(req)
    m = re.search(r"\[([^\]]+)\]", req)
    extras = {e.strip().lower() for e in m.group(1).split(",")} if m else set()
    return {IMPORT_NAME.get(d, d.replace("-", "_"))} | extras


def _imported_top_level() -> set[str]:
    mods: set[str] = set()
    for base in ("flexid", "cli"):
        for path in (ROOT / base).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    mods.update(a.name.split(".")[0] for a in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    mods.add(node.module.split(".")[0])
    return mods


def _declared() -> dict[str, str]:
    """requirement -> where it is declared."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    out = {r: "dependencies" for r in project["dependencies"]}
    for extra, reqs in project.get("optional-dependencies", {}).items():
        if extra not in NOT_IMPORTED_BY_PACKAGE:
            out.update({r: f"extra '{extra}'" for r in reqs})
    return out


def test_every_declared_dependency_is_imported():
    imported = _imported_top_level()
    unused = sorted(f"{r} ({where}, import name {' or '.join(sorted(_names(r)))})"
                    for r, where in _declared().items() if not _names(r) & imported)
    assert not unused, f"declared in pyproject.toml but never imported under flexid/ or cli/: {unused}"


def test_the_scan_sees_the_lazy_imports():
    """The check reads imports inside functions too (flexid imports heavy packages lazily)."""
    imported = _imported_top_level()
    assert {"filterpy", "cvxpy", "numpy", "scipy"} <= imported


def test_the_lock_was_made_from_the_declared_dependencies():
    # requirements.lock ends with the fingerprint of what `make lock` resolved (.ci/lock_inputs.py);
    # a dependency, extra or requires-python changed in pyproject.toml since then fails here
    import importlib.util

    spec = importlib.util.spec_from_file_location("lock_inputs", ROOT / ".ci" / "lock_inputs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    lines = [ln for ln in (ROOT / "requirements.lock").read_text(encoding="utf-8").splitlines()
             if ln.startswith(mod.PREFIX)]
    assert len(lines) == 1, "requirements.lock has no lock-inputs line: run make lock"
    assert lines[0].split()[4] == mod.fingerprint(), "pyproject.toml's dependencies changed: run make lock"
    # the Makefile locks the extras the fingerprint covers
    make = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert all(f"--extra {e}" in make for e in mod.LOCKED_EXTRAS)
