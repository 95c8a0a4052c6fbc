"""agvsmc: trajectory-tracking sliding mode control of differential-drive AGVs.

Implements and verifies Han, Cheng, Xu, "Trajectory Tracking Control of AGV Based on
Sliding Mode Control With the Improved Reaching Law", IEEE Access 7 (2019).

Subpackages, by concept: :mod:`agvsmc.laws` (reaching laws, Eq 34-44),
:mod:`agvsmc.plant` (frames and the vehicle, Eq 1-4, 17-33), :mod:`agvsmc.control`
(controllers, Eq 5-16, 45-50), :mod:`agvsmc.paths` (references, Eq 53-55),
:mod:`agvsmc.sim` (simulation, batch engine, Monte Carlo), :mod:`agvsmc.studies` (the
paper's experiments) and :mod:`agvsmc.report` (figures and the report). The names below
are the public API.
"""

#: Where each public name lives: imported on first use (PEP 562), so that ``import
#: agvsmc`` and the command line's first instant load no numerics.
_PUBLIC = {
    "errors": ("AgvsmcError", "NumericalError", "ParameterError"),
    "laws": (
        "LAWS",
        "ConstantLaw",
        "DoublePowerLaw",
        "ExponentialLaw",
        "ImprovedLaw",
        "PowerLaw",
        "QuickPowerLaw",
        "ReachingLaw",
        "ReachingTrajectory",
        "make_law",
        "register_law",
    ),
    "plant": ("DiscretePlant", "PlantEffects", "State", "VehicleParams"),
    "paths": ("Reference", "Setpoint", "Trajectory", "WaypointPath", "make_trajectory"),
    "control": (
        "CONTROLLERS",
        "ControlOutput",
        "Controller",
        "Gains",
        "SMCController",
        "make_controller",
        "register_controller",
    ),
    "sim": (
        "DivergenceError",
        "Disturbance",
        "Noise",
        "RunConfig",
        "SimulationResult",
        "RunResult",
        "EnsembleResult",
        "Uncertainty",
        "run_batch",
        "run_montecarlo",
        "simulate",
    ),
}
_HOME = {name: module for module, names in _PUBLIC.items() for name in names}
_SUBPACKAGES = (
    "laws",
    "plant",
    "paths",
    "control",
    "sensing",
    "sim",
    "studies",
    "report",
    "envs",
    "interop",
)


def __getattr__(name: str):
    import importlib

    value: object
    if name == "__version__":  # (importlib.metadata costs 20 ms: not at import)
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("agvsmc")
        except PackageNotFoundError:  # pragma: no cover - running from a source tree
            value = "0+unknown"
    elif name in _HOME:
        value = getattr(importlib.import_module(f".{_HOME[name]}", __name__), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'agvsmc' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "__version__",
    "AgvsmcError",
    "NumericalError",
    "ParameterError",
    "LAWS",
    "ReachingLaw",
    "ReachingTrajectory",
    "make_law",
    "register_law",
    "ConstantLaw",
    "ExponentialLaw",
    "PowerLaw",
    "QuickPowerLaw",
    "DoublePowerLaw",
    "ImprovedLaw",
    "VehicleParams",
    "State",
    "DiscretePlant",
    "Reference",
    "Setpoint",
    "Trajectory",
    "WaypointPath",
    "make_trajectory",
    "CONTROLLERS",
    "Controller",
    "ControlOutput",
    "Gains",
    "SMCController",
    "make_controller",
    "register_controller",
    "DivergenceError",
    "Disturbance",
    "Noise",
    "RunConfig",
    "SimulationResult",
    "RunResult",
    "EnsembleResult",
    "Uncertainty",
    "run_batch",
    "run_montecarlo",
    "simulate",
]
