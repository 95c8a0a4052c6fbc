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

numba caches compiled code on disk, one entry per compiled function; since a cached
function does not notice changes to its callees, each entry is named by a key of the code it
reaches (:func:`_key`): its own code, constants and records, and, transitively, those of every
twin, bound function and dispatch it can call. An edit to the command line, a report or a
study changes no key, and nothing is compiled again; an edit to one law changes the keys of
the kernels that can call it, and only those are compiled again. The cache is one folder
(:func:`cache_dir`); the newest :data:`KEEP_VERSIONS` entries of each function are kept and
older ones pruned. Registering a twin after the first compilation (a user's law or
controller) rebuilds the compiled namespace on next use, so nothing stale is called.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import glob
import math
import os
import re
import threading
import types
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

__all__ = [
    "twin",
    "twins",
    "register_dispatch",
    "compiled",
    "compiled_twin",
    "bound",
    "cache_dir",
    "is_cached",
    "kernel_tag",
    "prune_cache",
    "KEEP_VERSIONS",
]

_TWINS: dict[str, Callable] = {}
_DISPATCHED: set[str] = set()  # twins that a dispatch builder calls by code
_INLINED: set[str] = set()  # twins compiled into their callers (numba inline="always")
_DISPATCH: dict[str, Callable] = {}
_DISPATCH_KEYS: dict[str, Callable[[], str]] = {}  # what else a dispatch's code depends on
_OPTIONS: dict[str, Any] = {"cache": True, "error_model": "numpy", "nogil": True}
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
        and tuples of them (of one type: numba's homogeneous tuples), named records and
        numpy dtypes (of structured arrays), and other twins.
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
        if (
            other is not None
            and other.__code__ is not fn.__code__
            and (other.__module__, other.__qualname__) != (fn.__module__, fn.__qualname__)
        ):
            raise RuntimeError(
                f"two compiled twins are named {name!r}: {other.__module__} and {fn.__module__}"
            )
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


def register_dispatch(
    name: str, builder: Callable, *, key: Callable[[], str] | None = None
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


def _is_number_tuple(value) -> bool:
    """A plain tuple of numbers or of such tuples (a table of coefficients)."""
    return type(value) is tuple and all(
        (isinstance(v, (int, float)) and not isinstance(v, bool)) or _is_number_tuple(v)
        for v in value
    )


def _globals_of(fn: Callable, names: Mapping[str, object]) -> dict:
    """The module globals ``fn`` reads that a compiled function may read too: modules,
    numeric constants and tuples of them, named records and numpy dtypes (of structured
    arrays; twins are added separately)."""
    out = {}
    for key in fn.__code__.co_names:
        if key in names or key not in fn.__globals__:
            continue
        value = fn.__globals__[key]
        if (
            isinstance(value, (types.ModuleType, int, float, np.dtype))
            or _is_record(value)
            or _is_number_tuple(value)
        ):
            out[key] = value
    return out


def _namespace(functions: Sequence[Callable], extra: Mapping[str, object]) -> dict:
    ns: dict = {"math": math, "np": np}
    for fn in functions:
        for key, value in _globals_of(fn, extra).items():
            if (
                key in ns
                and ns[key] is not value
                and not (isinstance(value, float) and ns[key] == value)
            ):
                raise RuntimeError(
                    f"compiled twins: the global {key!r} differs between modules ({fn.__module__})"
                )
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
    """A hash of a function's code and of the numeric constants (and tuples of them),
    records and dtypes (their fields and shapes) it reads (what its compiled twin depends on, short of its callees);
    no source file is read."""
    h = hashlib.sha256(f"{fn.__module__}.{fn.__qualname__}".encode())
    _hash_code(h, fn.__code__)
    h.update(repr(fn.__defaults__).encode())
    for key, value in sorted(_globals_of(fn, {}).items()):
        shown = (
            value._fields
            if _is_record(value)
            else (value.__name__ if isinstance(value, types.ModuleType) else value)
        )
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


#: Part of every cache key: bump it when the way code is compiled changes (numba's options
#: are in the key already).
_KEY_SALT = "agvsmc-jit-1"

#: Versions of each compiled function kept in the cache (the newest, by modification time).
KEEP_VERSIONS = 3

_KEY_ATTR = "_agvsmc_key"


def _names(code: types.CodeType) -> set:
    """Every global name ``code`` and its nested code objects read."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _names(const)
    return names


def _key(
    fn: Callable,
    bindings: Mapping[str, object] | None = None,
    peers: Mapping[str, Callable] | None = None,
    *,
    _memo: dict | None = None,
) -> str:
    """The cache key of ``fn`` compiled with ``bindings`` (names bound to values: compiled
    functions carry their key, numbers are part of it) among ``peers`` (functions compiled
    together, calling each other): a hash of its code (:func:`_fingerprint`), numba's
    options, and the key of each twin, binding, peer or dispatch it can call by name."""
    memo = {} if _memo is None else _memo
    bindings, peers = bindings or {}, peers or {}
    ident = (fn.__module__, fn.__qualname__, id(fn.__code__))
    if ident in memo:
        return memo[ident]
    memo[ident] = "cycle"  # (numba compiles no mutual recursion; a guard, not a value)
    h = hashlib.sha256(_KEY_SALT.encode())
    h.update(repr(sorted(_OPTIONS.items())).encode())
    h.update(_fingerprint(fn).encode())
    h.update(repr(fn.__name__ in _INLINED).encode())
    for name in sorted(_names(fn.__code__)):
        if name in bindings:
            value = bindings[name]
            part = getattr(value, _KEY_ATTR, None)
            if part is None:
                py = getattr(value, "py_func", value)
                part = (
                    _key(py, {}, {}, _memo=memo)
                    if isinstance(py, types.FunctionType)
                    else repr(value)
                )
        elif name in peers:
            part = _key(peers[name], bindings, peers, _memo=memo)
        elif name in _TWINS:
            part = _key(_TWINS[name], {}, {}, _memo=memo)
        elif name in _DISPATCH:
            part = _dispatch_key(name, memo)
        else:
            continue
        h.update(f"{name}={part};".encode())
    memo[ident] = key = h.hexdigest()[:12]
    return key


def _dispatch_key(name: str, memo: dict) -> str:
    """The key of a dispatch (``rate_by_code``): its builder's module (the templates it
    re-creates), its wiring (:func:`register_dispatch` ``key``) and the keys of the twins
    it calls by code."""
    builder = _DISPATCH[name]
    h = hashlib.sha256(_KEY_SALT.encode())
    with contextlib.suppress(OSError, TypeError):
        h.update(Path(builder.__code__.co_filename).read_bytes())
    h.update(_fingerprint(builder).encode())
    if name in _DISPATCH_KEYS:
        h.update(_DISPATCH_KEYS[name]().encode())
    for twin_name in sorted(_DISPATCHED):
        h.update(f"{twin_name}={_key(_TWINS[twin_name], _memo=memo)};".encode())
    return h.hexdigest()[:12]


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
    """The numba cache directory: ``$AGVSMC_CACHE_DIR`` or ``$XDG_CACHE_HOME/agvsmc``
    (default ``~/.cache/agvsmc``), then ``numba``. Each compiled function's entry is named
    by its key (:func:`_key`), so one folder serves every version of the code."""
    base = os.environ.get("AGVSMC_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "agvsmc"
    )
    return Path(base) / "numba"


_KEYED = re.compile(r"^(?P<head>.+)__k[0-9a-f]{12}-\d+(?P<tail>\.py\d+.*)$")


def prune_cache(folder: Path | None = None, *, keep: int = KEEP_VERSIONS) -> int:
    """Remove all but the newest ``keep`` versions (keys) of each compiled function from the
    cache, and the folders of the cache layout before keys (``numba-<hash>``).

    Parameters
    ----------
    folder : Path, optional
        The cache (default :func:`cache_dir`).
    keep : int
        Versions kept per function.

    Returns
    -------
    int
        Files and folders removed.
    """
    import shutil

    folder = cache_dir() if folder is None else Path(folder)
    removed = 0
    for old in folder.parent.glob("numba-*"):  # the layout of agvsmc <= 0.1.0
        if old.is_dir():
            shutil.rmtree(old, ignore_errors=True)
            removed += 1
    if not folder.is_dir():
        return removed
    for sub in [folder, *[d for d in folder.iterdir() if d.is_dir()]]:
        groups: dict[str, list] = {}
        for index in sub.glob("*.nbi"):
            match = _KEYED.match(index.name[:-4])
            if match:
                groups.setdefault(match["head"] + match["tail"], []).append(index)
        for versions in groups.values():
            versions.sort(key=lambda p: p.stat().st_mtime, reverse=True)
            for index in versions[keep:]:
                base = index.name[:-4]
                for path in [index, *sub.glob(f"{glob.escape(base)}.*.nbc")]:
                    with contextlib.suppress(OSError):
                        path.unlink()
                        removed += 1
    return removed


_PRUNED: set = set()


def is_cached(function) -> bool:
    """Whether a compiled function (a dispatcher made here, such as a controller's closed
    loop) is in the cache; if not, its first use compiles it (about 20 s for a loop).

    Parameters
    ----------
    function : numba dispatcher
        A compiled function of :func:`compiled` or :func:`bound`.

    Returns
    -------
    bool
    """
    folder = cache_dir()
    name = _safe_qualname(function.py_func.__qualname__)
    return folder.is_dir() and any(folder.rglob(f"*.{glob.escape(name)}-*.nbi"))


def _safe_qualname(qualname: str) -> str:
    return qualname.replace("<", "").replace(">", "")


def _safe(tag: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in tag)


def _jit(g: Callable, folder: Path, key: str) -> Callable:
    import numba

    if folder not in _PRUNED:  # once per process and folder
        _PRUNED.add(folder)
        with contextlib.suppress(OSError):
            prune_cache(folder)
    g.__qualname__ = f"{g.__qualname__}__k{key}"  # the cache entry's name
    # numba can cache only a function whose code comes from a file (not one typed at a
    # prompt); it reads CACHE_DIR when the dispatcher is created
    cache = _OPTIONS["cache"] and os.path.isfile(g.__code__.co_filename)
    config: Any = numba.config  # (its settings are made at run time: no stub declares them)
    saved = config.CACHE_DIR
    config.CACHE_DIR = str(folder)
    try:
        inline = {"inline": "always"} if g.__name__ in _INLINED else {}
        dispatcher = numba.njit(**{**_OPTIONS, "cache": cache, **inline})(g)
    finally:
        config.CACHE_DIR = saved
    setattr(dispatcher, _KEY_ATTR, key)
    return dispatcher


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
        out: dict[str, Any] = {}
        memo: dict = {}
        for fn in functions:
            out[fn.__name__] = ns[fn.__name__] = _jit(
                _recreate(fn, ns), folder, _key(fn, _memo=memo)
            )

        def make(template: Callable, names: Mapping[str, object], qualname: str) -> Callable:
            local = dict(ns)
            local.update(names)
            return _jit(_recreate(template, local, qualname), folder, _key(template, names))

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
        raise RuntimeError(
            f"{fn.__module__}.{fn.__name__} is not marked as a compiled twin (agvsmc._jit.twin)"
        )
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
    peers = {fn.__name__: fn for fn in functions}
    for fn in functions:
        if generation is None:
            g: Callable = _recreate(fn, ns)
        else:
            g = _jit(
                _recreate(fn, ns, f"{fn.__qualname__}__{_safe(tag)}"),
                built._folder,
                _key(fn, extra, peers),
            )
        out[fn.__name__] = ns[fn.__name__] = g
    return types.SimpleNamespace(**out)


def bound(
    functions: Sequence[Callable], bindings: Mapping[str, Callable], *, tag: str, compiled: bool
) -> types.SimpleNamespace:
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
