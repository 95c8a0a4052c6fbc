"""The optional dependencies: which extra of agvsmc brings each, and the error that says
so (``pip install 'agvsmc[EXTRA]'``).

The core needs numpy, scipy, numba, matplotlib and pandas. The rest is installed with an
extra (pyproject.toml):

- ``expressions``: sympy, for paths given by expressions (``--x``, ``--y``);
- ``parquet``: pyarrow, for the Parquet tables of ``montecarlo`` and the studies;
- ``studies``: dask and distributed (``sweep``), optuna (``tune``), and pyarrow;
- ``control``: python-control (:mod:`agvsmc.interop.control`);
- ``gym``: gymnasium (:mod:`agvsmc.envs`).
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import AgvsmcError

#: The environment variable that lets Dask's own log messages through (a level name:
#: ``WARNING``, ``INFO``, ``DEBUG``; :func:`agvsmc.studies.cluster.dask_log_level`); by
#: default the command line prints only its own lines.
DASK_LOG = "AGVSMC_DASK_LOG"

__all__ = ["DASK_LOG", "MissingExtraError", "EXTRAS", "require", "check"]

#: Module -> (the PyPI distribution, the extra of agvsmc that installs it).
EXTRAS: dict[str, tuple[str, str]] = {
    "sympy": ("sympy", "expressions"),
    "pyarrow": ("pyarrow", "parquet"),
    "dask": ("dask", "studies"),
    "distributed": ("distributed", "studies"),
    "optuna": ("optuna", "studies"),
    "control": ("control", "control"),
    "gymnasium": ("gymnasium", "gym"),
}


class MissingExtraError(AgvsmcError, ImportError):
    """An optional dependency is not installed; the message names the ``pip install``
    that brings it."""


def _missing(module: str, extra: str, purpose: str) -> MissingExtraError:
    package = EXTRAS.get(module, (module, extra))[0]
    return MissingExtraError(
        f"{purpose} needs {package}, which is not installed: pip install 'agvsmc[{extra}]'"
    )


def require(module: str, extra: str, purpose: str) -> ModuleType:
    """Import ``module``, or raise :class:`MissingExtraError` naming the extra.

    Parameters
    ----------
    module : str
        The module to import, e.g. ``"sympy"``.
    extra : str
        agvsmc's extra that installs it, e.g. ``"expressions"``.
    purpose : str
        What needs it, as the message begins: ``"a path given by expressions"``.

    Returns
    -------
    module

    Raises
    ------
    MissingExtraError
        If ``module`` cannot be imported.
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise _missing(module, extra, purpose) from None


def check(modules: tuple[str, ...], purpose: str) -> None:
    """Check, before any work, that every one of ``modules`` can be found (without
    importing it), else raise :class:`MissingExtraError` for the first that cannot.

    Parameters
    ----------
    modules : tuple of str
        Module names of :data:`EXTRAS`.
    purpose : str
        What needs them, as the message begins: ``"agvsmc sweep"``.
    """
    from importlib.util import find_spec

    for module in modules:
        try:
            found = find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            raise _missing(module, EXTRAS[module][1], purpose)
