"""python-control style docstrings on every public function and method of twomass.

Modules are discovered with pkgutil.walk_packages, so modules added later are
covered too. A public callable that takes parameters (other than self/cls)
needs a ``Parameters`` section; one that returns a value needs ``Returns``.
Properties only need a docstring.
"""
import ast
import importlib
import inspect
import pkgutil
import re
import textwrap

import pytest

import twomass

CORE = ["twomass.cdm", "twomass.design", "twomass.loops", "twomass.plant", "twomass.observer"]


def public_modules():
    names = {"twomass"} | set(CORE)
    for info in pkgutil.walk_packages(twomass.__path__, prefix="twomass."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.add(info.name)
    for name in getattr(twomass, "__all__", ()):
        obj = getattr(twomass, name, None)
        if inspect.ismodule(obj):
            names.add(obj.__name__)
    return sorted(names)


MODULES = public_modules()


def test_core_modules_discovered():
    assert set(CORE) <= set(MODULES)
    assert "twomass.cli" in MODULES


def section(doc, title):
    return re.search(rf"^\s*{title}\s*\n\s*-{{3,}}\s*$", doc, re.M) is not None


def returns_value(func):
    """True if the function's own body has `return <something>` (not None) or yields."""
    try:
        src = textwrap.dedent(inspect.getsource(func))
    except (OSError, TypeError):
        return False
    tree = ast.parse(src)
    fdef = next(n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)))
    if fdef.returns is not None and not (isinstance(fdef.returns, ast.Constant)
                                         and fdef.returns.value is None):
        return True

    def walk(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
                continue
            if isinstance(child, (ast.Yield, ast.YieldFrom)):
                return True
            if isinstance(child, ast.Return) and child.value is not None and not (
                    isinstance(child.value, ast.Constant) and child.value.value is None):
                return True
            if walk(child):
                return True
        return False

    return walk(fdef)


def takes_parameters(func):
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return False
    return any(p for p in sig.parameters if p not in ("self", "cls"))


def own(obj, module):
    return getattr(obj, "__module__", None) == module.__name__


def public_members(module):
    # __all__ plus anything else without a leading underscore that the module defines
    names = list(getattr(module, "__all__", ()))
    names += [n for n in vars(module) if not n.startswith("_") and n not in names]
    for name in names:
        if name.startswith("_"):
            continue
        obj = getattr(module, name)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and own(obj, module):
            yield name, obj


def class_members(cls):
    """Public functions/properties defined in cls or its twomass base classes."""
    seen = set()
    for klass in cls.__mro__:
        if not klass.__module__.startswith("twomass"):
            continue
        for name, attr in vars(klass).items():
            if name.startswith("_") or name in seen:
                continue
            seen.add(name)
            if isinstance(attr, property):
                yield name, attr, "property"
            elif isinstance(attr, (classmethod, staticmethod)):
                yield name, attr.__func__, "method"
            elif inspect.isfunction(attr):
                yield name, attr, "method"


def problems_for(name, func):
    doc = inspect.getdoc(func)
    if not doc or not doc.strip():
        return [f"{name}: no docstring"]
    out = []
    if takes_parameters(func) and not section(doc, "Parameters"):
        out.append(f"{name}: takes parameters but has no 'Parameters' section")
    if returns_value(func) and not section(doc, "Returns") and not section(doc, "Yields"):
        out.append(f"{name}: returns a value but has no 'Returns' section")
    return out


@pytest.mark.parametrize("modname", MODULES)
def test_module_docstrings(modname):
    module = importlib.import_module(modname)
    problems = []
    if not (module.__doc__ or "").strip():
        problems.append(f"{modname}: module has no docstring")
    for name, obj in public_members(module):
        qual = f"{modname}.{name}"
        if inspect.isclass(obj):
            if not (inspect.getdoc(obj) or "").strip():
                problems.append(f"{qual}: class has no docstring")
            for mname, member, kind in class_members(obj):
                if kind == "property":
                    if not (member.__doc__ or "").strip():
                        problems.append(f"{qual}.{mname}: property has no docstring")
                else:
                    problems.extend(problems_for(f"{qual}.{mname}", member))
        else:
            problems.extend(problems_for(qual, obj))
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("name", twomass.__all__)
def test_exports_documented(name):
    obj = getattr(twomass, name)
    assert (inspect.getdoc(obj) or "").strip(), name


# ---- the checker itself must be able to fail


def _no_doc(x):
    return x


def _no_sections(x):
    """Something."""
    return x


def _no_returns(x):
    """Something.

    Parameters
    ----------
    x : int
    """
    return x + 1


def _fine(x):
    """Something.

    Parameters
    ----------
    x : int

    Returns
    -------
    int
    """
    return x


def _procedure():
    """Does a thing, returns nothing."""
    return None


def test_checker_detects_defects():
    assert problems_for("a", _no_doc) == ["a: no docstring"]
    assert len(problems_for("b", _no_sections)) == 2
    assert problems_for("c", _no_returns) == ["c: returns a value but has no 'Returns' section"]
    assert problems_for("d", _fine) == []
    assert problems_for("e", _procedure) == []
