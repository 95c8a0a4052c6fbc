"""``python -m agvsmc``: the command line (the same as the ``agvsmc`` script)."""

from .cli import main

raise SystemExit(main())
