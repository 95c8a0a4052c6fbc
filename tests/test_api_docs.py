"""Every public function and method documents exactly the parameters of its signature
(in the style of python-control's kwargs test): a parameter added without documentation,
or documentation left behind for a parameter that is gone, fails here."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re

import pytest

import agvsmc

#: Every module of the package (its __all__ is its public API).
MODULES = ["agvsmc"] + sorted(m.name for m in pkgutil.walk_packages(agvsmc.__path__, "agvsmc."))

_SECTION = re.compile(r"^\s*Parameters\s*\n\s*-{3,}\s*\n", re.MULTILINE)
_ENTRY = re.compile(
    r"^(\s*)(\*{0,2}[A-Za-z_][A-Za-z0-9_]*(?:\s*,\s*\*{0,2}[A-Za-z_][A-Za-z0-9_]*)*)"
    r"\s*(?::.*)?$"
)


def documented(doc: str) -> list[str] | None:
    """Names in the numpydoc ``Parameters`` section, or None if there is none."""
    m = _SECTION.search(doc or "")
    if not m:
        return None
    lines = doc[m.end() :].splitlines()
    names: list[str] = []
    indent = None
    for line in lines:
        if not line.strip():
            continue
        if re.match(r"^\s*[A-Z][A-Za-z ]+\s*$", line) and lines[
            lines.index(line) + 1
        ].strip().startswith("---"):
            break  # the next section
        lead = len(line) - len(line.lstrip())
        if indent is None:
            indent = lead
        if lead < indent:
            break
        if lead == indent:
            entry = _ENTRY.match(line)
            if entry:
                names += [n.strip().lstrip("*") for n in entry.group(2).split(",")]
    return names


def signature_names(fn) -> list[str]:
    params = list(inspect.signature(fn).parameters.values())
    if params and "." in fn.__qualname__ and params[0].name in ("self", "cls"):
        params = params[1:]  # a method's own instance or class
    return [p.name for p in params]


def public_callables():
    seen = set()
    for modname in MODULES:
        mod = importlib.import_module(modname)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if id(obj) in seen or not getattr(obj, "__module__", "").startswith("agvsmc"):
                continue
            seen.add(id(obj))
            if inspect.isfunction(obj):
                yield f"{obj.__module__}.{obj.__qualname__}", obj
            elif inspect.isclass(obj):
                if (
                    issubclass(obj, tuple)
                    or dataclasses.is_dataclass(obj)
                    or getattr(obj, "_is_protocol", False)
                ):
                    init = None  # fields are the signature; documented as Attributes
                else:
                    init = obj.__init__ if "__init__" in vars(obj) else None
                if init is not None:
                    yield f"{obj.__module__}.{obj.__qualname__}", (init, obj.__doc__)
                for mname, member in vars(obj).items():
                    if mname.startswith("_") or not inspect.isfunction(member):
                        continue
                    yield (
                        f"{obj.__module__}.{obj.__qualname__}.{mname}",
                        (member, inspect.getdoc(getattr(obj, mname))),
                    )  # an override inherits
                for mname, member in vars(obj).items():
                    if isinstance(member, classmethod) and not mname.startswith("_"):
                        yield f"{obj.__module__}.{obj.__qualname__}.{mname}", member.__func__


CASES = sorted(public_callables(), key=lambda c: c[0])


def test_the_public_api_is_found():
    names = [name for name, _ in CASES]
    assert "agvsmc.sim.simulate.simulate" in names and "agvsmc.cli.main" in names
    assert {"agvsmc.cli", "agvsmc._jit", "agvsmc.studies.robustness"} <= set(MODULES)
    assert len(names) > 150


@pytest.mark.parametrize("name,obj", CASES, ids=[c[0] for c in CASES])
def test_documented_parameters_match_the_signature(name, obj):
    fn, doc = obj if isinstance(obj, tuple) else (obj, obj.__doc__)
    params = signature_names(fn)
    docs = documented(doc)
    if not params:
        assert not docs, f"{name} documents parameters it does not have: {docs}"
        return
    assert docs is not None, f"{name} has parameters {params} but no Parameters section"
    assert sorted(set(docs)) == sorted(set(params)), (
        f"{name}: documented {docs}, signature {params}"
    )
