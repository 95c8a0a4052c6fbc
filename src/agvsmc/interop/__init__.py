"""Bridges from agvsmc to other libraries, each an optional extra.

:mod:`agvsmc.interop.control` (``pip install agvsmc[control]``): the linear drive model as
python-control state-space systems, and the plant, any registered controller and their
closed loop as discrete-time python-control blocks (docs/interop-control.md).

Nothing here is imported by ``import agvsmc``: import the submodule you need; only it
imports the other library.
"""

__all__: list[str] = []
