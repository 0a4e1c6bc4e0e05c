"""Every public function and class has a docstring; the examples in docstrings run."""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil

import pytest

import flexid


def _modules():
    for m in pkgutil.walk_packages(flexid.__path__, "flexid."):
        yield importlib.import_module(m.name)


MODULES = list(_modules())


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__)
def test_public_api_is_documented(mod):
    assert mod.__doc__ and mod.__doc__.strip(), f"{mod.__name__} has no module docstring"
    names = getattr(mod, "__all__", None)
    if names is None:
        return
    missing = []
    for name in names:
        obj = getattr(mod, name, None)
        if obj is None:
            missing.append(f"{name} (in __all__ but not defined)")
            continue
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and not (obj.__doc__ and obj.__doc__.strip()):
            missing.append(name)
    assert not missing, f"{mod.__name__}: undocumented public names {missing}"


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__)
def test_docstring_examples_run(mod):
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(mod, mod.__name__):
        runner.run(test)
    assert runner.failures == 0, f"{mod.__name__}: {runner.failures} docstring example(s) failed"
