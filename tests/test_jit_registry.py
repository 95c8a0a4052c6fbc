"""Twins and laws defined outside the package (a user's notebook): registered after the first
compilation, defined again with different code, typed at a prompt (no source file)."""

from __future__ import annotations

import sys
import textwrap
import types

import pytest

from agvsmc import _jit
from agvsmc.control import SMCController
from agvsmc.laws import base as law_base

NOTEBOOK_LAW = textwrap.dedent("""
    from dataclasses import dataclass
    from typing import ClassVar
    from agvsmc.laws.base import ReachingLaw, register_law
    from agvsmc.laws.bounds import GAIN
    from agvsmc.validation import param

    SCALE = {scale}

    def scaled_rate(s, k):
        if s > 0.0:
            return -SCALE * k
        if s < 0.0:
            return SCALE * k
        return 0.0

    @register_law
    @dataclass(frozen=True, kw_only=True)
    class ScaledLaw(ReachingLaw):
        name: ClassVar[str] = "test-scaled"
        equation: ClassVar[str] = "ds/dt = -SCALE k sgn(s)"
        rate_kernel = staticmethod(scaled_rate)
        k: float = param(1.5, GAIN, "gain")

        def _travel_time(self, a_hi, a_lo):
            return (a_hi - a_lo) / (SCALE * self.k)

        def _magnitude_at(self, a0, t):
            return a0 - SCALE * self.k * t
""")


def _define(source: str, module: str = "notebook") -> dict:
    """Run ``source`` as a notebook cell would: in module ``module``, with no source file."""
    mod = sys.modules.setdefault(module, types.ModuleType(module))
    exec(compile(source, "<cell>", "exec"), mod.__dict__)
    return mod.__dict__


@pytest.fixture
def restore_registries():
    _jit.twins()  # every module's twins registered first: the restore keeps them
    saved = (dict(law_base.LAWS), dict(law_base.LAW_CODES), list(law_base._KERNELS),
             list(law_base._ADAPTERS), dict(_jit._TWINS), set(_jit._DISPATCHED))
    try:
        yield
    finally:
        for target, value in zip((law_base.LAWS, law_base.LAW_CODES, law_base._KERNELS,
                                  law_base._ADAPTERS, _jit._TWINS, _jit._DISPATCHED), saved):
            target.clear()
            target.update(value) if isinstance(target, (dict, set)) else target.extend(value)
        _jit._GENERATION[0] += 1
        for module in ("notebook", "a", "b", "other_notebook"):
            sys.modules.pop(module, None)


def test_a_law_registered_after_compilation_reaches_the_compiled_dispatch(restore_registries):
    before = _jit.compiled()
    package_dir = _jit.cache_dir()
    law = _define(NOTEBOOK_LAW.format(scale=2.0))["ScaledLaw"]()
    assert law.code == len(law_base.LAWS) - 1
    fast = _jit.compiled()
    assert fast is not before and fast.rate_by_code(law.code, law.kernel_params, 1.0) == -3.0
    assert law.rate(-1.0) == 3.0
    # the package's own compiled code calls the new law: it cannot share the package's cache
    first_dir = _jit.cache_dir()
    assert first_dir != package_dir and first_dir.name.startswith(package_dir.name + "-")

    # the cell run again with other code: the law is replaced under its code, not stale
    again = _define(NOTEBOOK_LAW.format(scale=5.0))["ScaledLaw"]()
    assert again.code == law.code
    assert _jit.compiled().rate_by_code(again.code, again.kernel_params, 1.0) == -7.5
    assert _jit.cache_dir() not in (package_dir, first_dir)


def test_a_law_of_that_name_from_elsewhere_is_refused(restore_registries):
    _define(NOTEBOOK_LAW.format(scale=2.0))
    with pytest.raises(RuntimeError) as exc:
        _define(NOTEBOOK_LAW.format(scale=2.0), module="other_notebook")
    assert str(exc.value) == "reaching law 'test-scaled' registered twice"


def test_twins_of_one_name_from_two_modules_are_refused(restore_registries):
    first = _define("from agvsmc._jit import twin\n@twin\ndef helper_twin(x):\n    return x\n",
                    module="a")
    assert _jit._TWINS["helper_twin"] is first["helper_twin"]
    with pytest.raises(RuntimeError) as exc:
        _define("from agvsmc._jit import twin\n@twin\ndef helper_twin(x):\n    return 2 * x\n",
                module="b")
    assert str(exc.value) == "two compiled twins are named 'helper_twin': a and b"


def test_the_compiled_loop_of_an_outside_controller_is_named_by_its_code(restore_registries):
    assert _jit.kernel_tag("SMCController", SMCController.kernel_step) == "SMCController"
    step = "from agvsmc._jit import twin\n@twin\ndef my_step(d, m, t, x, xd, yd, hd):\n    return {}\n"
    one = _jit.kernel_tag("Mine", _define(step.format("x"))["my_step"])  # no file to read
    two = _jit.kernel_tag("Mine", _define(step.format("m"))["my_step"])
    assert one.startswith("Mine_") and two.startswith("Mine_") and one != two
    assert _jit.kernel_tag("Mine", _define(step.format("x"))["my_step"]) == one


def test_compiled_twin_refuses_a_function_that_is_not_a_twin():
    def not_a_twin(x):
        return x

    with pytest.raises(RuntimeError) as exc:
        _jit.compiled_twin(not_a_twin)
    assert str(exc.value) == (f"{__name__}.not_a_twin is not marked as a compiled twin "
                              f"(agvsmc._jit.twin)")


def test_the_controller_step_is_compiled_into_the_loop_and_others_are_not():
    """smc_step is an inlined twin (numba inline="always"); an ordinary twin is not. That it
    gives the same numbers is the batch = single-run tests' job."""
    import agvsmc.sim  # noqa: F401  (registers the loop's twins)

    built = _jit.compiled()
    assert built.smc_step.targetoptions.get("inline") == "always"
    assert "inline" not in built.plant_step.targetoptions
    assert "inline" not in built.metrics_step.targetoptions


def test_every_twin_is_registered_without_importing_the_package_first():
    """``import agvsmc`` loads its subpackages on first use: the compiled namespace must
    still hold every twin, as it does once every subpackage is imported."""
    import subprocess
    import sys

    code = ("from agvsmc import _jit\n"
            "first = sorted(f.__name__ for f in _jit.twins())\n"
            "import agvsmc.control, agvsmc.laws, agvsmc.paths, agvsmc.plant, agvsmc.sensing, "
            "agvsmc.sim, agvsmc.studies, agvsmc.report\n"
            "assert first == sorted(f.__name__ for f in _jit.twins()), 'missing twins'\n"
            "print(len(first))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert int(done.stdout) > 50
