"""Compiled twins of the scalar equation functions (numba), built from the same source.

The equations live once, as plain-``float`` functions in their concept modules
(:mod:`agvsmc.laws`, :mod:`agvsmc.control`, :mod:`agvsmc.plant`, :mod:`agvsmc.sim`). A module
marks each such function with :func:`twin`. The controller object and the single-run
simulator call them as Python; :func:`compiled` builds a numba-compiled twin of each from
the *same code object*: every function is re-created over one shared namespace in which
its callees are the compiled twins, then jitted (``nogil``, so that the batch engine runs
them on several threads). There is no second copy of any equation to keep in step.

Two further mechanisms, both explicit:

* **Dispatch over codes** (:func:`register_dispatch`): a compiled kernel cannot call a
  Python object, so a reaching law is passed as an integer code; the compiled
  ``rate_by_code`` is built from the law registry (:mod:`agvsmc.laws.base`).
* **Bindings** (:func:`bound`): the closed loop (:mod:`agvsmc.sim.loop`) calls the name
  ``controller_step``; :func:`bound` re-creates the loop functions over a namespace in
  which that name is a given controller's kernel step, compiled or as Python. The loop is
  therefore written once for every controller.

numba caches compiled code on disk; since a cached function does not notice changes to
callees in other files, the cache directory is keyed by a hash of all the source files
involved (:func:`cache_dir`).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import inspect
import math
import os
import types
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

__all__ = ["twin", "twins", "register_dispatch", "compiled", "compiled_twin", "bound",
           "cache_dir", "is_cached", "source_files", "kernel_tag"]

_TWINS: dict[str, Callable] = {}
_DISPATCH: dict[str, Callable] = {}
_OPTIONS = {"cache": True, "error_model": "numpy", "nogil": True}


def twin(fn: Callable) -> Callable:
    """Mark ``fn`` for compilation; returns ``fn`` unchanged.

    Parameters
    ----------
    fn : callable
        A plain-``float`` function using :mod:`math`, its own module's numeric constants
        and named records, and other twins.

    Returns
    -------
    callable
        ``fn``.
    """
    name = fn.__name__
    other = _TWINS.get(name)
    if other is not None and other.__code__ is not fn.__code__:
        raise RuntimeError(f"two compiled twins are named {name!r}: "
                           f"{other.__module__} and {fn.__module__}")
    _TWINS[name] = fn
    return fn


def twins() -> tuple[Callable, ...]:
    """Every function marked with :func:`twin`, in registration order."""
    _load()
    return tuple(_TWINS.values())


def register_dispatch(name: str, builder: Callable) -> None:
    """Register ``builder(namespace, make) -> function`` that builds the compiled function
    ``name`` over the namespace of the twins (``make`` re-creates and compiles a function)."""
    _DISPATCH[name] = builder


def _load() -> None:
    importlib.import_module("agvsmc")  # every module that defines twins


def _is_record(value) -> bool:
    return isinstance(value, type) and issubclass(value, tuple) and hasattr(value, "_fields")


def _globals_of(fn: Callable, names: Mapping[str, object]) -> dict:
    """The module globals ``fn`` reads that a compiled function may read too: modules,
    numeric constants and named records (twins are added separately)."""
    out = {}
    for key in fn.__code__.co_names:
        if key in names or key not in fn.__globals__:
            continue
        value = fn.__globals__[key]
        if isinstance(value, types.ModuleType) or _is_record(value) or (
                isinstance(value, (int, float)) and not isinstance(value, bool)):
            out[key] = value
        elif isinstance(value, bool):
            out[key] = value
    return out


def _namespace(functions: Sequence[Callable], extra: Mapping[str, object]) -> dict:
    ns: dict = {"math": math, "np": np}
    for fn in functions:
        for key, value in _globals_of(fn, extra).items():
            if key in ns and ns[key] is not value and not (
                    isinstance(value, float) and ns[key] == value):
                raise RuntimeError(f"compiled twins: the global {key!r} differs between "
                                   f"modules ({fn.__module__})")
            ns[key] = value
    ns.update(extra)
    return ns


def _recreate(fn: Callable, ns: dict, qualname: str | None = None) -> types.FunctionType:
    g = types.FunctionType(fn.__code__, ns, fn.__name__, fn.__defaults__, fn.__closure__)
    g.__module__, g.__doc__ = fn.__module__, fn.__doc__
    g.__qualname__ = qualname or fn.__qualname__
    return g


_PACKAGE = Path(__file__).resolve().parent


def _in_package(fn: Callable) -> bool:
    return _PACKAGE in Path(inspect.getsourcefile(fn)).resolve().parents


def source_files() -> list[Path]:
    """The package's source files that the compiled functions are built from (a twin
    defined outside the package, such as a user's controller, is not among them: see
    :func:`kernel_tag`)."""
    _load()
    files = {Path(__file__)}
    for fn in _TWINS.values():
        if _in_package(fn):
            files.add(Path(inspect.getsourcefile(fn)))
    for builder in _DISPATCH.values():
        files.add(Path(inspect.getsourcefile(builder)))
    from .sim import loop

    files.add(Path(loop.__file__))
    return sorted(files)


def kernel_tag(name: str, step: Callable) -> str:
    """The name of a closed loop compiled for a controller whose kernel step is ``step``.

    For a controller of the package, ``name``; for one defined elsewhere, ``name`` and a
    hash of the file that defines ``step``, so that a change there compiles anew (a cached
    function does not notice changes in its callees).

    Parameters
    ----------
    name : str
        The controller class's name.
    step : callable
        Its kernel step.

    Returns
    -------
    str
    """
    if _in_package(step):
        return name
    digest = hashlib.sha256(Path(inspect.getsourcefile(step)).read_bytes()).hexdigest()[:10]
    return f"{name}_{digest}"


@functools.cache
def _source_hash() -> str:
    h = hashlib.sha256()
    for path in source_files():
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """numba cache directory for this exact set of sources.

    ``$AGVSMC_CACHE_DIR`` or ``$XDG_CACHE_HOME/agvsmc`` (default ``~/.cache/agvsmc``),
    then ``numba-<hash of the package's sources>``.
    """
    base = os.environ.get("AGVSMC_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "agvsmc")
    return Path(base) / f"numba-{_source_hash()}"


def is_cached(tag: str) -> bool:
    """Whether the compiled closed loop for the controller ``tag`` is in the cache
    (if not, its first use compiles it: about 15 s)."""
    folder = cache_dir()
    return folder.is_dir() and any(folder.rglob(f"*.run_chunk__{_safe(tag)}-*.nbi"))


def _safe(tag: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in tag)


def _jit(g: Callable) -> Callable:
    import numba

    numba.config.CACHE_DIR = str(cache_dir())
    return numba.njit(**_OPTIONS)(g)


@functools.cache
def compiled() -> types.SimpleNamespace:
    """The compiled twins, as attributes named like the originals (compiled lazily on
    first call, loaded from the cache when present)."""
    _load()
    functions = list(_TWINS.values())
    ns = _namespace(functions, {})
    out = {}
    for fn in functions:
        out[fn.__name__] = ns[fn.__name__] = _jit(_recreate(fn, ns))

    def make(template: Callable, names: Mapping[str, object], qualname: str) -> Callable:
        local = dict(ns)
        local.update(names)
        return _jit(_recreate(template, local, qualname))

    for name, builder in _DISPATCH.items():
        out[name] = ns[name] = builder(ns, make)
    out["_namespace"] = ns
    return types.SimpleNamespace(**out)


_compiled = compiled
_LATE: dict = {}


def compiled_twin(fn: Callable) -> Callable:
    """The compiled twin of ``fn``: from :func:`compiled`, or, for a function marked with
    :func:`twin` after the twins were first compiled (a user's own controller), compiled
    now over the same namespace."""
    twin_ns = _compiled()
    found = getattr(twin_ns, fn.__name__, None)
    if found is not None and found.py_func.__code__ is fn.__code__:
        return found
    if fn.__code__ not in _LATE:
        if _TWINS.get(fn.__name__) is not fn:
            raise RuntimeError(f"{fn.__module__}.{fn.__name__} is not marked as a compiled "
                               f"twin (agvsmc._jit.twin)")
        ns = _namespace([fn], twin_ns._namespace)
        _LATE[fn.__code__] = ns[fn.__name__] = _jit(_recreate(fn, ns))
    return _LATE[fn.__code__]


@functools.cache
def _bound_cached(functions: tuple, bindings: tuple, tag: str, is_compiled: bool):
    extra = dict(bindings)
    if is_compiled:
        base = dict(compiled()._namespace)
        base.update(extra)
        ns = _namespace(functions, base)
    else:
        ns = {}
        for fn in functions:
            ns.update(fn.__globals__)
        ns.update(extra)
    out = {}
    for fn in functions:
        g = _recreate(fn, ns, f"{fn.__qualname__}__{_safe(tag)}" if is_compiled else None)
        out[fn.__name__] = ns[fn.__name__] = _jit(g) if is_compiled else g
    return types.SimpleNamespace(**out)


def bound(functions: Sequence[Callable], bindings: Mapping[str, Callable], *, tag: str,
          compiled: bool) -> types.SimpleNamespace:
    """Re-create ``functions`` over a namespace in which each name of ``bindings`` is the
    given function (its compiled twin if ``compiled``), the functions calling each other.

    Parameters
    ----------
    functions : sequence of callables
        Functions that call the names in ``bindings`` (and each other).
    bindings : mapping of str to callable
        Name to Python function; when ``compiled`` the function must be a twin.
    tag : str
        Names the compiled variant (its cache entry).
    compiled : bool
        numba-compiled or plain Python.

    Returns
    -------
    types.SimpleNamespace
        The re-created functions by name.
    """
    if compiled:
        resolved = tuple((k, compiled_twin(v)) for k, v in bindings.items())
    else:
        resolved = tuple(bindings.items())
    return _bound_cached(tuple(functions), resolved, tag, compiled)
