"""Test configuration: deterministic property tests (no example database, fixed seed).

Run ``pytest --hypothesis-profile=explore`` for fresh random examples.
"""

import pytest
from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile("deterministic")


@pytest.fixture
def cli(capsys):
    """``cli(*argv) -> (exit code, stdout, stderr)`` of one ``agvsmc`` command in-process."""
    from agvsmc.cli import main

    def run(*argv):
        code = main([str(a) for a in argv])
        out, err = capsys.readouterr()
        return code, out, err

    return run
