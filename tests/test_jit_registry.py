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
    saved = (
        dict(law_base.LAWS),
        dict(law_base.LAW_CODES),
        list(law_base._KERNELS),
        list(law_base._ADAPTERS),
        dict(_jit._TWINS),
        set(_jit._DISPATCHED),
    )
    try:
        yield
    finally:
        for target, value in zip(
            (
                law_base.LAWS,
                law_base.LAW_CODES,
                law_base._KERNELS,
                law_base._ADAPTERS,
                _jit._TWINS,
                _jit._DISPATCHED,
            ),
            saved,
        ):
            target.clear()
            target.update(value) if isinstance(target, (dict, set)) else target.extend(value)
        _jit._GENERATION[0] += 1
        for module in ("notebook", "a", "b", "other_notebook"):
            sys.modules.pop(module, None)


def test_a_law_registered_after_compilation_reaches_the_compiled_dispatch(restore_registries):
    before = _jit.compiled()
    package_key = before.rate_by_code._agvsmc_key
    law = _define(NOTEBOOK_LAW.format(scale=2.0))["ScaledLaw"]()
    assert law.code == len(law_base.LAWS) - 1
    fast = _jit.compiled()
    assert fast is not before and fast.rate_by_code(law.code, law.kernel_params, 1.0) == -3.0
    assert law.rate(-1.0) == 3.0
    # the package's own compiled code calls the new law: it cannot share the package's
    # cache entries (the dispatch and every kernel that calls it are keyed anew)
    first_key = fast.rate_by_code._agvsmc_key
    assert first_key != package_key
    assert fast.smc_step._agvsmc_key != before.smc_step._agvsmc_key
    assert fast.plant_step._agvsmc_key == before.plant_step._agvsmc_key  # calls no law

    # the cell run again with other code: the law is replaced under its code, not stale
    again = _define(NOTEBOOK_LAW.format(scale=5.0))["ScaledLaw"]()
    assert again.code == law.code
    assert _jit.compiled().rate_by_code(again.code, again.kernel_params, 1.0) == -7.5
    assert _jit.compiled().rate_by_code._agvsmc_key not in (package_key, first_key)


def test_a_law_of_that_name_from_elsewhere_is_refused(restore_registries):
    _define(NOTEBOOK_LAW.format(scale=2.0))
    with pytest.raises(RuntimeError) as exc:
        _define(NOTEBOOK_LAW.format(scale=2.0), module="other_notebook")
    assert str(exc.value) == "reaching law 'test-scaled' registered twice"


def test_twins_of_one_name_from_two_modules_are_refused(restore_registries):
    first = _define(
        "from agvsmc._jit import twin\n@twin\ndef helper_twin(x):\n    return x\n", module="a"
    )
    assert _jit._TWINS["helper_twin"] is first["helper_twin"]
    with pytest.raises(RuntimeError) as exc:
        _define(
            "from agvsmc._jit import twin\n@twin\ndef helper_twin(x):\n    return 2 * x\n",
            module="b",
        )
    assert str(exc.value) == "two compiled twins are named 'helper_twin': a and b"


def test_the_compiled_loop_of_an_outside_controller_is_named_by_its_code(restore_registries):
    assert _jit.kernel_tag("SMCController", SMCController.kernel_step) == "SMCController"
    step = (
        "from agvsmc._jit import twin\n@twin\ndef my_step(d, m, t, x, xd, yd, hd):\n    return {}\n"
    )
    one = _jit.kernel_tag("Mine", _define(step.format("x"))["my_step"])  # no file to read
    two = _jit.kernel_tag("Mine", _define(step.format("m"))["my_step"])
    assert one.startswith("Mine_") and two.startswith("Mine_") and one != two
    assert _jit.kernel_tag("Mine", _define(step.format("x"))["my_step"]) == one


def test_compiled_twin_refuses_a_function_that_is_not_a_twin():
    def not_a_twin(x):
        return x

    with pytest.raises(RuntimeError) as exc:
        _jit.compiled_twin(not_a_twin)
    assert str(exc.value) == (
        f"{__name__}.not_a_twin is not marked as a compiled twin (agvsmc._jit.twin)"
    )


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

    code = (
        "from agvsmc import _jit\n"
        "first = sorted(f.__name__ for f in _jit.twins())\n"
        "import agvsmc.control, agvsmc.laws, agvsmc.paths, agvsmc.plant, agvsmc.sensing, "
        "agvsmc.sim, agvsmc.studies, agvsmc.report\n"
        "assert first == sorted(f.__name__ for f in _jit.twins()), 'missing twins'\n"
        "print(len(first))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert int(done.stdout) > 50


_KEYS_SCRIPT = """
import json
from agvsmc import _jit
from agvsmc.control.base import CONTROLLERS, controller_spec
from agvsmc.sim.loop import loop_for

built = _jit.compiled()  # dispatchers only: nothing is compiled until called
keys = {name: getattr(value, "_agvsmc_key") for name, value in vars(built).items()
        if hasattr(value, "_agvsmc_key")}
for name in sorted(CONTROLLERS):
    loop = loop_for(controller_spec(name).cls, compiled=True)
    keys["run_chunk:" + name] = loop.run_chunk._agvsmc_key
print(json.dumps(keys))
"""


def _keys_of(tree) -> dict:
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": str(tree), "AGVSMC_CACHE_DIR": str(tree / "cache")}
    done = subprocess.run(
        [sys.executable, "-c", _KEYS_SCRIPT],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=tree,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_the_cache_keys_follow_the_code_each_kernel_reaches(tmp_path):
    """An edit to the command line or a report changes no key (nothing is compiled again);
    an edit to one reaching law changes the keys of the kernels that can call a law, and
    not the others."""
    import shutil
    from pathlib import Path

    source = Path(_jit.__file__).resolve().parent
    tree = tmp_path / "tree"
    shutil.copytree(source, tree / "agvsmc", ignore=shutil.ignore_patterns("__pycache__"))
    before = _keys_of(tree)
    assert len(before) > 60  # (the SMC modes share one class, and so one loop and key)

    for name in ("cli.py", "report/sections.py", "studies/sweep.py"):
        path = tree / "agvsmc" / name
        path.write_text(path.read_text() + "\n# an edit\nEDITED = 1\n")
    assert _keys_of(tree) == before

    law = tree / "agvsmc" / "laws" / "classic.py"
    text = law.read_text()
    assert text.count("@_jit.twin\ndef ") == 1
    head, rest = text.split("@_jit.twin\ndef ", 1)
    signature, body = rest.split(":\n", 1)
    law.write_text(f"{head}@_jit.twin\ndef {signature}:\n    edited = 1.0  # noqa: F841\n{body}")
    after = _keys_of(tree)
    changed = {name for name in before if after[name] != before[name]}
    assert "rate_by_code" in changed and "smc_step" in changed
    assert "run_chunk:discrete" in changed
    assert "plant_step" not in changed and "run_chunk:kanayama" not in changed
    assert len(changed) < len(before) / 2


def test_prune_keeps_the_newest_versions_of_each_function(tmp_path):
    import os

    cache = tmp_path / "numba"
    sub = cache / "sim_0123"
    sub.mkdir(parents=True)
    (tmp_path / "numba-0528e5ae9c76c3dd").mkdir()  # the layout before keys
    names = []
    for age, key in enumerate(["a" * 12, "b" * 12, "c" * 12, "d" * 12, "e" * 12]):
        base = f"loop.run_chunk__SMCController__k{key}-{300 + 7 * age}.py311"  # lines move
        for suffix in (".nbi", ".0.nbc", ".1.nbc"):
            path = sub / (base + suffix)
            path.write_text("x")
            os.utime(path, (1e9 - age * 100, 1e9 - age * 100))  # a is the newest
        names.append(base)
    (sub / "other.f-10.py311.nbi").write_text("x")  # not keyed: not ours to prune
    removed = _jit.prune_cache(cache, keep=3)
    assert removed == 1 + 2 * 3
    left = sorted(p.name for p in sub.iterdir())
    assert left == sorted(
        [n + s for n in names[:3] for s in (".nbi", ".0.nbc", ".1.nbc")] + ["other.f-10.py311.nbi"]
    )
    assert not (tmp_path / "numba-0528e5ae9c76c3dd").exists()
