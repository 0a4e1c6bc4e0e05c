"""No module of ``flexid/`` imports from a layer above its own (docs/architecture.md).

Every ``import flexid...`` and ``from flexid... import`` is found by parsing the source
(at module level and inside functions: a lazy import is still a dependency), and so are
``importlib.import_module("flexid...")`` calls with a literal name.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "flexid"

#: package -> layer (docs/architecture.md); "" is flexid/__init__.py and flexid/errors.py
LAYERS = {"": 0, "errors": 0, "data": 1, "lti": 2, "signals": 3, "results": 4, "plot": 4, "regressors": 5, "plants": 6,
          "simulate": 7, "identify": 8, "control": 9, "validate": 10, "report": 11, "batch": 11, "demo": 12}
#: same-layer imports that are allowed (importer -> imported)
SIDEWAYS = {("batch", "report"), ("plot", "results"), ("results", "plot")}


def _package(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "flexid" else ""


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom) and n.module and n.level == 0 and n.module.split(".")[0] == "flexid":
            if n.module == "flexid":   # `from flexid import data` is a package, `__version__` the root
                out += [(n.lineno, f"flexid.{a.name}" if a.name in LAYERS else "flexid") for a in n.names]
            else:
                out.append((n.lineno, n.module))
        elif isinstance(n, ast.Import):
            out += [(n.lineno, a.name) for a in n.names if a.name.split(".")[0] == "flexid"]
        elif isinstance(n, ast.Call) and getattr(n.func, "attr", None) == "import_module" and n.args \
                and isinstance(n.args[0], ast.Constant) and str(n.args[0].value).startswith("flexid"):
            out.append((n.lineno, str(n.args[0].value)))
        elif isinstance(n, ast.Call) and getattr(n.func, "attr", None) == "import_module" and n.args \
                and isinstance(n.args[0], ast.JoinedStr):
            lead = n.args[0].values[0]
            if isinstance(lead, ast.Constant) and str(lead.value).startswith("flexid."):
                out.append((n.lineno, str(lead.value).rstrip(".")))
    return out


def test_every_flexid_module_imports_only_its_own_layer_or_below():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        own = rel.parts[0].removesuffix(".py") if len(rel.parts) > 1 or rel.stem not in ("__init__",) else ""
        if own == "__init__":
            own = ""
        assert own in LAYERS, f"flexid/{rel}: package '{own}' has no layer in docs/architecture.md"
        for line, mod in _imports(path):
            tgt = _package(mod)
            if tgt == own:
                continue
            assert tgt in LAYERS, f"flexid/{rel}:{line}: imports '{mod}', a package with no layer"
            if LAYERS[tgt] > LAYERS[own] or (LAYERS[tgt] == LAYERS[own] and (own, tgt) not in SIDEWAYS):
                bad.append(f"flexid/{rel}:{line} ({own}, layer {LAYERS[own]}) imports {mod} "
                           f"({tgt}, layer {LAYERS[tgt]})")
    assert not bad, "imports against the layering of docs/architecture.md:\n" + "\n".join(bad)


def test_library_never_imports_the_cli_or_typer():
    for path in sorted(ROOT.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for n in ast.walk(tree):
            names = [a.name for a in n.names] if isinstance(n, ast.Import) else \
                [n.module or ""] if isinstance(n, ast.ImportFrom) else []
            for nm in names:
                assert nm.split(".")[0] not in ("cli", "typer", "click"), f"flexid/{path.relative_to(ROOT)}: imports {nm}"
