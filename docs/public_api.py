"""The public names of tmmkit, one definition for the API reference and its test.

A module is public when no part of its dotted name starts with ``_``. Its public names are its
``__all__`` when it has one, else the functions and classes it defines itself (not the ones it
imports) whose names do not start with ``_``. Used by ``docs/conf.py`` (the API pages, and the
build fails on a missing docstring) and by ``tests/test_docstrings.py`` (no Sphinx needed).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from types import ModuleType

PACKAGE = "tmmkit"


def public_modules(package: str = PACKAGE) -> list[str]:
    """Dotted names of every public module and package under ``package``, sorted."""
    root = importlib.import_module(package)
    names = [package]
    for info in pkgutil.walk_packages(root.__path__, prefix=package + "."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


def _defined_here(module: ModuleType, obj: object) -> bool:
    """True for a function or class (also a numba dispatcher) defined in ``module`` itself."""
    is_api = inspect.isclass(obj) or inspect.isfunction(obj) or hasattr(obj, "py_func")
    return is_api and getattr(obj, "__module__", None) == module.__name__


def public_names(module: ModuleType) -> list[str]:
    """The public names of ``module``: its ``__all__``, else what it defines (see module doc)."""
    if hasattr(module, "__all__"):
        return list(module.__all__)
    return sorted(
        name
        for name, obj in vars(module).items()
        if not name.startswith("_") and _defined_here(module, obj)
    )


def _documented(obj: object) -> bool:
    doc = getattr(obj, "__doc__", None)
    if doc is None and hasattr(obj, "py_func"):
        doc = obj.py_func.__doc__
    return bool(doc and doc.strip())


def missing_docstrings(package: str = PACKAGE) -> list[str]:
    """Dotted names of the public modules and names of ``package`` that have no docstring."""
    missing = []
    for modname in public_modules(package):
        module = importlib.import_module(modname)
        if not _documented(module):
            missing.append(modname)
        for name in public_names(module):
            obj = getattr(module, name)
            if (inspect.isclass(obj) or callable(obj)) and not _documented(obj):
                missing.append(f"{modname}.{name}")
            elif not (inspect.isclass(obj) or callable(obj)) and not inspect.getdoc(obj):
                # data: numpydoc reads the value's own docstring (GL08 when it has none, e.g. a
                # MappingProxyType), not the attribute docstring after its assignment
                missing.append(f"{modname}.{name}")
    return missing
