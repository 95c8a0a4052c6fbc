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
callees, the cache directory is keyed by a hash of the package's sources and of the code of
every twin defined outside the package that the package's own compiled code can reach
(a user's reaching law, through ``rate_by_code``): :func:`cache_dir`. The closed loop
compiled for a controller defined outside the package is named by a hash of its code
(:func:`kernel_tag`). Registering a twin after the first compilation (a user's law or
controller) rebuilds the compiled namespace on next use, so nothing stale is called.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import math
import os
import threading
import types
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

__all__ = ["twin", "twins", "register_dispatch", "compiled", "compiled_twin", "bound",
           "cache_dir", "is_cached", "kernel_tag"]

_TWINS: dict[str, Callable] = {}
_DISPATCHED: set[str] = set()  # twins that a dispatch builder calls by code
_INLINED: set[str] = set()  # twins compiled into their callers (numba inline="always")
_DISPATCH: dict[str, Callable] = {}
_DISPATCH_KEYS: dict[str, Callable[[], str]] = {}  # what else a dispatch's code depends on
_OPTIONS = {"cache": True, "error_model": "numpy", "nogil": True}
_GENERATION = [0]  # bumped whenever the set of twins or dispatchers changes
_LOCK = threading.RLock()


def twin(fn: Callable, *, dispatched: bool = False) -> Callable:
    """Mark ``fn`` for compilation; returns ``fn`` unchanged.

    Twins share one namespace, so their names must be unique; defining the same function
    again (same module and qualified name: a notebook cell run twice, a reloaded module)
    replaces it.

    Parameters
    ----------
    fn : callable
        A plain-``float`` function using :mod:`math`, its own module's numeric constants
        and named records, and other twins.
    dispatched : bool
        Called by a dispatch builder (:func:`register_dispatch`) rather than by name: a
        reaching law's kernel.

    Returns
    -------
    callable
        ``fn``.

    Raises
    ------
    RuntimeError
        Another function of that name is a twin already.
    """
    return _register(fn, dispatched=dispatched, inline=False)


def inlined_twin(fn: Callable) -> Callable:
    """:func:`twin` compiled into each caller (numba ``inline="always"``), for a large
    function called once per sample from the batch loop (a controller's step): the call,
    its record arguments and results then cost nothing. Same numbers.

    Parameters
    ----------
    fn : callable
        As for :func:`twin`.

    Returns
    -------
    callable
        ``fn``.
    """
    return _register(fn, dispatched=False, inline=True)


def _register(fn: Callable, *, dispatched: bool, inline: bool) -> Callable:
    name = fn.__name__
    with _LOCK:
        other = _TWINS.get(name)
        if other is not None and other.__code__ is not fn.__code__ and (
                other.__module__, other.__qualname__) != (fn.__module__, fn.__qualname__):
            raise RuntimeError(f"two compiled twins are named {name!r}: "
                               f"{other.__module__} and {fn.__module__}")
        if other is not fn:
            _TWINS[name] = fn
            _GENERATION[0] += 1
        if dispatched:
            _DISPATCHED.add(name)
        if inline:
            _INLINED.add(name)
        else:
            _INLINED.discard(name)
    return fn


def twins() -> tuple[Callable, ...]:
    """Every function marked with :func:`twin`, in registration order."""
    _load()
    return tuple(_TWINS.values())


def register_dispatch(name: str, builder: Callable, *, key: Callable[[], str] | None = None
                      ) -> None:
    """Register a builder of the compiled function ``name`` (such as ``rate_by_code``).

    Parameters
    ----------
    name : str
        The name the compiled function gets in the twins' namespace.
    builder : callable
        ``builder(namespace, make) -> function``: builds it over the namespace of the
        compiled twins; ``make(template, names, qualname)`` re-creates ``template`` over
        that namespace plus ``names`` and compiles it. The twins it calls by code are
        marked ``dispatched`` (:func:`twin`).
    key : callable, optional
        ``key() -> str``: what the built code depends on besides the twins' code (such as
        which code each law has); part of the cache folder's name when twins from outside
        the package are dispatched, so that a cache compiled for another assignment is
        never loaded.
    """
    with _LOCK:
        _DISPATCH[name] = builder
        if key is not None:
            _DISPATCH_KEYS[name] = key
        _GENERATION[0] += 1


def _load() -> None:
    # every module that defines twins (``import agvsmc`` alone loads them on first use)
    for name in ("laws", "plant", "paths", "control", "sim"):
        importlib.import_module(f"agvsmc.{name}")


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
        if isinstance(value, (types.ModuleType, int, float)) or _is_record(value):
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
    try:
        return _PACKAGE in Path(fn.__code__.co_filename).resolve().parents
    except (OSError, ValueError):
        return False


def _hash_code(h, code: types.CodeType) -> None:
    h.update(code.co_code)
    h.update(repr((code.co_names, code.co_varnames, code.co_argcount)).encode())
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            _hash_code(h, const)
        else:
            h.update(repr(const).encode())


def _fingerprint(fn: Callable) -> str:
    """A hash of a function's code and of the numeric constants and records it reads (what
    its compiled twin depends on, short of its callees); no source file is read."""
    h = hashlib.sha256(f"{fn.__module__}.{fn.__qualname__}".encode())
    _hash_code(h, fn.__code__)
    h.update(repr(fn.__defaults__).encode())
    for key, value in sorted(_globals_of(fn, {}).items()):
        shown = value._fields if _is_record(value) else (
            value.__name__ if isinstance(value, types.ModuleType) else value)
        h.update(f"{key}={shown!r}".encode())
    return h.hexdigest()


def _reachable(roots: Sequence[Callable]) -> list[Callable]:
    """``roots`` and the twins they call by name, transitively."""
    seen: dict[str, Callable] = {}
    todo = list(roots)
    while todo:
        fn = todo.pop()
        key = f"{fn.__module__}.{fn.__qualname__}"
        if key in seen:
            continue
        seen[key] = fn
        todo.extend(_TWINS[n] for n in fn.__code__.co_names if n in _TWINS)
    return [seen[k] for k in sorted(seen)]


def _outside_digest(roots: Sequence[Callable]) -> str:
    """A hash of the twins defined outside the package among ``roots`` and their callees
    (empty if there are none)."""
    outside = [fn for fn in _reachable(roots) if not _in_package(fn)]
    if not outside:
        return ""
    h = hashlib.sha256()
    for fn in outside:
        h.update(_fingerprint(fn).encode())
    return h.hexdigest()[:10]


def kernel_tag(name: str, step: Callable) -> str:
    """The name of a closed loop compiled for a controller whose kernel step is ``step``.

    For a controller of the package, ``name``; for one defined elsewhere, ``name`` and a
    hash of the code of ``step`` and of the twins it calls that are defined elsewhere too,
    so that a change there compiles anew (a cached function does not notice changes in
    its callees). No source file is read: it works in an interactive session.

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
    digest = _outside_digest([step])
    return f"{name}_{digest}" if digest else name


@functools.cache
def _source_hash() -> str:
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        h.update(path.relative_to(_PACKAGE).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """numba cache directory for this exact set of sources.

    ``$AGVSMC_CACHE_DIR`` or ``$XDG_CACHE_HOME/agvsmc`` (default ``~/.cache/agvsmc``),
    then ``numba-<hash of the package's sources>``, and ``-<hash>`` of the reaching-law
    kernels defined outside the package (and the twins they call), if any.
    """
    base = os.environ.get("AGVSMC_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "agvsmc")
    with _LOCK:
        extra = _outside_digest([_TWINS[n] for n in sorted(_DISPATCHED)])
        if extra:  # and how the dispatches are wired (the codes of the laws)
            wiring = "|".join(f"{n}:{_DISPATCH_KEYS[n]()}" for n in sorted(_DISPATCH_KEYS))
            extra += hashlib.sha256(wiring.encode()).hexdigest()[:6]
    return Path(base) / (f"numba-{_source_hash()}-{extra}" if extra
                         else f"numba-{_source_hash()}")


def is_cached(tag: str) -> bool:
    """Whether the compiled closed loop for the controller ``tag`` is in the cache
    (if not, its first use compiles it: about 20 s).

    Parameters
    ----------
    tag : str
        :func:`kernel_tag` of the controller.

    Returns
    -------
    bool
    """
    folder = cache_dir()
    return folder.is_dir() and any(folder.rglob(f"*.run_chunk__{_safe(tag)}-*.nbi"))


def _safe(tag: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in tag)


def _jit(g: Callable, folder: Path) -> Callable:
    import numba

    # numba can cache only a function whose code comes from a file (not one typed at a
    # prompt); it reads CACHE_DIR when the dispatcher is created
    cache = _OPTIONS["cache"] and os.path.isfile(g.__code__.co_filename)
    saved = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(folder)
    try:
        inline = {"inline": "always"} if g.__name__ in _INLINED else {}
        return numba.njit(**{**_OPTIONS, "cache": cache, **inline})(g)
    finally:
        numba.config.CACHE_DIR = saved


_BUILT: dict = {}  # generation -> namespace


def compiled() -> types.SimpleNamespace:
    """The compiled twins, as attributes named like the originals (compiled lazily on
    first call, loaded from the cache when present; rebuilt when a twin was registered
    since the last call)."""
    _load()
    with _LOCK:
        generation = _GENERATION[0]
        found = _BUILT.get(generation)
        if found is not None:
            return found
        folder = cache_dir()
        functions = list(_TWINS.values())
        ns = _namespace(functions, {})
        out = {}
        for fn in functions:
            out[fn.__name__] = ns[fn.__name__] = _jit(_recreate(fn, ns), folder)

        def make(template: Callable, names: Mapping[str, object], qualname: str) -> Callable:
            local = dict(ns)
            local.update(names)
            return _jit(_recreate(template, local, qualname), folder)

        for name, builder in _DISPATCH.items():
            out[name] = ns[name] = builder(ns, make)
        out["_namespace"] = ns
        out["_generation"] = generation
        out["_folder"] = folder
        _BUILT.clear()
        _BUILT[generation] = built = types.SimpleNamespace(**out)
        return built


_compiled = compiled  # (``bound`` has an argument named ``compiled``)


def compiled_twin(fn: Callable) -> Callable:
    """The compiled twin of ``fn`` (a function marked with :func:`twin`).

    Parameters
    ----------
    fn : callable
        The Python function.

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        ``fn`` is not marked with :func:`twin`.
    """
    found = getattr(compiled(), fn.__name__, None)
    if found is None or found.py_func.__code__ is not fn.__code__:
        raise RuntimeError(f"{fn.__module__}.{fn.__name__} is not marked as a compiled "
                           f"twin (agvsmc._jit.twin)")
    return found


@functools.cache
def _bound_cached(functions: tuple, bindings: tuple, tag: str, generation: int | None):
    extra = dict(bindings)
    if generation is not None:
        built = compiled()
        base = dict(built._namespace)
        base.update(extra)
        ns = _namespace(functions, base)
    else:
        ns = {}
        for fn in functions:
            ns.update(fn.__globals__)
        ns.update(extra)
    out = {}
    for fn in functions:
        if generation is None:
            g = _recreate(fn, ns)
        else:
            g = _jit(_recreate(fn, ns, f"{fn.__qualname__}__{_safe(tag)}"), built._folder)
        out[fn.__name__] = ns[fn.__name__] = g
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
        with _LOCK:
            resolved = tuple((k, compiled_twin(v)) for k, v in bindings.items())
            return _bound_cached(tuple(functions), resolved, tag, _compiled()._generation)
    return _bound_cached(tuple(functions), tuple(bindings.items()), tag, None)
