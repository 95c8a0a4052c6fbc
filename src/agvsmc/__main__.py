"""``python -m agvsmc``: the command line (the same as the ``agvsmc`` script)."""

from .cli import console

if __name__ == "__main__":  # (importing the module, as a docs walk does, runs nothing)
    console()
