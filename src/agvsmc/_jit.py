"""Compiled twins of the scalar equation functions (numba), built from the same source.

The equations live once, as plain-``float`` functions in their concept modules
(:mod:`agvsmc.reaching`, :mod:`agvsmc.outer_loop`, ...). The controller object and the
single-run simulator call them as Python. :func:`compiled` builds a numba-compiled twin
of each from the *same code object*: every function is re-created over one shared
namespace in which its callees are the compiled twins, then jitted. There is no second
copy of any equation to keep in step.

numba caches compiled code next to the source; since a cached function does not notice
changes to callees in other files, the cache directory is keyed by a hash of all the
source files involved (:func:`cache_dir`).
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import types
from pathlib import Path

import numpy as np

__all__ = ["TWINNED", "compiled", "cache_dir"]

#: (module, function) in dependency order: callees before callers.
TWINNED = (
    ("frames", "wrap_angle_scalar"),
    ("reaching", "logistic"), ("reaching", "constant_rate"), ("reaching", "power_rate"),
    ("reaching", "exponential_rate"), ("reaching", "quick_power_rate"),
    ("reaching", "double_power_rate"), ("reaching", "improved_rate"),
    ("reaching", "rate_by_code"),
    ("outer_loop", "virtual_input"), ("outer_loop", "heading_phasor"),
    ("outer_loop", "position_rates"),
    ("outer_loop", "position_jerk"), ("outer_loop", "desired_heading"),
    ("outer_loop", "travel_direction"), ("outer_loop", "heading_rates"),
    ("outer_loop", "heading_jerk"), ("outer_loop", "speed_profile"),
    ("inner_loop", "speed_surface"), ("inner_loop", "attitude_surface"),
    ("inner_loop", "speed_voltage"), ("inner_loop", "attitude_voltage"),
    ("inner_loop", "wheel_voltages"), ("inner_loop", "saturate"),
    ("inner_loop", "discrete_reaching_target"), ("inner_loop", "taylor_step"),
    ("inner_loop", "discrete_speed_voltage"), ("inner_loop", "discrete_attitude_voltage"),
    ("vehicle", "zoh_advance"), ("vehicle", "speed_inertia"), ("vehicle", "attitude_inertia"),
    ("vehicle", "model_coefficients"), ("vehicle", "_matmul"), ("vehicle", "expm_small"),
    ("vehicle", "_zoh_channel"), ("vehicle", "plant_coefficients"),
    ("metrics", "metrics_start"), ("metrics", "_reach"), ("metrics", "metrics_step"),
    ("metrics", "_settled"), ("metrics", "metrics_result"),
    ("controller", "control_law"),
    ("batch", "matrix2"), ("batch", "matrix3"), ("batch", "run_kernel"),
)

_PARALLEL = {"run_kernel"}


def _modules():
    import importlib

    names = sorted({m for m, _ in TWINNED})
    return {m: importlib.import_module(f"agvsmc.{m}") for m in names}


def cache_dir() -> Path:
    """numba cache directory for this exact set of sources.

    ``$AGVSMC_CACHE_DIR`` or ``~/.cache/agvsmc``, then ``numba-<hash of the sources>``.
    """
    h = hashlib.sha256(Path(__file__).read_bytes())  # the compile options live here
    for name, mod in sorted(_modules().items()):
        h.update(name.encode())
        h.update(Path(mod.__file__).read_bytes())
    base = os.environ.get("AGVSMC_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "agvsmc")
    return Path(base) / f"numba-{h.hexdigest()[:16]}"


@functools.cache
def compiled() -> types.SimpleNamespace:
    """The compiled twins, as attributes named like the originals (compiled lazily, cached)."""
    import numba

    numba.config.CACHE_DIR = str(cache_dir())
    mods = _modules()
    ns: dict = {"math": math, "np": np, "prange": numba.prange}
    for mod in mods.values():  # module-level numeric constants the functions read
        for key, val in vars(mod).items():
            if isinstance(val, (int, float)) and not isinstance(val, bool) and key.isupper() \
                    or key.startswith("_") and isinstance(val, float):
                ns.setdefault(key, val)
    out = {}
    for mod_name, fn_name in TWINNED:
        f = getattr(mods[mod_name], fn_name)
        g = types.FunctionType(f.__code__, ns, f.__name__, f.__defaults__, f.__closure__)
        g.__module__, g.__qualname__, g.__doc__ = f.__module__, f.__qualname__, f.__doc__
        options = {"cache": True, "error_model": "numpy"}
        if fn_name in _PARALLEL:
            options["parallel"] = True
        out[fn_name] = ns[fn_name] = numba.njit(**options)(g)
    return types.SimpleNamespace(**out)
