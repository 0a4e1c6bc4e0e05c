"""A library error message begins with the name of the public function that raises it.

The house convention (``fit_arx: solver must be one of ...``): the text of a raised
:class:`flexid.errors.FlexidError` subclass starts with the public function's own name and a
colon; a private helper's messages start with the name of a public function that calls it
(in its module, through private helpers); a method's with its public class's name. Module
nicknames (``ss:``, ``arx:``) and CLI command names (``validate-model:``) are refused. Only a
few families keep another prefix, each listed below with its reason.

Parse-only (``ast``): flexid/identify/*.py, flexid/validate/*.py, flexid/control/*.py. A
message whose text starts with a variable (``f"{who}: ..."``) is not checked here; the
literal ``who=``/``context=`` arguments and the literal first argument of ``check_int`` are.
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "flexid"
MODULES = sorted(p for d in ("identify", "validate", "control") for p in (ROOT / d).glob("*.py"))

#: prefixes that are not a function's name, kept on purpose (prefix -> reason)
ALLOWED_FAMILIES = {
    # the design registry (control/registry.py) and the methods it dispatches to speak for the public
    # entry flexid.control.design.design: "design: method 'x' ..." names the method the user chose
    "design": "design()'s registry checks and registered design methods",
    # a registered design method's own refusals name the method (method="pole-placement" | "lqr",
    # "decoupling" | "rigid-decoupling"), the way regress names its stage: the user chose it by this name
    # (also written dynamically as f"{method}: ..." in control/linear.py and control/decoupling.py)
    "pole-placement": "design method name",
    "lqr": "design method name",
    "decoupling": "design method name",
    "rigid-decoupling": "design method name",
}
#: the old nicknames and CLI command names: never a prefix again (issue 14)
REFUSED = {"ss", "arx", "pem", "validate-model", "arx regressor", "arx order selection", "arx stream",
           "spring static", "spring quasi-static", "spring stepped-sine", "spring modal", "spring noise",
           "friction map", "scara control", "scara validation", "scara compare", "scara sensitivity"}

#: a prefix: one to three identifier-like words, then ": " (or the end of the literal)
PREFIX = re.compile(r"^([A-Za-z_][\w-]*(?:[ .][A-Za-z_][\w-]*){0,2}):(?: |$)")


def _lead(node: ast.AST) -> str | None:
    """The literal text a string expression starts with (str, f-string, concatenation)."""
    while isinstance(node, ast.BinOp):
        node = node.left
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr) and node.values and isinstance(node.values[0], ast.Constant):
        return str(node.values[0].value)
    return None


def _call_name(func: ast.AST) -> str | None:
    return func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else None


def _error_classes(trees: list[ast.Module]) -> set[str]:
    """FlexidError and the classes deriving from it (flexid/errors.py and the scanned modules,
    top-level classes)."""
    classes = [n for t in [ast.parse((ROOT / "errors.py").read_text(encoding="utf-8")), *trees]
               for n in t.body if isinstance(n, ast.ClassDef)]
    names = {"FlexidError"}
    grew = True
    while grew:
        new = {c.name for c in classes if any(_call_name(b) in names for b in c.bases)} - names
        names |= new
        grew = bool(new)
    return names


def _public_callers(refs: dict[str, set[str]]) -> dict[str, set[str]]:
    """Top-level name -> the public top-level functions/classes of the module that reach it
    through private helpers (``refs``: the top-level names each one mentions)."""
    out: dict[str, set[str]] = {k: set() for k in refs}
    for pub in (k for k in refs if not k.startswith("_")):
        seen, stack = set(), [pub]
        while stack:
            x = stack.pop()
            if x not in seen:
                seen.add(x)
                stack += [y for y in refs[x] if y.startswith("_")]
        for x in seen:
            out[x].add(pub)
    return out


@functools.lru_cache(maxsize=1)
def _found() -> tuple[tuple[str, int, str, frozenset[str]], ...]:
    """(module, line, prefix, the prefixes allowed there) of every literal prefix in scope."""
    trees = [ast.parse(p.read_text(encoding="utf-8")) for p in MODULES]
    errors = _error_classes(trees)
    public = frozenset(n.name for t in trees for n in t.body
                       if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and not n.name.startswith("_"))
    rows = []
    for path, tree in zip(MODULES, trees):
        tops = [n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
        refs, texts = {}, {}
        for top in tops:                            # one walk of each top-level definition
            names, found = set(), []
            for n in ast.walk(top):
                if isinstance(n, ast.Name):
                    names.add(n.id)
                elif isinstance(n, ast.Raise) and isinstance(n.exc, ast.Call) and n.exc.args \
                        and _call_name(n.exc.func) in errors:
                    found.append((n.lineno, _lead(n.exc.args[0])))
                elif isinstance(n, ast.Call):
                    found += [(n.lineno, _lead(k.value)) for k in n.keywords if k.arg in ("who", "context")]
                    if _call_name(n.func) == "check_int" and n.args:
                        found.append((n.lineno, _lead(n.args[0])))
            refs[top.name], texts[top.name] = names, found
        top_names = set(refs)
        callers = _public_callers({k: v & top_names for k, v in refs.items()})
        for top in tops:
            if not top.name.startswith("_"):
                own = {top.name}
                if isinstance(top, ast.ClassDef):   # a method speaks for its class (or is a public method)
                    own |= {m.name for m in top.body if isinstance(m, ast.FunctionDef) and not m.name.startswith("_")}
            else:                                   # a private helper: a public caller, else any public name
                own = callers[top.name] or public
            for line, text in texts[top.name]:
                m = PREFIX.match(text or "") or re.match(r"^([A-Za-z_]\w*)$", text or "")
                if m:
                    rows.append((str(path.relative_to(ROOT.parent)), line, m.group(1), frozenset(own)))
    return tuple(rows)


def test_the_scan_sees_the_messages():
    """The scan is not vacuous: it finds the messages of the functions the convention began with."""
    rows = _found()
    assert len(rows) > 200
    seen = {p for _, _, p, _ in rows}
    assert {"fit_arx", "fit_subspace", "refine_pem", "validate_model", "predict_kstep", "select_arx_order",
            "fit_breakaway", "validate_scara_controller"} <= seen


def test_no_old_nickname_or_command_name_is_a_prefix():
    old = [f"{f}:{line}: '{p}:'" for f, line, p, _ in _found() if p in REFUSED]
    assert not old, "messages with a module nickname or CLI command name for a prefix:\n" + "\n".join(old)


def test_every_prefix_is_the_raising_function_or_an_allowed_family():
    bad = [f"{f}:{line}: '{p}:' (expected one of {', '.join(sorted(own))})"
           for f, line, p, own in _found() if p not in own and p not in ALLOWED_FAMILIES]
    assert not bad, "error prefixes that are not the public function's name:\n" + "\n".join(bad)
