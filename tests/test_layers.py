"""The package's layers (docs/architecture.md): a module imports only from its own layer
and the layers below it, at the top of the file or inside a function. Read from the source
(every ``import``), not from what happens to be loaded."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "agvsmc"

#: Layer of each subpackage or top-level module, lowest first; a module may import its own
#: layer and those below.
LAYERS = {
    "errors": 0,
    "validation": 0,
    "_jit": 0,
    "_extras": 0,
    "_signal": 0,
    "output": 0,
    "laws": 1,
    "plant": 1,
    "paths": 1,
    "sensing": 2,
    "control": 3,
    "sim": 4,
    "studies": 5,
    "interop": 5,
    "envs": 5,
    "report": 6,
    "cli": 7,
    "cli_parser": 7,
    "cli_studies": 7,
    "_program": 7,
    "__main__": 7,
    "__init__": 7,
}


def _part(module: str) -> str:
    """The subpackage or top-level module a dotted name inside agvsmc belongs to."""
    return module.split(".")[0]


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, agvsmc module) of every import of an agvsmc module in ``path``."""
    rel = path.relative_to(SRC).with_suffix("")
    package = list(rel.parts[:-1]) if rel.name != "__init__" else list(rel.parts[:-1])
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
                names = [".".join([*base, *(node.module.split(".") if node.module else [])])]
                if not node.module:
                    names = [".".join([*base, a.name]) for a in node.names]
            elif node.module and node.module.split(".")[0] == "agvsmc":
                names = (
                    [node.module[len("agvsmc.") :]]
                    if node.module != "agvsmc"
                    else [a.name for a in node.names]
                )
            else:
                continue
            out += [(node.lineno, n) for n in names if n]
        elif isinstance(node, ast.Import):
            out += [
                (node.lineno, a.name[len("agvsmc.") :])
                for a in node.names
                if a.name.startswith("agvsmc.")
            ]
    return out


def _modules():
    return sorted(p for p in SRC.rglob("*.py"))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(SRC)))
def test_no_module_imports_a_layer_above_its_own(path):
    rel = path.relative_to(SRC)
    own = _part(".".join(rel.with_suffix("").parts))
    assert own in LAYERS, f"{rel}: give it a layer"
    above = [
        (line, name) for line, name in _imports(path) if LAYERS.get(_part(name), -1) > LAYERS[own]
    ]
    assert not above, f"{rel} imports from above its layer: {above}"


def test_the_walk_finds_the_imports_it_must():
    # the reader itself: relative imports at two levels, absolute ones, inside functions
    found = dict((name, line) for line, name in _imports(SRC / "sim" / "results.py"))
    assert "sim.plots" in found and "errors" in found
    assert any(name.startswith("control") for _, name in _imports(SRC / "sim" / "config.py"))
